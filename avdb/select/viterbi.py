"""The Viterbi search of unit selection (paper Eq. 2), over many utterances in lock-step.

The one entry point is :func:`viterbi`. Its fast path is a compiled kernel
(``avdb.select.kernels``) that computes the join cost of Eq. 4 in place, so even brute-force
lattices of thousands of candidates per step need O(K) memory; small lattices take a numpy path
(so a cold one-file synth never loads numba) on :func:`avdb.select.costs.join_costs`. Both are tested against exhaustive search and each
other; a plain per-step dynamic programme is the oracle in ``tests/select/oracles.py``.
"""

from __future__ import annotations

import numpy as np

from avdb.select import kernels
from avdb.select.costs import join_costs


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
    if rows.size < kernels.SMALL:
        return _viterbi_small(rows, np.asarray(target, np.float64), last, first, next_row, w_join, lengths)
    return kernels.viterbi(rows, target, last, first, next_row, w_join, lengths)


def _viterbi_small(rows, target, last, first, next_row, w_join, lengths) -> np.ndarray:
    """The same search in numpy for small lattices (a cold one-file ``avdb synth`` never loads numba,
    whose first call costs 0.3–0.4 s); ties go to the lowest slot, as in the kernel."""
    U, N, K = rows.shape
    last, first = np.asarray(last, np.float64), np.asarray(first, np.float64)
    best = target[:, 0].copy()
    back = np.zeros((U, N, K), dtype=np.int64)
    end = np.asarray(lengths, np.int64) - 1
    final = np.zeros(U, dtype=np.int64)
    done = end == 0
    final[done] = np.argmin(best[done], axis=1)
    for j in range(1, N):
        rp, rc = rows[:, j - 1], rows[:, j]
        join = join_costs(last[rp][:, :, None, :], first[rc][:, None, :, :],
                          next_row[rp][:, :, None] == rc[:, None, :], weight=w_join)      # Eq. 4
        join[(rp < 0)[:, :, None] | (rc < 0)[:, None, :]] = np.inf
        total = best[:, :, None] + join                              # [U, K_prev, K]
        arg = np.argmin(total, axis=1)
        back[:, j] = arg
        best = np.take_along_axis(total, arg[:, None, :], axis=1)[:, 0, :] + target[:, j]
        best[rc < 0] = np.inf
        done = end == j
        final[done] = np.argmin(best[done], axis=1)
    choice = np.full((U, N), -1, dtype=np.int64)
    choice[np.arange(U), end] = final
    for j in range(N - 1, 0, -1):
        live = end >= j
        choice[live, j - 1] = back[live, j, choice[live, j]]
    return choice
