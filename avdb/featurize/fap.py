"""MPEG-4 axes, upright normalisation, neutral pose, FAPU and the 15 lip/jaw FAPs (DESIGN.md §4).

MPEG-4 axes: +x toward the face's left, +y up, +z forward out of the face. A FAP is the
displacement Δ of its FDP from the neutral pose along one axis, with a sign, divided by a FAPU
(a neutral-face distance / 1024).
"""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS

# FAP id → (FDP, FAPU name, axis index, sign); value = sign · Δ[axis] / FAPU.
FAP_TABLE: dict[int, tuple[str, str, int, float]] = {
    3: ("2.1", "MNS", 1, -1.0), 14: ("2.1", "MNS", 2, +1.0), 15: ("2.1", "MW", 0, -1.0),
    16: ("2.3", "MNS", 2, +1.0), 17: ("2.2", "MNS", 2, +1.0),
    51: ("8.1", "MNS", 1, -1.0), 52: ("8.2", "MNS", 1, +1.0),
    53: ("8.3", "MW", 0, +1.0), 54: ("8.4", "MW", 0, -1.0),
    55: ("8.5", "MNS", 1, -1.0), 56: ("8.6", "MNS", 1, -1.0),
    57: ("8.7", "MNS", 1, +1.0), 58: ("8.8", "MNS", 1, +1.0),
    59: ("8.3", "MNS", 1, +1.0), 60: ("8.4", "MNS", 1, +1.0),
}
FAP_NAMES: dict[int, str] = {
    3: "open_jaw", 14: "thrust_jaw", 15: "shift_jaw", 16: "push_b_lip", 17: "push_t_lip",
    51: "lower_t_midlip_o", 52: "raise_b_midlip_o", 53: "stretch_l_cornerlip_o",
    54: "stretch_r_cornerlip_o", 55: "lower_t_lip_lm_o", 56: "lower_t_lip_rm_o",
    57: "raise_b_lip_lm_o", 58: "raise_b_lip_rm_o", 59: "raise_l_cornerlip_o",
    60: "raise_r_cornerlip_o",
}
FAPU_NAMES = ("MNS", "MW", "ENS", "ES")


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
    defs = {"MNS": ("9.15", "2.2", 1), "MW": ("8.3", "8.4", 0),
            "ENS": ("3.5", "9.15", 1), "ES": ("3.5", "3.6", 0)}
    out: dict[str, float] = {}
    sources = []
    for name, (a, b, axis) in defs.items():
        key = f"{name}0"
        if overrides and key in overrides:
            out[name] = overrides[key] / 1024.0
            sources.append(f"{name}=[fapu]")
        elif a in neutral and b in neutral and neutral[a][axis] - neutral[b][axis] > 0:
            out[name] = float(neutral[a][axis] - neutral[b][axis]) / 1024.0
            sources.append(f"{name}=neutral")
        elif defaults and key in defaults:
            out[name] = defaults[key] / 1024.0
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


def fdp_displacements(fap_values: np.ndarray, units: dict[str, float]) -> dict[str, np.ndarray]:
    """Inverse of :func:`faps`: FDP id → [shape=(n, 3)] displacement (mm) implied by the FAPs.

    Used by the demo talker (to place markers) and the report's player.
    """
    disp: dict[str, np.ndarray] = {}
    for j, fap_id in enumerate(FAP_IDS):
        fdp, unit, axis, sign = FAP_TABLE[fap_id]
        d = disp.setdefault(fdp, np.zeros((fap_values.shape[0], 3)))
        d[:, axis] += sign * np.nan_to_num(fap_values[:, j]) * units[unit]
    return disp
