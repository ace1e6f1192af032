"""Any voice (issue 23): the front end that labels a recording without a TextGrid is chosen from the
audio, says why, and refuses labels it cannot vouch for."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from tests.cli_runner import run_avdb as avdb
from tests.conftest import REAL

VOICES = REAL.parent / "voices"
LIBRI = VOICES / "61-70968-0000.wav"
LIBRI_TEXT = "HE BEGAN A CONFUSED COMPLAINT AGAINST THE WIZARD WHO HAD VANISHED BEHIND THE CURTAIN ON THE LEFT"
needs_voices = pytest.mark.skipif(not LIBRI.exists(), reason="../shared/data/voices is not present")


@pytest.fixture(scope="module")
def aligned_store(built_store, tmp_path_factory):
    """A copy of the built demo store with the corpus aligner trained."""
    store, _ = built_store
    store.close()
    db = tmp_path_factory.mktemp("lab") / "s.duckdb"
    shutil.copy(store.path, db)
    r = avdb("train-aligner", "--db", db)
    assert r.returncode == 0, r.stderr
    return db


def test_a_corpus_speaker_gets_the_corpus_aligner(aligned_store, demo_corpus, tmp_path):
    """A demo-talker recording the store does not train on (a test take) is the store's speaker."""
    r = avdb("synth", demo_corpus / "t001_r1.wav", "-o", tmp_path / "a.json", "--json", "--db", aligned_store)
    assert r.returncode == 0, r.stderr
    lab = json.loads(r.stdout)["labelling"]
    assert lab["front_end"] == "corpus" and lab["reason"].startswith("auto: the voice matches")
    meta = json.loads((tmp_path / "a.json").read_text())
    assert meta["labelling"]["front_end"] == "corpus"


@needs_voices
def test_a_foreign_voice_gets_the_generic_front_end_and_says_why(aligned_store, tmp_path):
    r = avdb("synth", LIBRI, "--text", LIBRI_TEXT, "-o", tmp_path / "libri.json", "--db", aligned_store)
    assert r.returncode == 0, r.stderr
    assert "generic front end (auto: the voice is none of the store's speakers" in r.stdout
    out = json.loads((tmp_path / "libri.json").read_text())
    lab = out["labelling"]
    assert lab["front_end"] == "generic" and lab["confidence"]["ok"]
    phones = [u["phone"] for u in out["units"]]
    assert phones.count("sil") < len(phones) / 3 and {"k", "m", "p", "w", "z"} <= set(phones)
    # not one phone stretched over the utterance: the "one dh from 2.44 to 4.16 s"
    assert max(u["end_s"] - u["start_s"] for u in out["units"] if u["phone"] != "sil") < 0.5


@needs_voices
def test_recognition_reports_the_words_it_heard(aligned_store, tmp_path):
    r = avdb("synth", LIBRI, "-o", tmp_path / "rec.fap", "--aligner", "generic", "--json", "--db", aligned_store)
    assert r.returncode == 0, r.stderr
    heard = json.loads(r.stdout)["labelling"]["recognized"].split()
    ref = LIBRI_TEXT.lower().split()
    assert len(set(heard) & set(ref)) >= len(ref) // 2


@needs_voices
def test_a_voice_the_generic_model_cannot_follow_is_refused_in_one_line(aligned_store, tmp_path):
    espeak = VOICES / "espeak_en.wav"
    r = avdb("synth", espeak, "--text", "Bob bought my map. Papa plays a big piano.", "-o", tmp_path / "e.fap",
             "--db", aligned_store)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "cannot be trusted" in r.stderr
    assert "espeak_en.wav" in r.stderr and "--force" in r.stderr
    assert not (tmp_path / "e.fap").exists()
    assert "check the text, or give phone labels with --labels" in r.stderr
    r = avdb("synth", espeak, "--text", "Bob bought my map. Papa plays a big piano.", "-o", tmp_path / "e.fap",
             "--force", "--db", aligned_store)
    assert r.returncode == 0 and "written anyway: --force" in r.stderr and (tmp_path / "e.fap").exists()
    # in a batch, without its text: the hint names what a batch reads (it named --text and --labels,
    # which a folder does not take, and said "check the text" of an input that had none)
    (tmp_path / "batch").mkdir()
    (tmp_path / "batch" / "espeak.wav").write_bytes(espeak.read_bytes())
    r = avdb("synth", tmp_path / "batch", "-o", tmp_path / "out", "--db", aligned_store)
    assert r.returncode == 1 and "cannot be trusted" in r.stdout
    assert ("put what is said beside it as <stem>.txt (or in the manifest's text column), or put its phone "
            "labels beside it as <stem>.TextGrid") in r.stdout
    assert "--labels" not in r.stdout and "check the text" not in r.stdout
    assert r.stderr == "error: 1 of 1 inputs failed (listed above: espeak); nothing was written\n"


