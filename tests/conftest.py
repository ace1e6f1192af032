"""Shared fixtures: a small demo corpus (the fixture factory) and stores built from it.

Under pytest-xdist the session fixtures that cost seconds (the corpus, the built store) are made
once for the whole run, not once per worker: :func:`built_once` builds them in the run's shared
temporary folder under a file lock, and each worker reads the corpus there and works on its own
copy of a store (no two processes ever write one file)."""

from __future__ import annotations

import fcntl
import os
import pickle
import shutil
from collections.abc import Callable
from pathlib import Path

import pytest

from avdb.corpus.demo import DemoConfig, generate_corpus

SMALL = DemoConfig(sentences=4, reps=3, test_sentences=2, seed=7)
# The real samples: ``shared/data/real`` beside the checkout (the nearest ancestor folder that has it).
REAL = next((p / "shared" / "data" / "real" for p in Path(__file__).resolve().parents
             if (p / "shared" / "data" / "real").is_dir()), Path(__file__).resolve().parents[2] / "shared" / "data" / "real")


def built_once(tmp_path_factory, name: str, build: Callable[[Path], None]) -> Path:
    """The folder ``name`` after ``build(folder)``, run once per test run: under pytest-xdist the
    first worker to ask builds it in the run's shared temporary folder while the others wait on a
    file lock, then all read it; without xdist it is built in this process's temporary folder. A
    build that failed is retried by the next worker (and fails there the same way). Never write
    into the folder: copy what a test writes to (:func:`store_copy`)."""
    shared = os.environ.get("PYTEST_XDIST_WORKER") is not None
    root = tmp_path_factory.getbasetemp().parent if shared else tmp_path_factory.getbasetemp()
    folder, done = root / f"once-{name}", root / f"once-{name}.done"
    with open(root / f"once-{name}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)          # released when the file closes
        if not done.exists():
            shutil.rmtree(folder, ignore_errors=True)
            folder.mkdir()
            build(folder)
            done.touch()
    return folder


def store_copy(src: Path, dest_dir: Path):
    """This process's own store: a copy of the closed store file ``src`` (and its cache folder),
    opened for writing, under ``dest_dir`` with the same file name."""
    from avdb.store import init_store

    dest = dest_dir / src.name
    for p in src.parent.glob(src.name + "*"):       # the file, a write-ahead log if any, the .cache folder
        (shutil.copytree if p.is_dir() else shutil.copy2)(p, dest_dir / p.name)
    return init_store(dest)


def close_for_copy(store) -> None:
    """Write everything into the store file itself and close it (then it can be copied)."""
    with store.begin() as conn:
        conn.exec_driver_sql("CHECKPOINT")
    store.close()


def own_copy(store, dest_dir: Path):
    """A writable copy of the open shared ``store`` under ``dest_dir``, for a test that writes:
    the shared store stays as built for every later test of this worker."""
    close_for_copy(store)
    return store_copy(store.path, dest_dir)


@pytest.fixture(scope="session")
def demo_corpus(tmp_path_factory) -> Path:
    """A demo session folder: 4 sentences × 3 repetitions + 2 test sentences + a neutral take.
    One folder for every worker: read it, never write into it (``session_copy`` makes a copy)."""
    return built_once(tmp_path_factory, "demo", lambda folder: generate_corpus(folder, SMALL)) / SMALL.session


@pytest.fixture(scope="session")
def built_store(tmp_path_factory, demo_corpus):
    """A store with the demo corpus imported, split, synthesized (paper) and evaluated: this
    worker's own copy of the one built for the run, and the evaluation's result."""
    def build(folder: Path) -> None:
        from avdb.evaluate.run import evaluate_run
        from avdb.importer import import_path
        from avdb.select.methods import method_config
        from avdb.store import init_store
        from avdb.store.corpus_ops import paper_split
        from avdb.synthesis.synthesizer import synth_split

        store = init_store(folder / "avdb.duckdb")
        import_path(store, demo_corpus)
        with store.begin() as conn:
            paper_split(conn)
        for split in ("validation", "test"):
            synth_split(store, split, run="paper", cfg=method_config("paper"))
        evaluation = evaluate_run(store, "paper")
        close_for_copy(store)
        (folder / "evaluation.pickle").write_bytes(pickle.dumps(evaluation))

    folder = built_once(tmp_path_factory, "store", build)
    store = store_copy(folder / "avdb.duckdb", tmp_path_factory.mktemp("store"))
    return store, pickle.loads((folder / "evaluation.pickle").read_bytes())


@pytest.fixture
def built_copy(built_store, tmp_path):
    """This test's own writable copy of the built store (runs, statistics or splits it writes are
    seen by no other test)."""
    dest = tmp_path / "built-copy"
    dest.mkdir()
    store = own_copy(built_store[0], dest)
    yield store
    store.close()


@pytest.fixture
def session_copy(tmp_path, demo_corpus):
    """A writable copy of a few demo takes (for breaking files on purpose)."""
    def make(takes=("neutral", "s001_r1", "s001_r2"), name="copy") -> Path:
        dest = tmp_path / name
        dest.mkdir()
        toml = (demo_corpus / "session.toml").read_text(encoding="utf-8")
        (dest / "session.toml").write_text(toml.replace('name = "demo"', f'name = "{name}"'), encoding="utf-8")
        for t in takes:
            for p in demo_corpus.glob(f"{t}.*"):
                shutil.copy(p, dest / p.name)
        return dest
    return make


@pytest.fixture
def store(tmp_path):
    from avdb.store import init_store

    s = init_store(tmp_path / "test.duckdb")
    yield s
    s.close()
