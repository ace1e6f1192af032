"""The headroom of a demo store (issue 25): the generator's trajectory with and without its drift."""

from __future__ import annotations

import numpy as np

from avdb.corpus.demo.ceiling import split_ceiling


def test_a_trajectory_matching_the_recording_scores_one_and_drift_lowers_it():
    rng = np.random.default_rng(0)
    t = np.arange(300) / 75.0
    clean = np.cumsum(rng.normal(size=(300, 15)), axis=0)
    take = np.repeat([1, 2], 150)
    truth = {1: (t[:150], clean[:150]), 2: (t[150:], clean[150:])}
    assert split_ceiling(clean, take, t, truth) > 0.999
    drifted = clean + np.cumsum(rng.normal(0, 3, (300, 15)), axis=0)
    assert split_ceiling(drifted, take, t, truth) < 0.99
    assert split_ceiling(clean, take, t, {}) is None
