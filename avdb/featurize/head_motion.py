"""Rigid head-motion removal (paper Eq. 1) by least-squares fitting of two 3-D point sets.

Arun, Huang & Blostein (1987): for reference points p_i and observed q_i, the R, t minimising
Σ‖q_i − (R p_i + t)‖² come from the SVD of the cross-covariance, with the reflection fix
(det R = −1 → flip the last singular vector). Vectorised over frames.
"""

from __future__ import annotations

import numpy as np


def rigid_fit(reference: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame rotation and translation with ``observed ≈ R @ reference + t``.

    Parameters
    ----------
    reference : [shape=(k, 3)] reference points (k ≥ 3), mm.
    observed : [shape=(n_frames, k, 3)] the same points in each frame, mm.

    Returns
    -------
    R : [shape=(n_frames, 3, 3)] proper rotations (det = +1).
    t : [shape=(n_frames, 3)] translations, mm.
    """
    p = np.asarray(reference, dtype=float)
    q = np.asarray(observed, dtype=float)
    if q.ndim == 2:
        q = q[None]
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 3 or q.shape[1:] != p.shape:
        raise ValueError(f"reference.shape={p.shape}, observed.shape={q.shape}: need (k,3), (n,k,3), k>=3")
    pc = p.mean(axis=0)
    qc = q.mean(axis=1)
    H = np.matmul((p - pc).T[None], q - qc[:, None, :])       # Σ p' q'ᵀ
    U, _, Vt = np.linalg.svd(H)
    V, Ut = np.swapaxes(Vt, 1, 2), np.swapaxes(U, 1, 2)
    d = np.sign(np.linalg.det(np.matmul(V, Ut)))              # det(V Uᵀ)
    d[d == 0] = 1.0
    D = np.zeros((len(d), 3, 3))
    D[:, 0, 0] = 1.0
    D[:, 1, 1] = 1.0
    D[:, 2, 2] = d
    R = np.matmul(np.matmul(V, D), Ut)                        # V D Uᵀ
    t = qc - np.matmul(R, pc)
    return R, t


def remove_head_motion(xyz: np.ndarray, head: list[int] | np.ndarray,
                       reference: np.ndarray) -> np.ndarray:
    """Map every marker back into the reference head pose: ``p = Rᵀ (q − t)``.

    Parameters
    ----------
    xyz : [shape=(n_frames, n_markers, 3)] markers, mm.
    head : indices of the rigid head markers in ``xyz``.
    reference : [shape=(len(head), 3)] head markers in the reference (neutral) pose, mm.
    """
    R, t = rigid_fit(reference, xyz[:, head, :])
    return np.matmul(xyz - t[:, None, :], R)     # row vectors: (q − t)ᵀ R = (Rᵀ (q − t))ᵀ
