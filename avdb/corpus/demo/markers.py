"""Markers of the demo talker: a neutral face (MPEG-4 axes, mm) displaced by FAP × FAPU, rigid
head motion, noise and occlusion gaps, then mapped into the capture's axes."""

from __future__ import annotations

import numpy as np

from avdb.mpeg4 import fapu_of, fdp_displacements

# FDP id → (marker label, neutral position in MPEG-4 axes, mm). Origin under the nose (9.15).
FACE: dict[str, tuple[str, tuple[float, float, float]]] = {
    "9.15": ("NOSE_BASE", (0.0, 0.0, 0.0)),
    "2.1": ("CHIN", (0.0, -62.0, -6.0)),
    "2.2": ("LIP_IN_TOP", (0.0, -30.0, -1.0)),
    "2.3": ("LIP_IN_BOT", (0.0, -30.5, -1.0)),
    "8.1": ("LIP_TOP", (0.0, -25.0, 2.0)),
    "8.2": ("LIP_BOT", (0.0, -36.0, 1.0)),
    "8.3": ("CORNER_L", (25.0, -31.0, -9.0)),
    "8.4": ("CORNER_R", (-25.0, -31.0, -9.0)),
    "8.5": ("LIP_TOP_L", (12.0, -26.5, 0.5)),
    "8.6": ("LIP_TOP_R", (-12.0, -26.5, 0.5)),
    "8.7": ("LIP_BOT_L", (12.0, -35.0, -0.5)),
    "8.8": ("LIP_BOT_R", (-12.0, -35.0, -0.5)),
    "3.5": ("EYE_L", (32.0, 35.0, -22.0)),
    "3.6": ("EYE_R", (-32.0, 35.0, -22.0)),
}
HEAD: dict[str, tuple[float, float, float]] = {
    "HEAD_FRONT": (0.0, 75.0, -12.0), "HEAD_L": (68.0, 45.0, -70.0), "HEAD_R": (-68.0, 45.0, -70.0),
    "NOSE_BRIDGE": (0.0, 30.0, 6.0), "HEAD_TOP": (0.0, 115.0, -70.0),
}
# Demo capture axes: x forward, y toward the face's right, z up (MPEG-4 x = −y, y = z, z = x).
AXES = ("-y", "z", "x")
NECK = np.array([0.0, -80.0, -90.0])


def fapu_mm() -> dict[str, float]:
    """The demo face's FAPU (mm per unit), measured on its neutral FDPs."""
    return fapu_of({k: v for k, (_, v) in FACE.items()})


def labels() -> list[str]:
    return [lab for lab, _ in FACE.values()] + list(HEAD)


def face_markers(faps: np.ndarray) -> np.ndarray:
    """[shape=(n, n_markers, 3)] markers (MPEG-4 axes, mm, no head motion) for FAPs (n, 15)."""
    disp = fdp_displacements(faps, fapu_mm())
    n = faps.shape[0]
    cols = []
    for fdp, (_, pos) in FACE.items():
        cols.append(np.asarray(pos)[None, :] + disp.get(fdp, np.zeros((n, 3))))
    for pos in HEAD.values():
        cols.append(np.repeat(np.asarray(pos)[None, :], n, axis=0))
    return np.stack(cols, axis=1)


def rotation(yaw: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """[shape=(n, 3, 3)] rotations from angles (radians) about y, x and z."""
    cy, sy, cp, sp, cr, sr = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    one, zero = np.ones_like(yaw), np.zeros_like(yaw)
    Ry = np.stack([np.stack([cy, zero, sy], -1), np.stack([zero, one, zero], -1), np.stack([-sy, zero, cy], -1)], -2)
    Rx = np.stack([np.stack([one, zero, zero], -1), np.stack([zero, cp, -sp], -1), np.stack([zero, sp, cp], -1)], -2)
    Rz = np.stack([np.stack([cr, -sr, zero], -1), np.stack([sr, cr, zero], -1), np.stack([zero, zero, one], -1)], -2)
    return Rz @ Rx @ Ry


def head_motion(xyz: np.ndarray, rate: float, rng: np.random.Generator, *, degrees: float = 3.0,
                mm: float = 4.0) -> np.ndarray:
    """Apply a slow rigid head motion that starts at the identity pose (t = 0)."""
    n = xyz.shape[0]
    t = np.arange(n) / rate
    ang = []
    for _ in range(3):
        f = rng.uniform(0.15, 0.5)
        ang.append(np.radians(degrees) * np.sin(2 * np.pi * f * t) * rng.uniform(0.3, 1.0))
    R = rotation(*ang)
    shift = np.stack([mm * rng.uniform(0.3, 1) * np.sin(2 * np.pi * rng.uniform(0.1, 0.4) * t) for _ in range(3)], -1)
    return np.einsum("nij,nkj->nki", R, xyz - NECK) + NECK + shift[:, None, :]


def to_capture_axes(xyz: np.ndarray) -> np.ndarray:
    """MPEG-4 axes → the demo capture axes (inverse of ``AXES``)."""
    out = np.empty_like(xyz)
    for i, a in enumerate(AXES):
        sign = -1.0 if a[0] == "-" else 1.0
        out[..., "xyz".index(a[-1])] = sign * xyz[..., i]
    return out


def occlude(xyz: np.ndarray, rng: np.random.Generator, *, n_gaps: int = 3, max_len: int = 6) -> np.ndarray:
    """Blank a few short runs (≤ ``max_len`` frames) of distinct face markers (NaN = not seen)."""
    out = xyz.copy()
    n = xyz.shape[0]
    for m in rng.choice(len(FACE), size=min(n_gaps, len(FACE)), replace=False):
        length = int(rng.integers(2, max_len + 1))
        start = int(rng.integers(1, max(2, n - length - 1)))
        out[start:start + length, int(m), :] = np.nan
    return out
