"""Property (issue 29): the selector cache is a cache. Whatever happens to a file in ``<store>.cache/``
— truncated, extended, bytes flipped, NaN written into an array, replaced by a FIFO, a link or a
folder — the next synthesis gives exactly the animation of a clean store, never a traceback or a
hang, and the damage is reported as one note naming the file. ``<store>.cache`` itself being a file
is one clear error.

A longer run: ``AVDB_FUZZ_EXAMPLES=500 pytest tests/store/test_cache_fuzz.py``.
"""

from __future__ import annotations

import json
import os
import shutil

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from avdb.errors import StoreError
from avdb.select.methods import method_config
from avdb.store import cache_io
from tests.cli_runner import run_avdb
from tests.guards import no_hang

EXAMPLES = int(os.environ.get("AVDB_FUZZ_EXAMPLES", "25"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None, derandomize="AVDB_FUZZ_EXAMPLES" not in os.environ,
                database=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large,
                                                      HealthCheck.function_scoped_fixture])
PAPER = method_config("paper")


@pytest.fixture(scope="module")
def cached(tmp_path_factory, demo_corpus, built_store):
    """(store, wav, TextGrid, the clean synthesis, the cache file, its clean bytes), on a copy of the
    shared demo store without its cache folder (imported and split once for the whole suite)."""
    from avdb.store import open_store
    from avdb.synthesis.synthesizer import synth_file

    shared, _ = built_store
    with shared.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    path = tmp_path_factory.mktemp("cachefuzz") / "avdb.duckdb"
    shutil.copy(shared.path, path)
    store = open_store(path)
    wav, tg = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    clean = synth_file(store, wav, tg, cfg=PAPER)                 # built, then saved in the cache
    files = list(cache_io.cache_dir(store.path).glob("selector-*.arrays"))
    assert len(files) == 1
    yield store, wav, tg, clean, files[0], files[0].read_bytes()
    store.close()


def same_animation(a, b) -> bool:
    return np.array_equal(a.times, b.times) and np.array_equal(a.selection.frames, b.selection.frames,
                                                               equal_nan=True) \
        and np.array_equal(a.selection.rows, b.selection.rows)


def synth_again(cached):
    from avdb.synthesis.synthesizer import synth_file

    store, wav, tg, *_ = cached
    with no_hang():
        return synth_file(store, wav, tg, cfg=PAPER)


def restore(cached):
    path, good = cached[4], cached[5]
    if path.is_dir() and not path.is_symlink():
        shutil.rmtree(path)
    elif path.exists() or path.is_symlink():
        path.unlink()
    path.write_bytes(good)


def header(buf: bytes) -> tuple[dict, int]:
    """The JSON header of a cache file and where its arrays start (read without any check)."""
    _, n, _, _ = cache_io.PREFIX.unpack_from(buf, 0)
    start = cache_io.PREFIX.size
    return json.loads(bytes(buf[start:start + n]).rstrip(b"\0")), start + n


def key_and_fingerprint(cached) -> tuple[str, str]:
    meta = header(cached[5])[0]["meta"]
    return meta["key"], meta["fingerprint"]


def test_a_cached_selector_gives_the_built_ones_animation(cached):
    assert same_animation(synth_again(cached), cached[3])
    key, fp = key_and_fingerprint(cached)
    notes: list[str] = []
    assert cache_io.load_arrays(cached[0].path, key, fp, notes=notes) is not None and notes == []


mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1, exclude_max=True)),
    st.tuples(st.just("flip"), st.lists(st.tuples(st.floats(0, 1, exclude_max=True), st.integers(1, 255)),
                                        min_size=1, max_size=1024)),
    st.tuples(st.just("extend"), st.binary(min_size=1, max_size=4096)),
    st.tuples(st.just("splice"), st.floats(0, 1, exclude_max=True), st.binary(min_size=1, max_size=64)),
)


def mutate(good: bytes, how) -> bytes:
    kind, *args = how
    b = bytearray(good)
    if kind == "truncate":
        return bytes(b[: int(args[0] * len(b))])
    if kind == "flip":
        for where, mask in args[0]:
            b[int(where * len(b))] ^= mask
        return bytes(b)
    if kind == "extend":
        return bytes(b) + args[0]
    at = int(args[0] * len(b))
    return bytes(b[:at] + args[1] + b[at + len(args[1]):])


@FUZZ
@given(how=mutation)
def test_a_damaged_cache_file_is_rebuilt_and_changes_nothing(cached, how):
    store, *_, path, good = cached
    bad = mutate(good, how)
    if bad == good:
        return
    path.write_bytes(bad)
    key, fp = key_and_fingerprint(cached)
    notes: list[str] = []
    assert cache_io.load_arrays(store.path, key, fp, notes=notes) is None       # never the damaged arrays
    if not bad.startswith(b"AVDBARR1"):                  # (an earlier layout's magic: an ordinary miss)
        assert len(notes) == 1 and str(path) in notes[0] and "\n" not in notes[0], notes
    assert same_animation(synth_again(cached), cached[3])
    assert path.read_bytes() == good                     # rebuilt and saved: the next run loads it again


