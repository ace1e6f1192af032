"""Sweep and ablation runs are stored with their kind and are never the default run."""

from __future__ import annotations

import shutil

import pytest

from avdb.evaluate.run import evaluate_run
from avdb.evaluate.sweep import run_sweep
from avdb.reports.context import run_summaries, sweeps
from avdb.store import open_store, runs_io
from avdb.store.schema import SCHEMA_VERSION


def test_sweep_runs_are_not_the_default_run(built_copy):
    with built_copy.connect() as conn:
        mine = runs_io.run_row(conn)["name"]                     # the user's newest run
    res = run_sweep(built_copy, "alpha", [0.25, 1.0], method="paper")
    assert [p["value"] for p in res["points"]] == [0.25, 1.0]
    assert all(p["validation"] is not None and "perceptual" in p for p in res["points"])
    with built_copy.connect() as conn:
        assert runs_io.run_row(conn)["name"] == mine              # the user's run, not sweep-alpha=1
        kinds = dict(conn.exec_driver_sql("SELECT name, kind FROM synth_runs").fetchall())
        found = sweeps(run_summaries(conn))
    assert kinds["sweep-alpha=1"] == "sweep" and kinds["paper"] == "user"
    assert [p["value"] for p in found["alpha"]] == ["0.25", "1"]
    assert evaluate_run(built_copy, baselines=False)["run"] == mine


def test_a_store_with_only_sweep_runs_says_so(built_copy):
    from avdb.errors import StoreError

    with built_copy.begin() as conn:
        conn.exec_driver_sql("UPDATE synth_runs SET kind = 'sweep'")
    with built_copy.connect() as conn, pytest.raises(StoreError, match="only sweep/ablation/tune runs"):
        runs_io.run_row(conn)


def test_migration_marks_old_sweep_runs(built_store, tmp_path):
    """A version-2 store (no kind column) gets kinds; runs named as sweeps were made become 'sweep'."""
    store, _ = built_store
    with store.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    shutil.copy(store.path, tmp_path / "old.duckdb")
    import duckdb

    con = duckdb.connect(str(tmp_path / "old.duckdb"))
    mine = con.execute("SELECT name FROM synth_runs ORDER BY id DESC LIMIT 1").fetchone()[0]
    con.execute("INSERT INTO synth_runs (id, name, split, config_json, log_json, created_at) "
                "SELECT 99, 'sweep-alpha=1', 'validation', config_json, '{}', created_at FROM synth_runs LIMIT 1")
    con.execute("ALTER TABLE synth_runs DROP COLUMN kind")
    con.execute("DROP TABLE perceptual")
    con.execute("DROP TABLE tuned_configs")
    con.execute("DELETE FROM schema_version WHERE version >= 3")
    con.close()
    s = open_store(tmp_path / "old.duckdb")
    with s.connect() as conn:
        kinds = dict(conn.exec_driver_sql("SELECT name, kind FROM synth_runs").fetchall())
        assert runs_io.run_row(conn)["name"] == mine
        assert conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar() == SCHEMA_VERSION
    assert kinds.pop("sweep-alpha=1") == "sweep" and kinds["paper"] == "user"
    assert set(kinds.values()) == {"user"}
    s.close()
