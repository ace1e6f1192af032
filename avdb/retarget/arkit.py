"""FAPs → Apple ARKit's 52 blendshape weights (0…1), calibrated per store.

Calibration: for each FAP k, p1_k and p99_k are the 1st and 99th percentiles of its values over
the store's training frames (:mod:`avdb.retarget.calibration`). Three normalisations use them:

- ``n_k = clip((f_k − p1_k) / (p99_k − p1_k), 0, 1)``   (the whole range; JawOpen),
- ``pos_k = clip(f_k / p99_k, 0, 1)``                    (neutral 0 → 0, p99 → 1),
- ``neg_k = clip(f_k / p1_k, 0, 1)``                     (neutral 0 → 0, p1 → 1),

with p99_k floored at +5 % and p1_k capped at −5 % of the range so that a direction the
training data never reached stays nearly 0 instead of dividing by zero. ``r_k = p99_k − p1_k``.

The mapping table (ARKit name ← FAPs; "l" and "r" are the face's own left and right, as in
ARKit's names). Every channel is monotone in each of its inputs:

| ARKit | FAPs | weight |
|---|---|---|
| JawOpen | 3 | n_3 |
| JawForward | 14 | pos_14 |
| JawRight / JawLeft | 15 | pos_15 / neg_15 (FAP 15 > 0 moves the jaw to the face's right) |
| MouthClose | 3; 51 + 52 | JawOpen − LipsApart, clipped to 0…JawOpen; LipsApart = clip(−(f_51 + f_52) / r_3, 0, 1): lips together against an open jaw give MouthClose ≈ JawOpen |
| MouthFunnel | 16 + 17; 53 + 54 | P · (1 − C); P = ½(pos_16 + pos_17) protrusion, C = ½(neg_53 + neg_54) corners drawn in |
| MouthPucker | 16 + 17; 53 + 54 | P · C (P alone when the corners are not captured: C = ½) |
| MouthLeft / MouthRight | 53; 54 | √(pos_53 · neg_54) / √(neg_53 · pos_54) (both corners shift to one side) |
| MouthSmileLeft / Right | 59 / 60 | pos_59 / pos_60 |
| MouthFrownLeft / Right | 59 / 60 | neg_59 / neg_60 |
| MouthStretchLeft / Right | 53 / 54 | pos_53 / pos_54 |
| MouthPressLeft / Right | 51 + 52 | clip((f_51 + f_52) / p99_52, 0, 1) (lips pressed beyond neutral) |
| MouthUpperUpLeft / Right | 55 / 56 | neg_55 / neg_56 |
| MouthLowerDownLeft / Right | 57 + 3 / 58 + 3 | clip(−(f_57 + f_3) / r_57, 0, 1): the lower lip lowered beyond what the jaw does |

Every other channel (eyes, brows, cheeks, nose, tongue, MouthRoll*, MouthShrug*, MouthDimple*)
is 0: the 15 lip and jaw FAPs do not drive it. An uncaptured FAP counts as neutral (0).
"""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS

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


def percentile_arrays(calibration: dict[str, list[float | None]]) -> tuple[np.ndarray, np.ndarray]:
    """(p1, p99) [15] FAPU in ``FAP_IDS`` order from ``{"fap3": [p1, p99], …}``; a FAP without
    training values gets (−1, 1), and since it is also NaN in the stream its channels stay 0."""
    p1, p99 = np.full(len(FAP_IDS), -1.0), np.full(len(FAP_IDS), 1.0)
    for j, f in enumerate(FAP_IDS):
        v = calibration.get(f"fap{f}")
        if v and v[0] is not None and v[1] is not None and v[1] > v[0]:
            p1[j], p99[j] = float(v[0]), float(v[1])
    return p1, p99


def arkit_weights(faps: np.ndarray, calibration: dict[str, list[float | None]]) -> np.ndarray:
    """[n, 52] ARKit weights in 0…1 (``ARKIT_NAMES`` order) for a FAP stream [n, 15] (FAPU)."""
    F = np.asarray(faps, float).reshape(-1, len(FAP_IDS))
    captured = np.isfinite(F).any(axis=0)
    F = np.nan_to_num(F)
    p1, p99 = percentile_arrays(calibration)
    r = p99 - p1
    hi = np.maximum(p99, 0.05 * r)
    lo = np.minimum(p1, -0.05 * r)
    col = {f: j for j, f in enumerate(FAP_IDS)}

    def f(k):
        return F[:, col[k]]

    def n(k):
        return np.clip((f(k) - p1[col[k]]) / r[col[k]], 0, 1)

    def pos(k):
        return np.clip(f(k) / hi[col[k]], 0, 1)

    def neg(k):
        return np.clip(f(k) / lo[col[k]], 0, 1)

    out = {}
    out["JawOpen"] = n(3)
    out["JawForward"] = pos(14)
    out["JawRight"], out["JawLeft"] = pos(15), neg(15)
    apart = np.clip(-(f(51) + f(52)) / r[col[3]], 0, 1)
    out["MouthClose"] = np.clip(out["JawOpen"] - apart, 0, out["JawOpen"])
    P = 0.5 * (pos(16) + pos(17))
    C = 0.5 * (neg(53) + neg(54)) if captured[col[53]] or captured[col[54]] else np.full(len(F), 0.5)
    out["MouthFunnel"], out["MouthPucker"] = P * (1 - C), P * C
    out["MouthLeft"], out["MouthRight"] = np.sqrt(pos(53) * neg(54)), np.sqrt(neg(53) * pos(54))
    out["MouthSmileLeft"], out["MouthSmileRight"] = pos(59), pos(60)
    out["MouthFrownLeft"], out["MouthFrownRight"] = neg(59), neg(60)
    out["MouthStretchLeft"], out["MouthStretchRight"] = pos(53), pos(54)
    press = np.clip((f(51) + f(52)) / hi[col[52]], 0, 1)
    out["MouthPressLeft"] = out["MouthPressRight"] = press
    out["MouthUpperUpLeft"], out["MouthUpperUpRight"] = neg(55), neg(56)
    out["MouthLowerDownLeft"] = np.clip(-(f(57) + f(3)) / r[col[57]], 0, 1)
    out["MouthLowerDownRight"] = np.clip(-(f(58) + f(3)) / r[col[58]], 0, 1)
    W = np.zeros((len(F), len(ARKIT_NAMES)))
    for name, v in out.items():
        W[:, ARKIT_NAMES.index(name)] = v
    return W


def mapping_table() -> str:
    """The documented mapping table (this module's docstring, the table part)."""
    lines = __doc__.splitlines()
    return "\n".join(ln for ln in lines if ln.startswith("|"))
