"""Numpy oracles for the compiled search and costs of ``avdb.select`` (tests only).

Plain, readable implementations of Eq. 3 and the Viterbi search: the library's compiled
``avdb.select.viterbi.viterbi`` and ``avdb.select.costs.target_costs`` must agree with them. Eq. 4
has one definition, the library's numpy :func:`avdb.select.costs.join_costs`; the oracle below
arranges it for every pair of two steps.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def target_costs_reference(target_acoustic: np.ndarray, target_vowel: np.ndarray, cand_target: np.ndarray,
                 cand_row: np.ndarray, unit_acoustic: np.ndarray, unit_neighbours: dict[int, np.ndarray],
                 *, weights: tuple[float, float, float] = (1.0, 0.5, 0.25),
                 edge_penalty: float = 1.0, groups: np.ndarray | None = None) -> np.ndarray:
    """C^a (Eq. 3) of each (target, candidate) pair.

    target_acoustic : [n_targets, 48] normalised acoustic vectors of the input's phones.
    target_vowel : [n_targets] bool; vowels use context m ∈ −2…2, consonants −1…1.
    cand_target, cand_row : [C] the target index and unit row of each pair.
    unit_acoustic : [N, 48] normalised; unit_neighbours : m → [N] rows m places away (−1: none).
    edge_penalty : cost of a missing neighbour (either side at an utterance edge).
    groups : [n_targets] utterance of each target when several utterances are stacked
    (neighbours never cross utterances).
    Returns [C] costs.
    """
    n_t = len(target_acoustic)
    cost = np.zeros(len(cand_row))
    vowel = target_vowel[cand_target]
    for m in (-2, -1, 0, 1, 2):
        w = weights[abs(m)]
        if w == 0:
            continue
        idx = np.flatnonzero(vowel) if abs(m) == 2 else None      # ±2 context only for vowels
        ct = cand_target if idx is None else cand_target[idx]
        cr = cand_row if idx is None else cand_row[idx]
        tj = ct + m
        urow = unit_neighbours[m][cr] if m else cr
        ok = (tj >= 0) & (tj < n_t) & (urow >= 0)
        if groups is not None and m:
            ok &= groups[np.clip(tj, 0, n_t - 1)] == groups[ct]
        d = np.full(len(cr), float(edge_penalty))
        if ok.all():
            diff = target_acoustic[tj] - unit_acoustic[urow]
            d = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        elif ok.any():
            diff = target_acoustic[tj[ok]] - unit_acoustic[urow[ok]]
            d[ok] = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        if idx is None:
            cost += w * d
        else:
            cost[idx] += w * d
    return cost


def join_costs(last: np.ndarray, first: np.ndarray, natural: np.ndarray) -> np.ndarray:
    """C^v (Eq. 4) between every unit of step j−1 and every unit of step j, through the library's
    one definition (:func:`avdb.select.costs.join_costs`, which the compiled search is tested against).

    last : [K1, 15] last-frame FAPs of the previous candidates; first : [K2, 15] first-frame FAPs.
    natural : [K1, K2] bool, True where the second unit directly follows the first in its take
    (cost 0). NaN FAPs contribute nothing. Returns [K1, K2].
    """
    from avdb.select.costs import join_costs as eq4

    a = np.nan_to_num(last.astype(np.float64))
    b = np.nan_to_num(first.astype(np.float64))
    return eq4(a[:, None, :], b[None, :, :], natural)


@dataclass(frozen=True)
class Path:  # noqa: D101
    choice: np.ndarray        # [N] chosen candidate index per step
    target: np.ndarray        # [N] local target cost of the chosen candidates
    join: np.ndarray          # [N] local join cost into each chosen candidate (0 at step 0)
    total: float


def viterbi_reference(target: list[np.ndarray], join: list[np.ndarray | None]) -> Path:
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
    # plain dynamic programming, one step at a time: best[c] = cheapest path ending in candidate c
    best, back = np.asarray(target[0], float), []
    for j in range(1, len(target)):
        total = best[:, None] + np.asarray(join[j], float)        # [K_{j-1}, K_j]
        back.append(np.argmin(total, axis=0))
        best = total[back[-1], np.arange(total.shape[1])] + target[j]
    choice = [int(np.argmin(best))]
    for arg in reversed(back):
        choice.append(int(arg[choice[-1]]))
    choice = np.array(choice[::-1])
    t = np.array([target[j][c] for j, c in enumerate(choice)])
    jn = np.array([0.0] + [join[j][choice[j - 1], c] for j, c in enumerate(choice) if j])
    return Path(choice, t, jn, float(t.sum() + jn.sum()))
