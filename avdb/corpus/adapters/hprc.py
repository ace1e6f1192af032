"""Haskins Production Rate Comparison (HPRC) ``.mat`` files (MATLAB v5 struct arrays).

Element 0 is AUDIO (SRATE, SIGNAL N or N×1, PHONES and WORDS with LABEL / OFFS, SENTENCE); the
others are sensors (NAME, SRATE 100 Hz, SIGNAL N×6: x, y, z in mm, then orientation). Axes: x
forward, y toward the speaker's left, z up, so MPEG-4 (x, y, z) = (y, z, x)_hprc; head motion is
already corrected. Sensors → FDPs: UL → 8.1 and 2.2, LL → 8.2 and 2.3, JAW → 2.1, ML → 8.3.
Files may lack ML or JAWL. All files of one speaker (M01_…) form one session; sentence identity
comes from the SENTENCE field and repetitions from the file order (R01, R02, …).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from avdb.config import ImportConfig
from avdb.corpus.adapters.common import make_session, make_take, one_speaker
from avdb.corpus.labels import Interval
from avdb.corpus.mocap import Markers
from avdb.corpus.session import SessionData, SessionSpec
from avdb.errors import InputError

SENSOR_FDPS = {"UL": ("8.1", "2.2"), "LL": ("8.2", "2.3"), "JAW": ("2.1",), "ML": ("8.3",)}
AXES = ("+y", "+z", "+x")


def read_hprc(path: Path) -> dict:
    import scipy.io

    try:
        m = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except Exception as exc:
        raise InputError(path, f"not a readable MATLAB v5 file ({exc})", fix="check the download") from None
    var = [k for k in m if not k.startswith("__")]
    if not var:
        raise InputError(path, "holds no variable")
    elements = np.atleast_1d(m[var[0]])
    by_name = {str(e.NAME).upper(): e for e in elements}
    if "AUDIO" not in by_name:
        raise InputError(path, "no AUDIO element", where=f"variable {var[0]!r}")
    return by_name


def _intervals(struct, path, what: str) -> list[Interval]:
    items = np.atleast_1d(struct)
    out = []
    for k, it in enumerate(items):
        offs = np.atleast_1d(it.OFFS).astype(float)
        if offs.size != 2:
            raise InputError(path, f"{what} interval has OFFS of size {offs.size}", where=f"AUDIO.{what}[{k}]")
        out.append(Interval(float(offs[0]), float(offs[1]), str(it.LABEL)))
    return out


def load_hprc(files: list[Path], cfg: ImportConfig) -> SessionData:
    """One speaker's ``.mat`` files as one session."""
    speaker = one_speaker(files)
    takes, warnings, reps = [], [], {}
    labels_seen: set[str] = set()
    for f in files:
        el = read_hprc(f)
        audio = el["AUDIO"]
        sensors = [s for s in SENSOR_FDPS if s in el]
        labels_seen.update(sensors)
        rate = {float(el[s].SRATE) for s in sensors}
        if len(rate) != 1:
            raise InputError(f, f"sensor rates differ: {sorted(rate)}")
        xyz = np.stack([np.asarray(el[s].SIGNAL, float)[:, :3] for s in sensors], axis=1)
        markers = Markers(tuple(sensors), rate.pop(), xyz, str(f))
        sentence = str(getattr(audio, "SENTENCE", "") or "").strip()
        code = "hprc:" + re.sub(r"[^a-z0-9]+", " ", sentence.lower()).strip() if sentence else None
        reps[code] = reps.get(code, 0) + 1
        m = re.search(r"_R(\d+)", f.stem)
        takes.append(make_take(
            f.stem, samples=np.asarray(audio.SIGNAL, float), rate=int(audio.SRATE), audio_path=str(f.resolve()),
            phones=_intervals(audio.PHONES, f, "PHONES"),
            words=_intervals(audio.WORDS, f, "WORDS") if hasattr(audio, "WORDS") else [],
            markers=markers, needed=list(sensors), max_gap=cfg.max_gap, files=[f], sentence=code,
            repetition=int(m.group(1)) if m else reps[code], text=sentence or None, cfg=cfg))
    fdp_map = {fdp: s for s in SENSOR_FDPS if s in labels_seen for fdp in SENSOR_FDPS[s]}
    spec = SessionSpec(folder=files[0].parent, name=f"hprc-{speaker}", speaker=speaker, axes=AXES,
                       markers=fdp_map, format="hprc", captured_axes="xyz", max_gap=cfg.max_gap,
                       files=tuple(str(f.resolve()) for f in files))
    return make_session(spec, takes, warnings)


def hprc_audio(path: str | Path) -> tuple[np.ndarray, int]:
    """The AUDIO element's samples and rate (for the report's player)."""
    a = read_hprc(Path(path))["AUDIO"]
    return np.asarray(a.SIGNAL, float).reshape(-1), int(a.SRATE)
