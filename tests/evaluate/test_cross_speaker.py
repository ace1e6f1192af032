"""Real lips, two speakers (HPRC M01 and F01): F01's take synthesized from M01's units.

Relative to the phone labels, F01's lips move 1–2 frames (10–20 ms) earlier than M01's, so every
method synthesizing F01 from M01 is late; ``lead_ms`` moves the output back in sync."""

from __future__ import annotations

import pytest

from avdb.config import replace
from avdb.evaluate.tune import score_on_validation, validation_data
from avdb.select.methods import PAPER
from tests.conftest import REAL

F01 = REAL / "hprc-F01"
pytestmark = pytest.mark.skipif(not (REAL / "hprc").exists() or not F01.exists(),
                                reason="../shared/data/real/hprc and hprc-F01 are not present")


@pytest.fixture(scope="module")
def two_speakers(tmp_path_factory):
    from avdb.importer import import_path
    from avdb.store import init_store
    from avdb.store.corpus_ops import set_split

    store = init_store(tmp_path_factory.mktemp("hprc") / "h.duckdb")
    for p in (REAL / "hprc", F01):
        import_path(store, p, fmt="hprc")
    with store.begin() as conn:
        set_split(conn, "M01_B01_S01_R01_N", "train")
        set_split(conn, "F01_B01_S01_R01_N", "validation")
        data = validation_data(conn)
    yield store, data
    store.close()


def test_f01_from_m01_is_late_and_lead_brings_it_in_sync(two_speakers):
    store, data = two_speakers
    paper = score_on_validation(store, data, PAPER)
    assert paper["cc"] == pytest.approx(0.670, abs=0.01)          # the figure for paper
    assert paper["lag_frames"] >= 1
    led = score_on_validation(store, data, replace(PAPER, method="avdb", lead_ms=20.0))
    assert abs(led["lag_frames"]) < paper["lag_frames"]
    assert led["cc"] > paper["cc"]
