"""FAPs → Apple ARKit's 52 blendshape weights (0…1), calibrated per store.

Every weight is built from the calibrated inputs of :mod:`avdb.retarget.calibration`:
``u(name) = clip(input / scale, 0, 1)``, where an input is a FAP direction or a sum of FAPs and
its scale is the larger of the corpus's 99th percentile and a physical floor (so JawRight reaches
1.0 only at about 10 mm of jaw shift, not at the corpus's 1 mm of drift).

The mapping table (ARKit name ← inputs; "l" and "r" are the face's own left and right, as in
ARKit's names). Every channel is monotone in each of its inputs:

| ARKit | FAPs | weight |
|---|---|---|
| JawOpen | 3 | u(jaw_open) |
| JawForward | 14 | u(jaw_forward) |
| JawRight / JawLeft | 15 | u(jaw_right) / u(jaw_left) (FAP 15 > 0 moves the jaw to the face's right) |
| MouthClose | 3; 51 + 52; phones | JawOpen − LipsApart, clipped to 0…JawOpen; LipsApart = clip((contact − (f_51 + f_52)) / scale(jaw_open), 0, 1), and 0 while the phones hold a bilabial closure (``closed``): lips together against an open jaw give MouthClose ≈ JawOpen |
| MouthFunnel | 16 + 17; 53 + 54 | P · (1 − C); P = ½(u(push_b) + u(push_t)) protrusion, C = ½(u(corner_l_in) + u(corner_r_in)) corners drawn in |
| MouthPucker | 16 + 17; 53 + 54 | P · C (P alone when the corners are not captured: C = ½) |
| MouthLeft / MouthRight | 53; 54 | √(u(corner_l_out) · u(corner_r_in)) / √(u(corner_l_in) · u(corner_r_out)) (both corners shift to one side) |
| MouthSmileLeft / Right | 59 / 60 | u(corner_l_up) / u(corner_r_up) |
| MouthFrownLeft / Right | 59 / 60 | u(corner_l_down) / u(corner_r_down) |
| MouthStretchLeft / Right | 53 / 54 | u(corner_l_out) / u(corner_r_out) |
| MouthPressLeft / Right | 51 + 52 | u(press): the outer midlips closer than at rest, 1.0 when pressed into a line |
| MouthUpperUpLeft / Right | 55 / 56 | u(upper_l_up) / u(upper_r_up) |
| MouthLowerDownLeft / Right | 57 + 3 / 58 + 3 | u(lower_l_down) / u(lower_r_down): the lower lip lowered beyond what the jaw does |

Every other channel (eyes, brows, cheeks, nose, tongue, MouthRoll*, MouthShrug*, MouthDimple*)
is 0: the 15 lip and jaw FAPs do not drive it. An uncaptured FAP counts as neutral (0).
"""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS
from avdb.retarget.calibration import INPUTS, check_calibration

# The 52 names in the order of the Live Link Face CSV header (the real capture's order).
ARKIT_NAMES: tuple[str, ...] = (
    "EyeBlinkLeft", "EyeLookDownLeft", "EyeLookInLeft", "EyeLookOutLeft", "EyeLookUpLeft",
    "EyeSquintLeft", "EyeWideLeft", "EyeBlinkRight", "EyeLookDownRight", "EyeLookInRight",
    "EyeLookOutRight", "EyeLookUpRight", "EyeSquintRight", "EyeWideRight", "JawForward", "JawRight",
    "JawLeft", "JawOpen", "MouthClose", "MouthFunnel", "MouthPucker", "MouthRight", "MouthLeft",
    "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight", "MouthDimpleLeft",
    "MouthDimpleRight", "MouthStretchLeft", "MouthStretchRight", "MouthRollLower", "MouthRollUpper",
    "MouthShrugLower", "MouthShrugUpper", "MouthPressLeft", "MouthPressRight", "MouthLowerDownLeft",
    "MouthLowerDownRight", "MouthUpperUpLeft", "MouthUpperUpRight", "BrowDownLeft", "BrowDownRight",
    "BrowInnerUp", "BrowOuterUpLeft", "BrowOuterUpRight", "CheekPuff", "CheekSquintLeft",
    "CheekSquintRight", "NoseSneerLeft", "NoseSneerRight", "TongueOut")
