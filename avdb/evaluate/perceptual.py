"""Perceptual measures of lip animation (what animators look at first): do the lips close on
/p b m/, and are they in sync with the speech.

- ``bilabial_closure``: the share of /p b m/ phones in which the synthesized closure reaches at
  least ``threshold`` (80 %) of the recorded closure in the same phone. Closure c(t) = FAP 51 +
  FAP 52 (upper mid-lip lowered + lower mid-lip raised, FAPU; 0 = neutral), peak over the phone.
  Phones whose recorded peak closure is not positive (the lips did not close) are not counted.
- ``lag_frames``: the lag L ∈ −5…+5 output frames maximising the mean CC (Eq. 5) between the
  synthesized stream read L frames later and the recorded one, within each take (0 = in sync;
  L > 0: the synthesis is late by L frames).
Pure functions on [n_frames, 15] arrays in ``FAP_IDS`` column order.
"""

from __future__ import annotations

import numpy as np

from avdb.config import FAP_IDS
from avdb.evaluate.metrics import cc, nanmean

BILABIALS = ("p", "b", "m")
_C51, _C52 = FAP_IDS.index(51), FAP_IDS.index(52)


def closure(faps: np.ndarray) -> np.ndarray:
    """Lip closure c = FAP 51 + FAP 52 (FAPU) per frame. [n, 15] → [n]."""
    faps = np.asarray(faps, dtype=float)
    return faps[:, _C51] + faps[:, _C52]


def bilabial_closure(synth: np.ndarray, recorded: np.ndarray, take: np.ndarray, t_s: np.ndarray,
                     phone_take: np.ndarray, phone: np.ndarray, start_s: np.ndarray, end_s: np.ndarray,
                     *, threshold: float = 0.8) -> dict:
    """Share of /p b m/ phones whose synthesized peak closure ≥ ``threshold`` × the recorded one.

    synth, recorded : [n, 15] on the same frames; take, t_s : [n] take id and time (s) of each frame;
    phone_take, phone, start_s, end_s : [P] the phones of those takes.
    Returns {"share": float | None, "phones": counted phones, "closed": phones that reached it}."""
    sc, rc = closure(synth), closure(recorded)
    take, t_s = np.asarray(take), np.asarray(t_s, dtype=float)
    counted = closed = 0
    for k in np.unique(take):
        m = np.flatnonzero(take == k)
        tt = t_s[m]
        sel = (np.asarray(phone_take) == k) & np.isin(np.asarray(phone).astype(str), BILABIALS)
        for a, b in zip(np.asarray(start_s, float)[sel], np.asarray(end_s, float)[sel]):
            i = m[(tt >= a) & (tt < b)]
            if not len(i):                              # a phone shorter than a frame: nearest frame
                i = m[[int(np.argmin(np.abs(tt - 0.5 * (a + b))))]]
            r, s = rc[i], sc[i]
            if not np.isfinite(r).any() or np.nanmax(r) <= 0:
                continue
            counted += 1
            closed += int(np.isfinite(s).any() and np.nanmax(s) >= threshold * np.nanmax(r))
    return {"share": closed / counted if counted else None, "phones": counted, "closed": closed}


def lag_frames(synth: np.ndarray, recorded: np.ndarray, take: np.ndarray, *, max_lag: int = 5) -> dict:
    """The lag L ∈ −max_lag…max_lag maximising mean CC(synth[t + L], recorded[t]) within takes.

    Returns {"lag": int, "cc_at_lag": float, "cc_at_0": float}."""
    synth, recorded, take = np.asarray(synth, float), np.asarray(recorded, float), np.asarray(take)
    best, scores = 0, {}
    for L in range(-max_lag, max_lag + 1):
        s_parts, r_parts = [], []
        for k in np.unique(take):
            i = np.flatnonzero(take == k)
            n = len(i)
            if n <= abs(L) + 1:
                continue
            if L >= 0:
                s_parts.append(synth[i[L:]])
                r_parts.append(recorded[i[:n - L]])
            else:
                s_parts.append(synth[i[:n + L]])
                r_parts.append(recorded[i[-L:]])
        scores[L] = nanmean(cc(np.vstack(s_parts), np.vstack(r_parts))) if s_parts else float("nan")
    finite = {L: v for L, v in scores.items() if np.isfinite(v)}
    if finite:
        best = max(finite, key=lambda L: (finite[L], -abs(L)))     # ties: the smaller |lag|
    return {"lag": int(best), "cc_at_lag": scores.get(best), "cc_at_0": scores.get(0)}


def perceptual(synth, recorded, take, t_s, phones: dict, *, threshold: float = 0.8, max_lag: int = 5) -> dict:
    """Both measures; ``phones`` holds arrays ``take_id``, ``phone``, ``start_s``, ``end_s``.

    → {"bilabial_closure", "bilabial_phones", "lag_frames", "cc_at_lag"} (full precision)."""
    bc = bilabial_closure(synth, recorded, take, t_s, phones["take_id"], phones["phone"], phones["start_s"],
                          phones["end_s"], threshold=threshold)
    lg = lag_frames(synth, recorded, take, max_lag=max_lag)
    fin = lambda v: None if v is None or not np.isfinite(v) else float(v)  # noqa: E731
    return {"bilabial_closure": fin(bc["share"]), "bilabial_phones": bc["phones"], "lag_frames": lg["lag"],
            "cc_at_lag": fin(lg["cc_at_lag"])}
