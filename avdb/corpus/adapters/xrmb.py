"""Wisconsin X-ray Microbeam: ``.txy`` + ``.wav`` + ``.lab``.

``.txy``: column 0 time in µs (a frame every 6866 µs, ≈145.6 Hz), then ULx ULy LLx LLy T1x T1y
T2x T2y T3x T3y T4x T4y MIx MIy MMx MMy in µm; 1000000 means missing (the first frames often are).
x points forward (anterior), y up; midsagittal, no lateral axis: MPEG-4 z = x, y = y, lateral not
captured. Pellets → FDPs: UL → 8.1 and 2.2, LL → 8.2 and 2.3, MI (mandibular incisor) → 2.1.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avdb.config import ImportConfig
from avdb.corpus.adapters.common import clip_to_motion, files_of, make_session, make_take
from avdb.corpus.labels import read_lab
from avdb.corpus.mocap import Markers
from avdb.corpus.session import SessionData, SessionSpec
from avdb.errors import InputError

PELLETS = ("UL", "LL", "T1", "T2", "T3", "T4", "MI", "MM")
FDPS = {"8.1": "UL", "2.2": "UL", "8.2": "LL", "2.3": "LL", "2.1": "MI"}
AXES = ("+z", "+y", "+x")
MISSING = 1000000


def read_txy(path: Path) -> Markers:
    try:
        d = np.loadtxt(path, ndmin=2)
    except (OSError, ValueError) as exc:
        raise InputError(path, f"not a readable .txy file ({exc})") from None
    if d.shape[1] != 17:
        raise InputError(path, f"{d.shape[1]} columns; XRMB .txy has 17 (time + 8 pellets × x, y)")
    t = d[:, 0] / 1e6
    rate = float((len(t) - 1) / (t[-1] - t[0])) if len(t) > 1 else 145.6
    v = d[:, 1:].astype(float)
    v[v == MISSING] = np.nan
    xyz = np.zeros((len(d), len(PELLETS), 3))
    xyz[:, :, 0] = v[:, 0::2] / 1000.0
    xyz[:, :, 1] = v[:, 1::2] / 1000.0
    xyz[np.isnan(xyz[:, :, 0])] = np.nan
    return Markers(PELLETS, rate, xyz, str(path))


def load_xrmb(path: Path, cfg: ImportConfig) -> SessionData:
    import soundfile as sf

    txys = files_of(Path(path), ".txy")
    if not txys:
        raise InputError(path, "no .txy files", fix="pass XRMB .txy files (with .wav and .lab beside them)")
    speakers = sorted({t.stem.split("_")[0] for t in txys})
    if len(speakers) > 1:
        raise InputError(path, f"files of several speakers ({', '.join(speakers)})",
                         fix="import each speaker's files separately")
    takes, warnings = [], []
    for txy in txys:
        wav, lab = txy.with_suffix(".wav"), txy.with_suffix(".lab")
        for f in (wav, lab):
            if not f.exists():
                raise InputError(txy, f"no {f.name} beside it", fix="keep .wav, .txy and .lab together")
        markers = read_txy(txy)
        phones = clip_to_motion(str(lab), txy.stem, read_lab(lab).tier("phones"), markers.duration_s, warnings)
        try:
            y, sr = sf.read(str(wav), dtype="float32", always_2d=True)
        except Exception as exc:
            raise InputError(wav, f"not a readable audio file ({exc})") from None
        takes.append(make_take(txy.stem, samples=y, rate=sr, audio_path=str(wav.resolve()), phones=phones,
                               words=[], markers=markers, needed=["UL", "LL", "MI"], max_gap=10,
                               files=[wav, txy, lab], sentence=f"xrmb:{txy.stem.split('_', 1)[-1]}",
                               repetition=1, cfg=cfg))
    spec = SessionSpec(folder=Path(path), name=f"xrmb-{speakers[0]}", speaker=speakers[0], axes=AXES,
                       markers=dict(FDPS), format="xrmb", captured_axes="yz", phone_map="xrmb")
    return make_session(spec, takes, warnings)
