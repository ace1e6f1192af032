"""Target cost (paper Eq. 3) and join cost (Eq. 4); Eq. 2's weighting is applied by the selector.

All functions take arrays and return arrays; no I/O. Acoustic distances are Euclidean on
std-normalised MFCC thirds (48 values); join distances Euclidean on FAPs (FAPU), NaN FAPs skipped.
"""

from __future__ import annotations

import numpy as np


def neighbour_rows(prev_row: np.ndarray, next_row: np.ndarray, m: int) -> np.ndarray:
    """Row of the unit ``m`` places away in its own take (−1 where none). [N] → [N]."""
    step = prev_row if m < 0 else next_row
    rows = np.arange(len(prev_row))
    for _ in range(abs(m)):
        rows = np.where(rows >= 0, step[np.maximum(rows, 0)], -1)
    return rows


def target_costs(target_acoustic: np.ndarray, target_vowel: np.ndarray, cand_target: np.ndarray,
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
    """C^v (Eq. 4) between every unit of step j−1 and every unit of step j.

    last : [K1, 15] last-frame FAPs of the previous candidates; first : [K2, 15] first-frame FAPs.
    natural : [K1, K2] bool, True where the second unit directly follows the first in its take
    (cost 0). NaN FAPs contribute nothing. Returns [K1, K2].
    """
    a = np.nan_to_num(last.astype(np.float64))
    b = np.nan_to_num(first.astype(np.float64))
    d2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
    d = np.sqrt(np.maximum(d2, 0.0))
    d[natural] = 0.0
    return d
