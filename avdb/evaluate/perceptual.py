"""Perceptual measures of lip animation (what animators look at first): do the lips close on
/p b m/, touch the teeth on /f v/, round on /uw ow w/, never pass through each other, rest in
silences without jitter, and are they in sync with the speech (one line each: :data:`DEFINITIONS`).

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
from avdb.evaluate.metrics import cc_rows, nanmean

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


LABIODENTALS = ("f", "v")
ROUNDED = ("uw", "ow", "w")
SILENCES = ("sil",)
_LOWER_LIP = tuple(FAP_IDS.index(f) for f in (52, 57, 58))     # lower lip raised (mid, left, right)
_CORNERS = tuple(FAP_IDS.index(f) for f in (53, 54))           # corner stretch (negative: together)
_PROTRUDE = tuple(FAP_IDS.index(f) for f in (16, 17))          # lips pushed forward (bottom, top)
INTERPENETRATION_TOLERANCE = 0.1     # of the speaker's opening range


def _colmean(faps: np.ndarray, cols: tuple[int, ...]) -> np.ndarray:
    """Per-frame mean of the captured columns ``cols`` (NaN where none is captured)."""
    x = np.asarray(faps, dtype=float)[:, list(cols)]
    n = np.isfinite(x).sum(axis=1)
    return np.where(n > 0, np.nansum(x, axis=1) / np.maximum(n, 1), np.nan)


def lower_lip_raise(faps: np.ndarray) -> np.ndarray:
    """Lower-lip raise r = mean of the captured FAPs 52, 57, 58 (FAPU) per frame. [n, 15] → [n]."""
    return _colmean(faps, _LOWER_LIP)


def narrowing(faps: np.ndarray) -> np.ndarray:
    """Corner narrowing w = −(FAP 53 + FAP 54)/2 (FAPU; > 0: the corners come together). [n]."""
    return -_colmean(faps, _CORNERS)


def protrusion(faps: np.ndarray) -> np.ndarray:
    """Protrusion u = (FAP 16 + FAP 17)/2 (FAPU; > 0: the lips pushed forward). [n]."""
    return _colmean(faps, _PROTRUDE)


def _phone_frames(take, t_s, phone_take, phone, start_s, end_s, names):
    """Yield the frame indices of each phone of ``names`` (nearest frame for a phone shorter than one)."""
    take, t_s = np.asarray(take), np.asarray(t_s, dtype=float)
    ptake, pname = np.asarray(phone_take), np.asarray(phone).astype(str)
    start_s, end_s = np.asarray(start_s, float), np.asarray(end_s, float)
    for k in np.unique(take):
        m = np.flatnonzero(take == k)
        tt = t_s[m]
        sel = (ptake == k) & np.isin(pname, names)
        for a, b in zip(start_s[sel], end_s[sel]):
            i = m[(tt >= a) & (tt < b)]
            if not len(i):
                i = m[[int(np.argmin(np.abs(tt - 0.5 * (a + b))))]]
            yield k, a, b, i


def _peak_share(s_curves, r_curves, frames, threshold: float) -> dict:
    """Share of phones where, for every curve whose recorded peak is positive, the synthesized peak
    reaches ``threshold`` × the recorded one (phones with no positive recorded peak: not counted)."""
    counted = reached = 0
    for i in frames:
        ok, any_curve = True, False
        for s, r in zip(s_curves, r_curves):
            ri, si = r[i], s[i]
            if not np.isfinite(ri).any() or np.nanmax(ri) <= 0:
                continue
            any_curve = True
            ok &= bool(np.isfinite(si).any() and np.nanmax(si) >= threshold * np.nanmax(ri))
        if any_curve:
            counted += 1
            reached += int(ok)
    return {"share": reached / counted if counted else None, "phones": counted, "reached": reached}


def labiodental_contact(synth, recorded, take, t_s, phone_take, phone, start_s, end_s, *,
                        threshold: float = 0.8) -> dict:
    """Share of /f v/ phones whose synthesized peak lower-lip raise (:func:`lower_lip_raise`)
    reaches ``threshold`` × the recorded one (phones whose recorded raise is not positive: not counted)."""
    fr = [i for *_, i in _phone_frames(take, t_s, phone_take, phone, start_s, end_s, LABIODENTALS)]
    return _peak_share([lower_lip_raise(synth)], [lower_lip_raise(recorded)], fr, threshold)


def rounding(synth, recorded, take, t_s, phone_take, phone, start_s, end_s, *, threshold: float = 0.8) -> dict:
    """Share of /uw ow w/ phones whose synthesized peak narrowing and peak protrusion each reach
    ``threshold`` × the recorded ones (each where the recorded one is positive and captured)."""
    fr = [i for *_, i in _phone_frames(take, t_s, phone_take, phone, start_s, end_s, ROUNDED)]
    return _peak_share([narrowing(synth), protrusion(synth)], [narrowing(recorded), protrusion(recorded)],
                       fr, threshold)


def closed_levels(recorded, take, t_s, phone_take, phone, start_s, end_s, speaker_of_take: dict | None = None,
                  *, open_percentile: float = 1.0) -> dict:
    """Each speaker's "closed" lip level from recorded frames: speaker → (c_closed, range).

    c_closed is the median closure c = FAP 51 + 52 at the middle frame of the speaker's /p b m/
    (the outer mid-lips at rest against each other: the lip gap g = g₀ − c, so c_closed is the
    closed gap's closure); range = c_closed − the ``open_percentile`` percentile of c over all the
    speaker's frames (the opening range, FAPU). Speakers without a bilabial are left out."""
    c = closure(recorded)
    spk = speaker_of_take or {}
    take = np.asarray(take)
    mids: dict[str, list[float]] = {}
    for k, a, b, i in _phone_frames(take, t_s, phone_take, phone, start_s, end_s, BILABIALS):
        tt = np.asarray(t_s, float)[i]
        v = c[i[int(np.argmin(np.abs(tt - 0.5 * (a + b))))]]
        if np.isfinite(v):
            mids.setdefault(spk.get(int(k), ""), []).append(float(v))
    out = {}
    frame_spk = np.array([spk.get(int(k), "") for k in take], dtype=object)
    for name, vals in mids.items():
        level = float(np.median(vals))
        cs = c[(frame_spk == name) & np.isfinite(c)]
        rng = level - float(np.percentile(cs, open_percentile)) if len(cs) else 0.0
        out[name] = (level, max(rng, 1e-9))
    return out


def interpenetration(synth, take, levels: dict, speaker_of_take: dict | None = None, *,
                     tolerance: float = INTERPENETRATION_TOLERANCE) -> dict:
    """Share of frames whose synthesized lip gap falls below the speaker's closed level by more than
    ``tolerance`` × the speaker's opening range: c_synth > c_closed + tolerance · range, c = FAP 51 + 52
    (the gap g = g₀ − c, so g₀ cancels). ``levels``: :func:`closed_levels`. Frames of speakers without
    a level are not counted. → {"share", "frames"}."""
    c = closure(synth)
    spk = speaker_of_take or {}
    take = np.asarray(take)
    counted = bad = 0
    for k in np.unique(take):
        lv = levels.get(spk.get(int(k), ""))
        if lv is None:
            continue
        ck = c[take == k]
        ck = ck[np.isfinite(ck)]
        counted += len(ck)
        bad += int((ck > lv[0] + tolerance * lv[1]).sum())
    return {"share": bad / counted if counted else None, "frames": counted}


def _ratio(a: float, b: float) -> float | None:
    return float(a / b) if np.isfinite(a) and np.isfinite(b) and b > 0 else None


def silence_stillness(synth, recorded, take, t_s, phone_take, phone, start_s, end_s) -> dict:
    """Mouth motion energy in silences, synthesized over recorded: mean over silent frames of
    Σ_j (Δ FAP_j)² (Δ: one frame, inside the silence, captured FAPs), synth / recorded (1: as still as the
    recording; > 1: the synthesis moves more in pauses). → {"ratio", "frames"}."""
    synth, recorded = np.asarray(synth, float), np.asarray(recorded, float)
    take = np.asarray(take)
    cap = np.isfinite(recorded).any(axis=0)
    es, er, n = 0.0, 0.0, 0
    for *_, i in _phone_frames(take, t_s, phone_take, phone, start_s, end_s, SILENCES):
        i = i[1:]                                   # Δ within the silence (not the step into it)
        if not len(i):
            continue
        es += float(np.nansum((synth[i][:, cap] - synth[i - 1][:, cap]) ** 2))
        er += float(np.nansum((recorded[i][:, cap] - recorded[i - 1][:, cap]) ** 2))
        n += len(i)
    return {"ratio": _ratio(es, er), "frames": n}


def jitter(synth, recorded, take) -> dict:
    """Mean |Δ² FAP| (second difference within takes, captured FAPs, FAPU per frame²), synthesized
    over recorded (1: as smooth as the recording). → {"ratio", "synth", "recorded"}."""
    synth, recorded, take = np.asarray(synth, float), np.asarray(recorded, float), np.asarray(take)
    cap = np.isfinite(recorded).any(axis=0)
    ds, dr = [], []
    for k in np.unique(take):
        i = np.flatnonzero(take == k)
        if len(i) < 3:
            continue
        ds.append(np.abs(np.diff(synth[i][:, cap], 2, axis=0)))
        dr.append(np.abs(np.diff(recorded[i][:, cap], 2, axis=0)))
    if not ds:
        return {"ratio": None, "synth": None, "recorded": None}
    s, r = float(np.nanmean(np.vstack(ds))), float(np.nanmean(np.vstack(dr)))
    return {"ratio": _ratio(s, r), "synth": s, "recorded": r}


def lag_frames(synth: np.ndarray, recorded: np.ndarray, take: np.ndarray, *, max_lag: int = 5) -> dict:
    """The lag L ∈ −max_lag…max_lag maximising mean CC(synth[t + L], recorded[t]) within takes.

    Returns {"lag": int, "cc_at_lag": float, "cc_at_0": float}."""
    synth, recorded, take = np.asarray(synth, float), np.asarray(recorded, float), np.asarray(take)
    S, R = np.ascontiguousarray(synth.T), np.ascontiguousarray(recorded.T)   # frames gathered as rows: cc's layout
    best, scores = 0, {}
    # each frame's take (in np.unique order), its position in the take and the take's length
    _, inv, counts = np.unique(take, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")                  # frames take by take, in order
    first = np.r_[0, np.cumsum(counts)[:-1]]
    pos = np.empty(len(take), dtype=np.int64)
    pos[order] = np.arange(len(take)) - first[inv[order]]
    n_of = counts[inv[order]]
    for L in range(-max_lag, max_lag + 1):
        p, n = pos[order], n_of
        keep = (n > abs(L) + 1) & ((p >= L) if L >= 0 else (p < n + L))
        s_idx = order[keep]
        r_idx = order[np.flatnonzero(keep) - L]        # the frame L earlier (later for L < 0) in the take
        scores[L] = nanmean(cc_rows(S[:, s_idx], R[:, r_idx])) if len(s_idx) else float("nan")
    finite = {L: v for L, v in scores.items() if np.isfinite(v)}
    if finite:
        best = max(finite, key=lambda L: (finite[L], -abs(L)))     # ties: the smaller |lag|
    return {"lag": int(best), "cc_at_lag": scores.get(best), "cc_at_0": scores.get(0)}


def perceptual(synth, recorded, take, t_s, phones: dict, *, threshold: float = 0.8, max_lag: int = 5,
               speaker_of_take: dict | None = None, levels: dict | None = None) -> dict:
    """Every measure; ``phones`` holds arrays ``take_id``, ``phone``, ``start_s``, ``end_s``;
    ``speaker_of_take`` (take id → speaker) groups the closed levels (None: one speaker);
    ``levels`` (:func:`closed_levels`; None: from ``recorded``).

    → {"bilabial_closure", "bilabial_phones", "labiodental_contact", "labiodental_phones", "rounding",
    "rounding_phones", "interpenetration", "silence_stillness", "jitter", "lag_frames", "cc_at_lag"}
    (shares 0…1 and ratios, full precision)."""
    ph = (phones["take_id"], phones["phone"], phones["start_s"], phones["end_s"])
    bc = bilabial_closure(synth, recorded, take, t_s, *ph, threshold=threshold)
    ld = labiodental_contact(synth, recorded, take, t_s, *ph, threshold=threshold)
    rd = rounding(synth, recorded, take, t_s, *ph, threshold=threshold)
    if levels is None:
        levels = closed_levels(recorded, take, t_s, *ph, speaker_of_take)
    ip = interpenetration(synth, take, levels, speaker_of_take)
    st = silence_stillness(synth, recorded, take, t_s, *ph)
    jt = jitter(synth, recorded, take)
    lg = lag_frames(synth, recorded, take, max_lag=max_lag)
    fin = lambda v: None if v is None or not np.isfinite(v) else float(v)  # noqa: E731
    return {"bilabial_closure": fin(bc["share"]), "bilabial_phones": bc["phones"],
            "labiodental_contact": fin(ld["share"]), "labiodental_phones": ld["phones"],
            "rounding": fin(rd["share"]), "rounding_phones": rd["phones"],
            "interpenetration": fin(ip["share"]), "silence_stillness": fin(st["ratio"]),
            "jitter": fin(jt["ratio"]), "lag_frames": lg["lag"], "cc_at_lag": fin(lg["cc_at_lag"])}


# One line per measure, for the report and README (the order they are shown in).
DEFINITIONS: dict[str, str] = {
    "bilabial_closure": "share of /p b m/ whose synthesized peak closure (FAP 51 + 52) reaches 80 % of the recorded one",
    "labiodental_contact": "share of /f v/ whose synthesized peak lower-lip raise (mean FAP 52, 57, 58) reaches "
                           "80 % of the recorded one",
    "rounding": "share of /uw ow w/ whose peak corner narrowing −(FAP 53 + 54)/2 and protrusion (FAP 16 + 17)/2 "
                "each reach 80 % of the recorded ones",
    "interpenetration": "share of frames whose lip closure FAP 51 + 52 exceeds the speaker's closed level (median "
                        "at mid /p b m/, recorded) by more than 10 % of their opening range: the lips pass through "
                        "each other",
    "silence_stillness": "mouth motion energy Σ(ΔFAP)² in silences, synthesized / recorded (1: as still as the "
                         "recording)",
    "jitter": "mean |Δ²FAP| (frame-to-frame acceleration), synthesized / recorded (1: as smooth as the recording)",
    "lag_frames": "the shift (output frames, −5…+5) maximising the mean CC; 0 = in sync, positive = synthesis late",
}
