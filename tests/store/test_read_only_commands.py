"""Commands that only read leave the store file byte-identical (issue 29): what they need and the
store lacks is computed in memory or kept in the cache folder."""

from __future__ import annotations

import hashlib
import shutil

import pytest

from tests.cli_runner import run_avdb as avdb


def digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


@pytest.fixture
def store_copy(built_store, tmp_path):
    store, _ = built_store
    store.close()
    db = tmp_path / "copy.duckdb"
    shutil.copy(store.path, db)
    return db


def test_reading_commands_leave_the_store_as_it_was(store_copy, demo_corpus, tmp_path):
    db = store_copy
    before = digest(db)
    wav, tg = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    runs = [("info", "--json"), ("sql", "SELECT count(*) FROM takes"),
            ("synth", wav, "--labels", tg, "-o", tmp_path / "a.fap"),
            # the phone_window guide is fitted for a reading command and kept in the cache folder
            ("synth", wav, "--labels", tg, "-o", tmp_path / "b.json", "--method", "avdb"),
            ("export", "--run", "paper", "--take", "t001_r1", "-o", tmp_path / "e.fap"),
            ("report", "--run", "paper", "-o", tmp_path / "report")]
    for args in runs:
        r = avdb(*args, "--db", db)
        assert r.returncode == 0, (args, r.stderr)
        assert digest(db) == before, f"avdb {args[0]} changed the store file"


def test_a_guide_fitted_for_a_file_is_kept_in_the_cache_folder(store_copy, demo_corpus):
    import duckdb

    from avdb.config import replace
    from avdb.select.methods import AVDB
    from avdb.store import open_store
    from avdb.synthesis.synthesizer import Synthesizer

    db = store_copy
    with duckdb.connect(str(db)) as con:      # a store whose guide was never fitted (the evaluation's
        con.execute("DELETE FROM stats_cache WHERE key LIKE 'phone_window:%'")   # MLP is the guide's fit)
    before = digest(db)
    cache = db.parent / f"{db.name}.cache"
    cfg = replace(AVDB, guide_window=1.0, guide_blend=0.5, window_min_units=0)   # the small corpus: no fallback
    with open_store(db) as store:                  # the selector alone, into the cache folder
        Synthesizer(store, replace(cfg, guide_window=0.0)).file(demo_corpus / "t001_r1.wav",
                                                                demo_corpus / "t001_r1.TextGrid")
    kept = set(cache.iterdir())
    with open_store(db) as store:
        one = Synthesizer(store, cfg).file(demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid")
    assert digest(db) == before
    assert len(set(cache.iterdir()) - kept) == 1        # … and the fitted guide beside it
    with open_store(db) as store:              # a later process reads it back: the same animation
        two = Synthesizer(store, cfg).file(demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid")
    assert (one.selection.frames == two.selection.frames).all()
