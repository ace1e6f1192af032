"""TextGrid reading (long/short forms, UTF-8/UTF-16), phone normalisation and classes."""

from __future__ import annotations

import pytest

from avdb.corpus.labels import Interval, read_textgrid, validate_tier, write_textgrid
from avdb.corpus.phones import is_vowel, normalise_phone, phone_class
from avdb.errors import InputError

SHORT = '''File type = "ooTextFile"
Object class = "TextGrid"

0
0.9
<exists>
1
"IntervalTier"
"phones"
0
0.9
3
0
0.2
"sil"
0.2
0.55
"AA1"
0.55
0.9
"M"
'''


def test_short_form_textgrid(tmp_path):
    p = tmp_path / "short.TextGrid"
    p.write_text(SHORT, encoding="utf-8")
    tier = read_textgrid(p).tier("phones")
    assert [(iv.label, iv.start_s, iv.end_s) for iv in tier] == [("sil", 0, 0.2), ("AA1", 0.2, 0.55), ("M", 0.55, 0.9)]


@pytest.mark.parametrize("encoding", ["utf-8", "utf-8-sig", "utf-16", "utf-16-be-bom"])
def test_long_form_roundtrip_in_utf8_and_utf16(tmp_path, encoding):
    ivs = [Interval(0.0, 0.3, "sil"), Interval(0.3, 0.5, "é"), Interval(0.5, 1.0, "ŋ")]
    p = tmp_path / "a.TextGrid"
    write_textgrid(p, {"phones": ivs, "words": [Interval(0, 1.0, "café")]}, xmax=1.0)
    text = p.read_text(encoding="utf-8")
    if encoding == "utf-16-be-bom":                 # big-endian, with its mark (what the package decodes as utf-16)
        p.write_bytes(b"\xfe\xff" + text.encode("utf-16-be"))
    elif encoding != "utf-8":
        p.write_text(text, encoding=encoding)
    lf = read_textgrid(p)
    assert [iv.label for iv in lf.tier("phones")] == ["sil", "é", "ŋ"]
    assert lf.tier("words")[0].label == "café"


def test_missing_tier_lists_the_tiers_present(tmp_path):
    p = tmp_path / "a.TextGrid"
    write_textgrid(p, {"segments": [Interval(0, 1, "a")], "words": [Interval(0, 1, "w")]}, xmax=1)
    with pytest.raises(InputError, match=r"no tier named 'phones'; tiers present: 'segments', 'words'"):
        read_textgrid(p).tier("phones")


def test_garbage_is_not_a_textgrid(tmp_path):
    p = tmp_path / "a.TextGrid"
    p.write_bytes(b"\x00\x01 not a textgrid")
    with pytest.raises(InputError, match="a.TextGrid: not a readable Praat TextGrid"):
        read_textgrid(p)


@pytest.mark.parametrize("keep, what", [
    (3, "its header stops before the first tier"),
    (8, "the header declares 2 tiers, and the file holds 0"),
    (10, "tier 1 stops before its intervals count"),
    (21, "tier 'phones' declares 3 intervals, and the file holds 1 of them whole"),
    (22, "tier 'phones' declares 3 intervals, and the file holds 2 of them whole"),
    (26, "the header declares 2 tiers, and the file holds 1"),
    (33, "tier 'words' declares 2 intervals, and the file holds 0 of them whole"),
])
def test_a_textgrid_cut_short_says_so_and_where(tmp_path, keep, what):
    """A copy cut short used to read "not a readable Praat TextGrid (AttributeError: 'NoneType'
    object has no attribute 'groups')"."""
    p = tmp_path / "a.TextGrid"
    write_textgrid(p, {"phones": [Interval(0, 0.3, "sil"), Interval(0.3, 0.5, "AA1"), Interval(0.5, 1.0, "M")],
                       "words": [Interval(0, 0.3, ""), Interval(0.3, 1.0, "ma")]}, xmax=1.0)
    read_textgrid(p)                                            # whole, it reads
    p.write_text("\n".join(p.read_text().splitlines()[:keep]) + "\n")
    with pytest.raises(InputError) as err:
        read_textgrid(p)
    assert str(err.value) == (f"{p} (line {keep}, its last): the file ends early: {what} — it was cut short: "
                              "copy it again, or re-save it from Praat")


def test_a_broken_short_form_textgrid_is_not_called_cut_short(tmp_path):
    p = tmp_path / "short.TextGrid"
    p.write_text(SHORT.replace("0.55\n0.9", "0.55\nnine tenths"), encoding="utf-8")
    with pytest.raises(InputError, match="short.TextGrid: not a readable Praat TextGrid") as err:
        read_textgrid(p)
    assert "ends early" not in str(err.value)


def test_tolerance_allows_tiny_gaps_only():
    validate_tier("f", "phones", [Interval(0, 0.1, "a"), Interval(0.10005, 0.2, "b")])
    with pytest.raises(InputError, match="interval 2"):
        validate_tier("f", "phones", [Interval(0, 0.1, "a"), Interval(0.1002, 0.2, "b")])


def test_normalisation_and_classes():
    assert normalise_phone("AH0") == "ah" and normalise_phone(" EY1 ") == "ey"
    assert {normalise_phone(s) for s in ("sil", "sp", "", "pau", "SIL")} == {"sil"}
    assert phone_class("p") == phone_class("m") == "bilabial"
    assert phone_class("f") == "labiodental" and phone_class("uw") == "rounded_vowel"
    assert is_vowel("aa") and not is_vowel("s") and not is_vowel("sil")


def test_textgrid_times_keep_full_precision(tmp_path):
    """The package's default 10 µs rounding merged short intervals (half of a 1e6-interval file
    was lost and the rest passed validation); times are now read as written."""
    ivs = [Interval(k * 3e-6, (k + 1) * 3e-6, "a") for k in range(50)]
    write_textgrid(tmp_path / "fine.TextGrid", {"phones": ivs}, xmax=50 * 3e-6)
    back = read_textgrid(tmp_path / "fine.TextGrid").tier("phones")
    assert len(back) == 50
    assert [round(iv.end_s, 6) for iv in back] == [round((k + 1) * 3e-6, 6) for k in range(50)]
    validate_tier(str(tmp_path / "fine.TextGrid"), "phones", back)


def test_a_session_labelled_by_mfa_in_ipa_imports_the_same_phones(demo_corpus):
    """Import maps the Montreal Forced Aligner's IPA phones (``ɑ``, ``aj``, ``tʲ``, empty pauses,
    ``spn``) as ``synth --labels`` and boundary scoring do: onto the same avdb phones and classes."""
    from avdb.corpus.session import phone_rows
    from tests.mfa import as_mfa_ipa

    for tg in sorted(demo_corpus.glob("*.TextGrid")):
        arpabet = read_textgrid(tg).tier("phones")
        ipa = [Interval(iv.start_s, iv.end_s, as_mfa_ipa(iv.label)) for iv in arpabet]
        assert [r[1:] for r in phone_rows(ipa)] == [r[1:] for r in phone_rows(arpabet)], tg.name
    # MFA's spn (a word it could not spell: spoken, the mouth moves) is not silence where units are made
    assert phone_rows([Interval(0, 1, "spn")])[0][1] == "spn" and phone_rows([Interval(0, 1, "")])[0][1] == "sil"
