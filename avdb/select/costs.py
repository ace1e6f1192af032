"""Target cost (paper Eq. 3) and join cost (Eq. 4); Eq. 2's weighting is applied by the selector.

All functions take arrays and return arrays; no I/O. Acoustic distances are Euclidean on
std-normalised MFCC thirds (48 values). :func:`join_costs` is Eq. 4's one definition: the numpy
search (:func:`avdb.select.viterbi.viterbi` on small lattices) and the selector's cost breakdown
call it, and the compiled search (``avdb.select.kernels``), which computes it in place, is tested
against it. The numpy oracles of the other functions are in ``tests/select/oracles.py``.
"""

from __future__ import annotations

import numpy as np

from avdb.select import kernels


def neighbour_rows(prev_row: np.ndarray, next_row: np.ndarray, m: int) -> np.ndarray:
    """Row of the unit ``m`` places away in its own take (−1 where none). [N] → [N]."""
    step = prev_row if m < 0 else next_row
    rows = np.arange(len(prev_row))
    for _ in range(abs(m)):
        rows = np.where(rows >= 0, step[np.maximum(rows, 0)], -1)
    return rows


def neighbour_table(prev_row: np.ndarray, next_row: np.ndarray) -> np.ndarray:
    """[5, N] rows of the units m = −2…2 places away in their own take (−1: none)."""
    return np.ascontiguousarray(np.stack([neighbour_rows(prev_row, next_row, m) for m in (-2, -1, 0, 1, 2)]),
                                dtype=np.int64)


def join_costs(last: np.ndarray, first: np.ndarray, natural: np.ndarray, *, weight: float = 1.0) -> np.ndarray:
    """C^v (Eq. 4) of unit pairs, times ``weight``: ``weight · ‖last − first‖``, and 0 where the
    second unit directly follows the first in its take (a natural join).

    last : [..., D] last-frame FAPs of the earlier unit of each pair; first : [..., D] first-frame
    FAPs of the later one (broadcast against ``last``: ``last[:, None]`` and ``first[None]`` give
    every pair of two steps). Uncaptured (NaN) FAPs must be given as 0, so they add nothing.
    natural : [...] bool, broadcast with the pairs. Returns [...] costs (float64).
    """
    d = np.asarray(last, np.float64) - np.asarray(first, np.float64)
    return np.where(natural, 0.0, weight * np.sqrt((d * d).sum(-1)))


def target_costs(target_acoustic: np.ndarray, target_vowel: np.ndarray, cand_target: np.ndarray,
                 cand_row: np.ndarray, unit_acoustic: np.ndarray, unit_neighbours: np.ndarray,
                 *, weights: tuple[float, float, float] = (1.0, 0.5, 0.25),
                 edge_penalty: float = 1.0, groups: np.ndarray | None = None) -> np.ndarray:
    """C^a (Eq. 3) of each (target, candidate) pair: Σ_m w_|m| ‖a(t_{j+m}) − a(u_{+m})‖.

    target_acoustic : [n_targets, 48] normalised acoustic vectors of the input's phones.
    target_vowel : [n_targets] bool; vowels use context m ∈ −2…2, consonants −1…1.
    cand_target, cand_row : [C] the target index and unit row of each pair.
    unit_acoustic : [N, 48] normalised; unit_neighbours : [5, N] from :func:`neighbour_table`.
    edge_penalty : cost of a missing neighbour (either side at an utterance edge).
    groups : [n_targets] utterance of each target when several utterances are stacked
    (neighbours never cross utterances); default: one utterance.
    Returns [C] costs.
    """
    if groups is None:
        groups = np.zeros(len(target_acoustic), np.int64)
    if len(cand_row) < kernels.SMALL:
        return _target_costs_small(target_acoustic, target_vowel, cand_target, cand_row, unit_acoustic,
                                   unit_neighbours, weights=weights, edge_penalty=edge_penalty, groups=groups)
    return kernels.target_costs(target_acoustic, target_vowel, cand_target, cand_row,
                                np.ascontiguousarray(unit_acoustic, dtype=np.float32), unit_neighbours,
                                weights=weights, edge_penalty=edge_penalty, groups=groups)


def _target_costs_small(target_acoustic, target_vowel, cand_target, cand_row, unit_acoustic, unit_neighbours, *,
                        weights, edge_penalty, groups) -> np.ndarray:
    """:func:`target_costs` in numpy, for few pairs: numba's first call in a process costs 0.3–0.4 s
    (loading its cached kernels), more than a whole utterance's costs — a cold one-file
    ``avdb synth`` never loads numba. The size alone picks the path, so equal batches give equal
    numbers in one process, local workers or Dask."""
    n_t = len(target_acoustic)
    cost = np.zeros(len(cand_row))
    vowel = np.asarray(target_vowel)[cand_target]
    ta = np.asarray(target_acoustic, np.float32)
    ua = np.asarray(unit_acoustic, np.float32)
    for m in (-2, -1, 0, 1, 2):
        w = weights[abs(m)]
        if w == 0:
            continue
        idx = np.flatnonzero(vowel) if abs(m) == 2 else np.arange(len(cand_row))   # ±2 only for vowels
        ct, cr = cand_target[idx], cand_row[idx]
        tj = ct + m
        urow = unit_neighbours[m + 2][cr]
        ok = (tj >= 0) & (tj < n_t) & (urow >= 0)
        if m:
            ok &= groups[np.clip(tj, 0, n_t - 1)] == groups[ct]
        d = np.full(len(cr), float(edge_penalty))
        diff = (ta[tj[ok]] - ua[urow[ok]]).astype(np.float64)
        d[ok] = np.sqrt(np.einsum("ij,ij->i", diff, diff))
        cost[idx] += w * d
    return cost
