"""The store: schema version, migrations, bulk I/O, locking."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
import sqlalchemy as sa

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
from avdb.errors import StoreBusy, StoreError
from avdb.store import init_store, open_store
from avdb.store.db import fetch_arrays, insert_arrays, migrate
from avdb.store.schema import SCHEMA_VERSION, metadata


def test_init_creates_every_table_and_version(tmp_path):
    s = init_store(tmp_path / "a.duckdb")
    with s.connect() as conn:
        names = set(sa.inspect(conn).get_table_names())
        version = conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar()
    assert {t.name for t in metadata.sorted_tables} <= names
    assert version == SCHEMA_VERSION


def test_bulk_roundtrip_keeps_values_and_nulls(store):
    n = 5000
    cols = {"take_id": np.ones(n, np.int32), "frame": np.arange(n, dtype=np.int32), "t_s": np.arange(n) / 75.0}
    cols.update({f"fap{i}": np.full(n, np.nan, np.float32) for i in (3, 14, 15, 16, 17, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60)})
    cols["fap3"] = np.linspace(-100, 100, n).astype(np.float32)
    with store.begin() as conn:
        insert_arrays(conn, "fap_frames", cols)
    with store.connect() as conn:
        back = fetch_arrays(conn, "SELECT frame, fap3, fap14 FROM fap_frames ORDER BY frame")
    np.testing.assert_allclose(back["fap3"], cols["fap3"], rtol=1e-6)
    assert np.isnan(back["fap14"]).all()


def test_a_version_3_store_gains_phones_source_as_textgrid(tmp_path):
    """Migration v4_issue17_phone_source: existing labels are the imported ones."""
    s = init_store(tmp_path / "a.duckdb")
    with s.begin() as conn:            # a store as version 3 left it (no later column, no later row)
        conn.exec_driver_sql("ALTER TABLE phones DROP COLUMN source")
        conn.exec_driver_sql("ALTER TABLE synth_units DROP COLUMN running_cost")
        conn.exec_driver_sql("DELETE FROM schema_version WHERE version >= 4")
        conn.exec_driver_sql("INSERT INTO schema_version VALUES (3, 'v3_issue18_run_kind_perceptual_tuned', now())")
        conn.exec_driver_sql("INSERT INTO phones VALUES (1, 0, 'AH1', 'ah', 'open_vowel', true, 0.0, 0.1)")
    s.close()
    s = open_store(tmp_path / "a.duckdb")
    with s.connect() as conn:
        rows = conn.exec_driver_sql("SELECT phone, source FROM phones").fetchall()
        names = [r[0] for r in conn.exec_driver_sql("SELECT migration FROM schema_version ORDER BY version")]
    assert rows == [("ah", "textgrid")] and "v4_issue17_phone_source" in names
    assert names[names.index("v4_issue17_phone_source") + 1] == "v5_issue27_running_cost"


def test_a_version_4_store_gains_running_cost_as_null(tmp_path):
    """Migration v5_issue27_running_cost: units chosen before it have no running total (NULL)."""
    s = init_store(tmp_path / "a.duckdb")
    with s.begin() as conn:
        conn.exec_driver_sql("ALTER TABLE synth_units DROP COLUMN running_cost")
        conn.exec_driver_sql("DELETE FROM schema_version WHERE version >= 5")
        conn.exec_driver_sql("INSERT INTO schema_version VALUES (4, 'v4_issue17_phone_source', now())")
        conn.exec_driver_sql("INSERT INTO synth_units (run_id, take_id, target_idx, unit_id, target_cost, join_cost) "
                             "VALUES (1, 1, 0, 7, 0.5, 0.0)")
    s.close()
    s = open_store(tmp_path / "a.duckdb")
    with s.connect() as conn:
        rows = conn.exec_driver_sql("SELECT unit_id, target_cost, running_cost FROM synth_units").fetchall()
        version = conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar()
    s.close()
    assert rows == [(7, 0.5, None)] and version == SCHEMA_VERSION >= 5


def test_a_version_5_store_keeps_its_perceptual_rows_and_gains_every_measure(tmp_path):
    """Migration v6_issue25_perceptual_measures: rows stored before it read back with their columns;
    rows stored after it carry every measure (labiodental contact, rounding, …)."""
    from avdb.store import runs_io

    s = init_store(tmp_path / "a.duckdb")
    with s.begin() as conn:
        conn.exec_driver_sql("ALTER TABLE perceptual DROP COLUMN measures_json")
        conn.exec_driver_sql("DELETE FROM schema_version WHERE version >= 6")
        conn.exec_driver_sql("INSERT INTO perceptual VALUES (1, 'test', 'run', 0.9, 10, 0, 0.8)")
    s.close()
    s = open_store(tmp_path / "a.duckdb")
    with s.begin() as conn:
        old = runs_io.perceptual_of(conn, 1)
        runs_io.save_perceptual(conn, 2, "test", "run", {"bilabial_closure": 1.0, "rounding": 0.5})
        new = runs_io.perceptual_of(conn, 2)
    s.close()
    assert old[0]["bilabial_closure"] == 0.9 and "rounding" not in old[0]
    assert new[0]["rounding"] == 0.5 and new[0]["bilabial_closure"] == 1.0


def test_schema_version_is_the_last_migration():
    from avdb.store.migrations import MIGRATIONS

    assert SCHEMA_VERSION == max(v for v, _, _ in MIGRATIONS) == MIGRATIONS[-1][0]
    assert [v for v, _, _ in MIGRATIONS] == sorted({v for v, _, _ in MIGRATIONS})   # in order, each once


def test_newer_store_is_refused_with_advice(tmp_path):
    s = init_store(tmp_path / "a.duckdb")
    with s.begin() as conn:
        conn.exec_driver_sql(f"INSERT INTO schema_version VALUES ({SCHEMA_VERSION + 1}, 'future', now())")
    s.close()
    with pytest.raises(StoreError, match="newer than this avdb"):
        open_store(tmp_path / "a.duckdb")


def test_failing_migration_rolls_back_and_stays_pending(tmp_path):
    s = init_store(tmp_path / "a.duckdb")
    bad = [(SCHEMA_VERSION + 1, "add column then fail",
            ["ALTER TABLE takes ADD COLUMN extra INTEGER", "SELECT * FROM no_such_table"])]
    with pytest.raises(StoreError, match=r"migration 'add column then fail' \(to version \d+\) failed and was "
                                          r"rolled back; the store stays at version \d+"):
        migrate(s, bad)
    with s.connect() as conn:
        cols = [r[0] for r in conn.exec_driver_sql("DESCRIBE takes")]
        version = conn.exec_driver_sql("SELECT max(version) FROM schema_version").scalar()
    assert "extra" not in cols and version == SCHEMA_VERSION
    good = [(SCHEMA_VERSION + 1, "add column", ["ALTER TABLE takes ADD COLUMN extra INTEGER"])]
    assert migrate(s, good) == SCHEMA_VERSION + 1


def test_missing_store_says_how_to_create_it(tmp_path):
    with pytest.raises(StoreError, match="avdb init"):
        open_store(tmp_path / "nothing.duckdb")


def test_second_process_gets_store_in_use(tmp_path):
    path = tmp_path / "a.duckdb"
    init_store(path).close()
    holder = subprocess.Popen([sys.executable, "-c",
                               "import duckdb, sys, time; c = duckdb.connect(sys.argv[1]); "
                               "print('ready', flush=True); time.sleep(30)", str(path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "ready"
        with pytest.raises(StoreBusy, match="in use by another process"):
            open_store(path)
    finally:
        holder.kill()
        holder.wait()


def test_failed_bulk_insert_reports_its_cause_not_the_aborted_transaction(store):
    """A constraint broken inside the transaction is what the user sees (``unregister`` used to
    raise "Current transaction is aborted" from its ``finally`` and hide it)."""
    import duckdb
    import sqlalchemy as sa

    cols = {"take_id": np.ones(3, np.int32), "frame": np.arange(3, dtype=np.int32), "t_s": np.zeros(3)}
    cols.update({c: np.zeros(3) for c in MFCC_COLUMNS})
    cols["c1"] = np.array([0.0, np.nan, 0.0])          # NaN → NULL into a NOT NULL column
    with pytest.raises((duckdb.Error, sa.exc.DBAPIError)) as err:
        with store.begin() as conn:
            insert_arrays(conn, "mfcc_frames", cols)
    assert "aborted" not in str(err.value) and re.search(r"(?i)NOT NULL constraint", str(err.value)), err.value
    with store.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM mfcc_frames").scalar() == 0


def test_bulk_insert_refuses_infinite_values_and_stores_nan_as_null(store):
    cols = {"take_id": np.ones(2, np.int32), "frame": np.arange(2, dtype=np.int32), "t_s": np.zeros(2)}
    cols.update({c: np.array([np.nan, 1.0]) for c in FAP_COLUMNS})
    cols["fap3"] = np.array([np.inf, 1.0])
    with pytest.raises(StoreError, match=r"infinite values into fap_frames.fap3"):
        with store.begin() as conn:
            insert_arrays(conn, "fap_frames", cols)
    cols["fap3"] = np.array([np.nan, 2.0])
    with store.begin() as conn:
        insert_arrays(conn, "fap_frames", cols)
    with store.connect() as conn:
        rows = conn.exec_driver_sql("SELECT fap3, fap60 FROM fap_frames ORDER BY frame").fetchall()
    assert rows == [(None, None), (2.0, 1.0)]


def test_lock_is_busy_but_block_corruption_is_damage(tmp_path):
    """DuckDB's checksum errors name a "block": they are damage, not a lock held elsewhere."""
    from avdb.store.db import store_error

    p = tmp_path / "x.duckdb"
    busy = store_error(p, Exception('IO Error: Could not set lock on file "x": Conflicting lock is held in python'))
    damaged = store_error(p, Exception("Corrupt database file: computed checksum 1 does not match stored "
                                       "checksum 2 in block at location 12288"))
    assert isinstance(busy, StoreBusy)
    assert not isinstance(damaged, StoreBusy) and "the store file is damaged" in str(damaged)
    assert store_error(p, Exception("Binder Error: column x not found")) is None


