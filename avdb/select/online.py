"""Online unit selection on arrays: fixed-lag Viterbi and fixed-lag smoothing (DESIGN §14).

``avdb stream`` decides as the audio arrives. A step of the lattice (a phone) is *decided* once
``lag`` seconds of audio past its end are in: the cheapest path is searched from the last decided
unit through every step known so far, and the steps old enough are fixed for good. Later steps
are searched again at every update, so the decided path is always one connected path, and with a
lag at least as long as the utterance nothing is decided before the end: the result is the offline
:func:`avdb.select.viterbi.viterbi` exactly (the tests hold the two side by side).

Smoothing looks no further ahead than the look-ahead: :func:`min_acceleration_after` is the
offline minimum-acceleration smoother (:func:`avdb.select.trajectory.min_acceleration`) over the
frames up to the audio's end, with the frames already sent held fixed; :func:`constrained_after`
is the offline constrained solve (:func:`avdb.select.trajectory.constrained_smoothing`: levers
``contact_keep`` and ``lip_floor``) the same way, with the contacts of :func:`contact_pins` — the
chosen units' peaks that fall on frames not sent yet.

Pure functions of numpy arrays; no I/O.
"""

from __future__ import annotations

import numpy as np

from avdb.select.banded import second_difference_bands
from avdb.select.trajectory import (
    DENSE_MAX,
    PIN_WEIGHT,
    constrained_smoothing,
    contact_frames,
    lip_floor_active_set,
    min_acceleration,
)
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
    return viterbi_from_many(np.array([start_row]), rows[None], target[None], last, first, next_row, w_join=w_join,
                             lengths=np.array([len(rows)]))[0]


def viterbi_from_many(start_rows: np.ndarray, rows: np.ndarray, target: np.ndarray, last: np.ndarray,
                      first: np.ndarray, next_row: np.ndarray, *, w_join: float, lengths: np.ndarray) -> np.ndarray:
    """:func:`viterbi_from` for U lattices at once, lock-step (one search per kind: those that
    continue a decided unit, with it as a fixed first step, and those that start).

    start_rows : [U] (−1: none); rows, target : [U, N, K]; lengths : [U] steps of each (≥ 1).
    Returns [U, N] the chosen slot per step (−1 past a lattice's end)."""
    start_rows, rows = np.asarray(start_rows, np.int64), np.asarray(rows)
    target, lengths = np.asarray(target, np.float64), np.asarray(lengths, np.int64)
    U, N, K = rows.shape
    out = np.full((U, N), -1, dtype=np.int64)
    for heads in (False, True):
        idx = np.flatnonzero((start_rows >= 0) == heads)
        if not len(idx):
            continue
        R, T, L = rows[idx], target[idx], lengths[idx]
        if heads:                                   # the decided unit: the only way in
            R = np.concatenate([np.full((len(idx), 1, K), -1, dtype=rows.dtype), R], axis=1)
            T = np.concatenate([np.full((len(idx), 1, K), np.inf), T], axis=1)
            R[:, 0, 0], T[:, 0, 0], L = start_rows[idx], 0.0, L + 1
        choice = viterbi(R, T, last, first, next_row, w_join=w_join, lengths=L)
        out[idx] = choice[:, 1:] if heads else choice
    return out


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


