"""The generic English front end (issue 23): any voice aligns from its text, or is refused clearly."""

from __future__ import annotations

import csv
import shutil
import subprocess

import numpy as np
import pytest

from avdb.align.generic import align_text, avdb_phone, recognize, text_words
from avdb.align.lexicon import read_lexicon
from avdb.config import GenericConfig
from avdb.corpus.phones import CLASS_OF
from avdb.errors import InputError
from avdb.evaluate.boundaries import score_boundaries
from tests.conftest import REAL

VOICES = REAL.parent / "voices"
needs_voices = pytest.mark.skipif(not (VOICES / "voices.tsv").exists(), reason="../shared/data/voices is not present")
needs_hprc = pytest.mark.skipif(not (REAL / "hprc-F01").exists(), reason="../shared/data/real is not present")
# the words of the shared voices' transcripts that no dictionary has (a user's --lexicon FILE)
LEXICON = "ALIGNER AH0 L AY1 N ER0\nYKNOW Y AH0 N OW1   # y'know\n"


def voices() -> dict[str, str]:
    with open(VOICES / "voices.tsv", encoding="utf-8") as f:
        return {r["file"]: r["text"] for r in csv.DictReader(f, delimiter="\t")}


def wav(name: str) -> np.ndarray:
    from avdb.corpus.audio import read_wav

    return read_wav(VOICES / name).samples


def hprc(speaker: str):
    """(16 kHz samples, sentence, phone labels of the file) of an HPRC take."""
    from avdb.corpus.adapters.hprc import _intervals, read_hprc
    from avdb.corpus.audio import resample

    mat = next((REAL / ("hprc-F01" if speaker == "F01" else "hprc")).glob(f"{speaker}_*.mat"))
    a = read_hprc(mat)["AUDIO"]
    x = resample(np.asarray(a.SIGNAL, np.float32).reshape(-1), int(a.SRATE), 16000)
    return x / np.abs(x).max() * 0.9, str(a.SENTENCE), _intervals(a.PHONES, mat, "PHONES")


@pytest.fixture(scope="module")
def lexicon(tmp_path_factory):
    p = tmp_path_factory.mktemp("lex") / "lexicon.txt"
    p.write_text(LEXICON, encoding="utf-8")
    return read_lexicon(p)


def covers(labels, duration: float) -> bool:
    ph = labels.phones
    return (abs(ph[0][1]) < 1e-9 and abs(ph[-1][2] - duration) < 1e-6
            and all(abs(a[2] - b[1]) < 1e-9 for a, b in zip(ph, ph[1:])) and all(b > a for _, a, b in ph))


def test_pocketsphinx_phones_map_onto_avdbs():
    assert [avdb_phone(p) for p in ("SIL", "+NSN+", "+SPN+", "AH", "ZH", "HH")] == ["sil", "sil", "sil", "ah", "zh", "hh"]
    assert text_words("Montréal, \u201cforced\u201d ALIGNER!") == ["montréal", "forced", "aligner"]


def test_words_no_dictionary_has_are_one_error_that_names_them_all():
    x = np.zeros(16000, np.float32)
    with pytest.raises(InputError, match=r"2 words are not in .*'aligner', 'yknow'.*--lexicon FILE") as e:
        align_text(x, "the Aligner, yknow, aligner", source="talk.txt")
    assert str(e.value).startswith("talk.txt: ") and "WORD PH1 PH2" in str(e.value)
    with pytest.raises(InputError, match="holds no words"):
        align_text(x, " ... ")


@needs_voices
def test_mfa_michael_aligns_from_its_text_close_to_mfa(lexicon):
    from avdb.corpus.labels import read_textgrid

    x = wav("mfa_michael.wav")
    labels = align_text(x, voices()["mfa_michael.wav"], lexicon=lexicon)
    assert covers(labels, len(x) / 16000)
    assert [w for w, _, _ in labels.words] == ["montreal", "forced", "aligner"]
    assert [p for p, _, _ in labels.phones if p != "sil"][-5:] == ["ah", "l", "ay", "n", "er"]   # the lexicon's
    assert any("aligner" in n and "lexicon.txt" in n for n in labels.notes)
    assert labels.confidence.ok and labels.phone_pass == "pocketsphinx"
    s = score_boundaries(labels.phones, read_textgrid(VOICES / "mfa_michael.mfa.TextGrid").tier("phones"))
    assert s["within_50ms"] >= 0.9 and s["mean_ms"] < 25


@needs_voices
def test_a_lexicon_never_changes_another_calls_dictionary(lexicon):
    x = wav("mfa_michael.wav")
    align_text(x, "montreal forced aligner", lexicon=lexicon)
    with pytest.raises(InputError, match="'aligner'"):
        align_text(x, "montreal forced aligner")
    other = align_text(x, "montreal forced aligner", lexicon={"aligner": [["AH", "L", "AY", "N", "ER", "Z"]]})
    assert [p for p, _, _ in other.phones if p != "sil"][-2:] == ["er", "z"]


