"""The lattice keeps each target's best candidates by a partition (selector._best_per_target):
the very pairs, in the very order, that sorting every pair and cutting each target's list gives."""

from __future__ import annotations

import numpy as np
import pytest

from avdb.select.selector import _best_per_target, _order, _rank_within


@pytest.mark.parametrize("seed", range(40))
def test_the_partition_keeps_what_the_full_sort_keeps(seed):
    rng = np.random.default_rng(seed)
    n_targets = int(rng.integers(1, 40))
    count = rng.integers(1, 60, n_targets)
    q = np.repeat(np.sort(rng.choice(10_000, n_targets, replace=False)), count)
    pool = rng.normal(size=int(rng.integers(2, 80)))          # few distinct costs: many exact ties
    cost = rng.choice(pool, len(q))
    row = np.concatenate([rng.permutation(5000)[:c] for c in count])
    k = int(rng.integers(1, 40))
    order = _order(q, cost, row)
    want = order[_rank_within(q[order]) < k]
    np.testing.assert_array_equal(_best_per_target(q, cost, row, k), want)


def test_pairs_out_of_target_order_take_the_full_sort():
    q, cost, row = np.array([1, 0, 1, 0]), np.array([0.5, 0.2, 0.1, 0.3]), np.array([7, 8, 9, 6])
    np.testing.assert_array_equal(_best_per_target(q, cost, row, 1), [1, 2])
