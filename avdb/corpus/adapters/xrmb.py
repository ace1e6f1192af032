"""Wisconsin X-ray Microbeam: ``.txy`` + ``.wav`` + ``.lab``.

``.txy``: column 0 time in µs (a frame every 6866 µs, ≈145.6 Hz), then ULx ULy LLx LLy T1x T1y
T2x T2y T3x T3y T4x T4y MIx MIy MMx MMy in µm; 1000000 means missing (the first frames often are).
x points forward (anterior), y up; midsagittal, no lateral axis: MPEG-4 z = x, y = y, lateral not
captured. Pellets → FDPs: UL → 8.1 and 2.2, LL → 8.2 and 2.3, MI (mandibular incisor) → 2.1.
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

PELLETS = ("UL", "LL", "T1", "T2", "T3", "T4", "MI", "MM")
FDPS = {"8.1": "UL", "2.2": "UL", "8.2": "LL", "2.3": "LL", "2.1": "MI"}
AXES = ("+z", "+y", "+x")
MISSING = 1000000


def read_txy(path: Path) -> Markers:
    check_file(path, limit=LIMITS.max_mocap_bytes, what="motion file")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")      # an empty file is refused below
            d = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError, IndexError) as exc:
        raise InputError(path, f"not a readable .txy file ({exc})") from None
    if d.shape[0] == 0 or d.shape[1] != 17:
        raise InputError(path, f"{d.shape[1]} columns; XRMB .txy has 17 (time + 8 pellets × x, y)")
    t = d[:, 0] / 1e6
    with np.errstate(all="ignore"):
        rate = float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else 145.6
    v = d[:, 1:].astype(float)
    v[v == MISSING] = np.nan
    xyz = np.zeros((len(d), len(PELLETS), 3))
    xyz[:, :, 0] = v[:, 0::2] / 1000.0
    xyz[:, :, 1] = v[:, 1::2] / 1000.0
    xyz[np.isnan(xyz[:, :, 0])] = np.nan
    check_rate(path, rate, "frame rate (from the time column)")
    return checked(Markers(PELLETS, rate, xyz, str(path)))


def load_xrmb(files: list[Path], cfg: ImportConfig) -> SessionData:
    return load_lab_corpus(files, cfg, fmt="xrmb", suffix=".txy", read_motion=read_txy, needed=["UL", "LL", "MI"],
                           fdps=FDPS, axes=AXES, max_gap=cfg.max_gap,
                           sentence_of=lambda f: f"xrmb:{f.stem.split('_', 1)[-1]}")
