"""Concatenation (DESIGN.md §5 step 6): time-warp each chosen unit's recorded FAP frames onto
its target interval and cross-fade joins that are not natural."""

from __future__ import annotations

import numpy as np


def warp_times(t: np.ndarray, tgt_start: np.ndarray, tgt_end: np.ndarray, src_start: np.ndarray,
               src_end: np.ndarray, *, natural_speed: float = 0.0) -> np.ndarray:
    """Time warp: target time → source time of the unit (extends past both ends).

    All arrays [n]; returns [n] source times (s). ``natural_speed`` = 0: linear, start maps to
    start and end to end. w > 0: the rate is (1 − w)·(source / target duration) + w, about the
    centres (w = 1: the unit plays at its recorded speed, reading past its edges when the target
    is longer)."""
    scale = (src_end - src_start) / np.maximum(tgt_end - tgt_start, 1e-9)
    if not natural_speed:
        return src_start + (t - tgt_start) * scale
    scale = (1.0 - natural_speed) * scale + natural_speed
    return 0.5 * (src_start + src_end) + (t - 0.5 * (tgt_start + tgt_end)) * scale


def sample_bank(bank_t: np.ndarray, bank: np.ndarray, global_t: np.ndarray) -> np.ndarray:
    """FAPs of the recorded bank at global times (linear interpolation, held at the ends). → [n, 15].

    One binary search per time for all columns (as ``np.interp`` per column would give)."""
    if len(bank_t) == 1:
        return np.repeat(bank[:1].astype(np.float64), len(global_t), axis=0)
    i = np.clip(np.searchsorted(bank_t, global_t, side="right") - 1, 0, len(bank_t) - 2)
    w = np.clip((global_t - bank_t[i]) / (bank_t[i + 1] - bank_t[i]), 0.0, 1.0)[:, None]
    return (1.0 - w) * bank[i] + w * bank[i + 1]


def concatenate(times: np.ndarray, tgt_start: np.ndarray, tgt_end: np.ndarray,
                src_start: np.ndarray, src_end: np.ndarray, src_offset: np.ndarray,
                src_lo: np.ndarray, src_hi: np.ndarray, natural: np.ndarray,
                bank_t: np.ndarray, bank: np.ndarray, *, smooth_s: float = 0.02,
                natural_speed: float = 0.0) -> np.ndarray:
    """The synthesized FAP stream on ``times``.

    times : [n_frames] output frame times (s). tgt_start/tgt_end : [N] target intervals (s).
    src_start/src_end : [N] the chosen units' intervals in their own takes (s); src_offset : [N]
    their take's offset on the bank's global time axis; src_lo/src_hi : [N] their take's first and
    last frame time. natural : [N] True where unit j directly follows unit j−1 in its take.
    bank_t/bank : the recorded training frames (global time, FAPU).
    natural_speed : see :func:`warp_times` (0: linear warp).
    Returns [n_frames, 15] FAPU.
    """
    n = len(tgt_start)
    j = np.clip(np.searchsorted(tgt_start, times, side="right") - 1, 0, n - 1)
    out = _unit_values(times, j, tgt_start, tgt_end, src_start, src_end, src_offset, src_lo, src_hi,
                       bank_t, bank, natural_speed)
    if smooth_s <= 0 or n < 2:
        return out
    h = smooth_s / 2
    b = np.clip(np.searchsorted(tgt_start, times, side="left"), 1, n - 1)   # nearest boundary at or after
    b_prev = np.clip(b - 1, 1, n - 1)
    # For each frame, the closest boundary index k (between unit k−1 and k).
    k = np.where(np.abs(tgt_start[b] - times) <= np.abs(tgt_start[b_prev] - times), b, b_prev)
    dist = times - tgt_start[k]
    fade = (np.abs(dist) < h) & ~natural[k]
    if not fade.any():
        return out
    tf, kf = times[fade], k[fade]
    before = _unit_values(tf, kf - 1, tgt_start, tgt_end, src_start, src_end, src_offset, src_lo,
                          src_hi, bank_t, bank, natural_speed)
    after = _unit_values(tf, kf, tgt_start, tgt_end, src_start, src_end, src_offset, src_lo, src_hi,
                         bank_t, bank, natural_speed)
    w = ((dist[fade] + h) / (2 * h))[:, None]
    out[fade] = (1 - w) * before + w * after
    return out


def _unit_values(t, j, tgt_start, tgt_end, src_start, src_end, src_offset, src_lo, src_hi, bank_t, bank,
                 natural_speed=0.0):
    src = warp_times(t, tgt_start[j], tgt_end[j], src_start[j], src_end[j], natural_speed=natural_speed)
    src = np.clip(src, src_lo[j], src_hi[j])
    return sample_bank(bank_t, bank, src + src_offset[j])
