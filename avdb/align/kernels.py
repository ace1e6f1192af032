"""Compiled kernels for the aligner's hot loops (numba, which librosa already brings).

Private fast paths of :func:`avdb.align.flatstart.forward_backward` and
:func:`avdb.align.decode.viterbi_graph`; their numpy oracles (``forward_backward_numpy``,
``viterbi_graph_numpy``) stay beside them and the tests check that both agree. The kernels do the
recursions over frames only, with the same operations in the same order as the oracles (``logaddexp``
as numpy writes it, ties broken the same way), so their numbers are the oracles' numbers. The numba
code is in :mod:`avdb.align.jit` (loaded on first use, cached on disk).
"""

from __future__ import annotations

import numpy as np

from avdb.align.logspace import NEG_INF  # noqa: F401  (log 0 of every HMM score; imported from here by decode.py)

_KERNELS = None


def _kernels():
    global _KERNELS
    if _KERNELS is None:
        from avdb.align import jit

        _KERNELS = (jit.chain_forward_backward, jit.graph_viterbi, jit.mixture_logsumexp, jit.chain_posteriors)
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
