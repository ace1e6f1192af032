"""Loading the compiled selection kernels in the background while a batch reads its inputs.

A process's first call of numba-compiled code costs ≈ 0.6 s of CPU (importing numba, and with it
scipy.linalg; loading each cached kernel), before any selection can run. A batch command starts
that in a thread (:func:`start`) and meanwhile reads its recordings and labels and computes their
MFCCs, much of which runs outside the GIL (file reads, FFTs); selection then finds the kernels
loaded. The calls are tiny and give the kernels their real argument types, so the same compiled
versions are loaded; the numbers never depend on it.
"""

from __future__ import annotations

import threading

import numpy as np


def warm_kernels() -> None:
    """Call every compiled selection kernel once on a tiny input of its real argument types."""
    from avdb.select import kernels
    from avdb.select.banded import smooth_lanes
    from avdb.select.costs import neighbour_table

    units = np.zeros((3, 48), np.float32)
    nb = neighbour_table(np.array([-1, 0, 1]), np.array([1, 2, -1]))
    q = np.arange(3, dtype=np.int64)
    kernels.target_costs(units, np.ones(3, bool), q, q, units, nb, weights=(1.0, 0.5, 0.25), edge_penalty=1.0,
                         groups=np.zeros(3, np.int64))
    vis = np.zeros((1, 45), np.float32)
    idx = np.zeros(kernels.SMALL, np.int64)
    kernels.row_distances(vis, idx, vis, idx)
    rows = np.zeros((1, 2, 1), np.int64)
    faps = np.zeros((3, 15))
    kernels.viterbi(rows, np.zeros((1, 2, 1)), faps, faps, np.full(3, -1, np.int64), 1.0, np.array([2]))
    smooth_lanes(np.zeros((5, 1)), np.ones((5, 1)), np.ones(1), compiled=True)


def start() -> threading.Thread:
    """:func:`warm_kernels` in a daemon thread (join it, or not: selection waits on the import lock)."""
    t = threading.Thread(target=_quietly, name="avdb-warm-kernels", daemon=True)
    t.start()
    return t


def _quietly() -> None:
    try:
        warm_kernels()
    except Exception:  # noqa: BLE001 — a failed warm-up only means selection loads the kernels itself
        pass
