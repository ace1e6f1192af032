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

from pathlib import Path

import numpy as np

from avdb.config import ImportConfig
from avdb.corpus.adapters.common import clip_to_motion, files_of, make_session, make_take
from avdb.corpus.labels import Interval, read_lab
from avdb.corpus.mocap import Markers
from avdb.corpus.session import SessionData, SessionSpec
from avdb.errors import InputError

COILS = {"ui": (2, 7), "li": (3, 8), "ul": (4, 9), "ll": (5, 10), "tt": (6, 11), "tb": (12, 17),
         "td": (13, 18), "v": (14, 19), "bn": (16, 21)}
FDPS = {"8.1": "ul", "2.2": "ul", "8.2": "ll", "2.3": "ll", "2.1": "li"}
AXES = ("+z", "+y", "-x")      # MPEG-4 x = (uncaptured) lateral, y = up, z = −(toward the back)


def read_ema(path: Path) -> Markers:
    try:
        d = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a readable ASCII EMA file ({exc})") from None
    if d.shape[1] < 22:
        raise InputError(path, f"{d.shape[1]} columns; MOCHA EMA has 22", where="line 1")
    t = d[:, 0]
    rate = float(np.round((len(t) - 1) / (t[-1] - t[0]), 3)) if len(t) > 1 else 500.0
    xyz = np.zeros((len(d), len(COILS), 3))
    for k, (cx, cy) in enumerate(COILS.values()):
        xyz[:, k, 0], xyz[:, k, 1] = d[:, cx] / 100.0, d[:, cy] / 100.0
    xyz[d[:, 1] == 0] = np.nan
    ui = xyz[:, [0], :].copy()
    xyz = xyz - ui                                   # relative to the upper incisor
    xyz[:, 0, :] = 0.0
    return Markers(tuple(COILS), rate, xyz, str(path))


def load_mocha(path: Path, cfg: ImportConfig) -> SessionData:
    import soundfile as sf

    emas = files_of(Path(path), ".ema")
    if not emas:
        raise InputError(path, "no .ema files", fix="pass MOCHA .ema files (with .wav and .lab beside them)")
    speakers = sorted({e.stem.split("_")[0] for e in emas})
    if len(speakers) > 1:
        raise InputError(path, f"files of several speakers ({', '.join(speakers)})",
                         fix="import each speaker's files separately")
    takes, warnings = [], []
    for ema in emas:
        wav, lab = ema.with_suffix(".wav"), ema.with_suffix(".lab")
        for f in (wav, lab):
            if not f.exists():
                raise InputError(ema, f"no {f.name} beside it", fix="keep .wav, .ema and .lab together")
        markers = read_ema(ema)
        raw = read_lab(lab).tier("phones")
        phones = clip_to_motion(str(lab), ema.stem, raw, markers.duration_s, warnings)
        phones = [Interval(iv.start_s, iv.end_s, iv.label) for iv in phones]
        try:
            y, sr = sf.read(str(wav), dtype="float32", always_2d=True)
        except Exception as exc:
            raise InputError(wav, f"not a readable audio file ({exc})") from None
        takes.append(make_take(ema.stem, samples=y, rate=sr, audio_path=str(wav.resolve()), phones=phones,
                               words=[], markers=markers, needed=["li", "ul", "ll"], max_gap=50,
                               files=[wav, ema, lab], sentence=f"mocha:{ema.stem.split('_')[-1]}",
                               repetition=1, cfg=cfg))
    spec = SessionSpec(folder=Path(path), name=f"mocha-{speakers[0]}", speaker=speakers[0], axes=AXES,
                       markers=dict(FDPS), format="mocha", captured_axes="yz", max_gap=50,
                       phone_map="mocha")
    return make_session(spec, takes, warnings)
