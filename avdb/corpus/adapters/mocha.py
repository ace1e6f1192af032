"""MOCHA-TIMIT: ``.wav`` + ASCII ``.ema`` (500 Hz, 0.01 mm) + ``.lab`` (``start end phone``, s).

EMA columns (0-based): 0 time, 1 validity flag, then coils as (x, y) column pairs: ui (2, 7),
li (3, 8), ul (4, 9), ll (5, 10), tt (6, 11), tb (12, 17), td (13, 18), v (14, 19), bn (16, 21).
x increases toward the back of the mouth, y upward; midsagittal, no lateral axis. Positions are
taken relative to the upper incisor (which removes residual head motion), so MPEG-4 z = −x,
y = y, and the lateral axis is not captured (FAPs along x stay NULL). Coils → FDPs: ul → 8.1 and
2.2, ll → 8.2 and 2.3, li (lower incisor, the jaw) → 2.1. The EMA track may stop before the
labels: they are clipped with a warning. Frames flagged invalid are missing.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from avdb.config import LIMITS, ImportConfig
from avdb.corpus.adapters.common import load_lab_corpus
from avdb.corpus.files import check_file
from avdb.corpus.mocap import Markers, check_rate, checked
from avdb.corpus.session import SessionData
from avdb.errors import InputError

COILS = {"ui": (2, 7), "li": (3, 8), "ul": (4, 9), "ll": (5, 10), "tt": (6, 11), "tb": (12, 17),
         "td": (13, 18), "v": (14, 19), "bn": (16, 21)}
FDPS = {"8.1": "ul", "2.2": "ul", "8.2": "ll", "2.3": "ll", "2.1": "li"}
AXES = ("+z", "+y", "-x")      # MPEG-4 x = (uncaptured) lateral, y = up, z = −(toward the back)


def read_ema(path: Path) -> Markers:
    check_file(path, limit=LIMITS.max_mocap_bytes, what="motion file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # an empty file is refused below
            d = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError, IndexError) as exc:
        raise InputError(path, f"not a readable ASCII EMA file ({exc})") from None
    if d.shape[0] == 0 or d.shape[1] < 22:
        raise InputError(path, f"{d.shape[1]} columns; MOCHA EMA has 22", where="line 1")
    t = d[:, 0]
    with np.errstate(all="ignore"):
        rate = float(np.round((len(t) - 1) / (t[-1] - t[0]), 3)) if len(t) > 1 else 500.0
    xyz = np.zeros((len(d), len(COILS), 3))
    for k, (cx, cy) in enumerate(COILS.values()):
        xyz[:, k, 0], xyz[:, k, 1] = d[:, cx] / 100.0, d[:, cy] / 100.0
    xyz[d[:, 1] == 0] = np.nan
    ui = xyz[:, [0], :].copy()
    xyz = xyz - ui                                   # relative to the upper incisor
    xyz[:, 0, :] = 0.0
    check_rate(path, rate, "frame rate (from the time column)")
    return checked(Markers(tuple(COILS), rate, xyz, str(path)))


def load_mocha(files: list[Path], cfg: ImportConfig) -> SessionData:
    return load_lab_corpus(files, cfg, fmt="mocha", suffix=".ema", read_motion=read_ema, needed=["li", "ul", "ll"],
                           fdps=FDPS, axes=AXES, max_gap=5 * cfg.max_gap,   # 500 Hz: the same 0.1 s as at 100 Hz
                           sentence_of=lambda f: f"mocha:{f.stem.split('_')[-1]}")
