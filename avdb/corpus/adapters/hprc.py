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

from avdb.config import LIMITS, ImportConfig
from avdb.corpus.adapters.common import make_session, make_take, one_speaker
from avdb.corpus.files import check_file
from avdb.corpus.labels import Interval
from avdb.corpus.mocap import Markers
from avdb.corpus.session import SessionData, SessionSpec, TakeData
from avdb.errors import InputError

SENSOR_FDPS = {"UL": ("8.1", "2.2"), "LL": ("8.2", "2.3"), "JAW": ("2.1",), "ML": ("8.3",)}
AXES = ("+y", "+z", "+x")


def _loadmat(path: str) -> dict:
    import scipy.io

    return scipy.io.loadmat(path, squeeze_me=True, struct_as_record=False)


def isolated(path: Path, fn, *args):
    """``fn(*args)`` in a child process, for C readers that some damaged files crash (scipy's
    ``loadmat`` can die of a segmentation fault): a crash is an :class:`InputError` naming
    ``path``, not the end of avdb. One child serves every file of the run; a crashed one is
    replaced."""
    from concurrent.futures.process import BrokenProcessPool

    from avdb.corpus.workers import drop, reader_pool, signals_deferred, stop

    try:
        with signals_deferred():
            job = reader_pool("hprc", workers=1, preload=("scipy.io", __name__)).submit(fn, *args)
        return job.result()
    except BrokenProcessPool:
        drop("hprc")
        raise InputError(path, "the file reader crashed on this file: it is damaged",
                         fix="download or export it again") from None
    except (KeyboardInterrupt, SystemExit):    # Ctrl-C or SIGTERM: the file in hand is finished first
        stop("hprc")
        raise


def read_hprc(path: Path) -> dict:
    check_file(path, limit=LIMITS.max_mocap_bytes, what=".mat file")
    try:
        m = isolated(path, _loadmat, str(path))
    except InputError:
        raise
    except Exception as exc:
        raise InputError(path, f"not a readable MATLAB v5 file ({exc.__class__.__name__}: {_short(exc)})",
                         fix="check the download") from None
    var = [k for k in m if not k.startswith("__")]
    if not var:
        raise InputError(path, "holds no variable")
    elements = np.atleast_1d(m[var[0]])
    if elements.dtype != object or not all(hasattr(e, "_fieldnames") for e in elements):
        raise InputError(path, f"variable {var[0]!r} is not an HPRC struct array (AUDIO, then sensors)",
                         fix="pass HPRC .mat files as distributed")
    by_name = {str(field(e, "NAME", path, f"{var[0]}[{k}]")).upper(): e for k, e in enumerate(elements)}
    if "AUDIO" not in by_name:
        raise InputError(path, "no AUDIO element", where=f"variable {var[0]!r}")
    return by_name


def _short(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    return text[:120]


def field(struct, name: str, path, where: str):
    """``struct.name``, or an :class:`InputError` naming the missing field."""
    if not hasattr(struct, name):
        raise InputError(path, f"struct lacks the field {name}", where=where,
                         fix="pass HPRC .mat files as distributed")
    return getattr(struct, name)


def number(value, path, where: str) -> float:
    try:
        v = float(np.asarray(value, dtype=float).reshape(-1)[0])
    except (TypeError, ValueError, IndexError):
        raise InputError(path, f"{value!r} is not a number", where=where) from None
    if not np.isfinite(v):
        raise InputError(path, f"{v!r} is not a finite number", where=where)
    return v


def signal(value, path, where: str, *, columns: int | None = None) -> np.ndarray:
    try:
        a = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(path, "SIGNAL is not numeric", where=where) from None
    if columns is not None and (a.ndim != 2 or a.shape[1] < columns or a.shape[0] == 0):
        raise InputError(path, f"SIGNAL has shape {a.shape}; expected N×{columns} or wider", where=where)
    return a


def _intervals(struct, path, what: str) -> list[Interval]:
    items = np.atleast_1d(struct)
    out = []
    for k, it in enumerate(items):
        where = f"AUDIO.{what}[{k}]"
        try:
            offs = np.atleast_1d(field(it, "OFFS", path, where)).astype(float)
        except (TypeError, ValueError):
            raise InputError(path, f"{what} interval OFFS is not numeric", where=where) from None
        if offs.size != 2:
            raise InputError(path, f"{what} interval has OFFS of size {offs.size}", where=where)
        out.append(Interval(float(offs[0]), float(offs[1]), str(field(it, "LABEL", path, where))))
    return out


def load_hprc(files: list[Path], cfg: ImportConfig) -> SessionData:
    """One speaker's ``.mat`` files as one session."""
    speaker = one_speaker(files)
    takes: list[TakeData] = []
    warnings: list[str] = []
    reps: dict[str | None, int] = {}
    labels_seen: set[str] = set()
    for f in files:
        el = read_hprc(f)
        audio = el["AUDIO"]
        sensors = [s for s in SENSOR_FDPS if s in el]
        if not sensors:
            raise InputError(f, f"no sensor among {', '.join(SENSOR_FDPS)}", fix="pass HPRC .mat files as distributed")
        labels_seen.update(sensors)
        rate = {number(field(el[s], "SRATE", f, s), f, f"{s}.SRATE") for s in sensors}
        if len(rate) != 1:
            raise InputError(f, f"sensor rates differ: {sorted(rate)}")
        sigs = [signal(field(el[s], "SIGNAL", f, s), f, f"{s}.SIGNAL", columns=3)[:, :3] for s in sensors]
        if len({len(x) for x in sigs}) != 1:
            raise InputError(f, "sensor SIGNALs differ in length", where=", ".join(sensors))
        xyz = np.stack(sigs, axis=1)
        markers = Markers(tuple(sensors), rate.pop(), xyz, str(f))
        sentence = str(getattr(audio, "SENTENCE", "") or "").strip()
        code = "hprc:" + re.sub(r"[^a-z0-9]+", " ", sentence.lower()).strip() if sentence else None
        reps[code] = reps.get(code, 0) + 1
        m = re.search(r"_R(\d{1,6})", f.stem)
        sr = number(field(audio, "SRATE", f, "AUDIO"), f, "AUDIO.SRATE")
        takes.append(make_take(
            f.stem, samples=signal(field(audio, "SIGNAL", f, "AUDIO"), f, "AUDIO.SIGNAL"), rate=int(sr),
            audio_path=str(f.resolve()),
            phones=_intervals(field(audio, "PHONES", f, "AUDIO"), f, "PHONES"),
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
