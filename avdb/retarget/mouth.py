"""Mouth shapes from phones and FAPs together: Rhubarb Lip Sync's cues (A–H, X) and the 15
Oculus (OVRLipSync) visemes.

Rhubarb shapes: ``A`` closed (P B M), ``B`` slightly open, teeth together (most consonants, EE),
``C`` open (EH AE), ``D`` wide open (AA), ``E`` slightly rounded (AO ER), ``F`` puckered (UW OW
W), ``G`` F/V, ``H`` long L, ``X`` rest. The phone gives the shape; the FAPs decide how open a
vowel is (mean JawOpen over the phone: C or D, or only B) and whether a rounded vowel is really
puckered (mean lip protrusion: F or E). Then, as Rhubarb does, cues start ``anticipation_s``
before their phone (except after a closure: the lips stay shut until the release, so ``A``
ends where its phone does), and in-betweens are inserted: ``C`` between A/B and D, ``E`` between
C/D and F (after an ``A`` the in-between follows the release).
Times are whole centiseconds (Rhubarb's unit); the cues tile 0 … duration (truncated to 0.01 s).
"""

from __future__ import annotations

import numpy as np

from avdb.config import ExportConfig

RHUBARB_SHAPES = ("A", "B", "C", "D", "E", "F", "G", "H", "X")
OCULUS_VISEMES = ("sil", "PP", "FF", "TH", "DD", "kk", "CH", "SS", "nn", "RR", "aa", "E", "ih", "oh", "ou")

_OPEN = {"eh": "C", "ae": "C", "ah": "C", "ay": "C", "ey": "C", "ax": "C", "aa": "D", "aw": "D"}
_ROUND = {"uw": "F", "ow": "F", "w": "F", "uh": "F", "ux": "F", "ao": "E", "oy": "E", "er": "E", "axr": "E"}
_CLOSED = {"iy", "ih", "y", "ix"}
OCULUS_OF: dict[str, str] = {
    "sil": "sil", "p": "PP", "b": "PP", "m": "PP", "f": "FF", "v": "FF", "th": "TH", "dh": "TH",
    "t": "DD", "d": "DD", "k": "kk", "g": "kk", "ng": "kk", "hh": "kk", "ch": "CH", "jh": "CH",
    "sh": "CH", "zh": "CH", "s": "SS", "z": "SS", "n": "nn", "l": "nn", "r": "RR", "er": "RR",
    "axr": "RR", "aa": "aa", "ae": "aa", "ah": "aa", "ay": "aa", "aw": "aa", "eh": "E", "ey": "E",
    "ax": "E", "ih": "ih", "iy": "ih", "y": "ih", "ix": "ih", "ao": "oh", "ow": "oh", "oy": "oh",
    "uw": "ou", "uh": "ou", "w": "ou", "ux": "ou"}


def _mean_over(times: np.ndarray, values: np.ndarray, a: float, b: float) -> float:
    m = (times >= a) & (times < b)
    if m.any():
        return float(values[m].mean())
    return float(np.interp(0.5 * (a + b), times, values)) if len(times) else 0.0


def phone_shape(phone: str, start_s: float, end_s: float, *, times: np.ndarray, jaw_open: np.ndarray,
                protrusion: np.ndarray, cfg: ExportConfig = ExportConfig()) -> str:
    """The Rhubarb shape of one phone interval, given JawOpen and lip protrusion (0…1) per frame."""
    if phone == "sil":
        return "X"
    if phone in ("p", "b", "m"):
        return "A"
    if phone in ("f", "v"):
        return "G"
    if phone == "l":
        return "H" if end_s - start_s >= cfg.long_l_s else "B"
    if phone in _OPEN:
        jaw = _mean_over(times, jaw_open, start_s, end_s)
        return "D" if jaw >= cfg.open_d else "C" if jaw >= cfg.open_c else "B"
    if phone in _ROUND:
        base = _ROUND[phone]
        if base == "F" and _mean_over(times, protrusion, start_s, end_s) < 0.1:
            return "E"
        return base
    return "B"


def _tween(a: str, b: str) -> str | None:
    pair = {a, b}
    if "D" in pair and pair & {"A", "B"}:
        return "C"
    if "F" in pair and pair & {"C", "D"}:
        return "E"
    return None


def _merge(cues: list[list]) -> list[list]:
    out: list[list] = []
    for c in cues:
        if c[1] <= c[0]:
            continue
        if out and out[-1][2] == c[2]:
            out[-1][1] = c[1]
        else:
            out.append(list(c))
    return out