def test_a_store_that_shrank_after_a_removal_is_not_called_truncated(tmp_path, demo_corpus):
    """DuckDB cuts free blocks off the end of the file; only a file shorter than its used
    blocks is damaged."""
    from avdb.importer import import_path
    from avdb.store.corpus_ops import remove_session

    s = init_store(tmp_path / "a.duckdb")
    import_path(s, demo_corpus)
    with s.begin() as conn:
        remove_session(conn, "demo")
    s.close()
    with open_store(tmp_path / "a.duckdb") as s2, s2.connect() as conn:
        assert conn.exec_driver_sql("SELECT count(*) FROM takes").scalar() == 0


def test_the_same_split_again_keeps_what_was_derived_from_it(store, session_copy, demo_corpus):
    """``avdb split`` that assigns every take as it already was changes nothing, so the statistics
    derived from the split (the ARKit calibration, fitted guides) stay; a split that moves a take
    forgets them."""
    from avdb.importer import import_path
    from avdb.store import stats
    from avdb.store.splits import assign_splits

    takes = ("neutral", "s001_r1", "s001_r2", "s001_r3")
    folder = session_copy(takes=takes)
    listed = (demo_corpus / "takes.tsv").read_text(encoding="utf-8").splitlines()
    (folder / "takes.tsv").write_text("\n".join(ln for ln in listed if ln.split("\t")[0] in ("take", *takes)) + "\n",
                                      encoding="utf-8")
    import_path(store, folder)
    with store.write() as duck:
        assign_splits(duck)
        stats.put(duck, "probe", "s", {"kept": True})
    with store.write() as duck:
        counts = assign_splits(duck)
        assert stats.get(duck, "probe", "s") == {"kept": True}
        assert (counts["train"], counts["validation"]) == (2, 1), counts
    with store.write() as duck:
        assign_splits(duck, assignments=["s001_r1=none"])
        assign_splits(duck)                              # back to the scheme: s001_r1 moved
        assert stats.get(duck, "probe", "s") is None


def test_an_unknown_run_lists_the_users_runs_first_and_not_every_sweep(tmp_path):
    """A demo store holds 37 runs, most of them ablation and sweep runs: the message listed them all."""
    from avdb.errors import StoreError
    from avdb.store import init_store, runs_io

    store = init_store(tmp_path / "r.duckdb")
    with store.begin() as conn:
        for k in range(12):
            runs_io.reuse_or_create_run(conn, f"sweep-alpha={k}", "validation", "{}", kind="sweep")
        for name in ("paper", "avdb"):
            runs_io.reuse_or_create_run(conn, name, "validation", "{}")
    with store.connect() as conn, pytest.raises(StoreError) as err:
        runs_io.run_row(conn, "nope")
    assert str(err.value) == ("no run 'nope'; there are: paper, avdb, sweep-alpha=0, sweep-alpha=1, sweep-alpha=2, "
                              "sweep-alpha=3, sweep-alpha=4, sweep-alpha=5, … (+6 more)")
    store.close()
