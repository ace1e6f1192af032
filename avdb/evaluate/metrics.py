"""Evaluation metrics on FAP streams: the correlation coefficient of paper Eq. 5 and RMSE.

Streams are [n_frames, 15] in FAPU on the same frame grid; NaN (FAP not captured) is skipped.
"""

from __future__ import annotations

import numpy as np


def cc(synth: np.ndarray, recorded: np.ndarray) -> np.ndarray:
    """Eq. 5 per column: (1/T) Σ (f̂−μ̂)(f−μ) / (σ̂σ), pooled over all T frames given.

    [n, d] × [n, d] → [d]; NaN where a column has < 2 valid frames or no variance.
    """
    synth = np.atleast_2d(np.asarray(synth, float).T).T
    recorded = np.atleast_2d(np.asarray(recorded, float).T).T
    if synth.shape != recorded.shape:
        raise ValueError(f"synth.shape={synth.shape} must equal recorded.shape={recorded.shape}")
    # columns as contiguous rows: the row reductions below sum in the same (pairwise) order as a 1-D
    # column does, so a column without NaN gets the very number the per-column loop gives
    return cc_rows(np.ascontiguousarray(synth.T), np.ascontiguousarray(recorded.T))


def cc_rows(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """:func:`cc` of streams given as C-contiguous float rows, one per FAP: [d, n] × [d, n] → [d]
    (a caller that gathers frames can gather them in this layout at once)."""
    out = np.full(A.shape[0], np.nan)
    full = np.isfinite(A).all(axis=1) & np.isfinite(B).all(axis=1)
    if full.any() and A.shape[1] >= 2:
        a, b = A[full], B[full]
        ma, mb = a.mean(axis=1), b.mean(axis=1)
        sa, sb = a.std(axis=1), b.std(axis=1)
        num = np.mean((a - ma[:, None]) * (b - mb[:, None]), axis=1)
        # a constant column has no variance (its float std is ~1e-15 of its mean, not always 0)
        live = (sa > 1e-9 * (1.0 + np.abs(ma))) & (sb > 1e-9 * (1.0 + np.abs(mb)))
        with np.errstate(invalid="ignore", divide="ignore"):
            out[np.flatnonzero(full)] = np.where(live, num / (sa * sb), np.nan)
    for j in np.flatnonzero(~full):
        ok = np.isfinite(A[j]) & np.isfinite(B[j])
        if ok.sum() < 2:
            continue
        a, b = A[j, ok], B[j, ok]
        sa, sb = a.std(), b.std()
        if sa > 1e-9 * (1.0 + abs(a.mean())) and sb > 1e-9 * (1.0 + abs(b.mean())):
            out[j] = float(np.mean((a - a.mean()) * (b - b.mean())) / (sa * sb))
    return out


def rmse(synth: np.ndarray, recorded: np.ndarray) -> np.ndarray:
    """Root-mean-square error per column (FAPU), NaN frames skipped. [n, d] × [n, d] → [d]."""
    diff = np.asarray(synth, float) - np.asarray(recorded, float)
    ok = np.isfinite(diff)
    sq = np.where(ok, diff * diff, 0.0)
    n = ok.sum(axis=0)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(sq.sum(axis=0) / np.maximum(n, 1)), np.nan)


def take_mean_cc(synth: np.ndarray, recorded: np.ndarray, take: np.ndarray) -> np.ndarray:
    """Mean over takes of each take's own CC per column. take : [n] take id of each frame."""
    per = [cc(synth[take == k], recorded[take == k]) for k in np.unique(take)]
    if not per:
        return np.full(synth.shape[1], np.nan)
    stack = np.vstack(per)
    with np.errstate(all="ignore"):
        counts = np.isfinite(stack).sum(0)
        return np.where(counts > 0, np.nansum(stack, 0) / np.maximum(counts, 1), np.nan)


def nanmean(x: np.ndarray) -> float:
    x = np.asarray(x, float)
    return float(np.mean(x[np.isfinite(x)])) if np.isfinite(x).any() else float("nan")
