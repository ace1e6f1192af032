"""Issue 29, the smaller points of ``import --align``: ``lexicon.txt`` is read as every input is (a
FIFO is named, never waited on; a link's target is not echoed), words are whole after NFC (a
combining accent does not split ``varlé``), and ``sil`` for a take of speech is refused by the
coverage check. Each failure is one InputError and the store stays as it was."""

from __future__ import annotations

import os

import pytest

from avdb.errors import InputError
from tests.guards import no_hang


def counts(store):
    from avdb.store.corpus_io import table_counts

    with store.connect() as conn:
        c = table_counts(conn)
    c.pop("imports")
    return c


def text_only(session_copy, demo_corpus, name, takes=("neutral", "s001_r1", "s001_r2"), keep=()):
    """A copy of some demo takes with takes.tsv and no TextGrids (except ``keep``)."""
    folder = session_copy(takes, name=name)
    lines = (demo_corpus / "takes.tsv").read_text(encoding="utf-8").splitlines()
    rows = [lines[0]] + [ln for ln in lines[1:] if ln.split("\t")[0] in takes]
    (folder / "takes.tsv").write_text("\n".join(rows) + "\n", encoding="utf-8")
    for p in folder.glob("*.TextGrid"):
        if p.stem not in keep:
            p.unlink()
    return folder


def set_text(folder, take, text):
    lines = (folder / "takes.tsv").read_text(encoding="utf-8").splitlines()
    out = []
    for ln in lines:
        cols = ln.split("\t")
        if cols[0] == take:
            cols[3] = text
        out.append("\t".join(cols))
    (folder / "takes.tsv").write_text("\n".join(out) + "\n", encoding="utf-8")


def refused(store, folder, match):
    from avdb.importer import import_path

    before = counts(store)
    with no_hang(120), pytest.raises(InputError, match=match) as e:
        import_path(store, folder, align=True)
    assert "\n" not in str(e.value)
    assert counts(store) == before
    return str(e.value)


# -- lexicon.txt ---------------------------------------------------------------------------------

def test_a_fifo_lexicon_is_named_not_waited_on(session_copy, demo_corpus, store):
    folder = text_only(session_copy, demo_corpus, "fifo")
    os.mkfifo(folder / "lexicon.txt")
    refused(store, folder, r"lexicon\.txt: is a FIFO, not a regular file")


def test_a_fifo_lexicon_of_a_session_with_nothing_to_transcribe(session_copy, demo_corpus, store):
    """Only the neutral take lacks labels (it is silence): the lexicon is not needed, but it is
    still part of the plan's content hash, which read it with a plain read_bytes() and hung."""
    folder = text_only(session_copy, demo_corpus, "fifo2", keep=("s001_r1", "s001_r2"))
    os.mkfifo(folder / "lexicon.txt")
    refused(store, folder, r"lexicon\.txt: is a FIFO, not a regular file")


def test_a_dangling_lexicon_link_is_named(session_copy, demo_corpus, store, tmp_path):
    folder = text_only(session_copy, demo_corpus, "dangling")
    (folder / "lexicon.txt").symlink_to(tmp_path / "gone.txt")
    refused(store, folder, r"lexicon\.txt: no such file")


def test_a_linked_lexicon_does_not_echo_its_target(session_copy, demo_corpus, store, tmp_path):
    secret = tmp_path / "secret.txt"
    secret.write_text("admin:x:0:0:hunter2:/home/admin:/bin/bash\nhunter2\n", encoding="utf-8")
    folder = text_only(session_copy, demo_corpus, "linked")
    (folder / "lexicon.txt").symlink_to(secret)
    msg = refused(store, folder, r"lexicon\.txt \(line 1\): a word without phones")
    assert "admin" not in msg and "hunter2" not in msg and "bash" not in msg
    secret.write_text("word HUNTER2 X\n", encoding="utf-8")
    msg = refused(store, folder, r"lexicon\.txt \(line 1\): 2 tokens are not ARPAbet phones")
    assert "HUNTER2" not in msg


