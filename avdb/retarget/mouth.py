"""Mouth shapes from phones and FAPs together: Rhubarb Lip Sync's cues (A–H, X) and the 15
Oculus (OVRLipSync) visemes.

Rhubarb shapes: ``A`` closed (P B M), ``B`` slightly open, teeth together (most consonants, EE),
``C`` open (EH AE), ``D`` wide open (AA), ``E`` slightly rounded (AO ER), ``F`` puckered (UW OW
W), ``G`` F/V, ``H`` long L, ``X`` rest. The phone gives the shape; the FAPs decide how open a
vowel is (mean JawOpen over the phone: C or D, or only B) and whether a rounded vowel is really
puckered (mean lip protrusion: F or E).

One phone timing for both exports (:func:`phone_timing`), the one the ARKit stream shows too: a
phone's shape starts ``anticipation_s`` before its sound, except after a bilabial closure (the
lips stay shut until the release, the closure's end) and into a pause (the mouth waits for the
sound to end); anticipation never leaves the previous phone less than ``min_cue_s``.

Rhubarb's timing rules, in whole centiseconds (Rhubarb's unit), the cues tiling 0 … duration
(truncated to 0.01 s):

1. every cue lasts at least ``min_cue_s`` (7 cs): a shorter cue joins its longer neighbour (never
   the closure before it, whose end is the release);
2. closures are kept: a closure ``A`` shorter than that starts earlier instead (its end stays at
   the release);
3. in-betweens, as Rhubarb inserts them: ``C`` between A/B and D, ``E`` between C/D and F, up to
   ``tween_s`` long, taken from the neighbours' time beyond ``min_cue_s`` (after an ``A`` from the
   next cue only: it follows the release); one that cannot last ``min_tween_s`` (5 cs: more than a
   frame at 24 fps) is left out.

So no cue is shorter than 5 cs, and an importer that keys each cue on frame ``round(start · fps)``
(or floor) at 24, 25 or 30 fps loses none.
"""

from __future__ import annotations

import numpy as np

from avdb.config import ExportConfig
from avdb.phones import PHONE_CLASSES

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


BILABIAL = frozenset(PHONE_CLASSES["bilabial"])


def phone_timing(phones: list[tuple[str, float, float]], *,
                 cfg: ExportConfig = ExportConfig()) -> list[tuple[str, float, float]]:
    """The phones as the mouth shows them: ``(phone, start_s, end_s)``, contiguous, each start
    ``anticipation_s`` early (not after a bilabial closure, not into a pause ``sil``, and never
    leaving the previous phone less than ``min_cue_s``); the last ends where the last phone does."""
    ph = [(p, float(a), float(b)) for p, a, b in phones if b > a]
    if not ph:
        return []
    starts = [a for _, a, _ in ph]
    for i in range(1, len(ph)):
        if ph[i][0] != "sil" and ph[i - 1][0] not in BILABIAL:
            keep = min(starts[i - 1] + cfg.min_cue_s, ph[i][1])
            starts[i] = max(keep, ph[i][1] - cfg.anticipation_s)
    starts = list(np.maximum.accumulate(starts))           # anticipation never reorders
    ends = starts[1:] + [ph[-1][2]]
    return [(p, a, b) for (p, _, _), a, b in zip(ph, starts, ends)]


def closure_mask(phones: list[tuple[str, float, float]], times: np.ndarray, *,
                 cfg: ExportConfig = ExportConfig()) -> np.ndarray:
    """[n] bool: the frames at ``times`` that lie in a bilabial's :func:`phone_timing` interval
    (from its anticipated start to its release), where the lips are shut."""
    t = np.asarray(times, float)
    m = np.zeros(len(t), bool)
    for p, a, b in phone_timing(phones, cfg=cfg):
        if p in BILABIAL:
            m |= (t >= a) & (t < b)
    return m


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


def _hold_minimum(cues: list[list], min_cs: int) -> list[list]:
    """Rules 1 and 2: every cue at least ``min_cs`` long (unless it is the only one); a short
    closure A starts earlier, any other short cue joins a neighbour."""
    while len(cues) > 1:
        short = [i for i, c in enumerate(cues) if c[1] - c[0] < min_cs]
        if not short:
            break
        i = min(short, key=lambda k: (cues[k][1] - cues[k][0], k))
        c = cues[i]
        if c[2] == "A" and (i > 0 or c[1] < cues[-1][1]):
            need = min_cs - (c[1] - c[0])
            if i > 0:
                take = min(need, cues[i - 1][1] - cues[i - 1][0])
                c[0] -= take
                cues[i - 1][1] = c[0]
                need -= take
            if need > 0 and i + 1 < len(cues):      # a closure at the very start: it ends later instead
                take = min(need, cues[i + 1][1] - cues[i + 1][0])
                c[1] += take
                cues[i + 1][0] = c[1]
        else:
            options = [j for j in (i - 1, i + 1) if 0 <= j < len(cues)]
            if len(options) == 2 and cues[i - 1][2] == "A":
                options = [i + 1]                   # a closure's end is its release: never move it
            j = max(options, key=lambda k: (cues[k][1] - cues[k][0], -k))
            if j < i:
                cues[j][1] = c[1]
            else:
                cues[j][0] = c[0]
            del cues[i]
        cues = _merge(cues)
    return cues


