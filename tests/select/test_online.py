"""Fixed-lag Viterbi and fixed-lag smoothing (avdb.select.online) against the offline search and
smoother they must reduce to, and against brute force."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.select.online import (
    constrained_after,
    contact_pins,
    decided_count,
    fixed_lag_viterbi,
    min_acceleration_after,
    viterbi_from,
)
from avdb.select.trajectory import constrained_smoothing, contact_frames, min_acceleration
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


def brute_smooth(history, y, tau, w=None):
    """argmin Σ w_i (x_i − y_i)² + λ‖D²[h; x]‖² by least squares on the stacked system (h fixed)."""
    lam = tau ** 4
    h = history[-2:]
    m, n = len(h), len(y)
    N = m + n
    D = np.zeros((max(N - 2, 0), N))
    for i in range(N - 2):
        D[i, i:i + 3] = (1, -2, 1)
    sw = np.sqrt(np.ones(n) if w is None else w)
    A = np.vstack([np.diag(sw), np.sqrt(lam) * D[:, m:]])
    out = np.empty_like(y)
    for j in range(y.shape[1]):
        b = np.concatenate([sw * y[:, j], -np.sqrt(lam) * D[:, :m] @ h[:, j]])
        out[:, j] = np.linalg.lstsq(A, b, rcond=None)[0]
    return out


def test_weighted_smoothing_after_sent_frames_is_the_weighted_least_squares():
    rng = np.random.default_rng(11)
    history, y, w = rng.normal(size=(2, 3)), rng.normal(size=(9, 3)), rng.uniform(0.5, 20.0, 9)
    np.testing.assert_allclose(min_acceleration_after(history, y, 1.7, w), brute_smooth(history, y, 1.7, w), atol=1e-9)


def closure_signal(rng, n=60):
    """15 FAP columns, FAP 51 and 52 (columns 5, 6) a lip closure that peaks twice."""
    y = np.cumsum(rng.normal(scale=0.3, size=(n, 15)), axis=0)
    bump = 60 * np.exp(-0.5 * ((np.arange(n) - 20) / 3) ** 2) + 70 * np.exp(-0.5 * ((np.arange(n) - 45) / 3) ** 2)
    y[:, 5] = y[:, 6] = bump
    return y


def test_the_constrained_solve_without_history_is_the_offline_one():
    rng = np.random.default_rng(2)
    y = closure_signal(rng)
    taus = np.full(15, 1.9)
    pins = {5: {20: 61.0}, 6: {20: 59.0}, 3: {33: 4.0}}
    cap = np.full(len(y), 100.0)
    np.testing.assert_array_equal(constrained_after(np.zeros((0, 15)), y, taus, pins, cap),
                                  constrained_smoothing(y, taus, pins, cap))


def test_continuing_sent_frames_the_constrained_solve_keeps_the_offline_path():
    """Two frames of the offline solution held, the rest solved again with the pins that follow
    them: the same frames (the optimum given its own start), the contacts held."""
    rng = np.random.default_rng(4)
    y = closure_signal(rng)
    taus = np.full(15, 1.9)
    pins = {5: {20: 61.0, 45: 70.0}, 6: {20: 59.0, 45: 70.0}}
    full = constrained_smoothing(y, taus, pins)
    for h in (6, 30):
        later = {j: {i - h: v for i, v in p.items() if i >= h} for j, p in pins.items()}
        got = constrained_after(full[:h], y[h:], taus, later)
        np.testing.assert_allclose(got, full[h:], atol=1e-6)
        assert abs(got[45 - h, 5] - 70.0) < 1e-3


def test_continuing_sent_frames_the_lip_bound_holds():
    rng = np.random.default_rng(6)
    y = closure_signal(rng)
    cap = np.full(len(y) - 10, 100.0)
    out = constrained_after(y[8:10], y[10:], np.full(15, 2.5), {5: {35: 70.0}, 6: {35: 70.0}}, cap)
    assert (out[:, 5] + out[:, 6]).max() <= 100.0 + 1e-9        # the kept contact too (140 → 100)
    assert abs(out[35, 5] + out[35, 6] - 100.0) < 1e-3


def test_contacts_are_found_over_their_whole_interval_and_kept_on_frames_not_sent():
    """A bilabial peaking before the first frame not sent has no pin left; one peaking after it is
    pinned where contact_frames finds it, numbered from that frame; one not heard yet has none."""
    times = np.arange(30) / 60
    unit = np.zeros((30, 15))
    unit[:, 5] = unit[:, 6] = np.r_[np.linspace(0, 30, 10), np.linspace(30, 0, 10), np.linspace(0, 40, 10)]
    groups = {7: ((5, 6), np.eye(15)[5] + np.eye(15)[6])}
    phone, start, end = np.array([7, 3, 7, 7]), np.array([0.0, 0.17, 0.34, 0.6]), np.array([0.17, 0.34, 0.49, 0.7])
    offline = contact_frames(phone, start, end, times, unit, groups)
    assert sorted(offline[5]) == [9, 29]              # the last target, after every frame, on the last one
    pins = contact_pins(phone, start, end, times, unit, groups, first=12, final=False)
    assert pins == {5: {17: 40.0}, 6: {17: 40.0}}
    assert contact_pins(phone, start, end, times, unit, groups, first=0, final=True) == offline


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


def test_many_lattices_at_once_are_each_searched_as_alone():
    rng = np.random.default_rng(21)
    rows, target, last, first, next_row, _, _ = lattice(rng, n_steps=7, k=4)
    lengths = np.array([7, 3, 5, 1])
    R = np.stack([rows] * 4)
    T = np.stack([target + rng.random(target.shape) for _ in range(4)])
    for u, n in enumerate(lengths):
        R[u, n:], T[u, n:] = -1, np.inf
    starts = np.array([-1, 3, 17, -1])
    from avdb.select.online import viterbi_from_many

    many = viterbi_from_many(starts, R, T, last, first, next_row, w_join=0.6, lengths=lengths)
    for u, n in enumerate(lengths):
        alone = viterbi_from(int(starts[u]), R[u, :n], T[u, :n], last, first, next_row, w_join=0.6)
        np.testing.assert_array_equal(many[u, :n], alone)
        assert (many[u, n:] == -1).all()
