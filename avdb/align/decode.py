"""Viterbi over a composed phone graph (log domain; compiled, with a numpy oracle vectorised over states).

The graph has N nodes (one phone each, 3 emitting states left to right). ``arcs[n, m]`` is the log
weight of leaving node n's last state into node m's first state (−inf: no arc); ``start[m]`` and
``final[n]`` are log weights of starting in / ending at a node. Emission scores come in as
``emit[t, n, k]``. Returns the best node sequence with its frame spans.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.align.kernels import NEG_INF  # log(0) of every HMM score (defined in the leaf, kernels.py)


@dataclass(frozen=True)
class Graph:
    arcs: np.ndarray     # [N, N] log weights node exit → node entry
    start: np.ndarray    # [N]
    final: np.ndarray    # [N]
    loop: np.ndarray     # [N, 3] log self-loop probability per state
    step: np.ndarray     # [N, 3] log probability of leaving each state forward


@dataclass(frozen=True)
class Alignment:
    nodes: np.ndarray    # [n_segments] node index of each visited node, in order
    start: np.ndarray    # [n_segments] first frame
    end: np.ndarray      # [n_segments] last frame + 1
    states: np.ndarray   # [T] state index (0..2) of every frame
    score: float


def viterbi_graph(emit: np.ndarray, g: Graph) -> Alignment:
    """Best path through ``g`` for emissions ``emit`` [T, N, 3] (log domain), compiled
    (:mod:`avdb.align.kernels`); :func:`viterbi_graph_numpy` is the same in numpy (the oracle)."""
    from avdb.align.kernels import graph_viterbi

    T, N, _ = emit.shape
    if T == 0:
        raise ValueError("emit has no frames")
    preds, pred_w = _sparse_arcs(g.arcs)
    if preds is None:                                 # dense: every node is a predecessor, in order
        preds, pred_w = np.tile(np.arange(N), (N, 1)), np.ascontiguousarray(g.arcs.T)
    node_of, state_of, score = graph_viterbi(emit, g.start, g.final, g.loop, g.step, preds, pred_w)
    if score <= NEG_INF / 2:
        raise ValueError("no path through the graph (too few frames for its phones?)")
    return _segments(node_of, state_of, score)


def _segments(node_of: np.ndarray, state_of: np.ndarray, score: float) -> Alignment:
    T = len(node_of)
    change = np.r_[True, (np.diff(node_of) != 0) | (np.diff(state_of) < 0)]
    starts = np.flatnonzero(change)
    ends = np.r_[starts[1:], T]
    return Alignment(node_of[starts], starts, ends, state_of, score)


def viterbi_graph_numpy(emit: np.ndarray, g: Graph) -> Alignment:
    """:func:`viterbi_graph` in numpy, vectorised over states (the kernel's test oracle)."""
    T, N, _ = emit.shape
    if T == 0:
        raise ValueError("emit has no frames")
    preds, pred_w = _sparse_arcs(g.arcs)              # most graphs are sparse: O(N) entries per frame
    delta = np.full((N, 3), NEG_INF)
    delta[:, 0] = g.start + emit[0, :, 0]
    # back[t, n, k]: −1 stay, −2 from state k−1 of the same node, m ≥ 0 from node m's last state
    back = np.full((T, N, 3), -1, dtype=np.int64)
    for t in range(1, T):
        exit_ = delta[:, 2] + g.step[:, 2]
        if preds is None:
            into = exit_[:, None] + g.arcs                  # [N_from, N_to]
            src = np.argmax(into, axis=0)
            entry = into[src, np.arange(N)]
        else:
            into = exit_[preds] + pred_w                    # [N_to, max_preds]
            j = np.argmax(into, axis=1)
            src = preds[np.arange(N), j]
            entry = into[np.arange(N), j]
        new = np.empty_like(delta)
        stay0 = delta[:, 0] + g.loop[:, 0]
        new[:, 0] = np.maximum(stay0, entry)
        back[t, :, 0] = np.where(entry > stay0, src, -1)
        for k in (1, 2):
            stay = delta[:, k] + g.loop[:, k]
            move = delta[:, k - 1] + g.step[:, k - 1]
            new[:, k] = np.maximum(stay, move)
            back[t, :, k] = np.where(move > stay, -2, -1)
        delta = new + emit[t]
    end_scores = delta[:, 2] + g.final
    n = int(np.argmax(end_scores))
    score = float(end_scores[n])
    if score <= NEG_INF / 2:
        raise ValueError("no path through the graph (too few frames for its phones?)")
    k = 2
    node_of = np.empty(T, dtype=np.int64)
    state_of = np.empty(T, dtype=np.int64)
    for t in range(T - 1, -1, -1):
        node_of[t], state_of[t] = n, k
        b = back[t, n, k]
        if t == 0:
            break
        if b == -2:
            k -= 1
        elif b >= 0:
            n, k = int(b), 2
    return _segments(node_of, state_of, score)


def _sparse_arcs(arcs: np.ndarray, max_preds: int = 8):
    """Predecessor lists (−inf padded) when every node has at most ``max_preds`` incoming arcs."""
    live = arcs > NEG_INF / 2
    counts = live.sum(axis=0)
    if counts.max(initial=0) > max_preds:
        return None, None
    N = arcs.shape[0]
    k = max(1, int(counts.max(initial=0)))
    preds = np.zeros((N, k), dtype=np.int64)
    w = np.full((N, k), NEG_INF)
    for m in range(N):
        src = np.flatnonzero(live[:, m])
        preds[m, : len(src)] = src
        w[m, : len(src)] = arcs[src, m]
    return preds, w


def path_score(emit: np.ndarray, g: Graph, nodes: list[int], states: list[int]) -> float:
    """The log score of one explicit (node, state) path — for checking the decoder by brute force."""
    s = g.start[nodes[0]] + emit[0, nodes[0], states[0]] if states[0] == 0 else NEG_INF
    for t in range(1, len(nodes)):
        n0, k0, n1, k1 = nodes[t - 1], states[t - 1], nodes[t], states[t]
        if n1 == n0 and k1 == k0:
            w = g.loop[n0, k0]
        elif n1 == n0 and k1 == k0 + 1:
            w = g.step[n0, k0]
        elif k0 == 2 and k1 == 0:
            w = g.step[n0, 2] + g.arcs[n0, n1]
        else:
            return NEG_INF
        s += w + emit[t, n1, k1]
    return s + g.final[nodes[-1]] if states[-1] == 2 else NEG_INF