def _insert_tweens(cues: list[list], *, min_cs: int, tween_cs: int, min_tween_cs: int) -> list[list]:
    """Rule 3: in-betweens from the neighbours' time beyond ``min_cs`` (never from a closure)."""
    out = [cues[0]]
    for c in cues[1:]:
        prev = out[-1]
        t = _tween(prev[2], c[2])
        if t:
            give_l = 0 if prev[2] == "A" else max(0, prev[1] - prev[0] - min_cs)
            give_r = 0 if c[2] == "A" else max(0, c[1] - c[0] - min_cs)
            total = min(tween_cs, give_l + give_r)
            if total >= min_tween_cs:
                left = min(give_l, total // 2) if give_r else min(give_l, total)
                right = min(give_r, total - left)
                left = total - right
                b = prev[1]
                prev[1] = b - left
                out.append([b - left, b + right, t])
                c = [b + right, c[1], c[2]]
        out.append(c)
    return out


def mouth_cues(phones: list[tuple[str, float, float]], *, duration_s: float, times: np.ndarray,
               jaw_open: np.ndarray, protrusion: np.ndarray,
               cfg: ExportConfig = ExportConfig()) -> list[tuple[int, int, str]]:
    """Contiguous Rhubarb cues ``(start_cs, end_cs, shape)`` tiling 0 … ⌊100·duration⌋ cs, timed by
    the module's rules."""
    end_cs = int(np.floor(duration_s * 100 + 1e-6))
    if end_cs <= 0:
        return [(0, 0, "X")]          # Rhubarb's own answer for an empty recording: one zero-length X
    cs = lambda s: int(round(s * 100))  # noqa: E731
    shown = phone_timing(phones, cfg=cfg)
    cues: list[list] = []
    for (p, a, b), (_, sa, sb) in zip([q for q in phones if q[2] > q[1]], shown):
        shape = phone_shape(p, a, b, times=times, jaw_open=jaw_open, protrusion=protrusion, cfg=cfg)
        lo, hi = min(cs(sa), end_cs), min(cs(sb), end_cs)
        if hi > lo:                                 # a phone shorter than the grid leaves no cue
            cues.append([lo, hi, shape])
    if not cues:
        cues = [[0, end_cs, "X"]]
    if cues[0][0] > 0:
        cues.insert(0, [0, cues[0][0], "X"])          # before the first phone: rest
    if cues[-1][1] < end_cs:
        cues.append([cues[-1][1], end_cs, "X"])
    cues = _merge(cues)
    cues = _hold_minimum(cues, cs(cfg.min_cue_s))
    cues = _insert_tweens(cues, min_cs=cs(cfg.min_cue_s), tween_cs=cs(cfg.tween_s), min_tween_cs=cs(cfg.min_tween_s))
    return [(int(a), int(b), s) for a, b, s in cues if b > a]


def oculus_visemes(phones: list[tuple[str, float, float]], *, times: np.ndarray, jaw_open: np.ndarray,
                   lips_apart: np.ndarray, protrusion: np.ndarray, stretch: np.ndarray,
                   cfg: ExportConfig = ExportConfig()) -> np.ndarray:
    """[n, 15] viseme weights per frame (``OCULUS_VISEMES`` order), each row summing to 1.

    Phone part: each phone's viseme over its :func:`phone_timing` interval (the Rhubarb cues'
    timing: PP holds until the release), ``sil`` outside the phones, cross-faded over
    ``viseme_fade_s`` with a triangular kernel centred on each boundary. FAP part: each viseme's
    evidence e ∈ 0…1 (sil: no motion, PP: lips together, aa: JawOpen, oh/ou: protrusion, E/ih:
    corners stretched, others ½) multiplies the phone part by (½ + e); rows are then normalised."""
    times = np.asarray(times, float)
    n = len(times)
    onehot = np.zeros((n, len(OCULUS_VISEMES)))
    onehot[:, 0] = 1.0
    for p, a, b in phone_timing(phones, cfg=cfg):
        v = OCULUS_VISEMES.index(OCULUS_OF.get(p, "DD"))
        m = (times >= a) & (times < b)
        onehot[m] = 0.0
        onehot[m, v] = 1.0
    if n > 2:
        dt = float(np.median(np.diff(times)))
        k = max(1, int(round(cfg.viseme_fade_s / max(dt, 1e-9))))
        kern = np.r_[np.arange(1, k + 1), np.arange(k - 1, 0, -1)].astype(float)
        kern /= kern.sum()
        pad = np.pad(onehot, ((k - 1, k - 1), (0, 0)), mode="edge")
        onehot = np.stack([np.convolve(pad[:, j], kern, mode="valid") for j in range(onehot.shape[1])], 1)
    e = np.full_like(onehot, 0.5)
    e[:, OCULUS_VISEMES.index("sil")] = 1 - np.maximum.reduce([jaw_open, protrusion, lips_apart])
    e[:, OCULUS_VISEMES.index("PP")] = 1 - lips_apart
    e[:, OCULUS_VISEMES.index("aa")] = jaw_open
    for name in ("oh", "ou"):
        e[:, OCULUS_VISEMES.index(name)] = protrusion
    for name in ("E", "ih"):
        e[:, OCULUS_VISEMES.index(name)] = stretch
    w = onehot * (0.5 + np.clip(e, 0, 1))
    return w / w.sum(axis=1, keepdims=True)
