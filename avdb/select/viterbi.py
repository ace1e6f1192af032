"""A generic Viterbi search over a unit lattice (knows nothing about phones or FAPs).

Costs are handed in: ``target[j]`` is the (K_j,) cost of each candidate of step j, ``join[j]``
the (K_{j−1}, K_j) cost of going from each candidate of step j−1 to each of step j (join[0] is
unused). Lower is better. O(N·K²) in numpy, no Python loop over K².
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Path:
    choice: np.ndarray        # [N] chosen candidate index per step
    target: np.ndarray        # [N] local target cost of the chosen candidates
    join: np.ndarray          # [N] local join cost into each chosen candidate (0 at step 0)
    total: float


def viterbi(target: list[np.ndarray], join: list[np.ndarray | None]) -> Path:
    """Cheapest path through the lattice; validates shapes, then runs :func:`_viterbi`."""
    if not target:
        raise ValueError("target is empty: need at least one step")
    if len(join) != len(target):
        raise ValueError(f"len(join)={len(join)} must equal len(target)={len(target)}")
    for j in range(1, len(target)):
        want = (len(target[j - 1]), len(target[j]))
        if join[j] is None or join[j].shape != want:
            got = None if join[j] is None else join[j].shape
            raise ValueError(f"join[{j}].shape={got} must be {want}")
    if any(len(t) == 0 for t in target):
        raise ValueError("every step needs at least one candidate")
    return _viterbi([np.asarray(t, float) for t in target], [None] + [np.asarray(m, float) for m in join[1:]])


def _viterbi(target: list[np.ndarray], join: list[np.ndarray | None]) -> Path:
    n = len(target)
    best = target[0].copy()
    back: list[np.ndarray] = [np.zeros(len(target[0]), dtype=np.int64)]
    for j in range(1, n):
        total = best[:, None] + join[j]                  # (K_{j-1}, K_j)
        arg = np.argmin(total, axis=0)
        best = total[arg, np.arange(total.shape[1])] + target[j]
        back.append(arg)
    choice = np.empty(n, dtype=np.int64)
    choice[-1] = int(np.argmin(best))
    for j in range(n - 1, 0, -1):
        choice[j - 1] = back[j][choice[j]]
    t = np.array([target[j][choice[j]] for j in range(n)])
    jn = np.array([0.0] + [join[j][choice[j - 1], choice[j]] for j in range(1, n)])
    return Path(choice, t, jn, float(t.sum() + jn.sum()))