@needs_voices
@pytest.mark.parametrize("name", ["61-70968-0000.wav", "acoustic_corpus.wav", "cold_corpus.wav", "mfa_michael.wav",
                                  "common_voice_en_22058264.wav", "common_voice_en_22058266.wav",
                                  "common_voice_en_22058267.wav"])
def test_every_real_voice_aligns_from_its_text_and_is_accepted(name, lexicon):
    x = wav(name)
    labels = align_text(x, voices()[name], lexicon=lexicon)
    c = labels.confidence
    assert c.ok, c.describe()
    assert c.reached_end and [w for w, _, _ in labels.words] == text_words(voices()[name])
    assert covers(labels, len(x) / 16000) and all(p in CLASS_OF for p, _, _ in labels.phones)


@needs_voices
def test_the_espeak_voice_is_refused_unless_every_phone_is_plausible():
    labels = align_text(wav("espeak_en.wav"), voices()["espeak_en.wav"])
    c = labels.confidence
    if c.ok:   # allowed only with plausible durations, every word in order
        assert not c.implausible_phones and c.reached_end
    else:
        assert c.problems and c.score < 0.5 and "the alignment did not reach the end" in c.describe()


@needs_voices
def test_another_sentences_text_is_refused():
    labels = align_text(wav("61-70968-0000.wav"), "the birch canoe slid on the smooth planks")
    assert not labels.confidence.ok and labels.confidence.score < 0.5


def test_white_noise_with_a_text_is_refused():
    x = (0.1 * np.random.default_rng(3).normal(size=3 * 16000)).astype(np.float32)
    c = align_text(x, "a rod is used to catch pink salmon").confidence
    assert not c.ok and any("no speech" in p for p in c.problems) and c.explained is None


@needs_hprc
def test_hprc_boundaries_from_the_text_agree_with_the_files_labels():
    for speaker in ("F01", "M01"):
        x, sentence, ref = hprc(speaker)
        labels = align_text(x, sentence)
        s = score_boundaries(labels.phones, ref)
        assert labels.confidence.ok and s["within_50ms"] >= 0.95, (speaker, s)


@needs_hprc
@pytest.mark.xdist_group("librosa")
def test_fast_speech_still_aligns_and_the_split_fallback_stays_inside_the_words():
    import librosa

    x, sentence, _ = hprc("F01")
    fast = librosa.effects.time_stretch(x, rate=2.5)           # 1.0 s for 28 phones
    labels = align_text(fast, sentence)
    assert labels.confidence.reached_end and len(labels.words) == 8
    split = align_text(x, sentence, cfg=GenericConfig(phone_pass=False))
    assert split.phone_pass == "split" and any("phone pass failed" in n for n in split.notes)
    for w, a, b in split.words:
        inside = [p for p, s, e in split.phones if s >= a - 1e-9 and e <= b + 1e-9 and p != "sil"]
        assert inside, w
    assert [p for p, _, _ in split.phones if p != "sil"] == [p for p, _, _ in labels.phones if p != "sil"]


@needs_voices
def test_recognition_reports_the_words_found_and_agreement_with_a_text():
    x = wav("61-70968-0000.wav")[: int(1.95 * 16000)]      # "he began a confused complaint against"
    text = " ".join(voices()["61-70968-0000.wav"].split()[:6])
    labels = recognize(x, text=text)
    found = labels.recognized.split()
    assert len(found) >= 4 and labels.text == labels.recognized
    assert labels.confidence.agreement is not None and labels.confidence.agreement >= 0.5
    assert [w for w, _, _ in labels.words] == found and covers(labels, len(x) / 16000)
    assert recognize(x).confidence.agreement is None


@pytest.mark.skipif(shutil.which("flite") is None, reason="flite is not installed")
def test_a_generated_voice_is_accepted_with_its_text_and_refused_with_another(tmp_path):
    from avdb.corpus.audio import read_wav

    out = tmp_path / "slt.wav"
    subprocess.run(["flite", "-voice", "slt", "-t", "The boy was there when the sun rose.", "-o", str(out)],
                   check=True, capture_output=True)
    x = np.concatenate([np.zeros(4800, np.float32), read_wav(out).samples, np.zeros(4800, np.float32)])
    right = align_text(x, "The boy was there when the sun rose.")
    wrong = align_text(x, "Glue the sheet to the dark blue background.")
    assert right.confidence.ok and not wrong.confidence.ok
    assert align_text(x, "The boy was there when the sun rose.").phones == right.phones   # whatever came before