def mouth_cues(phones: list[tuple[str, float, float]], *, duration_s: float, times: np.ndarray,
               jaw_open: np.ndarray, protrusion: np.ndarray,
               cfg: ExportConfig = ExportConfig()) -> list[tuple[int, int, str]]:
    """Contiguous Rhubarb cues ``(start_cs, end_cs, shape)`` tiling 0 … ⌊100·duration⌋ cs."""
    end_cs = int(np.floor(duration_s * 100 + 1e-6))
    cs = lambda s: int(round(s * 100))  # noqa: E731
    shapes = [(phone_shape(p, a, b, times=times, jaw_open=jaw_open, protrusion=protrusion, cfg=cfg),
               a, b) for p, a, b in phones if b > a]
    if end_cs <= 0:
        return [(0, 0, "X")]          # Rhubarb's own answer for an empty recording: one zero-length X
    cues: list[list] = [[0, end_cs, "X"]] if not shapes else []
    if shapes:
        bounds = [cs(a) for _, a, _ in shapes] + [cs(shapes[-1][2])]
        # anticipation: a cue that leads into speech (not into rest) starts early
        ant, min_cs = cs(cfg.anticipation_s), max(1, cs(cfg.min_cue_s))
        for i in range(1, len(shapes)):
            # into rest the mouth waits for the sound to end; a closure (A) holds until its release
            if shapes[i][0] != "X" and shapes[i - 1][0] != "A":
                bounds[i] = max(bounds[i - 1] + min_cs, bounds[i] - ant)
        bounds[0] = 0
        bounds[-1] = end_cs
        bounds = [min(b, end_cs) for b in np.maximum.accumulate(bounds)]   # anticipation never reorders
        for i, (shape, _, _) in enumerate(shapes):
            if bounds[i + 1] > bounds[i]:             # a phone shorter than the grid leaves no cue
                cues.append([bounds[i], bounds[i + 1], shape])
        if cues[-1][1] < end_cs:
            cues.append([cues[-1][1], end_cs, "X"])
        cues = _merge(cues)
        # cues shorter than min_cue_s join their longer neighbour
        changed = True
        while changed and len(cues) > 1:
            changed = False
            for i, c in enumerate(cues):
                if c[1] - c[0] < min_cs:
                    j = i - 1 if i == len(cues) - 1 or (i > 0 and cues[i - 1][1] - cues[i - 1][0]
                                                       >= cues[i + 1][1] - cues[i + 1][0]) else i + 1
                    if j < i:
                        cues[j][1] = c[1]
                    else:
                        cues[j][0] = c[0]
                    del cues[i]
                    cues = _merge(cues)
                    changed = True
                    break
        # in-betweens on the boundary, taken from both sides (at most half of each)
        half = max(1, cs(cfg.tween_s) // 2)      # the in-betweens come last: no merging removes them
        out = [cues[0]]
        for c in cues[1:]:
            prev = out[-1]
            t = _tween(prev[2], c[2])
            if t:
                left = 0 if prev[2] == "A" else min(half, (prev[1] - prev[0]) // 2)
                right = min(2 * half if prev[2] == "A" else half, (c[1] - c[0]) // 2)
                if left + right >= 1:
                    b = prev[1]
                    prev[1] = b - left
                    out.append([b - left, b + right, t])
                    c = [b + right, c[1], c[2]]
            out.append(c)
        cues = _merge([c for c in out if c[1] > c[0]])
    return [(int(a), int(b), s) for a, b, s in cues]


def oculus_visemes(phones: list[tuple[str, float, float]], *, times: np.ndarray, jaw_open: np.ndarray,
                   lips_apart: np.ndarray, protrusion: np.ndarray, stretch: np.ndarray,
                   cfg: ExportConfig = ExportConfig()) -> np.ndarray:
    """[n, 15] viseme weights per frame (``OCULUS_VISEMES`` order), each row summing to 1.

    Phone part: the current phone's viseme (boundaries ``anticipation_s`` early), cross-faded over
    ``tween_s`` with a triangular kernel. FAP part: each viseme's evidence e ∈ 0…1 (sil: no motion,
    PP: lips together, aa: JawOpen, oh/ou: protrusion, E/ih: corners stretched, others ½)
    multiplies the phone part by (½ + e); rows are then normalised."""
    times = np.asarray(times, float)
    n = len(times)
    onehot = np.zeros((n, len(OCULUS_VISEMES)))
    onehot[:, 0] = 1.0
    for p, a, b in phones:
        v = OCULUS_VISEMES.index(OCULUS_OF.get(p, "DD"))
        shift = 0.0 if p == "sil" else cfg.anticipation_s
        m = (times >= a - shift) & (times < b - shift)
        onehot[m] = 0.0
        onehot[m, v] = 1.0
    if n > 2:
        dt = float(np.median(np.diff(times)))
        k = max(1, int(round(cfg.tween_s / max(dt, 1e-9))))
        kern = np.r_[np.arange(1, k + 1), np.arange(k - 1, 0, -1)].astype(float)
        kern /= kern.sum()
        pad = np.pad(onehot, ((k - 1, k - 1), (0, 0)), mode="edge")
        onehot = np.stack([np.convolve(pad[:, j], kern, mode="valid") for j in range(onehot.shape[1])], 1)
    e = np.full_like(onehot, 0.5)
    e[:, OCULUS_VISEMES.index("sil")] = 1 - np.maximum.reduce([jaw_open, protrusion, lips_apart])
    e[:, OCULUS_VISEMES.index("PP")] = 1 - lips_apart
    e[:, OCULUS_VISEMES.index("aa")] = jaw_open
    for v in ("oh", "ou"):
        e[:, OCULUS_VISEMES.index(v)] = protrusion
    for v in ("E", "ih"):
        e[:, OCULUS_VISEMES.index(v)] = stretch
    w = onehot * (0.5 + np.clip(e, 0, 1))
    return w / w.sum(axis=1, keepdims=True)