def min_acceleration_after(history: np.ndarray, y: np.ndarray, tau_frames: float,
                           w: np.ndarray | None = None) -> np.ndarray:
    """Minimum-acceleration smoothing of ``y`` continuing frames already fixed.

    argmin_x Σ_i w_i (x_i − y_i)² + λ‖D²[h; x]‖², λ = τ⁴ (τ in frames), h the last two rows of
    ``history`` (held fixed: they were sent); ``w`` [n] per-frame weights (default 1: a heavy weight
    pins a frame to its y). history : [h, d] (h ≥ 0); y : [n, d]. Returns [n, d]. With no history
    this is :func:`avdb.select.trajectory.min_acceleration` itself; columns that are NaN (FAPs not
    captured) stay NaN.
    """
    y = np.asarray(y, np.float64)
    h = np.asarray(history, np.float64).reshape(-1, y.shape[1])[-2:]
    if not len(h):
        return min_acceleration(y, tau_frames, w)
    out = np.array(y, copy=True)
    n, m = len(y), len(h)
    ok = np.isfinite(y).all(axis=0) & np.isfinite(h).all(axis=0)
    if not ok.any() or not n:
        return out
    lam = float(tau_frames) ** 4
    main, off1, off2 = second_difference_bands(n + m)        # of DᵀD over [h; x] (read only)
    band = np.zeros((3, n))                                   # upper banded form of W + λ (DᵀD)_xx
    band[2] = (1.0 if w is None else np.asarray(w, np.float64)) + lam * main[m:]
    band[1, 1:] = lam * off1[m:]
    band[0, 2:] = lam * off2[m:]
    rhs = y[:, ok].copy() if w is None else y[:, ok] * np.asarray(w, np.float64)[:, None]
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


def contact_pins(phone: np.ndarray, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray,
                 unit_frames: np.ndarray, groups: dict, *, first: int = 0, final: bool = True) -> dict:
    """The contacts of lever ``contact_keep`` (:func:`avdb.select.trajectory.contact_frames`) that
    a stream can still hold: found on ``times`` (frames from some already sent on, so a contact's
    peak is looked for over its whole interval), kept when they fall on frame ``first`` or later,
    and numbered from there. Before the end (``final`` False) a target that starts after the
    newest frame has no contact yet (offline it would be pinned on the last frame).
    → column → {frame − first: value}."""
    phone = np.asarray(phone)
    if not final and len(times):
        phone = np.where(np.asarray(start_s) > times[-1], -1, phone)     # not heard yet: no group
    pins = contact_frames(phone, start_s, end_s, times, unit_frames, groups)
    return {j: {i - first: v for i, v in p.items() if i >= first} for j, p in pins.items()}


def constrained_after(history: np.ndarray, y: np.ndarray, tau_frames: np.ndarray, pins: dict,
                      cap: np.ndarray | None = None, *, iterations: int = 6) -> np.ndarray:
    """:func:`avdb.select.trajectory.constrained_smoothing` of ``y`` [n, 15] continuing the frames
    already sent (``history`` [h, 15], its last two held fixed, as :func:`min_acceleration_after`):
    ``pins`` column → {frame: value} equality constraints (weights of ``PIN_WEIGHT``), ``cap`` [n]
    the most the lip closure FAP 51 + 52 may reach (NaN: no bound), by the same active set. With no
    history it is ``constrained_smoothing`` itself."""
    h = np.asarray(history, np.float64).reshape(-1, np.shape(y)[1])[-2:]
    if not len(h):
        return constrained_smoothing(y, tau_frames, pins, cap, iterations=iterations)
    y = np.asarray(y, dtype=float)
    n = len(y)
    pins = {j: dict(p) for j, p in pins.items()}
    out = y.copy()

    def solve(cols):
        # the columns in groups of one time constant and one set of pinned frames: one solve each
        groups: dict[tuple, list[int]] = {}
        for j in cols:
            groups.setdefault((float(tau_frames[j]), tuple(sorted(pins.get(j) or ()))), []).append(j)
        for (t, frames), js in groups.items():
            yj, w = y[:, js].copy(), None
            if frames:
                idx = np.array(frames, dtype=np.int64)
                w = np.ones(n)
                w[idx] = PIN_WEIGHT
                for c, j in enumerate(js):
                    yj[idx, c] = [pins[j][i] for i in frames]
            out[:, js] = min_acceleration_after(h[:, js], yj, t, w) if t > 0 else yj

    return lip_floor_active_set(solve, out, pins, cap, iterations=iterations)


