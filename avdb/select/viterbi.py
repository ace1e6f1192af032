"""A generic Viterbi search over unit lattices (knows nothing about phones or FAPs).

Costs are handed in, kept apart from the search (as in Festival's clunits): a target cost per
candidate of every step, and a function giving the join costs from every candidate of step j−1 to
every candidate of step j. Lower is better. Several utterances are searched in lock-step: arrays
are padded to the longest utterance and the largest candidate list (padding costs +inf).
O(N·K²) numpy work per step, no Python loop over candidates.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


@dataclass(frozen=True)
class Path:
    choice: np.ndarray        # [N] chosen candidate index per step
    target: np.ndarray        # [N] local target cost of the chosen candidates
    join: np.ndarray          # [N] local join cost into each chosen candidate (0 at step 0)
    total: float


def viterbi(target: list[np.ndarray], join: list[np.ndarray | None]) -> Path:
    """Cheapest path through one lattice.

    target[j] : [K_j] costs of step j's candidates; join[j] : [K_{j−1}, K_j] (join[0] unused).
    """
    if not target:
        raise ValueError("target is empty: need at least one step")
    if len(join) != len(target):
        raise ValueError(f"len(join)={len(join)} must equal len(target)={len(target)}")
    for j in range(1, len(target)):
        want = (len(target[j - 1]), len(target[j]))
        if join[j] is None or np.shape(join[j]) != want:
            raise ValueError(f"join[{j}].shape={None if join[j] is None else np.shape(join[j])} must be {want}")
    if any(len(t) == 0 for t in target):
        raise ValueError("every step needs at least one candidate")
    n, k = len(target), max(len(t) for t in target)
    tc = np.full((1, n, k), np.inf)
    for j, t in enumerate(target):
        tc[0, j, : len(t)] = t

    def join_at(j: int) -> np.ndarray:
        m = np.zeros((1, k, k))
        a, b = np.shape(join[j])
        m[0, :a, :b] = join[j]
        return m

    choice = viterbi_batch(tc, join_at, np.array([n]))[0]
    t = np.array([target[j][c] for j, c in enumerate(choice)])
    jn = np.array([0.0] + [join[j][choice[j - 1], c] for j, c in enumerate(choice) if j])
    return Path(choice, t, jn, float(t.sum() + jn.sum()))


def viterbi_batch(target: np.ndarray, join_at: Callable[[int], np.ndarray], lengths: np.ndarray):
    """Lock-step Viterbi over U utterances.

    target : [U, N, K] target costs, +inf for padding. join_at(j) : [U, K, K] join costs into step j
    (j ≥ 1). lengths : [U] steps of each utterance (≥ 1).
    Returns choice [U, N]: the chosen candidate per step (−1 past an utterance's end).
    """
    U, N, K = target.shape
    lengths = np.asarray(lengths, dtype=np.int64)
    best = target[:, 0].copy()
    back = np.zeros((U, N, K), dtype=np.int64)
    last = lengths - 1
    final = np.zeros(U, dtype=np.int64)
    done = last == 0
    final[done] = np.argmin(best[done], axis=1)
    for j in range(1, N):
        total = best[:, :, None] + join_at(j)                    # [U, K_prev, K]
        arg = np.argmin(total, axis=1)                           # [U, K]
        back[:, j] = arg
        best = np.take_along_axis(total, arg[:, None, :], axis=1)[:, 0, :] + target[:, j]
        done = last == j
        final[done] = np.argmin(best[done], axis=1)
    choice = np.full((U, N), -1, dtype=np.int64)
    choice[np.arange(U), last] = final
    for j in range(N - 1, 0, -1):
        live = last >= j
        choice[live, j - 1] = back[live, j, choice[live, j]]
    return choice
