"""Fixtures of the live tests: a demo store with a trained corpus aligner, its live model, and a
test take's audio and labels."""

from __future__ import annotations

from pathlib import Path

import pytest

from tests.conftest import built_once, close_for_copy, store_copy


@pytest.fixture(scope="session")
def live_store(tmp_path_factory, demo_corpus):
    """The small demo corpus imported, split (paper scheme) and with its phone aligner trained:
    this worker's own copy of the one built for the run."""
    def build(folder: Path) -> None:
        from avdb.align.service import train_aligner
        from avdb.importer import import_path
        from avdb.store import init_store
        from avdb.store.corpus_ops import paper_split

        store = init_store(folder / "live.duckdb")
        import_path(store, demo_corpus)
        with store.begin() as conn:
            paper_split(conn)
        train_aligner(store)
        close_for_copy(store)

    store = store_copy(built_once(tmp_path_factory, "live", build) / "live.duckdb", tmp_path_factory.mktemp("live"))
    yield store
    store.close()


@pytest.fixture(scope="session")
def live_model(live_store):
    from avdb.live.model import load_live_model

    return load_live_model(live_store)


@pytest.fixture(scope="session")
def test_take(live_store) -> tuple[Path, list[tuple[str, float, float]]]:
    """(WAV, phone labels) of the first test take (a sentence the training split never says)."""
    from avdb.corpus.labels import read_textgrid
    from avdb.store.live_io import split_takes

    with live_store.connect() as conn:
        take = split_takes(conn, "test")[0]
    wav = Path(take["audio_path"])
    phones = [(iv.label, iv.start_s, iv.end_s) for iv in read_textgrid(wav.with_suffix(".TextGrid")).tier("phones")]
    return wav, phones
