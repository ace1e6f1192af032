"""Target cost (paper Eq. 3); Eq. 4's join cost is computed inside the search
(:func:`avdb.select.viterbi.viterbi`) and Eq. 2's weighting is applied by the selector.

All functions take arrays and return arrays; no I/O. Acoustic distances are Euclidean on
std-normalised MFCC thirds (48 values). The numpy oracles the tests check these against are in
``tests/select/oracles.py``.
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
    return kernels.target_costs(target_acoustic, target_vowel, cand_target, cand_row,
                                np.ascontiguousarray(unit_acoustic, dtype=np.float32), unit_neighbours,
                                weights=weights, edge_penalty=edge_penalty, groups=groups)
