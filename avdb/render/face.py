"""The one face geometry of avdb's exports: the video, the ``.glb`` mesh and the report's player.

A *template face* (MPEG-4 axes, mm, origin at the nose base FDP 9.15; the demo talker's
proportions: MNS0 = 30 mm, MW0 = 50 mm) is moved by a FAP stream in three linear steps:

1. FAPs → FDP displacements (mm): ``Δ(fdp)[axis] += sign · FAP · FAPU`` (DESIGN §4 table).
2. FDP displacements → *control* displacements: ``D = A · Δ``. A control is a lip or jaw point;
   it may follow several FDPs (the upper lip midpoint follows 8.1 in y and 2.2 in z, so FAP 17
   protrudes it).
3. Controls → drawn or meshed vertices: ``v = v₀ + W · D`` (each vertex a weighted sum of controls).

Everything is linear in the FAPs, so a ``.glb`` morph target (the vertex displacement of 1 FAPU
of one FAP) is exact, and the player (``player.js``) evaluates the very same matrices, which it
receives as JSON from :func:`player_geometry`.

A session's speaker is drawn on the template scaled to its FAPU: x by MW/MW0, y and z by
MNS/MNS0 (x by MNS/MNS0 too when the mouth width is not captured). Uncaptured FAPs move nothing,
so a midsagittal capture (MOCHA, XRMB, HPRC without corners) is drawn in profile only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.mpeg4 import FAP_FDPS, FAP_IDS, FAP_TABLE, FAPU_DIVISOR

MNS0_MM = 30.0
MW0_MM = 50.0
TEMPLATE_FAPU = {"MNS": MNS0_MM / FAPU_DIVISOR, "MW": MW0_MM / FAPU_DIVISOR}

FDPS: tuple[str, ...] = FAP_FDPS          # the FDPs the 15 FAPs move (columns of the control matrix)
# control → (neutral position mm, {FDP: weight}); lip points carry the protrusion FDP 2.2/2.3.
CONTROLS: dict[str, tuple[tuple[float, float, float], dict[str, float]]] = {
    "jaw": ((0.0, -62.0, -6.0), {"2.1": 1.0}),
    "top": ((0.0, -25.0, 2.0), {"8.1": 1.0, "2.2": 1.0}),
    "bottom": ((0.0, -36.0, 1.0), {"8.2": 1.0, "2.3": 1.0}),
    "corner_l": ((25.0, -31.0, -9.0), {"8.3": 1.0}),
    "corner_r": ((-25.0, -31.0, -9.0), {"8.4": 1.0}),
    "top_l": ((12.0, -26.5, 0.5), {"8.5": 1.0, "2.2": 0.7}),
    "top_r": ((-12.0, -26.5, 0.5), {"8.6": 1.0, "2.2": 0.7}),
    "bottom_l": ((12.0, -35.0, -0.5), {"8.7": 1.0, "2.3": 0.7}),
    "bottom_r": ((-12.0, -35.0, -0.5), {"8.8": 1.0, "2.3": 0.7}),
}
CONTROL_NAMES: tuple[str, ...] = tuple(CONTROLS)
LATERAL_FAPS = frozenset({15, 53, 54, 55, 56, 57, 58, 59, 60})

# Key points of the drawn outlines: (x, y, z) mm, {control: weight}. Loops are closed.
_OUTER = [((-25.0, -31.0, -9.0), {"corner_r": 1}), ((-12.0, -26.5, 0.5), {"top_r": 1}),
          ((0.0, -25.0, 2.0), {"top": 1}), ((12.0, -26.5, 0.5), {"top_l": 1}),
          ((25.0, -31.0, -9.0), {"corner_l": 1}), ((12.0, -35.0, -0.5), {"bottom_l": 1}),
          ((0.0, -36.0, 1.0), {"bottom": 1}), ((-12.0, -35.0, -0.5), {"bottom_r": 1})]
_INNER = [((-21.0, -30.8, -6.0), {"corner_r": 1}), ((-10.0, -29.6, -1.0), {"top_r": 1}),
          ((0.0, -29.4, 0.0), {"top": 1}), ((10.0, -29.6, -1.0), {"top_l": 1}),
          ((21.0, -30.8, -6.0), {"corner_l": 1}), ((10.0, -31.4, -1.5), {"bottom_l": 1}),
          ((0.0, -31.4, -0.5), {"bottom": 1}), ((-10.0, -31.4, -1.5), {"bottom_r": 1})]
_JAW = [((-60.0, -8.0, -72.0), {}), ((-56.0, -36.0, -52.0), {"jaw": 0.35}),
        ((-40.0, -56.0, -28.0), {"jaw": 0.8}), ((-16.0, -64.0, -10.0), {"jaw": 1.0}),
        ((0.0, -65.0, -6.0), {"jaw": 1.0}), ((16.0, -64.0, -10.0), {"jaw": 1.0}),
        ((40.0, -56.0, -28.0), {"jaw": 0.8}), ((56.0, -36.0, -52.0), {"jaw": 0.35}),
        ((60.0, -8.0, -72.0), {})]
_NOSE: list[tuple[tuple[float, float, float], dict[str, float]]] = [((-13.0, 3.0, -4.0), {}), ((-6.0, -1.0, 2.0), {}), ((0.0, 0.0, 4.0), {}),
         ((6.0, -1.0, 2.0), {}), ((13.0, 3.0, -4.0), {})]
# Profile (x = 0), from the nose bridge down over the upper lip, then lower lip, chin and jaw.
_PROFILE_UPPER = [((0.0, 32.0, 6.0), {}), ((0.0, 10.0, 19.0), {}), ((0.0, 4.0, 16.0), {}),
                  ((0.0, 0.0, 4.0), {}), ((0.0, -14.0, 4.5), {"top": 0.4}),
                  ((0.0, -23.0, 7.0), {"top": 1}), ((0.0, -27.5, 6.0), {"top": 1}),
                  ((0.0, -29.4, 2.5), {"top": 1}), ((0.0, -29.6, -4.0), {"top": 1})]
_PROFILE_LOWER = [((0.0, -31.4, -4.0), {"bottom": 1}), ((0.0, -31.6, 2.5), {"bottom": 1}),
                  ((0.0, -34.0, 6.0), {"bottom": 1}), ((0.0, -38.5, 4.5), {"bottom": 1}),
                  ((0.0, -44.0, 1.5), {"bottom": 0.5, "jaw": 0.5}), ((0.0, -53.0, 6.5), {"jaw": 1}),
                  ((0.0, -60.0, 3.0), {"jaw": 1}), ((0.0, -64.0, -6.0), {"jaw": 1}),
                  ((0.0, -61.0, -35.0), {"jaw": 0.6}), ((0.0, -42.0, -70.0), {"jaw": 0.15}),
                  ((0.0, -12.0, -76.0), {})]


@dataclass(frozen=True)
class Outline:
    """A drawn curve: neutral points ``v0`` [n, 3] mm and control weights ``W`` [n, n_controls]."""

    name: str
    v0: np.ndarray
    W: np.ndarray
    closed: bool


def _catmull_rom(keys: list, *, closed: bool, per_segment: int) -> tuple[np.ndarray, np.ndarray]:
    """Dense points of a uniform Catmull-Rom spline through key points, and their control weights
    (the spline is linear in its keys, so weights blend the same way)."""
    P = np.array([k[0] for k in keys], float)
    K = np.array([[k[1].get(c, 0.0) for c in CONTROL_NAMES] for k in keys], float)
    n = len(P)
    segs = n if closed else n - 1
    rows_p, rows_k = [], []
    for i in range(segs):
        idx = [(i - 1) % n, i, (i + 1) % n, (i + 2) % n] if closed else \
              [max(i - 1, 0), i, min(i + 1, n - 1), min(i + 2, n - 1)]
        for s in np.arange(per_segment) / per_segment:
            b = 0.5 * np.array([-s ** 3 + 2 * s ** 2 - s, 3 * s ** 3 - 5 * s ** 2 + 2,
                                -3 * s ** 3 + 4 * s ** 2 + s, s ** 3 - s ** 2])
            rows_p.append(b @ P[idx])
            rows_k.append(b @ K[idx])
    if not closed:
        rows_p.append(P[-1])
        rows_k.append(K[-1])
    return np.array(rows_p), np.array(rows_k)


def _outline(name: str, keys: list, *, closed: bool, per_segment: int = 6) -> Outline:
    v0, W = _catmull_rom(keys, closed=closed, per_segment=per_segment)
    return Outline(name, v0, W, closed)


FRONT: tuple[Outline, ...] = (_outline("outer_lips", _OUTER, closed=True), _outline("inner_lips", _INNER, closed=True),
                              _outline("jaw", _JAW, closed=False), _outline("nose", _NOSE, closed=False, per_segment=3))
PROFILE: tuple[Outline, ...] = (_outline("upper", _PROFILE_UPPER, closed=False, per_segment=4),
                                _outline("lower", _PROFILE_LOWER, closed=False, per_segment=4))


def control_matrix() -> np.ndarray:
    """``A`` [n_controls, n_fdps]: how each control follows the FDPs."""
    return np.array([[CONTROLS[c][1].get(f, 0.0) for f in FDPS] for c in CONTROL_NAMES])


def fdp_jacobian(fapu: dict[str, float]) -> np.ndarray:
    """[n_faps, n_fdps, 3] mm of FDP displacement for 1 FAPU of each FAP (``FAP_IDS`` order)."""
    J = np.zeros((len(FAP_IDS), len(FDPS), 3))
    for j, fap in enumerate(FAP_IDS):
        fdp, unit, axis, sign = FAP_TABLE[fap]
        if fdp in FDPS:
            J[j, FDPS.index(fdp), axis] = sign * fapu.get(unit, TEMPLATE_FAPU[unit])
    return J


def control_displacements(faps: np.ndarray, fapu: dict[str, float] = TEMPLATE_FAPU) -> np.ndarray:
    """[n, n_controls, 3] mm control displacements of a FAP stream [n, 15] (NaN → 0, no motion)."""
    F = np.nan_to_num(np.asarray(faps, float).reshape(-1, len(FAP_IDS)))
    fdp = np.einsum("nj,jfa->nfa", F, fdp_jacobian(fapu))
    return np.einsum("cf,nfa->nca", control_matrix(), fdp)


def speaker_scale(fapu: dict[str, float | None] | None) -> np.ndarray:
    """(sx, sy, sz) that scales the template to a speaker's FAPU (1 for the template itself)."""
    fapu = fapu or {}
    mns, mw = fapu.get("MNS"), fapu.get("MW")
    sy = (mns * FAPU_DIVISOR / MNS0_MM) if mns else 1.0
    sx = (mw * FAPU_DIVISOR / MW0_MM) if mw else sy
    return np.array([sx, sy, sy])


