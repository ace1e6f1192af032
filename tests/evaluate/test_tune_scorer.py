"""``avdb tune``'s shared scorer gives every configuration exactly the score a fresh synthesis gives it."""

from __future__ import annotations

import numpy as np

from avdb.config import replace
from avdb.evaluate.tune import ValidationScorer, score_on_validation, validation_data
from avdb.select.methods import method_config
from tests.evaluate.test_tune import copy_store


def test_shared_scorer_scores_as_a_fresh_synthesis_in_any_order(built_store, tmp_path):
    store = copy_store(built_store[0], tmp_path / "s.duckdb")
    try:
        with store.connect() as conn:
            data = validation_data(conn)
        base = replace(method_config("avdb"), method="avdb")
        # selection-time levers (shared selector) and construction-time ones (a selector of their own)
        cfgs = [base, replace(base, alpha=0.3, candidates=15), replace(base, join_velocity=1.0),
                replace(base, lead_ms=20.0, trajectory_smooth=0.0), replace(base, guide_window=0.0),
                replace(base, mfcc_normalise=1.0, guide_evidence=3.0), base]
        scorer = ValidationScorer(store, data)
        shared = [scorer(c) for c in cfgs]
        fresh = [score_on_validation(store, data, c) for c in cfgs]
        for c, a, b in zip(cfgs, shared, fresh):
            assert a.keys() == b.keys()
            for k in a:
                assert np.array_equal(a[k], b[k], equal_nan=True), (c, k, a[k], b[k])
        assert len({round(s["cc"], 12) for s in fresh}) > 2          # the configurations do differ
        assert len(scorer.search._synths) == 4    # base (+ alpha, lead_ms …), join_velocity, guide_window, mfcc_normalise
    finally:
        store.close()
