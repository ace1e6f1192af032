"""MPEG-4 axes, upright normalisation, neutral pose, FAPU and the 15 lip/jaw FAPs (DESIGN.md §4).

MPEG-4 axes: +x toward the face's left, +y up, +z forward out of the face. A FAP is the
displacement Δ of its FDP from the neutral pose along one axis, with a sign, divided by a FAPU
(a neutral-face distance / 1024).
"""

from __future__ import annotations

import numpy as np

# The MPEG-4 definitions live in avdb.mpeg4 (the names stay importable from here).
from avdb.mpeg4 import (  # noqa: F401
    FAP_IDS,
    FAP_NAMES,
    FAP_TABLE,
    FAPU_DEFINITIONS,
    FAPU_DIVISOR,
    FAPU_NAMES,
    fdp_displacements,
)


def apply_axes(xyz: np.ndarray, axes: tuple[str, str, str]) -> np.ndarray:
    """Capture axes → MPEG-4 axes. ``axes[i]`` is the signed capture axis MPEG-4 axis i is.

    ``axes = ("-y", "z", "x")`` gives mpeg.x = −capture.y, mpeg.y = capture.z, mpeg.z = capture.x.
    """
    out = np.empty_like(xyz, dtype=float)
    for i, a in enumerate(axes):
        sign = -1.0 if a.startswith("-") else 1.0
        out[..., i] = sign * xyz[..., "xyz".index(a[-1])]
    return out


def upright_rotation(eye_left: np.ndarray, eye_right: np.ndarray) -> np.ndarray:
    """Smallest rotation making the eye line (3.6 → 3.5, right eye → left eye) parallel to +x.

    Rodrigues' formula on the unit eye vector e: R e = x̂. [shape=(3,)] → [shape=(3, 3)].
    """
    e = np.asarray(eye_left, float) - np.asarray(eye_right, float)
    e /= np.linalg.norm(e)
    x = np.array([1.0, 0.0, 0.0])
    v = np.cross(e, x)
    s, c = np.linalg.norm(v), float(e @ x)
    if s < 1e-12:
        return np.eye(3) if c > 0 else np.diag([-1.0, 1.0, -1.0])
    K = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]]) / s
    return np.eye(3) + s * K + (1 - c) * (K @ K)


def fapu(neutral: dict[str, np.ndarray], overrides: dict[str, float] | None = None,
         defaults: dict[str, float] | None = None) -> tuple[dict[str, float], str]:
    """FAPU (mm per unit) from neutral FDP positions (MPEG-4 axes, mm), each distance / 1024.

    MNS = 9.15.y − 2.2.y, MW = 8.3.x − 8.4.x, ENS = 3.5.y − 9.15.y, ES = 3.5.x − 3.6.x.
    ``overrides`` (MNS0 … in mm, from ``[fapu]``) win; ``defaults`` fill what cannot be measured.
    Returns the values and a description of their source.
    """
    out: dict[str, float] = {}
    sources = []
    for name, (a, b, axis) in FAPU_DEFINITIONS.items():
        key = f"{name}0"
        if overrides and key in overrides:
            out[name] = overrides[key] / FAPU_DIVISOR
            sources.append(f"{name}=[fapu]")
        elif a in neutral and b in neutral and neutral[a][axis] - neutral[b][axis] > 0:
            out[name] = float(neutral[a][axis] - neutral[b][axis]) / FAPU_DIVISOR
            sources.append(f"{name}=neutral")
        elif defaults and key in defaults:
            out[name] = defaults[key] / FAPU_DIVISOR
            sources.append(f"{name}=default")
    return out, ", ".join(sources)


def faps(positions: dict[str, np.ndarray], neutral: dict[str, np.ndarray],
         units: dict[str, float], *, captured_axes: str = "xyz") -> np.ndarray:
    """The 15 FAPs of the paper's Table 1 per frame.

    Parameters
    ----------
    positions : FDP id → [shape=(n_frames, 3)] head-corrected, upright positions (MPEG-4 axes, mm).
    neutral : FDP id → [shape=(3,)] neutral position (same frame).
    units : FAPU name → mm per FAPU.
    captured_axes : the MPEG-4 axes the capture measures; FAPs along the others stay NaN.

    Returns
    -------
    [shape=(n_frames, 15)] float32 in FAPU, columns in ``FAP_IDS`` order, NaN where the FDP or
    its FAPU is absent.
    """
    n = len(next(iter(positions.values()))) if positions else 0
    out = np.full((n, len(FAP_IDS)), np.nan, dtype=np.float32)
    for j, fap_id in enumerate(FAP_IDS):
        fdp, unit, axis, sign = FAP_TABLE[fap_id]
        if fdp in positions and fdp in neutral and unit in units and "xyz"[axis] in captured_axes:
            out[:, j] = sign * (positions[fdp][:, axis] - neutral[fdp][axis]) / units[unit]
    return out

