"""Viterbi against brute force, cost functions, time warping (pure functions on arrays)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.select.concatenate import concatenate, warp_times
from avdb.select.costs import join_costs as join_costs_eq4
from avdb.select.costs import neighbour_table, target_costs
from avdb.select.viterbi import viterbi
from tests.select.oracles import join_costs, target_costs_reference, viterbi_reference


def _lattice(rng, lengths, k=5, n_units=12, d=3):
    """Random lock-step lattice: rows (−1 padding), target costs, unit edge FAPs, successors."""
    U, N = len(lengths), int(max(lengths))
    rows = rng.integers(0, n_units, size=(U, N, k))
    rows[:, :, k - 1] = -1                                    # a padding slot on every step
    target = rng.random((U, N, k))
    target[rows < 0] = np.inf
    last, first = rng.normal(size=(n_units, d)), rng.normal(size=(n_units, d))
    next_row = np.r_[np.arange(1, n_units), -1]               # one take: unit r+1 follows unit r
    return rows, target, last, first, next_row


def _path_cost(rows, target, last, first, next_row, w_join, u, path):
    """A path's Eq. 2 total with Eq. 4 from its one definition (``costs.join_costs``)."""
    total = sum(target[u, j, c] for j, c in enumerate(path))
    for j in range(1, len(path)):
        rp, rc = rows[u, j - 1, path[j - 1]], rows[u, j, path[j]]
        total += float(join_costs_eq4(last[rp], first[rc], next_row[rp] == rc, weight=w_join))
    return total


@pytest.mark.parametrize("seed", range(12))
def test_viterbi_equals_exhaustive_search(seed):
    rng = np.random.default_rng(seed)
    lengths = rng.integers(1, 5, size=rng.integers(1, 4))
    lat = _lattice(rng, lengths, k=4, n_units=6)          # small: many natural joins get chosen
    choice = viterbi(*lat, w_join=0.7, lengths=lengths)
    for u, n in enumerate(lengths):
        best = min(itertools.product(range(3), repeat=int(n)), key=lambda p: _path_cost(*lat, 0.7, u, p))
        assert tuple(choice[u, :n]) == best
        assert (choice[u, n:] == -1).all()


def test_viterbi_validates_shapes():
    rows, target, last, first, next_row = _lattice(np.random.default_rng(0), [3, 2])
    with pytest.raises(ValueError, match="must be the same"):
        viterbi(rows, target[:, :2], last, first, next_row, w_join=1.0, lengths=[3, 2])
    with pytest.raises(ValueError, match="lengths must be"):
        viterbi(rows, target, last, first, next_row, w_join=1.0, lengths=[4, 2])


def test_lock_step_batch_equals_one_utterance_at_a_time():
    rng = np.random.default_rng(5)
    lengths = np.array([4, 1, 6, 3])
    rows, target, last, first, next_row = _lattice(rng, lengths, k=6, n_units=30)
    batch = viterbi(rows, target, last, first, next_row, w_join=0.5, lengths=lengths)
    for u, n in enumerate(lengths):
        one = viterbi(rows[u:u + 1, :n], target[u:u + 1, :n], last, first, next_row, w_join=0.5, lengths=[n])
        assert list(batch[u, :n]) == list(one[0])


@pytest.mark.parametrize("seed", range(6))
def test_numpy_oracle_equals_exhaustive_search(seed):
    rng = np.random.default_rng(seed)
    sizes = rng.integers(1, 5, size=rng.integers(1, 6))
    tc = [rng.random(k) for k in sizes]
    join = [None] + [rng.random((sizes[j - 1], sizes[j])) for j in range(1, len(sizes))]
    best = min(itertools.product(*[range(k) for k in sizes]),
               key=lambda p: sum(tc[j][c] for j, c in enumerate(p))
               + sum(join[j][p[j - 1], p[j]] for j in range(1, len(p))))
    path = viterbi_reference(tc, join)
    assert tuple(path.choice) == best
    assert path.total == pytest.approx(path.target.sum() + path.join.sum())


def test_join_cost_is_zero_for_natural_successors():
    last = np.array([[0.0, 0.0], [1.0, 1.0]])
    first = np.array([[3.0, 4.0], [1.0, 1.0]])
    natural = np.array([[True, False], [False, False]])
    j = join_costs(last, first, natural)
    assert j[0, 0] == 0.0 and j[0, 1] == pytest.approx(np.sqrt(2)) and j[1, 1] == pytest.approx(0.0)
    assert j[1, 0] == pytest.approx(np.sqrt(4 + 9))


def test_join_cost_skips_uncaptured_faps():
    last = np.array([[1.0, np.nan]])
    first = np.array([[4.0, np.nan]])
    assert join_costs(last, first, np.zeros((1, 1), bool))[0, 0] == pytest.approx(3.0)


