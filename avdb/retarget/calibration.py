"""The ARKit mapping's calibration: how far each input must move for its channel to read 1.0
(DESIGN.md §10). Pure functions: the training frames come in as arrays (the store's query is
:func:`avdb.store.calibration_io.training_faps`; who computes and stores it, :mod:`avdb.calibration`).

Each ARKit channel is driven by *inputs*: a FAP direction or a sum of FAPs, in FAPU (table below).
An input's weight is ``clip(input / scale, 0, 1)`` with

    scale = max(p99 of the input over the training frames,  floor_mm / FAPU_mm)

The floor is a displacement on a face, in millimetres, that the channel's 1.0 must not come
before: the full excursion of a gesture speech does not make fully (the jaw sideways or forward,
lips pressed, a sneer, a smile), or, for the jaw's opening, the least lowering that is a full
speech vowel. It turns into FAPU with the store's FAPU (MPEG-4: MNS = mouth–nose separation / 1024,
MW = mouth width / 1024; the median over the training takes' sessions, else the template face's
30 and 50 mm). So 1 mm of jaw drift is JawRight 0.1, not 1.0, and a nearly still FAP stays nearly
0; where the corpus moves further than the floor (the jaw's opening in speech), its 99th
percentile reads 1.0.

| input | FAPs (FAPU) | unit | floor mm | why that floor |
|---|---|---|---|---|
| jaw_open | +f3 | MNS | 5 | the least chin lowering that is a full speech vowel (open vowels lower it 5–15 mm) |
| jaw_forward | +f14 | MNS | 8 | the mandible's full protrusion (about 7–11 mm) |
| jaw_right / jaw_left | +f15 / −f15 | MW | 10 | the mandible's full lateral excursion (about 8–12 mm each way) |
| press | f51 + f52 (outer midlips closer than at rest) | MNS | 12 | lips pressed into a line: most of the two lips' vermilion height (about 18 mm) |
| push_b / push_t | +f16 / +f17 | MNS | 6 | a rounded vowel's full lip protrusion (about 5–8 mm) |
| corner_l_out / corner_r_out | +f53 / +f54 | MW | 10 | a wide grin draws each corner about 10 mm outward |
| corner_l_in / corner_r_in | −f53 / −f54 | MW | 8 | a pucker draws each corner about 8 mm inward |
| upper_l_up / upper_r_up | −f55 / −f56 | MNS | 6 | a sneer lifts the upper lip about 6 mm |
| lower_l_down / lower_r_down | −(f57 + f3) / −(f58 + f3) | MNS | 8 | the lower lip pulled down off the jaw, baring the teeth (about 8 mm) |
| corner_l_up / corner_r_up | +f59 / +f60 | MNS | 10 | a broad smile lifts the corners about 10 mm |
| corner_l_down / corner_r_down | −f59 / −f60 | MNS | 6 | a frown pulls the corners about 6 mm down |

``lips_apart`` (``contact − (f51 + f52)``: the outer midlips less pressed together than where
they part) has no scale of its own: it is measured on ``jaw_open``'s, so that lips together
against an open jaw give ``MouthClose ≈ JawOpen``, as ARKit defines it. ``contact`` is where this
store's lips part: the median of f51 + f52 over the training frames at the bilabial releases (the
end of a p, b or m), never below 0 (the rest pose, where MPEG-4's neutral face has the lips just
touching). An input whose FAPs were not captured (NaN in every training frame) gets its floor.

The calibration also keeps each FAP's minimum and maximum over the training frames: the
``.glb``'s morph targets are scaled to them (weight 1 = that direction's full range in the store).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from avdb.config import FAP_COLUMNS, FAP_IDS
from avdb.errors import StoreError

VERSION = 2
TEMPLATE_FAPU_MM = {"MNS": 30.0 / 1024, "MW": 50.0 / 1024}   # the template face (avdb.render.face)
_COL = {f: j for j, f in enumerate(FAP_IDS)}


def _f(F: np.ndarray, fap: int) -> np.ndarray:
    return F[:, _COL[fap]]


@dataclass(frozen=True)
class Input:
    """One row of the module's table: ``value(F)`` [n] FAPU of a FAP stream F [n, 15]."""

    name: str
    faps: tuple[int, ...]
    unit: str
    floor_mm: float
    value: Callable[[np.ndarray], np.ndarray]


INPUTS: tuple[Input, ...] = (
    Input("jaw_open", (3,), "MNS", 5.0, lambda F: _f(F, 3)),
    Input("jaw_forward", (14,), "MNS", 8.0, lambda F: _f(F, 14)),
    Input("jaw_right", (15,), "MW", 10.0, lambda F: _f(F, 15)),
    Input("jaw_left", (15,), "MW", 10.0, lambda F: -_f(F, 15)),
    Input("press", (51, 52), "MNS", 12.0, lambda F: _f(F, 51) + _f(F, 52)),
    Input("push_b", (16,), "MNS", 6.0, lambda F: _f(F, 16)),
    Input("push_t", (17,), "MNS", 6.0, lambda F: _f(F, 17)),
    Input("corner_l_out", (53,), "MW", 10.0, lambda F: _f(F, 53)),
    Input("corner_r_out", (54,), "MW", 10.0, lambda F: _f(F, 54)),
    Input("corner_l_in", (53,), "MW", 8.0, lambda F: -_f(F, 53)),
    Input("corner_r_in", (54,), "MW", 8.0, lambda F: -_f(F, 54)),
    Input("upper_l_up", (55,), "MNS", 6.0, lambda F: -_f(F, 55)),
    Input("upper_r_up", (56,), "MNS", 6.0, lambda F: -_f(F, 56)),
    Input("lower_l_down", (57, 3), "MNS", 8.0, lambda F: -(_f(F, 57) + _f(F, 3))),
    Input("lower_r_down", (58, 3), "MNS", 8.0, lambda F: -(_f(F, 58) + _f(F, 3))),
    Input("corner_l_up", (59,), "MNS", 10.0, lambda F: _f(F, 59)),
    Input("corner_r_up", (60,), "MNS", 10.0, lambda F: _f(F, 60)),
    Input("corner_l_down", (59,), "MNS", 6.0, lambda F: -_f(F, 59)),
    Input("corner_r_down", (60,), "MNS", 6.0, lambda F: -_f(F, 60)),
)
INPUT_NAMES: tuple[str, ...] = tuple(i.name for i in INPUTS)


