"""Visual speech of the demo talker: per-phone FAP targets blended with Cohen–Massaro dominance.

Dominance of segment s at time t: D_s(t) = α_s · exp(−θ_s |t − c_s|), with c_s the segment
centre; the FAP track is Σ_s D_s T_s / Σ_s D_s (Cohen & Massaro 1993). FAPs in FAPU, columns in
``FAP_IDS`` order.
"""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS
from avdb.corpus.demo.phoneset import PHONES, PhoneSpec

COL = {f: j for j, f in enumerate(FAP_IDS)}


def phone_target(p: PhoneSpec, strength: float = 1.0) -> np.ndarray:
    """[shape=(15,)] FAP target (FAPU) of one phone's articulation, scaled by ``strength``."""
    t = np.zeros(len(FAP_IDS))
    jaw = 320.0 * p.jaw * (1.0 - 0.7 * p.close)
    t[COL[3]] = jaw
    t[COL[15]] = 30.0 * p.jaw - 10.0 * p.round    # a slightly asymmetric opening
    t[COL[14]] = 70.0 * p.jaw - 30.0 * p.labiodental + 20.0 * p.round
    lower = -0.85 * jaw + 150.0 * p.close + 110.0 * p.labiodental
    upper = 70.0 * p.close - 60.0 * p.jaw - 15.0 * p.spread
    t[COL[51]] = upper
    t[COL[52]] = lower
    t[COL[55]] = t[COL[56]] = 0.8 * upper
    t[COL[57]] = t[COL[58]] = 0.85 * lower
    corner = 90.0 * p.spread - 120.0 * p.round - 20.0 * p.close
    t[COL[53]] = t[COL[54]] = corner
    t[COL[59]] = t[COL[60]] = 25.0 * p.spread - 30.0 * p.jaw - 10.0 * p.round
    t[COL[16]] = 140.0 * p.round - 60.0 * p.labiodental + 20.0 * p.close
    t[COL[17]] = 150.0 * p.round + 25.0 * p.close
    return t * strength


def dominance_blend(times: np.ndarray, segments: list[tuple[str, float, float]], *,
                    strength: float = 1.0, theta: float = 22.0) -> np.ndarray:
    """FAP track [shape=(len(times), 15)] for ``segments`` = [(phone, start_s, end_s), …]."""
    T = np.array([phone_target(PHONES[p], strength) for p, _, _ in segments])       # (S, 15)
    centre = np.array([(a + b) / 2 for _, a, b in segments])
    half = np.array([(b - a) / 2 for _, a, b in segments])
    alpha = np.array([PHONES[p].dominance for p, _, _ in segments])
    dist = np.maximum(np.abs(times[:, None] - centre[None, :]) - 0.5 * half[None, :], 0.0)
    D = alpha[None, :] * np.exp(-theta * dist)                                    # (n, S)
    # Bilabial closure and labiodental contact dominate the lips, not the jaw.
    lips = np.array([1.0 if COL_IS_LIP[j] else 0.0 for j in range(len(FAP_IDS))])
    boost = np.array([2.0 if (PHONES[p].close or PHONES[p].labiodental) else 1.0 for p, _, _ in segments])
    Dl = D * boost[None, :]
    w_jaw = D / D.sum(axis=1, keepdims=True)
    w_lip = Dl / Dl.sum(axis=1, keepdims=True)
    return (w_jaw @ T) * (1 - lips) + (w_lip @ T) * lips


COL_IS_LIP = [f in (16, 17, 51, 52, 55, 56, 57, 58) for f in FAP_IDS]


def corner_drift(n: int, rate: float, rng: np.random.Generator, *, scale: float = 8.0) -> np.ndarray:
    """A slow random walk of the mouth corners and jaw shift (FAPU) [shape=(n, 15)]."""
    walk = np.cumsum(rng.normal(0.0, 1.0, size=(n, 3)), axis=0) / np.sqrt(rate)
    k = max(1, int(rate * 0.4))
    kernel = np.ones(k) / k
    smooth = np.column_stack([np.convolve(walk[:, i], kernel, mode="same") for i in range(3)])
    smooth *= scale / max(1e-9, smooth.std(axis=0).max() if n > 1 else 1.0) * 0.5
    out = np.zeros((n, len(FAP_IDS)))
    out[:, COL[53]] = smooth[:, 0]
    out[:, COL[54]] = smooth[:, 0] * 0.6 + smooth[:, 1] * 0.4
    out[:, COL[59]] = smooth[:, 1] * 0.5
    out[:, COL[60]] = smooth[:, 1] * 0.5 + smooth[:, 2] * 0.3
    out[:, COL[15]] = smooth[:, 2] * 0.8
    return out
