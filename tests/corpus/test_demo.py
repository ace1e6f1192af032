"""The demo talker: determinism, real files through the real importer, phone-dependent audio."""

from __future__ import annotations

import filecmp
import json

import numpy as np

from avdb.corpus.demo import DemoConfig, generate_corpus

TINY = DemoConfig(sentences=2, reps=2, test_sentences=1, seed=11)


def test_same_seed_same_files(tmp_path):
    """The same seed writes the same files, in this process or in two worker processes."""
    a = generate_corpus(tmp_path / "a", TINY, workers=1)
    b = generate_corpus(tmp_path / "b", TINY, workers=2)
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir())
    assert {"session.toml", "takes.tsv", "neutral.wav", "s001_r1.trc", "s001_r1.TextGrid", "s001_r1.faps.csv"} <= set(names)
    match, mismatch, errors = filecmp.cmpfiles(a, b, names, shallow=False)
    assert not mismatch and not errors
    c = generate_corpus(tmp_path / "c", DemoConfig(sentences=2, reps=2, test_sentences=1, seed=12))
    assert not filecmp.cmp(a / "s001_r1.wav", c / "s001_r1.wav", shallow=False)


def test_takes_tsv_follows_the_paper_scheme(demo_corpus):
    rows = [ln.split("\t") for ln in (demo_corpus / "takes.tsv").read_text().splitlines()[1:]]
    splits = {r[0]: r[4] for r in rows}
    assert splits["s001_r1"] == splits["s001_r2"] == "train" and splits["s001_r3"] == "validation"
    assert splits["t001_r1"] == "test" and splits["neutral"] == "none"


def test_audio_depends_on_the_phones(built_store):
    """Unit vectors of different phone classes lie further apart than repetitions of the same phone
    in the same context."""
    store, _ = built_store
    from avdb.store.units_io import load_units

    with store.connect() as conn:
        u = load_units(conn, split="train")
    x = u.acoustic / np.tile(u.mfcc_std, 3)
    key = [(p, a, b) for p, a, b in zip(u.phone, np.r_[[""], u.phone[:-1]], np.r_[u.phone[1:], [""]])]
    same, diff = [], []
    rng = np.random.default_rng(0)
    for i in rng.choice(len(u), 300, replace=False):
        reps = [j for j in range(len(u)) if key[j] == key[i] and u.take_id[j] != u.take_id[i]]
        others = np.flatnonzero(u.phone_class != u.phone_class[i])
        if reps:
            same.append(np.linalg.norm(x[i] - x[reps[0]]))
            diff.append(np.linalg.norm(x[i] - x[rng.choice(others)]))
    assert len(same) > 50
    assert np.median(diff) > 1.5 * np.median(same)


def test_small_demo_runs_end_to_end(tmp_path):
    from avdb.pipeline import run_demo

    lines = []
    res = run_demo(tmp_path / "d", sentences=3, reps=2, test_sentences=1, seed=5, say=lines.append)
    assert (tmp_path / "d" / "report" / "index.html").exists()
    for method in ("paper", "avdb"):
        for split in ("validation", "test"):
            assert np.isfinite(res["runs"][method][split])
    assert any("correlation coefficient" in ln for ln in lines)
    assert any(ln.startswith("report: ") for ln in lines)
    # the demo's avdb run is the store's tuned default (chosen on validation), as `avdb synth` uses
    from avdb.store import open_store

    with open_store(tmp_path / "d" / "avdb.duckdb").read() as con:
        tuned = con.execute("SELECT config_json FROM tuned_configs WHERE method = 'avdb'").fetchone()[0]
        used = con.execute("SELECT config_json FROM synth_runs WHERE name = 'avdb'").fetchone()[0]
    assert json.loads(tuned) == json.loads(used)
    assert any(ln.startswith("tune: default avdb configuration") for ln in lines)
    # the headroom (issue 25): the drift-free generator's CC, in the output and in the report
    for split in ("validation", "test"):
        c = res["ceiling"][split]
        assert 0.5 < c["ceiling"] < c["generator"] < 1.0       # the drift is in the recording, not predictable
    assert any(ln.startswith("ceiling, the generator's trajectory without its drift") for ln in lines)
    html = (tmp_path / "d" / "report" / "index.html").read_text(encoding="utf-8")
    assert "Headroom" in html and f"{res['ceiling']['test']['ceiling']:.3f}" in html


def _write_in_worker(out: str) -> tuple[int, bool]:
    from pathlib import Path

    from avdb.corpus import workers
    from avdb.corpus.demo import DemoConfig, generate, generate_corpus

    # "many" takes are PARALLEL_TAKES or more (outside a worker, two processes would write them);
    # this worker lowers the bar to a 6-take corpus instead of writing 42 takes (seconds of CPU)
    cfg = DemoConfig(sentences=2, reps=2, test_sentences=1, seed=3)
    generate.PARALLEL_TAKES = 1 + cfg.sentences * cfg.reps + cfg.test_sentences
    folder = generate_corpus(Path(out), cfg)
    return len(list(folder.glob("*.wav"))), "demo" in workers._POOLS


def test_a_corpus_written_inside_a_worker_process_nests_no_pool(tmp_path):
    """``avdb bench`` writes its sessions on worker processes: the demo generator there writes its
    (many) takes itself instead of nesting a second pool (which hung the bench)."""
    from concurrent.futures import ProcessPoolExecutor
    from multiprocessing import get_context

    from tests.guards import no_hang

    # a spawned worker (a fork of this multi-threaded test process is not safe to run numpy in)
    with no_hang(120), ProcessPoolExecutor(max_workers=1, mp_context=get_context("spawn")) as pool:
        wavs, nested = pool.submit(_write_in_worker, str(tmp_path)).result(timeout=110)
    assert wavs == 6 and not nested