def test_target_cost_uses_context_in_the_candidates_own_take():
    # units 0,1,2 are one take (prev/next rows), unit 3 is alone
    prev_row = np.array([-1, 0, 1, -1])
    next_row = np.array([1, 2, -1, -1])
    nb = neighbour_table(prev_row, next_row)
    acoustic = np.array([[0.0], [1.0], [2.0], [1.0]])
    targets = np.array([[0.0], [1.0], [2.0]])
    # consonant target 1 (context ±1): unit 1 matches target and both neighbours exactly;
    # unit 3 matches the centre but has no neighbours → 2 edge penalties × w1
    cost = target_costs(targets, np.array([False] * 3), np.array([1, 1]), np.array([1, 3]), acoustic, nb,
                        weights=(1.0, 0.5, 0.25), edge_penalty=4.0)
    assert cost[0] == pytest.approx(0.0)
    assert cost[1] == pytest.approx(0.5 * 4 + 0.5 * 4)
    # vowel target uses ±2: both unit 1's second neighbours are missing → 2 × 0.25 × penalty
    cost_v = target_costs(targets, np.array([True] * 3), np.array([1]), np.array([1]), acoustic, nb,
                          weights=(1.0, 0.5, 0.25), edge_penalty=4.0)
    assert cost_v[0] == pytest.approx(2 * 0.25 * 4)


def test_time_warp_preserves_start_and_end_values():
    bank_t = np.linspace(0, 1, 101)
    bank = np.column_stack([np.sin(bank_t * 3), bank_t ** 2])
    times = np.linspace(0, 0.5, 51)
    out = concatenate(times, np.array([0.0]), np.array([0.5]), np.array([0.2]), np.array([0.8]),
                      np.array([0.0]), np.array([0.0]), np.array([1.0]), np.array([False]),
                      bank_t, bank, smooth_s=0.0)
    np.testing.assert_allclose(out[0], [np.interp(0.2, bank_t, bank[:, j]) for j in range(2)], atol=1e-9)
    np.testing.assert_allclose(out[-1], [np.interp(0.8, bank_t, bank[:, j]) for j in range(2)], atol=1e-9)
    assert warp_times(np.array([0.25]), np.array([0.0]), np.array([0.5]), np.array([0.2]), np.array([0.8]))[0] \
        == pytest.approx(0.5)


def test_crossfade_only_at_joins_that_are_not_natural():
    bank_t = np.r_[np.linspace(0, 1, 101), 10 + np.linspace(0, 1, 101)]
    bank = np.r_[np.zeros(101), np.ones(101)][:, None]
    times = np.linspace(0, 1, 101)
    args = (np.array([0.0, 0.5]), np.array([0.5, 1.0]), np.array([0.0, 0.0]), np.array([0.5, 0.5]),
            np.array([0.0, 10.0]), np.array([0.0, 0.0]), np.array([1.0, 1.0]))
    hard = concatenate(times, *args, np.array([False, True]), bank_t, bank, smooth_s=0.1)
    soft = concatenate(times, *args, np.array([False, False]), bank_t, bank, smooth_s=0.1)
    assert hard[49, 0] == 0.0 and hard[50, 0] == 1.0
    assert 0.0 < soft[48, 0] < 0.5 < soft[52, 0] < 1.0


def test_compiled_kernels_match_their_numpy_oracles():
    from avdb.select.kernels import row_distances

    rng = np.random.default_rng(8)
    n_units, d = 40, 15
    last, first = rng.normal(size=(n_units, d)), rng.normal(size=(n_units, d))
    next_row = np.r_[np.arange(1, n_units), -1]
    lengths = np.array([5, 2, 4])
    U, N, K = 3, 5, 6
    R = rng.integers(0, n_units, size=(U, N, K))
    R[:, :, 5] = -1
    T = rng.random((U, N, K))
    T[R < 0] = np.inf

    from avdb.select import kernels
    from avdb.select.viterbi import _viterbi_small

    ref = _viterbi_small(R, T, last, first, next_row, 0.7, lengths)     # the numpy path (small lattices)
    got = kernels.viterbi(R, T, last, first, next_row, 0.7, lengths)    # the compiled path (large ones)
    for u, n in enumerate(lengths):
        assert list(got[u, :n]) == list(ref[u, :n])
        best = min(itertools.product(range(K - 1), repeat=int(n)),
                   key=lambda p, u=u: _path_cost(R, T, last, first, next_row, 0.7, u, p))
        assert tuple(got[u, :n]) == best
    a, b = rng.normal(size=(30, 4)).astype(np.float32), rng.normal(size=(10, 4)).astype(np.float32)
    rows, idx = rng.integers(0, 30, 50), rng.integers(0, 10, 50)
    np.testing.assert_allclose(row_distances(a, rows, b, idx), np.linalg.norm(a[rows] - b[idx], axis=1), rtol=1e-5)
    prev_row = np.r_[-1, np.arange(n_units - 1)]
    table = neighbour_table(prev_row, next_row)
    nb = {m: table[m + 2] for m in (-2, -1, 1, 2)}
    ua = rng.normal(size=(n_units, 48)).astype(np.float32)
    ta = rng.normal(size=(12, 48)).astype(np.float32)
    tv, groups = rng.random(12) > 0.5, np.repeat([0, 1], 6)
    ct, cr = rng.integers(0, 12, 200), rng.integers(0, n_units, 200)
    want = target_costs_reference(ta, tv, ct, cr, ua, nb, edge_penalty=2.0, groups=groups)
    have = target_costs(ta, tv, ct, cr, ua, table, weights=(1.0, 0.5, 0.25), edge_penalty=2.0, groups=groups)
    np.testing.assert_allclose(have, want, rtol=1e-5)
