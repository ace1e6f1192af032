"""Compiled kernels for the hot loops of selection (numba, which librosa already brings).

Private fast paths: call them through :func:`avdb.select.costs.target_costs` and
:func:`avdb.select.viterbi.viterbi`. Each computes exactly what its numpy oracle computes (the
tests check they agree): the lock-step Viterbi computes Eq. 4 in place as
:func:`avdb.select.costs.join_costs` defines it, the target cost is ``tests/select/oracles.py``'s;
they only avoid materialising the gathered rows. Compiled code is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np


def _build():
    import numba

    @numba.njit(parallel=True, fastmath=False, cache=True)
    def target_costs_kernel(tgt, vowel, groups, cand_t, cand_r, units, nb, weights, edge):  # pragma: no cover
        n_t, dim = tgt.shape
        out = np.zeros(cand_t.shape[0])
        for i in numba.prange(cand_t.shape[0]):
            q, r = cand_t[i], cand_r[i]
            total = 0.0
            for mi in range(5):
                m = mi - 2
                w = weights[abs(m)]
                if w == 0.0 or (abs(m) == 2 and not vowel[q]):
                    continue
                tj = q + m
                u = nb[mi, r]
                if tj < 0 or tj >= n_t or u < 0 or groups[tj] != groups[q]:
                    total += w * edge
                    continue
                acc = 0.0
                for k in range(dim):
                    d = tgt[tj, k] - units[u, k]
                    acc += d * d
                total += w * np.sqrt(acc)
            out[i] = total
        return out

    @numba.njit(parallel=True, cache=True)
    def row_distance_kernel(a, rows, b, idx):  # pragma: no cover
        out = np.empty(rows.shape[0])
        for i in numba.prange(rows.shape[0]):
            acc = 0.0
            for k in range(a.shape[1]):
                d = a[rows[i], k] - b[idx[i], k]
                acc += d * d
            out[i] = np.sqrt(acc)
        return out

    @numba.njit(cache=True)
    def lockstep_viterbi_kernel(R, T, last, first, next_row, w_join, lengths):  # pragma: no cover
        U, N, K = T.shape
        D = last.shape[1]
        choice = np.full((U, N), -1, np.int64)
        for u in range(U):
            L = lengths[u]
            best = T[u, 0].copy()
            back = np.zeros((L, K), np.int64)
            for j in range(1, L):
                new = np.full(K, np.inf)
                for c in range(K):
                    rc = R[u, j, c]
                    if rc < 0:
                        continue
                    bi, bv = 0, np.inf
                    for p in range(K):
                        rp = R[u, j - 1, p]
                        if rp < 0 or best[p] == np.inf:
                            continue
                        if next_row[rp] == rc:
                            jc = 0.0
                        else:
                            acc = 0.0
                            for k in range(D):
                                d = last[rp, k] - first[rc, k]
                                acc += d * d
                            jc = w_join * np.sqrt(acc)
                        v = best[p] + jc
                        if v < bv:
                            bv, bi = v, p
                    new[c] = bv + T[u, j, c]
                    back[j, c] = bi
                best = new
            c = int(np.argmin(best))
            choice[u, L - 1] = c
            for j in range(L - 1, 0, -1):
                c = back[j, c]
                choice[u, j - 1] = c
        return choice

    @numba.njit(cache=True)
    def penta_solve_kernel(d0, d1, d2, b):  # pragma: no cover
        n, m = b.shape
        x = np.empty((n, m))
        l0, l1, l2 = np.zeros(n), np.zeros(n), np.zeros(n)
        shared = d0.shape[1] == 1
        for j in range(m):
            c = 0 if shared else j
            if j == 0 or not shared:          # banded Cholesky L (rows i: l2 at i-2, l1 at i-1, l0 at i)
                for i in range(n):
                    a2 = d2[i, c] / l0[i - 2] if i >= 2 else 0.0
                    a1 = (d1[i, c] - a2 * l1[i - 1]) / l0[i - 1] if i >= 1 else 0.0
                    l2[i], l1[i] = a2, a1
                    l0[i] = np.sqrt(d0[i, c] - a1 * a1 - a2 * a2)
            z = np.empty(n)
            for i in range(n):
                v = b[i, j]
                if i >= 1:
                    v -= l1[i] * z[i - 1]
                if i >= 2:
                    v -= l2[i] * z[i - 2]
                z[i] = v / l0[i]
            for i in range(n - 1, -1, -1):
                v = z[i]
                if i + 1 < n:
                    v -= l1[i + 1] * x[i + 1, j]
                if i + 2 < n:
                    v -= l2[i + 2] * x[i + 2, j]
                x[i, j] = v / l0[i]
        return x

    return target_costs_kernel, row_distance_kernel, lockstep_viterbi_kernel, penta_solve_kernel


_KERNELS = None


def _kernels():
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = _build()
    return _KERNELS


SMALL = 20_000   # below this many rows, numpy: numba's first call in a process costs 0.3–0.4 s


def row_distances(a: np.ndarray, rows: np.ndarray, b: np.ndarray, idx: np.ndarray) -> np.ndarray:
    """‖a[rows[i]] − b[idx[i]]‖ for every i (float32 inputs, float64 sums); compiled from ``SMALL``
    rows on (the size alone picks the path, so equal inputs always give equal numbers)."""
    if len(rows) < SMALL:
        d = (np.asarray(a, np.float32)[rows] - np.asarray(b, np.float32)[idx]).astype(np.float64)
        return np.sqrt(np.einsum("ij,ij->i", d, d))
    return _kernels()[1](np.ascontiguousarray(a, dtype=np.float32), np.asarray(rows, dtype=np.int64),
                         np.ascontiguousarray(b, dtype=np.float32), np.asarray(idx, dtype=np.int64))


def viterbi(R, T, last, first, next_row, w_join: float, lengths) -> np.ndarray:
    """Lock-step Viterbi with the Eq. 4 join computed in place (see ``avdb.select.viterbi``)."""
    return _kernels()[2](np.asarray(R, dtype=np.int64), np.ascontiguousarray(T, dtype=np.float64),
                         np.ascontiguousarray(last, dtype=np.float64), np.ascontiguousarray(first, dtype=np.float64),
                         np.asarray(next_row, dtype=np.int64), float(w_join), np.asarray(lengths, dtype=np.int64))


def penta_solve(d0: np.ndarray, d1: np.ndarray, d2: np.ndarray, rhs: np.ndarray) -> np.ndarray:
    """Solve A x = rhs for symmetric positive definite pentadiagonal A, column by column (banded
    Cholesky, O(n) per column). d0 [n] or [n, m] the diagonal, d1 the first sub-diagonal (d1[i] =
    A[i, i−1], d1[0] unused), d2 the second (d2[i] = A[i, i−2]); one column of bands is shared by every
    column of ``rhs`` [n, m] (factorised once), m columns give each its own matrix.

    Compiled once numba is loaded anyway (selection of a batch loads it); otherwise — a cold
    one-file ``avdb synth`` — :func:`penta_solve_numpy`, the same operations in the same order
    (bit-identical: tests/select/test_contacts.py), so the path never changes a number."""
    import sys

    rhs = np.ascontiguousarray(rhs, dtype=np.float64)
    m = rhs.shape[1]

    def bands(d):
        d = np.asarray(d, dtype=np.float64)
        return np.ascontiguousarray(d.reshape(len(d), -1) if d.ndim > 1 else d[:, None])

    b0, b1, b2 = bands(d0), bands(d1), bands(d2)
    if max(b0.shape[1], b1.shape[1], b2.shape[1]) > 1:
        b0, b1, b2 = (np.ascontiguousarray(np.broadcast_to(x, (len(x), m))) for x in (b0, b1, b2))
    if "numba" in sys.modules:
        return _kernels()[3](b0, b1, b2, rhs)
    return penta_solve_numpy(b0, b1, b2, rhs)


def penta_solve_numpy(d0: np.ndarray, d1: np.ndarray, d2: np.ndarray, b: np.ndarray) -> np.ndarray:
    """:func:`penta_solve`'s kernel in numpy (bands [n, 1] or [n, m], b [n, m]): a loop over rows,
    vectorised over columns."""
    n, m = b.shape
    k = d0.shape[1]
    l0, l1, l2 = np.zeros((n, k)), np.zeros((n, k)), np.zeros((n, k))
    for i in range(n):
        a2 = d2[i] / l0[i - 2] if i >= 2 else np.zeros(k)
        a1 = (d1[i] - a2 * l1[i - 1]) / l0[i - 1] if i >= 1 else np.zeros(k)
        l2[i], l1[i] = a2, a1
        l0[i] = np.sqrt(d0[i] - a1 * a1 - a2 * a2)
    z, x = np.empty((n, m)), np.empty((n, m))
    for i in range(n):
        v = b[i].copy()
        if i >= 1:
            v -= l1[i] * z[i - 1]
        if i >= 2:
            v -= l2[i] * z[i - 2]
        z[i] = v / l0[i]
    for i in range(n - 1, -1, -1):
        v = z[i].copy()
        if i + 1 < n:
            v -= l1[i + 1] * x[i + 1]
        if i + 2 < n:
            v -= l2[i + 2] * x[i + 2]
        x[i] = v / l0[i]
    return x


def target_costs(target_acoustic, target_vowel, cand_target, cand_row, unit_acoustic, neighbour_table,
                      *, weights, edge_penalty, groups) -> np.ndarray:
    """Eq. 3 for every pair, compiled. ``neighbour_table`` : [5, N] rows m = −2…2 away (−1: none)."""
    return _kernels()[0](np.ascontiguousarray(target_acoustic, dtype=np.float32), np.asarray(target_vowel, dtype=np.bool_),
                   np.asarray(groups, dtype=np.int64), np.asarray(cand_target, dtype=np.int64),
                   np.asarray(cand_row, dtype=np.int64), unit_acoustic, neighbour_table,
                   np.asarray(weights, dtype=np.float64), float(edge_penalty))
