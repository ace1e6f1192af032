"""Low-pass filtering of marker trajectories before FAP extraction.

Optical and EMA captures carry white measurement noise (the demo talker: 0.2 mm per coordinate,
≈ 8 FAPU on the lip FAPs) while lips move below ≈ 10 Hz. As in standard motion-capture practice,
each coordinate is filtered with a zero-phase Butterworth low-pass (forward and backward, so no
delay is added: the filtered response is order ``2 · order``). Arrays in, arrays out.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np


@lru_cache(maxsize=32)
def _design(order: int, cutoff_hz: float, rate: float) -> np.ndarray:
    from scipy.signal import butter

    return butter(order, cutoff_hz, fs=rate, output="sos")


def filters(rate: float, cutoff_hz: float) -> bool:
    """Whether :func:`lowpass` changes a capture at ``rate`` (frames/s): it is on (cut-off > 0) and
    the capture is fast enough to carry motion above the cut-off (rate > 2.5 × cut-off)."""
    return cutoff_hz > 0 and rate > 2.5 * cutoff_hz


def lowpass(xyz: np.ndarray, rate: float, *, cutoff_hz: float = 12.0, order: int = 2) -> np.ndarray:
    """Zero-phase low-pass of frames along axis 0 (any trailing shape), ``rate`` in frames/s.

    ``cutoff_hz`` ≤ 0 turns it off; so does a capture too slow to carry anything above the cutoff
    (``rate`` ≤ 2.5 × ``cutoff_hz``). NaN runs stay NaN and each finite run is filtered on its own;
    runs too short to filter (≤ 3 × (2·order + 1) frames) are kept as they are.
    """
    x = np.asarray(xyz, float)
    if not filters(rate, cutoff_hz) or len(x) < 2:
        return x
    from scipy.signal import sosfiltfilt

    sos = _design(int(order), float(cutoff_hz), float(rate))
    pad = 3 * (2 * len(sos) + 1)
    flat = x.reshape(len(x), -1)
    finite = np.isfinite(flat).all(axis=0)
    if finite.all() and len(x) > pad:       # the common case: one call over every coordinate
        return np.ascontiguousarray(sosfiltfilt(sos, flat, axis=0)).reshape(x.shape)   # (it returns a reversed view)
    out = flat.copy()
    if len(x) > pad and finite.any():
        out[:, finite] = sosfiltfilt(sos, flat[:, finite], axis=0)
    for j in np.flatnonzero(~finite):
        ok = np.isfinite(flat[:, j])
        edges = np.flatnonzero(np.diff(np.concatenate([[0], ok.astype(np.int8), [0]])))
        for a, b in zip(edges[::2], edges[1::2]):
            if b - a > pad:
                out[a:b, j] = sosfiltfilt(sos, flat[a:b, j])
    return np.ascontiguousarray(out).reshape(x.shape)
