"""The minimum-acceleration smoothing system solved in O(n): ``(W + λ DᵀD) x = W y`` by LDLᵀ.

``W + λ DᵀD`` (D the second difference, W a diagonal of point weights) is symmetric positive
definite and pentadiagonal, so an LDLᵀ factorisation without pivoting solves it in O(n) per column
(:func:`avdb.select.trajectory.min_acceleration` solves it densely, O(n³)). Several columns
("lanes"), each with its own λ and weights, are solved at once.

Two implementations of the same arithmetic, operation for operation, so they agree bit for bit (the
tests check it): numpy, looping over frames with every lane at once (no compile: a cold one-file
``avdb synth``; the oracle), and a compiled scalar loop (numba) for batches and for any process that
has loaded numba anyway (:func:`use_compiled`). The numpy loop itself compiled by numba would be one
source, but numba takes 4.8 s to compile its array expressions on a new install (in every process
until the cache is written) against 0.6 s for the scalar loop, which also runs twice as fast (6 ms
against 12 ms for 20 000 frames × 15 lanes).
"""

from __future__ import annotations

import functools

import numpy as np

COMPILED_MIN_FRAMES = 2000   # a batch with this many output frames solves compiled (same numbers)


def use_compiled(frames: int) -> bool:
    """Whether a batch of ``frames`` output frames solves with the compiled loop: from
    ``COMPILED_MIN_FRAMES`` on, or at any size once numba is loaded in this process anyway (tune,
    the demo, librosa's users). Never a different number, only a different speed."""
    import sys

    return frames >= COMPILED_MIN_FRAMES or "numba" in sys.modules


@functools.lru_cache(maxsize=64)
def second_difference_bands(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Diagonals (main [n], first [n−1], second [n−2] off-diagonal) of DᵀD, D the [n−2, n] second
    difference operator (row i = 1, −2, 1 at i, i+1, i+2)."""
    main, off1, off2 = np.zeros(n), np.zeros(max(n - 1, 0)), np.ones(max(n - 2, 0))
    if n >= 3:
        main[:n - 2] += 1.0
        main[1:n - 1] += 4.0
        main[2:] += 1.0
        off1[:n - 2] -= 2.0
        off1[1:n - 1] -= 2.0
    for a in (main, off1, off2):
        a.flags.writeable = False                 # shared by every call of this size
    return main, off1, off2


def band(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(main [n], first off-diagonal [n]: entry i couples frames i and i − 1, entry 0 unused) of DᵀD,
    D the [n − 2, n] second difference; the second off-diagonal is 1 (none below 3 frames)."""
    main, off1, _ = second_difference_bands(n)
    return main, np.r_[0.0, off1]


def smooth_lanes(y: np.ndarray, w: np.ndarray, lam: np.ndarray, *, compiled: bool = False) -> np.ndarray:
    """argmin_x Σ_i w_i (x_i − y_i)² + λ ‖D²x‖² of every column (lane) of ``y``.

    y, w : [n, L] signals and point weights; lam : [L] λ of each lane (τ⁴, τ in frames).
    compiled : the numba loop instead of the numpy one (the same numbers). Returns [n, L]."""
    y = np.ascontiguousarray(y, dtype=np.float64)
    w = np.ascontiguousarray(w, dtype=np.float64)
    lam = np.ascontiguousarray(lam, dtype=np.float64)
    main, off1 = band(len(y))
    if compiled:
        return _kernel()(y, w, lam, main, off1)
    return _solve_numpy(y, w, lam, main, off1)


def _solve_numpy(y, w, lam, main, off1):
    n, L = y.shape
    d = np.empty((n, L))
    m1 = np.zeros((n, L))
    m2 = np.zeros((n, L))
    z = np.empty((n, L))
    a2 = lam * 1.0
    for i in range(n):
        a0 = w[i] + lam * main[i]
        b = w[i] * y[i]
        if i >= 2:
            m2[i] = a2 / d[i - 2]
            m1[i] = (lam * off1[i] - m2[i] * d[i - 2] * m1[i - 1]) / d[i - 1]
            d[i] = a0 - m1[i] * m1[i] * d[i - 1] - m2[i] * m2[i] * d[i - 2]
            z[i] = b - m1[i] * z[i - 1] - m2[i] * z[i - 2]
        elif i == 1:
            m1[i] = (lam * off1[i]) / d[i - 1]
            d[i] = a0 - m1[i] * m1[i] * d[i - 1]
            z[i] = b - m1[i] * z[i - 1]
        else:
            d[i] = a0
            z[i] = b
    x = np.empty((n, L))
    for i in range(n - 1, -1, -1):
        if i <= n - 3:
            x[i] = z[i] / d[i] - m1[i + 1] * x[i + 1] - m2[i + 2] * x[i + 2]
        elif i == n - 2:
            x[i] = z[i] / d[i] - m1[i + 1] * x[i + 1]
        else:
            x[i] = z[i] / d[i]
    return x


_KERNEL = None


def _kernel():
    """The compiled scalar loop: :func:`_solve_numpy`'s operations in the same order, lane by lane."""
    global _KERNEL
    if _KERNEL is None:
        import numba

        @numba.njit(cache=True, fastmath=False)
        def solve_lanes(y, w, lam, main, off1):  # pragma: no cover  (compiled; tested against _solve_numpy)
            n, L = y.shape
            x = np.empty((n, L))
            d = np.empty(n)
            m1 = np.zeros(n)
            m2 = np.zeros(n)
            z = np.empty(n)
            for k in range(L):
                lk = lam[k]
                a2 = lk * 1.0
                for i in range(n):
                    a0 = w[i, k] + lk * main[i]
                    b = w[i, k] * y[i, k]
                    if i >= 2:
                        m2[i] = a2 / d[i - 2]
                        m1[i] = (lk * off1[i] - m2[i] * d[i - 2] * m1[i - 1]) / d[i - 1]
                        d[i] = a0 - m1[i] * m1[i] * d[i - 1] - m2[i] * m2[i] * d[i - 2]
                        z[i] = b - m1[i] * z[i - 1] - m2[i] * z[i - 2]
                    elif i == 1:
                        m1[i] = (lk * off1[i]) / d[i - 1]
                        d[i] = a0 - m1[i] * m1[i] * d[i - 1]
                        z[i] = b - m1[i] * z[i - 1]
                    else:
                        d[i] = a0
                        z[i] = b
                for i in range(n - 1, -1, -1):
                    if i <= n - 3:
                        x[i, k] = z[i] / d[i] - m1[i + 1] * x[i + 1, k] - m2[i + 2] * x[i + 2, k]
                    elif i == n - 2:
                        x[i, k] = z[i] / d[i] - m1[i + 1] * x[i + 1, k]
                    else:
                        x[i, k] = z[i] / d[i]
            return x

        _KERNEL = solve_lanes
    return _KERNEL