def store_fapu_mm(mns: np.ndarray | None = None, mw: np.ndarray | None = None) -> dict[str, float]:
    """``{"MNS": mm, "MW": mm}``: the median of the given per-frame (or per-take) FAPU, the
    template face's where none is known."""
    out = dict(TEMPLATE_FAPU_MM)
    for k, v in (("MNS", mns), ("MW", mw)):
        a = np.asarray([] if v is None else v, float)
        a = a[np.isfinite(a) & (a > 0)]
        if len(a):
            out[k] = float(np.median(a))
    return out


def calibration_from_frames(faps: np.ndarray, *, fapu_mm: dict[str, float] | None = None, q: float = 0.99,
                            releases: np.ndarray | None = None, contact_q: float = 0.5) -> dict:
    """The calibration of a store from its training frames.

    faps : [shape=(n_frames, 15)] FAPU, ``FAP_IDS`` order, NaN where not captured.
    fapu_mm : mm per FAPU (``{"MNS", "MW"}``; default the template face's).
    q : the quantile of each input that reads 1.0 when it is above the floor (default 0.99).
    releases : [shape=(n_releases, 15)] FAPU, the training frames at the bilabial releases.
    contact_q : the quantile of the lips' compression (f51 + f52) at those releases below which
        the lips count as parted (default the median; never below 0, the rest pose).

    Returns a JSON-able dict: ``{"version", "frames", "fapu_mm", "scale": {input: FAPU},
    "quantile": {input: FAPU or None}, "contact": FAPU, "releases": n,
    "range": {"fap3": [min, max] or None, …}}``."""
    F = np.asarray(faps, float).reshape(-1, len(FAP_IDS))
    if not len(F):
        raise StoreError("the store has no training frames to calibrate the ARKit mapping on — "
                         "import sessions and run `avdb split` first")
    units = {**TEMPLATE_FAPU_MM, **(fapu_mm or {})}
    scale, quant = {}, {}
    for inp in INPUTS:
        v = inp.value(F)
        v = v[np.isfinite(v)]
        qv = float(np.quantile(v, q)) if len(v) else None
        quant[inp.name] = None if qv is None else round(qv, 4)
        floor = inp.floor_mm / units[inp.unit]
        scale[inp.name] = round(max(floor, qv if qv is not None else 0.0), 4)
    rng: dict[str, list[float] | None] = {}
    for j, c in enumerate(FAP_COLUMNS):
        v = F[:, j][np.isfinite(F[:, j])]
        rng[c] = [round(float(v.min()), 4), round(float(v.max()), 4)] if len(v) else None
    R = np.asarray(releases if releases is not None else np.zeros((0, len(FAP_IDS))), float)
    R = R.reshape(-1, len(FAP_IDS))
    squeeze = _f(R, 51) + _f(R, 52)
    squeeze = squeeze[np.isfinite(squeeze)]
    contact = float(np.clip(np.quantile(squeeze, contact_q), 0.0, scale["press"])) if len(squeeze) else 0.0
    return {"version": VERSION, "frames": int(len(F)), "quantile_q": q,
            "contact": round(contact, 4), "releases": int(len(squeeze)), "contact_q": contact_q,
            "fapu_mm": {k: round(float(units[k]), 6) for k in ("MNS", "MW")},
            "scale": scale, "quantile": quant, "range": rng}


def check_calibration(calibration) -> dict:
    """``calibration`` if it is one of this version, else a clear error (a stale or foreign dict)."""
    if not isinstance(calibration, dict) or calibration.get("version") != VERSION \
            or set(calibration.get("scale", {})) != set(INPUT_NAMES):
        raise StoreError("the ARKit calibration is not one of this avdb version — run `avdb split` (or any "
                         "writing command) to recompute it")
    return calibration


def scale_table(calibration: dict) -> list[dict]:
    """One row per input: its floor (mm and FAPU), the corpus quantile and the scale (FAPU and
    mm), for reports and notes."""
    cal = check_calibration(calibration)
    rows = []
    for inp in INPUTS:
        mm = cal["fapu_mm"][inp.unit]
        qv = cal["quantile"][inp.name]
        rows.append({"input": inp.name, "unit": inp.unit, "floor_mm": inp.floor_mm,
                     "quantile_mm": None if qv is None else round(qv * mm, 3),
                     "scale_fapu": cal["scale"][inp.name], "scale_mm": round(cal["scale"][inp.name] * mm, 3),
                     "from": "floor" if qv is None or qv * mm < inp.floor_mm else "corpus"})
    return rows
