"""The background warm-up of a batch (avdb/synthesis/warmup.py) loads the very kernels selection
then calls: selection adds no compiled version of its own (issue 26)."""

from __future__ import annotations

import numpy as np

from avdb.select import banded, kernels
from avdb.select.lockstep import build_selector, select_batch
from avdb.select.methods import AVDB
from avdb.synthesis import warmup
from avdb.synthesis.synthesizer import split_items


def signatures() -> dict[str, tuple]:
    k = kernels._kernels()
    return {"target_costs": tuple(k[0].signatures), "row_distances": tuple(k[1].signatures),
            "viterbi": tuple(k[2].signatures), "smoothing": tuple(banded._kernel().signatures)}


def test_the_warm_up_loads_the_kernels_a_batch_uses(built_store):
    store, _ = built_store
    warmup.start().join()
    warm = signatures()
    assert all(warm.values())                          # every kernel loaded
    with store.connect() as conn:
        sel = build_selector(conn, AVDB)
        items = split_items(conn, "validation") + split_items(conn, "test")
    targets, times = [it.targets for it in items] * 8, [it.times for it in items] * 8   # a batch's size
    b = sel.stack(targets)
    assert len(sel.candidates(b).q) >= kernels.SMALL and sum(len(t) for t in times) >= banded.COMPILED_MIN_FRAMES
    out = select_batch(sel, targets, times)
    assert signatures() == warm                        # no other compiled version was needed
    assert all(np.isfinite(s.total) for s in out)
