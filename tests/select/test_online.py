"""Fixed-lag Viterbi and fixed-lag smoothing (avdb.select.online) against the offline search and
smoother they must reduce to, and against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.select.online import decided_count, fixed_lag_viterbi, min_acceleration_after, viterbi_from
from avdb.select.trajectory import min_acceleration
from avdb.select.viterbi import viterbi


def lattice(rng, n_steps=9, k=4, n_units=40):
    """A random lattice over ``n_units`` units (a few natural successors), with phone-like timing."""
    last, first = rng.normal(size=(n_units, 15)), rng.normal(size=(n_units, 15))
    next_row = np.where(rng.random(n_units) < 0.5, rng.integers(0, n_units, n_units), -1)
    rows = np.stack([rng.choice(n_units, k, replace=False) for _ in range(n_steps)])
    target = rng.random((n_steps, k)) * 3
    if k > 2:                                    # some padding slots
        rows[1, -1], target[1, -1] = -1, np.inf
    durations = rng.uniform(0.04, 0.2, n_steps)
    ends = np.cumsum(durations)
    return rows, target, last, first, next_row, ends - durations, ends


def path_cost(rows, target, last, first, next_row, w_join, slots, start_row=-1):
    r = rows[np.arange(len(rows)), slots]
    total = float(target[np.arange(len(rows)), slots].sum())
    prev = start_row
    for u in r:
        if prev >= 0 and next_row[prev] != u:
            total += w_join * float(np.linalg.norm(last[prev] - first[u]))
        prev = u
    return total


@pytest.mark.parametrize("seed", range(6))
def test_fixed_lag_with_lag_over_the_utterance_is_the_offline_viterbi(seed):
    rng = np.random.default_rng(seed)
    rows, target, last, first, next_row, starts, ends = lattice(rng)
    offline = viterbi(rows[None], target[None], last, first, next_row, w_join=0.7, lengths=np.array([len(rows)]))[0]
    for lag in (ends[-1], ends[-1] + 1.0, 1e9):
        online = fixed_lag_viterbi(rows, target, last, first, next_row, w_join=0.7, starts=starts, ends=ends, lag=lag)
        np.testing.assert_array_equal(online, offline)


@pytest.mark.parametrize("seed", range(4))
def test_viterbi_from_a_decided_unit_is_the_cheapest_continuation(seed):
    rng = np.random.default_rng(seed)
    rows, target, last, first, next_row, _, _ = lattice(rng, n_steps=4, k=3)
    start = int(rng.integers(0, len(last)))
    got = viterbi_from(start, rows, target, last, first, next_row, w_join=0.9)
    costs = {s: path_cost(rows, target, last, first, next_row, 0.9, np.array(s), start)
             for s in itertools.product(range(3), repeat=4)}
    best = min(costs.values())
    assert costs[tuple(got.tolist())] == pytest.approx(best)


@pytest.mark.parametrize("seed", range(4))
def test_a_decided_step_never_depends_on_audio_beyond_the_look_ahead(seed):
    """Changing the costs of every step that starts after step j's end + lag leaves step j's decision."""
    rng = np.random.default_rng(seed)
    rows, target, last, first, next_row, starts, ends = lattice(rng, n_steps=12)
    lag = 0.15
    base = fixed_lag_viterbi(rows, target, last, first, next_row, w_join=0.8, starts=starts, ends=ends, lag=lag)
    for j in range(len(rows) - 1):
        later = starts >= ends[j] + lag
        if not later.any():
            continue
        other = target.copy()
        other[later] = np.where(np.isfinite(other[later]), rng.random(other[later].shape) * 50, np.inf)
        changed = fixed_lag_viterbi(rows, other, last, first, next_row, w_join=0.8, starts=starts, ends=ends, lag=lag)
        assert changed[j] == base[j]


def test_a_short_lag_costs_at_least_the_offline_optimum_and_stays_one_path():
    rng = np.random.default_rng(11)
    rows, target, last, first, next_row, starts, ends = lattice(rng, n_steps=15)
    offline = viterbi(rows[None], target[None], last, first, next_row, w_join=1.0, lengths=np.array([15]))[0]
    best = path_cost(rows, target, last, first, next_row, 1.0, offline)
    for lag in (0.0, 0.1, 0.3):
        slots = fixed_lag_viterbi(rows, target, last, first, next_row, w_join=1.0, starts=starts, ends=ends, lag=lag)
        assert (slots >= 0).all() and (rows[np.arange(15), slots] >= 0).all()     # never a padding slot
        assert path_cost(rows, target, last, first, next_row, 1.0, slots) >= best - 1e-9


def test_decided_count_is_the_prefix_old_enough():
    ends = np.array([0.1, 0.2, 0.35, 0.5])
    assert decided_count(ends, 0.3, 0.1) == 2
    assert decided_count(ends, 0.19, 0.1) == 0
    assert decided_count(ends, 10.0, 0.1) == 4


def brute_smooth(history, y, tau):
    """argmin ‖x − y‖² + λ‖D²[h; x]‖² by least squares on the stacked system (h fixed)."""
    lam = tau ** 4
    h = history[-2:]
    m, n = len(h), len(y)
    N = m + n
    D = np.zeros((max(N - 2, 0), N))
    for i in range(N - 2):
        D[i, i:i + 3] = (1, -2, 1)
    A = np.vstack([np.eye(n), np.sqrt(lam) * D[:, m:]])
    out = np.empty_like(y)
    for j in range(y.shape[1]):
        b = np.concatenate([y[:, j], -np.sqrt(lam) * D[:, :m] @ h[:, j]])
        out[:, j] = np.linalg.lstsq(A, b, rcond=None)[0]
    return out


@pytest.mark.parametrize("n,hist", [(1, 1), (1, 2), (2, 2), (7, 2), (7, 1), (30, 5)])
def test_smoothing_after_sent_frames_is_the_constrained_least_squares(n, hist):
    rng = np.random.default_rng(n + hist)
    history, y = rng.normal(size=(hist, 3)), rng.normal(size=(n, 3))
    np.testing.assert_allclose(min_acceleration_after(history, y, 1.9), brute_smooth(history, y, 1.9), atol=1e-9)


def test_smoothing_without_history_is_the_offline_smoother_and_nan_columns_stay():
    rng = np.random.default_rng(3)
    y = rng.normal(size=(40, 15))
    y[:, 4] = np.nan
    np.testing.assert_allclose(min_acceleration_after(np.zeros((0, 15)), y, 1.9), min_acceleration(y, 1.9))
    out = min_acceleration_after(rng.normal(size=(2, 15)), y, 1.9)
    assert np.isnan(out[:, 4]).all() and np.isfinite(np.delete(out, 4, axis=1)).all()


def test_a_straight_line_continues_unchanged():
    t = np.arange(12, dtype=float)[:, None]
    line = 0.5 + 0.25 * t
    np.testing.assert_allclose(min_acceleration_after(line[:2], line[2:], 3.0), line[2:], atol=1e-9)


def test_long_windows_take_the_banded_solver_and_agree():
    rng = np.random.default_rng(5)
    history, y = rng.normal(size=(2, 2)), rng.normal(size=(400, 2))
    np.testing.assert_allclose(min_acceleration_after(history, y, 2.0), brute_smooth(history, y, 2.0), atol=1e-8)
