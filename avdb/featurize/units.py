"""Unit vectors (DESIGN.md §4): acoustic thirds and edge FAPs of each phone interval."""

from __future__ import annotations

import numpy as np


def interval_means(t: np.ndarray, x: np.ndarray, start_s: np.ndarray, end_s: np.ndarray) -> np.ndarray:
    """Mean of frames ``x`` whose time lies in [start, end); interpolated at the middle when
    no frame falls inside (very short intervals).

    t : [shape=(n_frames,)] s; x : [shape=(n_frames, d)]; start_s, end_s : [shape=(n,)] s.
    Returns [shape=(n, d)] float32.
    """
    csum = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(x, axis=0, dtype=np.float64)])
    a = np.searchsorted(t, start_s, side="left")
    b = np.searchsorted(t, end_s, side="left")
    count = (b - a)[:, None]
    means = (csum[b] - csum[a]) / np.maximum(count, 1)
    empty = count[:, 0] == 0
    if empty.any():
        mid = 0.5 * (start_s[empty] + end_s[empty])
        means[empty] = interpolate_frames(t, x, mid)
    return means.astype(np.float32)


def interpolate_frames(t: np.ndarray, x: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Linear interpolation of each column of ``x`` [shape=(n, d)] at times ``at`` (held at ends)."""
    return np.column_stack([np.interp(at, t, x[:, j]) for j in range(x.shape[1])]) if len(at) else \
        np.zeros((0, x.shape[1]))


def acoustic_vectors(mfcc_t: np.ndarray, mfcc: np.ndarray, start_s: np.ndarray,
                     end_s: np.ndarray) -> np.ndarray:
    """a(u): the mean normalised MFCC of each third of every interval, concatenated.

    mfcc : [shape=(n_frames, 16)] (cepstral-mean subtracted). Returns [shape=(n, 48)] float32.
    """
    start_s = np.asarray(start_s, float)
    end_s = np.asarray(end_s, float)
    d = (end_s - start_s) / 3.0
    thirds = [interval_means(mfcc_t, mfcc, start_s + k * d, start_s + (k + 1) * d) for k in range(3)]
    return np.hstack(thirds)


def edge_faps(fap_t: np.ndarray, fap: np.ndarray, start_s: np.ndarray,
              end_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """FAPs at the first and last mocap frame of each interval (by time, interpolated).

    fap : [shape=(n_frames, 15)] FAPU, NaN columns stay NaN. Returns two [shape=(n, 15)] float32.
    """
    first = _interp_nan(fap_t, fap, np.asarray(start_s, float))
    last = _interp_nan(fap_t, fap, np.asarray(end_s, float))
    return first.astype(np.float32), last.astype(np.float32)


def _interp_nan(t, x, at):
    out = np.full((len(at), x.shape[1]), np.nan)
    for j in range(x.shape[1]):
        if not np.isnan(x[:, j]).all():
            out[:, j] = np.interp(at, t, x[:, j])
    return out


def unit_vectors(mfcc_t: np.ndarray, mfcc: np.ndarray, fap_t: np.ndarray, fap: np.ndarray,
                 start_s: np.ndarray, end_s: np.ndarray) -> np.ndarray:
    """Everything a unit carries for the costs: a(u) | first-frame FAPs | last-frame FAPs.

    Returns [shape=(n, 48 + 15 + 15)] float32, one row per interval (Eq. 3 and Eq. 4 inputs)."""
    a = acoustic_vectors(mfcc_t, mfcc, start_s, end_s)
    f0, f1 = edge_faps(fap_t, fap, start_s, end_s)
    return np.hstack([a, f0, f1]).astype(np.float32)
