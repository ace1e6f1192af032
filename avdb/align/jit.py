"""The aligner's numba kernels, compiled on first use and cached on disk (``cache=True``).

Imported only through :mod:`avdb.align.kernels` (numba loads with it). The kernels are module
functions, not closures: numba's cache keys a function that calls another jitted function through a
closure cell anew in every process (measured: 2.7 s of compilation on each first call, and a new cache
file each time), while module-level callees are looked up as globals.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from avdb.align.logspace import NEG_INF as NEG


@numba.njit(cache=True, inline="always")
def logaddexp(x, y):  # pragma: no cover
    """numpy's ``logaddexp`` (npy_logaddexp), to the bit. Where the smaller term is > 50 nats
    below a larger one of magnitude ≥ 1, log1p(exp(−50)) ≈ 2e-22 is below half an ulp of the
    larger (≥ 1.1e-16), so the sum rounds to the larger and the exp and log1p are skipped."""
    if x == y:
        return x + 0.6931471805599453
    tmp = x - y
    if tmp > 0:
        if tmp > 50.0 and abs(x) >= 1.0:
            return x
        return x + math.log1p(math.exp(-tmp))
    if tmp <= 0:
        if tmp < -50.0 and abs(y) >= 1.0:
            return y
        return y + math.log1p(math.exp(tmp))
    return tmp


@numba.njit(cache=True, nogil=True)
def chain_forward_backward(emit, loop, step):  # pragma: no cover
    """α and β of a left-to-right chain (start in state 0, end in state S−1), log domain."""
    T, S = emit.shape
    alpha = np.full((T, S), NEG)
    alpha[0, 0] = emit[0, 0]
    for t in range(1, T):
        for s in range(S):
            move = alpha[t - 1, s - 1] + step[s - 1] if s > 0 else NEG
            alpha[t, s] = logaddexp(alpha[t - 1, s] + loop[s], move) + emit[t, s]
    beta = np.full((T, S), NEG)
    beta[T - 1, S - 1] = 0.0
    for t in range(T - 2, -1, -1):
        for s in range(S):
            nxt = emit[t + 1, s] + beta[t + 1, s]
            move = step[s] + (emit[t + 1, s + 1] + beta[t + 1, s + 1]) if s < S - 1 else NEG
            beta[t, s] = logaddexp(loop[s] + nxt, move)
    return alpha, beta


@numba.njit(cache=True, inline="always")
def exp0(x):  # pragma: no cover
    """exp(x), with the call skipped where it underflows to 0.0 anyway (x < −746)."""
    return 0.0 if x < -746.0 else math.exp(x)


@numba.njit(cache=True, nogil=True)
def chain_posteriors(alpha, beta, emit, loop, step, log_p):  # pragma: no cover
    """γ, expected self-loops and forward moves from α and β, in the order numpy computes
    ``flatstart._posteriors`` (sums over frames in frame order)."""
    T, S = emit.shape
    gamma = np.empty((T, S))
    for t in range(T):
        for s in range(S):
            gamma[t, s] = exp0(min(alpha[t, s] + beta[t, s] - log_p, 0.0))
    xl = np.zeros(S)
    xs = np.ones(S)
    for s in range(S - 1):
        xs[s] = 0.0
    for t in range(T - 1):
        for s in range(S):
            nxt = emit[t + 1, s] + beta[t + 1, s]
            xl[s] += exp0(alpha[t, s] + loop[s] + nxt - log_p)
            if s < S - 1:
                xs[s] += exp0(alpha[t, s] + step[s] + (emit[t + 1, s + 1] + beta[t + 1, s + 1]) - log_p)
    return gamma, xl, xs


@numba.njit(cache=True, nogil=True)
def mixture_logsumexp(ll, resp):  # pragma: no cover
    """log Σ_m exp(ll[r, m]) per row of ll [R, M] (float32); with ``resp`` [R, M] (else [0, 0]) also
    the component posteriors exp(ll − that), from one exp per component."""
    R, M = ll.shape
    out = np.empty(R)
    want = resp.shape[0] == R
    r = np.empty(M)
    for i in range(R):
        top = ll[i, 0]
        for m in range(1, M):
            if ll[i, m] > top:
                top = ll[i, m]
        tot = 0.0
        for m in range(M):
            x = ll[i, m] - top
            r[m] = 0.0 if x < -104.0 else math.exp(x)      # float32: exp underflows to 0 below −103.98
            tot += r[m]
        out[i] = top + math.log(tot)
        if want:
            for m in range(M):
                resp[i, m] = r[m] / tot
    return out


@numba.njit(cache=True, nogil=True)
def graph_viterbi(emit, start, final, loop, step, preds, pred_w):  # pragma: no cover
    """Best (node, state) path of a phone graph; preds [N, K] / pred_w [N, K] list each node's
    incoming arcs (weight ≤ NEG / 2: padding). Returns (node [T], state [T], score)."""
    T, N, _ = emit.shape
    K = preds.shape[1]
    delta = np.full((N, 3), NEG)
    for n in range(N):
        delta[n, 0] = start[n] + emit[0, n, 0]
    back = np.full((T, N, 3), -1, np.int64)
    new = np.empty((N, 3))
    exit_ = np.empty(N)
    for t in range(1, T):
        for n in range(N):
            exit_[n] = delta[n, 2] + step[n, 2]
        for n in range(N):
            src = preds[n, 0]
            entry = exit_[src] + pred_w[n, 0]
            for j in range(1, K):
                v = exit_[preds[n, j]] + pred_w[n, j]
                if v > entry:
                    entry, src = v, preds[n, j]
            stay = delta[n, 0] + loop[n, 0]
            if entry > stay:
                new[n, 0] = entry
                back[t, n, 0] = src
            else:
                new[n, 0] = stay
            for k in range(1, 3):
                stay = delta[n, k] + loop[n, k]
                move = delta[n, k - 1] + step[n, k - 1]
                if move > stay:
                    new[n, k] = move
                    back[t, n, k] = -2
                else:
                    new[n, k] = stay
        for n in range(N):
            for k in range(3):
                delta[n, k] = new[n, k] + emit[t, n, k]
    best, score = 0, delta[0, 2] + final[0]
    for n in range(1, N):
        v = delta[n, 2] + final[n]
        if v > score:
            best, score = n, v
    node_of = np.empty(T, np.int64)
    state_of = np.empty(T, np.int64)
    n, k = best, 2
    for t in range(T - 1, -1, -1):
        node_of[t], state_of[t] = n, k
        if t == 0:
            break
        b = back[t, n, k]
        if b == -2:
            k -= 1
        elif b >= 0:
            n, k = b, 2
    return node_of, state_of, score