def test_a_lexicon_of_its_own_quotes_only_word_like_tokens(session_copy, demo_corpus, store):
    folder = text_only(session_copy, demo_corpus, "ownlex")
    (folder / "lexicon.txt").write_text("zzxq Z IH1 K S\nfoo F UW1 Q\n", encoding="utf-8")
    refused(store, folder, r"lexicon\.txt \(line 2\): 'Q' is not an ARPAbet phone")
    (folder / "lexicon.txt").write_text("root:x:0:0:/root:/bin/bash\n", encoding="utf-8")
    msg = refused(store, folder, r"\(line 1\): a word without phones")
    assert "/bin/bash" not in msg


# -- Unicode -------------------------------------------------------------------------------------

def test_words_are_nfc_and_combining_marks_do_not_split_them():
    from avdb.align.lexicon import words_of

    assert words_of("Varle\u0301 cafe\u0301s") == ["varl\u00e9", "caf\u00e9s"]
    assert words_of("varl\u00e9") == words_of("varle\u0301")              # composed = decomposed
    assert words_of("q\u0301x, it's") == ["q\u0301x", "it's"]             # no composed form: still one word


def test_the_unknown_word_error_names_whole_words(session_copy, demo_corpus, store):
    folder = text_only(session_copy, demo_corpus, "accents")
    set_text(folder, "s001_r2", "yoichi smock varle\u0301 teasley")
    msg = refused(store, folder, r"1 word is in neither the CMU dictionary nor lexicon\.txt")
    assert "'varl\u00e9' (take s001_r2)" in msg and "'varle'" not in msg


def test_a_lexicon_entry_matches_the_other_normal_form(session_copy, demo_corpus):
    from avdb.align.selflabel import plan_alignment
    from avdb.corpus.session import load_session

    folder = text_only(session_copy, demo_corpus, "nfc")
    set_text(folder, "s001_r2", "yoichi varl\u00e9")                    # composed in the text …
    (folder / "lexicon.txt").write_text("VARLE\u0301 V AA1 R L EY0\n", encoding="utf-8")   # … decomposed here
    plan = plan_alignment(load_session(folder, require_labels=False))
    assert plan.transcripts["s001_r2"][0] == ["yoichi", "varl\u00e9"]
    assert plan.transcripts["s001_r2"][1][1] == [["V", "AA1", "R", "L", "EY0"]]


# -- "sil" for a take of speech ------------------------------------------------------------------

SIL_TAKES = ("neutral", "s001_r1", "s001_r2", "s001_r3", "s002_r1", "s002_r2", "s003_r1", "s004_r1")


def with_quiet_take(folder):
    """Add ``quiet``: 1.5 s of room noise at −80 dBFS (a truly silent take; the demo's neutral.wav is
    noise normalised to −19 dBFS), the neutral take's markers, and the text ``sil``."""
    import numpy as np

    from avdb.corpus.audio import write_wav

    write_wav(folder / "quiet.wav", (np.random.default_rng(0).normal(0, 1e-4, 24000)).astype(np.float32))
    (folder / "quiet.trc").write_bytes((folder / "neutral.trc").read_bytes())
    with open(folder / "takes.tsv", "a", encoding="utf-8") as f:
        f.write("quiet\t\t\tsil\tnone\n")
    return folder


def test_silence_text_for_a_take_of_speech_is_refused(session_copy, demo_corpus, store):
    """The probe's case: ``sil`` for a take of speech was stored as silence. A silent take's own
    ``sil`` is fine; only the take of speech is named."""
    folder = with_quiet_take(text_only(session_copy, demo_corpus, "sil", takes=SIL_TAKES))
    set_text(folder, "s001_r2", "<sil>")
    msg = refused(store, folder, r"the text of 1 take plainly does not cover the speech: s001_r2 \(its text says "
                                 r"silence, but \d+% of the take is as loud as the session.s speech")
    assert "quiet" not in msg


def test_silence_text_for_a_silent_take_is_accepted(session_copy, demo_corpus, store):
    from avdb.importer import import_path

    folder = with_quiet_take(text_only(session_copy, demo_corpus, "silok", takes=SIL_TAKES))
    with no_hang(120):
        assert import_path(store, folder, align=True).status == "imported"
    with store.connect() as conn:
        labels = conn.exec_driver_sql("SELECT p.label FROM phones p JOIN takes t ON t.id = p.take_id "
                                      "WHERE t.name = 'quiet'").fetchall()
    assert labels == [("sil",)]
