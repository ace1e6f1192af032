"""Shared fixtures: a small demo corpus (the fixture factory) and stores built from it."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from avdb.corpus.demo import DemoConfig, generate_corpus

SMALL = DemoConfig(sentences=4, reps=3, test_sentences=2, seed=7)
# The real samples: ``shared/data/real`` beside the checkout (the nearest ancestor folder that has it).
REAL = next((p / "shared" / "data" / "real" for p in Path(__file__).resolve().parents
             if (p / "shared" / "data" / "real").is_dir()), Path(__file__).resolve().parents[2] / "shared" / "data" / "real")


@pytest.fixture(scope="session")
def demo_corpus(tmp_path_factory) -> Path:
    """A demo session folder: 4 sentences × 3 repetitions + 2 test sentences + a neutral take."""
    return generate_corpus(tmp_path_factory.mktemp("demo"), SMALL)


@pytest.fixture(scope="session")
def built_store(tmp_path_factory, demo_corpus):
    """A store with the demo corpus imported, split, synthesized (paper) and evaluated."""
    from avdb.evaluate.run import evaluate_run
    from avdb.importer import import_path
    from avdb.select.methods import method_config
    from avdb.store import init_store
    from avdb.store.corpus_ops import paper_split
    from avdb.synthesis.synthesizer import synth_split

    store = init_store(tmp_path_factory.mktemp("store") / "avdb.duckdb")
    import_path(store, demo_corpus)
    with store.begin() as conn:
        paper_split(conn)
    for split in ("validation", "test"):
        synth_split(store, split, run="paper", cfg=method_config("paper"))
    evaluation = evaluate_run(store, "paper")
    return store, evaluation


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