@needs_voices
def test_another_sentences_text_is_refused(aligned_store, tmp_path):
    r = avdb("synth", LIBRI, "--text", "the birch canoe slid on the smooth planks", "-o", tmp_path / "w.fap",
             "--aligner", "generic", "--db", aligned_store)
    assert r.returncode == 1 and "cannot be trusted" in r.stderr and not (tmp_path / "w.fap").exists()


def test_white_noise_with_a_text_is_refused(aligned_store, tmp_path):
    noise = tmp_path / "noise.wav"
    sf.write(noise, np.random.default_rng(0).normal(0, 0.1, 16000 * 3).astype(np.float32), 16000)
    for front in ("generic", "auto"):
        r = avdb("synth", noise, "--text", "the birch canoe slid on the smooth planks", "-o", tmp_path / "n.fap",
                 "--aligner", front, "--db", aligned_store)
        assert r.returncode == 1 and r.stderr.count("\n") == 1 and "cannot be trusted" in r.stderr, (front, r.stderr)
    assert not (tmp_path / "n.fap").exists()


def test_the_corpus_aligner_asked_for_without_one_is_one_line(built_store, demo_corpus, tmp_path):
    store, _ = built_store
    store.close()
    db = tmp_path / "noaligner.duckdb"
    shutil.copy(store.path, db)                    # the built store has no aligner (tests train on copies)
    r = avdb("synth", demo_corpus / "t001_r1.wav", "-o", tmp_path / "x.fap", "--aligner", "corpus", "--db", db)
    assert r.returncode == 1 and "train-aligner" in r.stderr and r.stderr.count("\n") == 1
    r = avdb("synth", demo_corpus / "t001_r1.wav", "-o", tmp_path / "x.fap", "--aligner", "nope", "--db", db)
    assert r.returncode == 1 and "auto, corpus, generic" in r.stderr


@needs_voices
def test_align_writes_generic_labels_and_says_so(aligned_store, tmp_path):
    from avdb.corpus.labels import read_textgrid

    out = tmp_path / "libri.TextGrid"
    r = avdb("align", LIBRI, "--text", LIBRI_TEXT, "-o", out, "--json", "--db", aligned_store)
    assert r.returncode == 0, r.stderr
    res = json.loads(r.stdout)
    assert res["front_end"] == "generic" and res["confidence"]["ok"]
    words = [iv.label for iv in read_textgrid(out).tier("words") if iv.label]
    assert [w.lower() for w in words] == LIBRI_TEXT.lower().split()


@needs_voices
def test_words_the_dictionary_lacks_come_from_a_lexicon(aligned_store, tmp_path):
    wav = VOICES / "mfa_michael.wav"
    r = avdb("synth", wav, "--text", "montreal forced aligner", "-o", tmp_path / "m.fap", "--aligner", "generic",
             "--db", aligned_store)
    assert r.returncode == 1 and "not in the generic front end's dictionary: 'aligner'" in r.stderr
    assert "--lexicon" in r.stderr and not (tmp_path / "m.fap").exists()
    lex = tmp_path / "lexicon.txt"
    lex.write_text("ALIGNER AH L AY N ER\n", encoding="utf-8")
    r = avdb("synth", wav, "--text", "montreal forced aligner", "-o", tmp_path / "m.fap", "--aligner", "generic",
             "--lexicon", lex, "--db", aligned_store)
    assert r.returncode == 0, r.stderr


def test_a_batch_labels_each_input_by_its_front_end(aligned_store, demo_corpus, tmp_path):
    d = tmp_path / "in"
    d.mkdir()
    shutil.copy(demo_corpus / "t002_r1.wav", d / "demo_voice.wav")
    inputs = [d / "demo_voice.wav"]
    if LIBRI.exists():
        shutil.copy(LIBRI, d / "libri.wav")
        (d / "libri.txt").write_text(LIBRI_TEXT, encoding="utf-8")
        inputs.append(d / "libri.wav")
    r = avdb("synth", d, "-o", tmp_path / "out", "--db", aligned_store)
    assert r.returncode == 0, r.stderr
    assert all((tmp_path / "out" / f"{Path(p).stem}.fap").exists() for p in inputs)