def pose(outline: Outline, D: np.ndarray, scale: np.ndarray = np.ones(3)) -> np.ndarray:
    """[n_frames, n_points, 3] mm: the outline's points for control displacements ``D``."""
    return outline.v0[None] * scale + np.einsum("pc,nca->npa", outline.W, D)


def is_midsagittal(faps: np.ndarray) -> bool:
    """True when no lateral FAP (15, 53…60) was captured: the stream describes the midline only."""
    F = np.asarray(faps, float).reshape(-1, len(FAP_IDS))
    cols = [j for j, f in enumerate(FAP_IDS) if f in LATERAL_FAPS]
    return not np.isfinite(F[:, cols]).any()


def player_geometry() -> dict:
    """The geometry as JSON for ``player.js`` (it applies the same three linear steps)."""
    def pack(o: Outline) -> dict:
        return {"name": o.name, "closed": o.closed, "v0": np.round(o.v0, 3).tolist(),
                "W": np.round(o.W, 4).tolist()}
    return {"fdps": list(FDPS), "controls": list(CONTROL_NAMES), "A": control_matrix().tolist(),
            "front": [pack(o) for o in FRONT], "profile": [pack(o) for o in PROFILE],
            "template_fapu": dict(TEMPLATE_FAPU), "MNS0": MNS0_MM, "MW0": MW0_MM,
            "lateral_faps": sorted(LATERAL_FAPS)}