DRIVEN: tuple[str, ...] = (
    "JawOpen", "JawForward", "JawRight", "JawLeft", "MouthClose", "MouthFunnel", "MouthPucker",
    "MouthLeft", "MouthRight", "MouthSmileLeft", "MouthSmileRight", "MouthFrownLeft", "MouthFrownRight",
    "MouthStretchLeft", "MouthStretchRight", "MouthPressLeft", "MouthPressRight", "MouthUpperUpLeft",
    "MouthUpperUpRight", "MouthLowerDownLeft", "MouthLowerDownRight")
COL = {f: j for j, f in enumerate(FAP_IDS)}


def arkit_weights(faps: np.ndarray, calibration: dict, *, closed: np.ndarray | None = None) -> np.ndarray:
    """[n, 52] ARKit weights in 0…1 (``ARKIT_NAMES`` order) for a FAP stream [n, 15] (FAPU), with a
    calibration of :func:`avdb.retarget.calibration.calibration_from_frames`.

    closed : [n] bool, the frames where the phones hold the lips shut (a bilabial, from its shown
        start to its release: :func:`avdb.retarget.mouth.closure_mask`); None: the FAPs alone."""
    scale = check_calibration(calibration)["scale"]
    F = np.asarray(faps, float).reshape(-1, len(FAP_IDS))
    captured = np.isfinite(F).any(axis=0)
    F = np.nan_to_num(F)
    value = {i.name: i.value for i in INPUTS}

    def u(name):
        return np.clip(value[name](F) / scale[name], 0.0, 1.0)

    out = {}
    out["JawOpen"] = u("jaw_open")
    out["JawForward"] = u("jaw_forward")
    out["JawRight"], out["JawLeft"] = u("jaw_right"), u("jaw_left")
    apart = np.clip((calibration["contact"] - (F[:, COL[51]] + F[:, COL[52]])) / scale["jaw_open"], 0, 1)
    if closed is not None:
        apart = np.where(np.asarray(closed, bool).reshape(-1), 0.0, apart)
    out["MouthClose"] = np.clip(out["JawOpen"] - apart, 0, out["JawOpen"])
    P = 0.5 * (u("push_b") + u("push_t"))
    C = 0.5 * (u("corner_l_in") + u("corner_r_in")) if captured[COL[53]] or captured[COL[54]] \
        else np.full(len(F), 0.5)
    out["MouthFunnel"], out["MouthPucker"] = P * (1 - C), P * C
    out["MouthLeft"] = np.sqrt(u("corner_l_out") * u("corner_r_in"))
    out["MouthRight"] = np.sqrt(u("corner_l_in") * u("corner_r_out"))
    out["MouthSmileLeft"], out["MouthSmileRight"] = u("corner_l_up"), u("corner_r_up")
    out["MouthFrownLeft"], out["MouthFrownRight"] = u("corner_l_down"), u("corner_r_down")
    out["MouthStretchLeft"], out["MouthStretchRight"] = u("corner_l_out"), u("corner_r_out")
    out["MouthPressLeft"] = out["MouthPressRight"] = u("press")
    out["MouthUpperUpLeft"], out["MouthUpperUpRight"] = u("upper_l_up"), u("upper_r_up")
    out["MouthLowerDownLeft"], out["MouthLowerDownRight"] = u("lower_l_down"), u("lower_r_down")
    W = np.zeros((len(F), len(ARKIT_NAMES)))
    for name, v in out.items():
        W[:, ARKIT_NAMES.index(name)] = v
    return W


def mapping_table() -> str:
    """The documented mapping table (this module's docstring, the table part)."""
    lines = __doc__.splitlines()
    return "\n".join(ln for ln in lines if ln.startswith("|"))
