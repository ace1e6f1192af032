"""Online unit selection on arrays: fixed-lag Viterbi and fixed-lag smoothing (DESIGN §14).

``avdb stream`` decides as the audio arrives. A step of the lattice (a phone) is *decided* once
``lag`` seconds of audio past its end are in: the cheapest path is searched from the last decided
unit through every step known so far, and the steps old enough are fixed for good. Later steps
are searched again at every update, so the decided path is always one connected path, and with a
lag at least as long as the utterance nothing is decided before the end: the result is the offline
:func:`avdb.select.viterbi.viterbi` exactly (the tests hold the two side by side).

Smoothing looks no further ahead than the look-ahead: :func:`min_acceleration_after` is the
offline minimum-acceleration smoother (:func:`avdb.select.trajectory.min_acceleration`) over the
frames up to the audio's end, with the frames already sent held fixed.

Pure functions of numpy arrays; no I/O.
"""

from __future__ import annotations

import numpy as np

from avdb.select.trajectory import DENSE_MAX, min_acceleration
from avdb.select.viterbi import viterbi


def viterbi_from(start_row: int, rows: np.ndarray, target: np.ndarray, last: np.ndarray, first: np.ndarray,
                 next_row: np.ndarray, *, w_join: float) -> np.ndarray:
    """Cheapest path through one lattice that continues from the decided unit ``start_row``.

    start_row : the unit row decided for the step before this lattice (−1: the utterance starts
    here, so the first step has no join cost).
    rows, target : [N, K] candidate unit rows (−1 = padding) and weighted target costs (+inf for
    padding) of the undecided steps; last, first, next_row, w_join as in
    :func:`avdb.select.viterbi.viterbi` (Eq. 4, 0 into a natural successor).
    Returns [N] the chosen slot of each step.
    """
    rows, target = np.asarray(rows), np.asarray(target, np.float64)
    if rows.ndim != 2 or target.shape != rows.shape or not len(rows):
        raise ValueError(f"rows {rows.shape} and target {target.shape} must be the same [N ≥ 1, K]")
    if start_row < 0:
        return viterbi(rows[None], target[None], last, first, next_row, w_join=w_join,
                       lengths=np.array([len(rows)]))[0]
    head_r = np.full((1, rows.shape[1]), -1, dtype=rows.dtype)
    head_t = np.full((1, rows.shape[1]), np.inf)
    head_r[0, 0], head_t[0, 0] = start_row, 0.0             # the decided unit: the only way in
    choice = viterbi(np.vstack([head_r, rows])[None], np.vstack([head_t, target])[None], last, first,
                     next_row, w_join=w_join, lengths=np.array([len(rows) + 1]))[0]
    return choice[1:]


def decided_count(ends: np.ndarray, now: float, lag: float) -> int:
    """How many leading steps are decided at audio time ``now``: those whose end + ``lag`` ≤ now
    (steps are in time order, so this is a prefix)."""
    ends = np.asarray(ends, np.float64)
    late = np.flatnonzero(ends + lag > now + 1e-9)
    return int(late[0]) if len(late) else len(ends)


def fixed_lag_viterbi(rows: np.ndarray, target: np.ndarray, last: np.ndarray, first: np.ndarray,
                      next_row: np.ndarray, *, w_join: float, starts: np.ndarray, ends: np.ndarray,
                      lag: float) -> np.ndarray:
    """The path fixed-lag decoding chooses on a lattice whose steps arrive in time.

    At every step's end (and at the utterance's end) the decoder knows the steps that have begun
    (start < now), searches them from the last decided unit (:func:`viterbi_from`) and decides the
    steps whose end + ``lag`` ≤ now; at the end it decides the rest.
    rows, target : [N, K] as in :func:`viterbi_from`; starts, ends : [N] step intervals (s, in order).
    Returns [N] the chosen slot of each step. With ``lag`` ≥ the utterance's length it is the offline
    Viterbi path.
    """
    rows, target = np.asarray(rows), np.asarray(target, np.float64)
    starts, ends = np.asarray(starts, np.float64), np.asarray(ends, np.float64)
    n = len(rows)
    choice = np.full(n, -1, dtype=np.int64)
    done, start_row = 0, -1
    for now in [*np.unique(ends).tolist(), np.inf]:
        decide = n if now == np.inf else decided_count(ends, now, lag)
        if decide <= done:
            continue
        known = max(decide, int(np.searchsorted(starts, now, side="left")))
        path = viterbi_from(start_row, rows[done:known], target[done:known], last, first, next_row, w_join=w_join)
        choice[done:decide] = path[:decide - done]
        start_row = int(rows[decide - 1, choice[decide - 1]])
        done = decide
    return choice


def min_acceleration_after(history: np.ndarray, y: np.ndarray, tau_frames: float) -> np.ndarray:
    """Minimum-acceleration smoothing of ``y`` continuing frames already fixed.

    argmin_x ‖x − y‖² + λ‖D²[h; x]‖², λ = τ⁴ (τ in frames), h the last two rows of ``history``
    (held fixed: they were sent). history : [h, d] (h ≥ 0); y : [n, d]. Returns [n, d]. With no
    history this is :func:`avdb.select.trajectory.min_acceleration` itself; columns that are NaN
    (FAPs not captured) stay NaN.
    """
    y = np.asarray(y, np.float64)
    h = np.asarray(history, np.float64).reshape(-1, y.shape[1])[-2:]
    if not len(h):
        return min_acceleration(y, tau_frames)
    out = np.array(y, copy=True)
    n, m = len(y), len(h)
    ok = np.isfinite(y).all(axis=0) & np.isfinite(h).all(axis=0)
    if not ok.any() or not n:
        return out
    lam = float(tau_frames) ** 4
    main, off1, off2 = _second_difference_bands(n + m)        # of DᵀD over [h; x]
    band = np.zeros((3, n))                                   # upper banded form of I + λ (DᵀD)_xx
    band[2] = 1.0 + lam * main[m:]
    band[1, 1:] = lam * off1[m:]
    band[0, 2:] = lam * off2[m:]
    rhs = y[:, ok].copy()
    if m == 2:                                                # the coupling (DᵀD)_xh · h
        rhs[0] -= lam * (off1[1] * h[1, ok] + off2[0] * h[0, ok])
        if n > 1:
            rhs[1] -= lam * off2[1] * h[1, ok]
    else:
        rhs[0] -= lam * off1[0] * h[0, ok]
        if n > 1:
            rhs[1] -= lam * off2[0] * h[0, ok]
    if n <= DENSE_MAX:
        a = np.diag(band[2])
        i = np.arange(n)
        a[i[:-1], i[1:]] = a[i[1:], i[:-1]] = band[1, 1:]
        a[i[:-2], i[2:]] = a[i[2:], i[:-2]] = band[0, 2:]
        out[:, ok] = np.linalg.solve(a, rhs)
    else:
        from scipy.linalg import solveh_banded

        out[:, ok] = solveh_banded(band, rhs)
    return out


def _second_difference_bands(N: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonals (main [N], first [N−1], second [N−2] off-diagonal) of DᵀD, D the [N−2, N] second
    difference operator (row i = 1, −2, 1 at i, i+1, i+2)."""
    main, off1, off2 = np.zeros(N), np.zeros(max(N - 1, 0)), np.ones(max(N - 2, 0))
    if N >= 3:
        main[:N - 2] += 1.0
        main[1:N - 1] += 4.0
        main[2:] += 1.0
        off1[:N - 2] -= 2.0
        off1[1:N - 1] -= 2.0
    return main, off1, off2