# --- the .glb mesh: two grid patches (above and below the mouth line) ------------------------

def _mouth_line(x: np.ndarray) -> np.ndarray:
    """y (mm) of the lips' meeting line; flat beyond the corners."""
    return -30.0 - 0.8 * np.clip(np.abs(x) / 25.0, 0, 1) ** 2


def _depth(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """z (mm) of the template's skin: a rounded mask with the lips bulging forward."""
    lips = 4.0 * np.exp(-((y + 30.5) / 6.0) ** 2) * np.exp(-(x / 20.0) ** 2)
    chin = 3.0 * np.exp(-((y + 54.0) / 7.0) ** 2) * np.exp(-(x / 14.0) ** 2)
    return 1.0 - 0.017 * x ** 2 - 0.002 * (y + 25.0) ** 2 + lips + chin


def _skin_weights(v: np.ndarray, names: tuple[str, ...], sigma: dict[str, float]) -> np.ndarray:
    """[n, n_controls]: Gaussian influence of each named control, normalised where they overlap."""
    W = np.zeros((len(v), len(CONTROL_NAMES)))
    for c in names:
        p = np.array(CONTROLS[c][0])
        d2 = ((v[:, :2] - p[:2]) ** 2).sum(1)
        W[:, CONTROL_NAMES.index(c)] = np.exp(-d2 / (2 * sigma.get(c, 7.0) ** 2))
    total = W.sum(1, keepdims=True)
    return W / np.maximum(total, 1.0)


@dataclass(frozen=True)
class Mesh:
    v0: np.ndarray          # [n, 3] float32 mm, the neutral face
    faces: np.ndarray       # [m, 3] uint16 vertex indices, counter-clockwise seen from the front
    W: np.ndarray           # [n, n_controls] control weights

    def morph_targets(self, fapu: dict[str, float] = TEMPLATE_FAPU) -> np.ndarray:
        """[15, n, 3] vertex displacement (mm) for 1 FAPU of each FAP: ``W · A · ∂Δ/∂FAP``."""
        ctrl = np.einsum("cf,jfa->jca", control_matrix(), fdp_jacobian(fapu))
        return np.einsum("vc,jca->jva", self.W, ctrl)


def face_mesh(*, cols: int = 23, rows_upper: int = 8, rows_lower: int = 12) -> Mesh:
    """The built-in face: lips, chin and cheeks around the FDPs, cut along the mouth line so that
    the lips can part (the two patches share positions, not vertices, along the cut)."""
    x = np.linspace(-55.0, 55.0, cols)
    verts: list[np.ndarray] = []
    weights: list[np.ndarray] = []
    faces: list[tuple[int, int, int]] = []
    upper = ("top", "top_l", "top_r", "corner_l", "corner_r")
    lower = ("bottom", "bottom_l", "bottom_r", "corner_l", "corner_r", "jaw")
    sigma = {"jaw": 16.0, "corner_l": 8.0, "corner_r": 8.0}
    for rows, y_far, names, flip in ((rows_upper, -3.0, upper, False), (rows_lower, -68.0, lower, True)):
        base = sum(len(v) for v in verts)
        y0 = _mouth_line(x)
        t = np.linspace(0.0, 1.0, rows + 1)
        Y = y0[None, :] + (y_far - y0[None, :]) * t[:, None] ** 1.3
        X = np.broadcast_to(x, Y.shape)
        V = np.stack([X, Y, _depth(X, Y)], -1).reshape(-1, 3)
        W = _skin_weights(V, names, sigma)
        # beyond the corners the cut must stay closed: there only the corners move the seam, and the
        # lips' and jaw's pull grows with the distance from it (over 10 mm)
        outside = np.clip((np.abs(V[:, 0]) - 22.0) / 6.0, 0.0, 1.0)
        away = np.clip(np.abs(V[:, 1] - _mouth_line(V[:, 0])) / 10.0, 0.0, 1.0)
        fade = 1.0 - outside * (1.0 - away)
        for c in names:
            if not c.startswith("corner"):
                W[:, CONTROL_NAMES.index(c)] *= fade
        verts.append(V)
        weights.append(W)
        for r in range(rows):
            for col in range(cols - 1):
                a, b = base + r * cols + col, base + r * cols + col + 1
                d, e = a + cols, b + cols
                # upper patch rows run upward, lower patch rows downward: keep both facing +z
                faces += [(a, b, e), (a, e, d)] if not flip else [(a, e, b), (a, d, e)]
    return Mesh(np.vstack(verts).astype(np.float32), np.array(faces, np.uint16), np.vstack(weights))


# --- lips that never cross in the drawing ----------------------------------------------------

# The FAPs that bring the lips together vertically (a positive value closes): 51/55/56 lower the upper
# lip, 52/57/58 raise the lower lip. The drawing opens the lips along these, never along the others.
CLOSING_FAPS: tuple[int, ...] = (51, 52, 55, 56, 57, 58)


def _lip_pairs() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rows of the drawn outlines that face each other across the mouth: (neutral y of the upper point
    − neutral y of the lower point [P] mm, its control weights W_up − W_low [P, n_controls], and
    whether the pair's neutral gap is 0 (the corners, where both halves share a point) [P]).

    The outer and inner lip loops run corner_r → top → corner_l → bottom → corner_r: point i of the
    upper half faces point n − i of the lower half (the template is symmetric, so they share x at rest,
    and the corners move both alike). The profile's last upper-lip points face its first lower-lip points."""
    dy: list[np.ndarray] = []
    dw: list[np.ndarray] = []
    for o in FRONT[:2]:
        n = len(o.v0)
        half = n // 2
        up = np.arange(1, half)
        low = n - up
        dy.append(o.v0[up, 1] - o.v0[low, 1])
        dw.append(o.W[up] - o.W[low])
    u, lo = PROFILE
    for a, b in ((-1, 0), (-5, 4)):      # the lip ends (z −4) and the red of the lips (z 2.5) facing each other
        dy.append(np.array([u.v0[a, 1] - lo.v0[b, 1]]))
        dw.append((u.W[a] - lo.W[b])[None])
    gap, weight = np.concatenate(dy), np.vstack(dw)
    return gap, weight, np.abs(gap) < 1e-9


def lip_gaps(faps: np.ndarray, fapu: dict[str, float | None] | None = None) -> np.ndarray:
    """[n, P] mm: upper minus lower lip height of every facing pair of drawn points (:func:`_lip_pairs`)
    on each frame, for a speaker's FAPU (the player's and the video's scaling). < 0: the drawn lips cross."""
    units = {k: v for k, v in (fapu or {}).items() if v}
    dy, dw, _ = _lip_pairs()
    D = control_displacements(faps, {**TEMPLATE_FAPU, **units})
    return dy[None] * speaker_scale(fapu)[1] + np.einsum("pc,nc->np", dw, D[:, :, 1])


def uncrossed(faps: np.ndarray, fapu: dict[str, float | None] | None = None) -> np.ndarray:
    """The FAP stream as drawn: on a frame whose drawn lips would cross (:func:`lip_gaps` < 0), the
    closing part of the closing FAPs (:data:`CLOSING_FAPS`, their positive values) is scaled down by
    the one factor that brings the deepest crossing to contact (gap 0): the lips are drawn pressed
    together in the frame's own shape, never through each other. Every other frame and FAP is
    unchanged (with no closing FAP positive the drawn lips are apart: the template's neutral gaps are
    positive and no other FAP moves the facing points apart differently). [n, 15] → [n, 15], NaN stays."""
    F = np.array(faps, dtype=float, copy=True).reshape(-1, len(FAP_IDS))
    gaps = lip_gaps(F, fapu)
    _, _, corner = _lip_pairs()
    cols = [FAP_IDS.index(f) for f in CLOSING_FAPS]
    pos = np.zeros_like(F)
    pos[:, cols] = np.clip(np.nan_to_num(F[:, cols]), 0.0, None)
    opening = lip_gaps(np.nan_to_num(F) - pos, fapu) - gaps          # what removing all closing opens: ≥ 0
    cross = (gaps < 0) & ~corner[None] & (opening > 1e-12)
    lam = np.where(cross, -gaps / np.maximum(opening, 1e-12), 0.0).max(axis=1, initial=0.0)
    F[:, cols] -= np.clip(lam, 0.0, 1.0)[:, None] * pos[:, cols]
    return F
