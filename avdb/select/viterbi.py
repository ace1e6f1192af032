"""The Viterbi search of unit selection (paper Eq. 2), over many utterances in lock-step.

The one entry point is :func:`viterbi`. Its fast path is a compiled kernel
(``avdb.select.kernels``) that computes the join cost of Eq. 4 in place, so even brute-force
lattices of thousands of candidates per step need O(K) memory. The readable numpy search it is
tested against lives in ``tests/select/oracles.py``.
"""

from __future__ import annotations

import numpy as np

from avdb.select import kernels


def viterbi(rows: np.ndarray, target: np.ndarray, last: np.ndarray, first: np.ndarray,
            next_row: np.ndarray, *, w_join: float, lengths: np.ndarray) -> np.ndarray:
    """Cheapest unit sequence of each utterance.

    rows : [U, N, K] candidate unit rows per utterance, step and slot (−1 = padding).
    target : [U, N, K] weighted target costs α·C^a/s_a (+inf for padding).
    last, first : [n_units, 15] last- and first-frame FAPs of every unit (NaN FAPs as 0).
    next_row : [n_units] the row of each unit's natural successor in its take (−1: none);
    the join into a natural successor costs 0, any other join w_join·‖last − first‖ (Eq. 4).
    lengths : [U] steps of each utterance (≥ 1).
    Returns [U, N] the chosen slot per step (−1 past an utterance's end).
    """
    rows = np.asarray(rows)
    if rows.ndim != 3 or np.shape(target) != rows.shape:
        raise ValueError(f"rows {rows.shape} and target {np.shape(target)} must be the same [U, N, K]")
    lengths = np.asarray(lengths)
    if len(lengths) != rows.shape[0] or (lengths < 1).any() or (lengths > rows.shape[1]).any():
        raise ValueError(f"lengths must be U={rows.shape[0]} values in 1…{rows.shape[1]}")
    return kernels.viterbi(rows, target, last, first, next_row, w_join, lengths)
