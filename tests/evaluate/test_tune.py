"""``avdb tune``: a coordinate search on validation only, stored as the store's avdb default."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from avdb.config import replace
from avdb.evaluate.tune import coordinate_search, tune
from avdb.select.methods import AVDB, PAPER, method_config, store_config
from avdb.show import search_table
from avdb.store import open_store

SMALL_GRID = {"guide_blend": (0.0, 0.5), "trajectory_smooth": (0.0, 25.0)}


def copy_store(store, dest):
    with store.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    shutil.copy(store.path, dest)
    return open_store(dest)


def test_coordinate_search_finds_the_best_of_a_separable_objective():
    calls = []

    def score(cfg):
        calls.append(cfg)
        return {"cc": -(cfg.alpha - 0.7) ** 2 - (cfg.candidates - 15) ** 2 / 1e4}

    best, table, s = coordinate_search(score, AVDB, {"alpha": (0.3, 0.5, 0.7), "candidates": (15, 30, 60)})
    assert (best.alpha, best.candidates) == (0.7, 15)
    assert s["cc"] == pytest.approx(0.0)
    assert len(calls) == len({c for c in calls})          # each configuration scored once
    assert sum(r["chosen"] for r in table if r["round"] == 1 and r["lever"] == "alpha") == 1


@pytest.fixture(scope="module")
def tuned_pair(built_store, tmp_path_factory):
    """Tune twice: on a copy of the store, and on a copy whose test takes lost all their data."""
    store, _ = built_store
    d = tmp_path_factory.mktemp("tune")
    a = copy_store(store, d / "a.duckdb")
    b = copy_store(store, d / "b.duckdb")
    with b.begin() as conn:
        test = "SELECT id FROM takes WHERE split = 'test'"
        for t in ("phones", "mfcc_frames", "fap_frames", "units", "words"):
            conn.exec_driver_sql(f"DELETE FROM {t} WHERE take_id IN ({test})")
        before = conn.exec_driver_sql("SELECT count(*) FROM fap_frames").scalar()
    ra, rb = tune(a, grid=SMALL_GRID, rounds=2), tune(b, grid=SMALL_GRID, rounds=2)
    yield a, b, ra, rb, before
    a.close()
    b.close()


def test_tune_never_reads_the_test_split(tuned_pair):
    """A store whose test takes have no phones, MFCCs or FAPs tunes to exactly the same search."""
    _, b, ra, rb, before = tuned_pair
    assert ra["config"] == rb["config"]
    assert [(r["lever"], r["value"], r["cc"]) for r in ra["search"]] == \
           [(r["lever"], r["value"], r["cc"]) for r in rb["search"]]
    with b.connect() as conn:   # and tuning wrote nothing for test takes
        assert conn.exec_driver_sql("SELECT count(*) FROM fap_frames").scalar() == before
        assert conn.exec_driver_sql("SELECT count(*) FROM synth_frames s JOIN takes t ON t.id = s.take_id "
                                    "WHERE t.split = 'test' AND s.run_id IN (SELECT id FROM synth_runs "
                                    "WHERE kind = 'tune')").scalar() == 0


def test_tuned_config_is_the_store_default_and_paper_is_untouched(tuned_pair):
    a, _, ra, _, _ = tuned_pair
    cfg = store_config(a, "avdb")
    assert store_config(a, "paper") == PAPER == method_config("paper")
    with a.connect() as conn:
        kinds = dict(conn.exec_driver_sql("SELECT name, kind FROM synth_runs").fetchall())
        # the tune run is scored on validation (for the report's run list), never on test
        scored = dict(conn.exec_driver_sql(
            "SELECT e.split, count(*) FROM evaluations e JOIN synth_runs r ON r.id = e.run_id "
            "WHERE r.kind = 'tune' GROUP BY 1").fetchall())
    # each lever ends on a value of its grid, or keeps the built-in value the search starts from
    assert cfg.guide_blend in SMALL_GRID["guide_blend"] + (AVDB.guide_blend,)
    assert cfg.trajectory_smooth in SMALL_GRID["trajectory_smooth"] + (AVDB.trajectory_smooth,)
    assert replace(cfg, guide_blend=0.0) is not None and cfg.method == "avdb"
    assert set(scored) == {"validation"}
    best = max((r for r in ra["search"]), key=lambda r: r["cc"])
    assert ra["validation"]["cc"] == pytest.approx(best["cc"])    # the best point tried is kept
    assert kinds["tune"] == "tune"
    assert "val CC" in search_table(ra["search"]).splitlines()[0]


def test_synth_and_report_use_the_tuned_default(tuned_pair, tmp_path):
    from typer.testing import CliRunner

    from avdb.cli import app
    from avdb.reports.render import render_report

    a, _, ra, _, _ = tuned_pair
    r = CliRunner().invoke(app, ["synth", "--split", "validation", "--run", "mine", "--db", str(a.path)])
    assert r.exit_code == 0, r.output
    with a.connect() as conn:
        import json

        cfg = json.loads(conn.exec_driver_sql("SELECT config_json FROM synth_runs WHERE name = 'mine'").scalar())
    from avdb.config import SelectConfig, from_dict

    assert from_dict(SelectConfig, cfg) == from_dict(SelectConfig, ra["config"])
    index = render_report(a, tmp_path / "rep", run="mine")
    html = index.read_text(encoding="utf-8")
    assert "Default avdb configuration of this store" in html and "guide_blend" in html
    assert not np.isnan(ra["validation"]["cc"])
