"""The Synthesizer: its selector cache (content fingerprint), speaker scopes, label checks, cold path."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avdb.errors import InputError, StoreError
from avdb.select.methods import AVDB, PAPER
from avdb.store.cache_io import cache_dir, cache_file
from avdb.store.db import raw
from avdb.store.units_io import content_fingerprint
from avdb.synthesis import synthesizer as synth_mod
from avdb.synthesis.synthesizer import Synthesizer, cache_key

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture
def own_store(tmp_path, session_copy):
    """A small store of its own (tests here change its contents)."""
    from avdb.importer import import_path
    from avdb.store import init_store

    folder = session_copy(takes=TAKES)
    store = init_store(tmp_path / "own.duckdb")
    import_path(store, folder)
    split_by_repetition(store)
    return store, folder


TAKES = ("neutral", "s001_r1", "s001_r2", "s001_r3", "s002_r1", "s002_r2", "s002_r3")


def split_by_repetition(store) -> None:
    """Repetitions 1–2 train, 3 validation (the copies carry no takes.tsv)."""
    with store.begin() as conn:
        conn.exec_driver_sql("UPDATE takes SET split = CASE WHEN name LIKE '%_r3' THEN 'validation' "
                             "WHEN name LIKE 's%' THEN 'train' ELSE 'none' END")


def test_a_loaded_selector_chooses_exactly_as_a_built_one(built_store, demo_corpus, monkeypatch):
    store, _ = built_store
    take = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    shutil.rmtree(cache_dir(store.path), ignore_errors=True)
    built = Synthesizer(store, AVDB).file(*take)
    assert cache_file(store.path, cache_key(AVDB, None)).exists()

    def no_build(*a, **k):
        raise AssertionError("the selector was rebuilt although the cache matches")

    monkeypatch.setattr(synth_mod, "build_selector", no_build)
    loaded = Synthesizer(store, AVDB).file(*take)
    assert (loaded.selection.rows == built.selection.rows).all()
    np.testing.assert_array_equal(loaded.selection.frames, built.selection.frames)
    assert loaded.selection.total == built.selection.total


def test_the_detrended_bank_is_kept_beside_the_store_and_never_recomputed(built_store, demo_corpus, monkeypatch):
    """unit_detrend's bank (the units less their takes' slow drift) is computed once per training
    split: a later process loads it and plays exactly the same frames; a damaged copy is computed again."""
    from avdb.select import selector as sel_mod
    from avdb.synthesis.synthesizer import unit_bank_key

    assert AVDB.unit_detrend > 0
    store, _ = built_store
    take = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    shutil.rmtree(cache_dir(store.path), ignore_errors=True)
    sel_mod._UNIT_BANKS.clear()
    built = Synthesizer(store, AVDB).file(*take)
    kept = cache_file(store.path, unit_bank_key(AVDB, None))
    assert kept.exists()

    def no_drift(*a, **k):
        raise AssertionError("the drift was computed again although it is kept")

    sel_mod._UNIT_BANKS.clear()
    with monkeypatch.context() as m:
        m.setattr(sel_mod, "take_drift", no_drift)
        loaded = Synthesizer(store, AVDB).file(*take)
    assert (loaded.selection.rows == built.selection.rows).all()
    np.testing.assert_array_equal(loaded.selection.frames, built.selection.frames)

    kept.write_bytes(b"AVDBARR1" + b"\xff" * 100)
    sel_mod._UNIT_BANKS.clear()
    again = Synthesizer(store, AVDB).file(*take)
    np.testing.assert_array_equal(again.selection.frames, built.selection.frames)
    assert kept.stat().st_size > 1000                     # written again


def test_fingerprint_follows_contents(own_store):
    store, _ = own_store
    with store.connect() as conn:
        before = content_fingerprint(raw(conn))
        tid = conn.exec_driver_sql("SELECT min(id) FROM takes WHERE split = 'train'").scalar()
    # one recorded FAP value of one training frame changes: ids and counts stay the same
    with store.begin() as conn:
        conn.exec_driver_sql("UPDATE fap_frames SET fap3 = fap3 + 0.5 WHERE take_id = ? AND frame = 3", (tid,))
    with store.connect() as conn:
        changed = content_fingerprint(raw(conn))
    with store.begin() as conn:
        conn.exec_driver_sql("UPDATE fap_frames SET fap3 = fap3 - 0.5 WHERE take_id = ? AND frame = 3", (tid,))
        restored = content_fingerprint(raw(conn))
        conn.exec_driver_sql("UPDATE takes SET split = 'none' WHERE id = ?", (tid,))
        resplit = content_fingerprint(raw(conn))
    assert changed != before and restored == before and resplit != before


def test_changed_training_data_is_never_served_from_a_stale_cache(own_store):
    store, _ = own_store
    first = Synthesizer(store, PAPER).selector()
    with store.begin() as conn:
        tid = conn.exec_driver_sql("SELECT min(id) FROM takes WHERE split = 'train'").scalar()
        conn.exec_driver_sql("UPDATE fap_frames SET fap3 = fap3 + 7.0 WHERE take_id = ?", (tid,))
    second = Synthesizer(store, PAPER).selector()
    assert second.units.state != first.units.state
    rows = np.flatnonzero(second.units.bank_t < first.units.bank_t.min() + 10_000.0)   # the first take's frames
    np.testing.assert_allclose(second.units.bank[rows, 0], first.units.bank[rows, 0] + 7.0, rtol=1e-6)


def test_a_damaged_cache_file_is_rebuilt(own_store):
    store, folder = own_store
    Synthesizer(store, PAPER).selector()
    path = cache_file(store.path, cache_key(PAPER, None))
    path.write_bytes(b"AVDBARR1" + b"\xff" * 100)
    r = Synthesizer(store, PAPER).file(folder / "s001_r1.wav", folder / "s001_r1.TextGrid")
    assert np.isfinite(r.selection.frames[:, 0]).all()
    assert path.stat().st_size > 1000                     # written again


def test_split_synthesis_uses_the_takes_own_speaker(tmp_path, session_copy):
    from avdb.importer import import_path
    from avdb.store import init_store
    from avdb.synthesis.synthesizer import synth_file, synth_split

    store = init_store(tmp_path / "two.duckdb")
    a = session_copy(takes=TAKES, name="alice")
    b = session_copy(takes=TAKES, name="bob")
    for folder, who in ((a, "alice"), (b, "bob")):
        toml = folder / "session.toml"
        toml.write_text(toml.read_text(encoding="utf-8").replace('speaker = "demo"', f'speaker = "{who}"'),
                        encoding="utf-8")
        import_path(store, folder)
    split_by_repetition(store)
    own = synth_split(store, "validation", run="own", cfg=PAPER)
    assert own.unit_speakers and set(own.unit_speakers) == {"alice", "bob"}
    with store.connect() as conn:
        mixed = conn.exec_driver_sql("""SELECT count(*) FROM synth_units su JOIN synth_runs r ON r.id = su.run_id
            JOIN units u ON u.id = su.unit_id JOIN takes src ON src.id = u.take_id JOIN takes tgt ON tgt.id = su.take_id
            WHERE r.name = 'own' AND src.session_id <> tgt.session_id""").scalar()
    assert mixed == 0                                    # every take built from its own speaker's units
    only_bob = synth_split(store, "validation", run="bob", cfg=PAPER, speaker="bob")
    assert set(only_bob.unit_speakers) == {"bob"}
    r = synth_file(store, a / "s001_r3.wav", a / "s001_r3.TextGrid", cfg=PAPER, speaker="alice")
    assert set(r.unit_speakers) == {"alice"}
    with pytest.raises(StoreError, match="--speaker 'carol': no training units.*alice, bob"):
        synth_file(store, a / "s001_r3.wav", a / "s001_r3.TextGrid", cfg=PAPER, speaker="carol")


def test_a_word_tier_is_refused_as_phones(built_store, demo_corpus):
    store, _ = built_store
    with pytest.raises(InputError, match=r"t001_r1.TextGrid \(tier 'words'\): \d+ of \d+ labels are not phones"):
        Synthesizer(store, PAPER).file(demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid", tier="words")


def test_cold_synth_of_one_file_loads_neither_librosa_nor_numba_nor_scipy(built_store, demo_corpus, tmp_path):
    """The cold one-file path (selector from the cache) stays numpy + DuckDB: the imports that cost
    a cold ``avdb synth`` most of its second (measured by ``avdb bench``'s cold_synth_s). Run as the
    user runs it, through the command line: SQLAlchemy came back there once, through a check that only
    ``--split`` needs."""
    store, _ = built_store
    Synthesizer(store, AVDB).selector()                  # the cache exists
    code = f"""
import sys
from avdb.cli import main
try:
    main(["synth", {str(demo_corpus / 't001_r1.wav')!r}, "--labels", {str(demo_corpus / 't001_r1.TextGrid')!r},
          "-o", {str(tmp_path / 'x.fap')!r}, "--db", {str(store.path)!r}])
except SystemExit as exc:
    assert not exc.code, exc.code
print(sorted(m for m in ("librosa", "numba", "scipy", "sklearn", "sqlalchemy") if m in sys.modules))
"""
    store.close()
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"})
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip().splitlines()[-1] == "[]"
    assert (tmp_path / "x.fap").stat().st_size > 0
