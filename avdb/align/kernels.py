"""Compiled kernels for the aligner's hot loops (numba, which librosa already brings).

Private fast paths of :func:`avdb.align.flatstart.forward_backward` and
:func:`avdb.align.decode.viterbi_graph`; their numpy oracles (``forward_backward_numpy``,
``viterbi_graph_numpy``) stay beside them and the tests check that both agree. The kernels do the
recursions over frames only, with the same operations in the same order as the oracles (``logaddexp``
as numpy writes it, ties broken the same way), so their numbers are the oracles' numbers. Compiled
code is cached on disk (``cache=True``).
"""

from __future__ import annotations

import numpy as np

from avdb.align.decode import NEG_INF as NEG


def _build():
    import math

    import numba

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

    return chain_forward_backward, graph_viterbi, mixture_logsumexp, chain_posteriors


_KERNELS = None


def _kernels():
    global _KERNELS
    if _KERNELS is None:
        _KERNELS = _build()
    return _KERNELS


def chain_forward_backward(emit: np.ndarray, loop: np.ndarray, step: np.ndarray):
    """(γ [T, S], expected self-loops [S], expected forward moves [S], log P(X)) of
    :func:`avdb.align.flatstart.forward_backward`, compiled."""
    emit, loop, step = (np.ascontiguousarray(a, dtype=np.float64) for a in (emit, loop, step))
    alpha, beta = _kernels()[0](emit, loop, step)
    log_p = float(alpha[-1, -1])
    return (*_kernels()[3](alpha, beta, emit, loop, step, log_p), log_p)


def mixture_logsumexp(ll: np.ndarray, *, posteriors: bool = False):
    """log Σ_m exp(ll[..., m]) over the last axis of ``ll`` [..., M] (float64, shape ll.shape[:-1]);
    with ``posteriors`` also (that, exp(ll − that) [..., M] float32). Compiled: one exp per component."""
    ll = np.ascontiguousarray(ll, dtype=np.float32)
    flat = ll.reshape(-1, ll.shape[-1])
    resp = np.empty_like(flat) if posteriors else np.empty((0, 0), np.float32)
    tot = _kernels()[2](flat, resp).reshape(ll.shape[:-1])
    return (tot, resp.reshape(ll.shape)) if posteriors else tot


def graph_viterbi(emit: np.ndarray, start, final, loop, step, preds, pred_w) -> tuple[np.ndarray, np.ndarray, float]:
    """(node [T], state [T], score) of :func:`avdb.align.decode.viterbi_graph`, compiled."""
    f64 = np.float64
    node_of, state_of, score = _kernels()[1](
        np.ascontiguousarray(emit, dtype=f64), np.ascontiguousarray(start, dtype=f64),
        np.ascontiguousarray(final, dtype=f64), np.ascontiguousarray(loop, dtype=f64),
        np.ascontiguousarray(step, dtype=f64), np.ascontiguousarray(preds, dtype=np.int64),
        np.ascontiguousarray(pred_w, dtype=f64))
    return node_of, state_of, float(score)


def one_thread():
    """BLAS and OpenMP on one thread while training or aligning: the aligner's matrices are small
    (a take's frames × its states' Gaussians), and threads competing with other processes made a
    400 × 102 × 480 product 46 ms instead of 1.2 ms on a loaded 2-core machine, and scikit-learn's
    mixture fits 2.55 s instead of 0.07 s each (measured). The limit reaches the libraries loaded
    when it is set: import scikit-learn first."""
    from threadpoolctl import threadpool_limits

    return threadpool_limits(1)
