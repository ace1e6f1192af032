"""Many configurations through one SplitSearch get exactly what each gets alone (the ablation,
sweeps and the demo rely on it)."""

from __future__ import annotations

import numpy as np

from avdb.config import replace
from avdb.select.methods import method_config
from avdb.synthesis.search import SplitSearch
from avdb.synthesis.synthesizer import Synthesizer, split_items
from tests.evaluate.test_tune import copy_store


def test_a_shared_search_selects_as_a_fresh_synthesizer_in_any_order(built_store, tmp_path):
    store = copy_store(built_store[0], tmp_path / "s.duckdb")     # a search writes derived statistics
    base = replace(method_config("avdb"), method="avdb")
    cfgs = [base, replace(base, trajectory_smooth=0.0), replace(base, alpha=0.3), method_config("paper"),
            replace(base, contact_keep=0.0, lead_ms=20.0), replace(base, guide_window=1.0), base,
            replace(base, trajectory_smooth=0.0)]
    search = SplitSearch(store)
    with store.connect() as conn:
        items = {sp: split_items(conn, sp) for sp in ("validation", "test")}
    for cfg in cfgs:
        for split in ("test", "validation"):
            shared = search.selections(cfg, split)
            fresh, _ = Synthesizer(store, cfg).split_selections(split, items[split])
            assert len(shared) == len(fresh) == len(items[split])
            for a, b in zip(shared, fresh):
                np.testing.assert_array_equal(a.rows, b.rows)
                np.testing.assert_array_equal(a.frames, b.frames)
                np.testing.assert_array_equal(a.running_cost, b.running_cost)
    assert len(search._synths) == 2                     # guide_window builds the only other selector
    frames = {i: np.vstack([r.frames for r in search.selections(c, "test")]) for i, c in enumerate(cfgs[:3])}
    assert not np.array_equal(frames[0], frames[1]) and not np.array_equal(frames[0], frames[2])
    store.close()
