"""``avdb import --align --aligner generic`` (issue 23): takes labelled from their text by the generic
English front end; labels it cannot vouch for refuse the import, naming the takes."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
import soundfile as sf

from tests.align.test_selflabel import _restrict_tsv, _text_only
from tests.cli_runner import run_avdb as avdb
from tests.conftest import REAL

VOICES = REAL.parent / "voices"


def small_session(demo_corpus, dest, takes=("neutral", "s001_r1", "s001_r2", "s002_r1")):
    folder = _text_only(demo_corpus, dest)
    for p in folder.iterdir():
        if p.suffix in (".wav", ".trc") and p.stem not in takes:
            p.unlink()
    _restrict_tsv(folder)
    return folder


def test_a_voice_the_generic_model_cannot_follow_refuses_the_import(demo_corpus, tmp_path):
    """The demo talker is a formant-like synthetic voice: the generic labels are refused, by take."""
    folder = small_session(demo_corpus, tmp_path / "demo")
    db = tmp_path / "s.duckdb"
    r = avdb("import", folder, "--align", "--aligner", "generic", "--db", db)
    err = [ln for ln in r.stderr.splitlines() if ln.startswith("error:")]      # (progress lines aside)
    assert r.returncode == 1 and len(err) == 1 and "Traceback" not in r.stderr, r.stderr
    assert "cannot vouch for the labels" in r.stderr and "s001_r1" in r.stderr and "takes.tsv" in r.stderr
    info = json.loads(avdb("info", "--json", "--db", db).stdout)
    assert info["sessions"] == 0


def test_aligner_without_align_is_one_line(demo_corpus, tmp_path):
    r = avdb("import", demo_corpus, "--aligner", "generic", "--db", tmp_path / "s.duckdb")
    assert r.returncode == 1 and "--align" in r.stderr


@pytest.mark.skipif(not (VOICES / "mfa_michael.wav").exists(), reason="../shared/data/voices is not present")
def test_a_real_voice_is_labelled_by_the_generic_front_end(demo_corpus, tmp_path):
    """A real recording in place of a demo take's audio (padded to the capture's length), its words
    from takes.tsv and the session's lexicon.txt for the one word the dictionaries lack."""
    folder = small_session(demo_corpus, tmp_path / "real")
    from avdb.corpus.audio import read_wav

    duration = read_wav(folder / "s001_r1.wav").duration_s
    voice = read_wav(VOICES / "mfa_michael.wav").samples
    pad = np.zeros(max(0, int(duration * 16000) - len(voice)), np.float32)
    sf.write(folder / "s001_r1.wav", np.r_[voice, pad][: int(duration * 16000)], 16000)
    lines = (folder / "takes.tsv").read_text(encoding="utf-8").splitlines()
    head = lines[0].split("\t")
    rows = [ln.split("\t") for ln in lines[1:]]
    for row in rows:
        if row[0] == "s001_r1":
            row[head.index("text")] = "montreal forced aligner"
            row[head.index("sentence")] = "michael"
    (folder / "takes.tsv").write_text("\n".join(["\t".join(head)] + ["\t".join(r) for r in rows
                                                                    if r[0] in ("neutral", "s001_r1")]) + "\n")
    for p in folder.iterdir():
        if p.stem not in ("neutral", "s001_r1") and p.suffix in (".wav", ".trc"):
            p.unlink()
    (folder / "lexicon.txt").write_text("ALIGNER AH L AY N ER\n", encoding="utf-8")
    db = tmp_path / "s.duckdb"
    r = avdb("import", folder, "--align", "--aligner", "generic", "--db", db)
    assert r.returncode == 0, r.stderr
    assert "generic English front end" in r.stdout
    words = avdb("sql", "SELECT w.label FROM words w JOIN takes t ON t.id = w.take_id WHERE t.name = 's001_r1' "
                 "AND w.label <> '' ORDER BY w.idx", "--json", "--db", db).stdout
    assert [w["label"].lower() for w in json.loads(words)] == ["montreal", "forced", "aligner"]
    src = avdb("sql", "SELECT DISTINCT source FROM phones p JOIN takes t ON t.id = p.take_id "
               "WHERE t.name = 's001_r1'", "--json", "--db", db).stdout
    assert json.loads(src) == [{"source": "aligned"}]
    shutil.rmtree(folder)