def test_nan_written_into_an_array_is_caught_by_the_checksum(cached):
    """The probe's case: a NaN in ``u_bank`` gave rc 0 and an all-zero animation."""
    store, *_, path, good = cached
    doc, base = header(good)
    dtype, shape, offset = doc["arrays"]["u_bank"]
    at = base + offset
    nan = np.full(8, np.nan, dtype=np.dtype(dtype)).tobytes()
    path.write_bytes(good[:at] + nan + good[at + len(nan):])
    notes: list[str] = []
    key, fp = key_and_fingerprint(cached)
    assert cache_io.load_arrays(store.path, key, fp, notes=notes) is None
    assert "checksum" in notes[0]
    assert same_animation(synth_again(cached), cached[3])


@pytest.mark.parametrize("kind", ["fifo", "link_out", "dangling_link", "folder", "empty", "unreadable"])
def test_a_cache_path_that_is_no_regular_file_is_never_followed(cached, tmp_path, kind):
    store, *_, path, good = cached
    outside = tmp_path / "outside.arrays"
    outside.write_bytes(good)                           # a sound file, but not one of this cache folder
    path.unlink()
    if kind == "fifo":
        os.mkfifo(path)
    elif kind == "link_out":
        path.symlink_to(outside)
    elif kind == "dangling_link":
        path.symlink_to(tmp_path / "nothing")
    elif kind == "folder":
        path.mkdir()
    elif kind == "empty":
        path.write_bytes(b"")
    else:
        path.write_bytes(good)
        path.chmod(0)
        if os.access(path, os.R_OK):                    # (root reads it anyway: the sound file is used)
            restore(cached)
            pytest.skip("running as root: chmod 0 does not stop reading")
    try:
        key, fp = key_and_fingerprint(cached)
        notes: list[str] = []
        with no_hang():
            assert cache_io.load_arrays(store.path, key, fp, notes=notes) is None
        assert len(notes) == 1 and str(path) in notes[0], notes
        assert same_animation(synth_again(cached), cached[3])
        assert outside.read_bytes() == good              # the link's target is neither read as ours nor written
        if kind != "folder":                             # replaced by a sound regular file
            assert not path.is_symlink() and path.read_bytes() == good
    finally:
        restore(cached)


def test_an_entry_of_another_key_or_training_data_is_not_used(cached):
    store, *_, path, good = cached
    key, fp = key_and_fingerprint(cached)
    notes: list[str] = []
    assert cache_io.load_arrays(store.path, key, "other training data", notes=notes) is None
    assert notes == []                                   # an ordinary miss: no note
    shutil.copy(path, cache_io.cache_file(store.path, "another key"))
    assert cache_io.load_arrays(store.path, "another key", fp, notes=notes) is None
    assert len(notes) == 1 and "another entry" in notes[0]
    cache_io.cache_file(store.path, "another key").unlink()


def test_arrays_that_pass_the_checksum_but_do_not_fit_are_a_note(cached):
    """A sound file of another layout (e.g. a future version's): :func:`load_with` catches the
    reader's failure and says so, it does not raise."""
    store, *_ = cached
    cache_io.save_arrays(store.path, "odd", "fp", {"x": np.arange(3)})
    notes: list[str] = []
    assert cache_io.load_with(store.path, "odd", "fp", lambda a: a["missing"], notes=notes) is None
    assert len(notes) == 1 and "KeyError" in notes[0]
    assert cache_io.load_with(store.path, "odd", "fp", lambda a: int(a["x"].sum()), notes=notes) == 3
    cache_io.cache_file(store.path, "odd").unlink()


@pytest.mark.parametrize("kind", ["file", "fifo", "dangling_link"])
def test_the_cache_folder_path_taken_by_something_else_is_one_error(cached, tmp_path, kind):
    store, wav, tg, *_ = cached
    d = cache_io.cache_dir(store.path)
    moved = tmp_path / "moved"
    shutil.move(d, moved)
    try:
        if kind == "file":
            d.write_text("not a folder")
        elif kind == "fifo":
            os.mkfifo(d)
        else:
            d.symlink_to(tmp_path / "nothing")
        with pytest.raises(StoreError, match=r"\.cache: .*cache folder"):
            cache_io.load_arrays(store.path, "k", "fp")
        with no_hang():
            r = run_avdb("synth", wav, "--labels", tg, "--method", "paper", "-o", tmp_path / "x.fap",
                         "--db", store.path)
        assert r.returncode == 1 and r.stderr.count("\n") == 1 and str(d) in r.stderr, r.stderr
        assert "Traceback" not in r.stderr and not (tmp_path / "x.fap").exists()
    finally:
        if d.is_symlink() or d.exists():
            d.unlink()
        shutil.move(moved, d)


def test_a_damaged_cache_gives_the_clean_output_file_through_the_cli(cached, tmp_path):
    store, wav, tg, _, path, good = cached

    def synth(out):
        with no_hang():
            r = run_avdb("synth", wav, "--labels", tg, "--method", "paper", "-o", out, "--db", store.path)
        assert r.returncode == 0 and "Traceback" not in r.stderr, r.stderr
        return out.read_bytes()

    clean = synth(tmp_path / "clean.fap")
    b = bytearray(good)
    for i in range(len(b) // 3, len(b) // 3 + 1024):      # the probe's "1 KB of flipped bytes"
        b[i] ^= 0xFF
    path.write_bytes(bytes(b))
    assert synth(tmp_path / "damaged.fap") == clean
    path.write_bytes(good[: len(good) // 2])
    assert synth(tmp_path / "truncated.fap") == clean
