"""Marker trajectory readers: TRC (Motion Analysis ASCII), C3D (``c3d`` package) and CSV.

Every reader returns :class:`Markers`: positions in millimetres in the capture's own axes, with
NaN where a marker was not seen. Writers for TRC and CSV are here too (the demo talker and tests).
"""

from __future__ import annotations

import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.config import LIMITS, InputLimits
from avdb.corpus.files import check_file, read_text
from avdb.errors import InputError

UNIT_SCALE = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "um": 0.001, "µm": 0.001}


@dataclass(frozen=True)
class Markers:
    """Marker trajectories of one take."""

    labels: tuple[str, ...]
    rate: float              # frames per second
    xyz: np.ndarray          # [shape=(n_frames, n_markers, 3)] mm, capture axes, NaN = missing
    path: str = ""

    @property
    def n_frames(self) -> int:
        return self.xyz.shape[0]

    @property
    def duration_s(self) -> float:
        return self.n_frames / self.rate

    def times(self) -> np.ndarray:
        return np.arange(self.n_frames) / self.rate

    def index(self, label: str) -> int:
        return self.labels.index(label)


def read_markers(path: str | Path, *, units: str = "mm") -> Markers:
    """Read a TRC, C3D or CSV file by its extension."""
    suffix = Path(path).suffix.lower()
    if suffix == ".trc":
        return read_trc(path)
    if suffix == ".c3d":
        return read_c3d(path)
    if suffix == ".csv":
        return read_csv(path, units=units)
    raise InputError(path, f"unknown marker file type {suffix!r}", fix="use .trc, .c3d or .csv")


def _scale(path, units: str) -> float:
    u = units.strip().lower()
    if u not in UNIT_SCALE:
        raise InputError(path, f"unknown length unit {units!r}", fix=f"use one of {sorted(UNIT_SCALE)}")
    return UNIT_SCALE[u]


def _fill_empty(body: str, sep: str) -> str:
    """Empty fields → ``nan`` (plain string replaces: fast on hour-long files)."""
    body = body.strip("\n")
    double = sep + sep
    while double in body:
        body = body.replace(double, f"{sep}nan{sep}")
    body = body.replace(f"{sep}\n", f"{sep}nan\n").replace(f"\n{sep}", f"\nnan{sep}")
    if body.endswith(sep):
        body += "nan"
    if body.startswith(sep):
        body = "nan" + body
    return body


def _first_line(exc: Exception) -> str:
    text = str(exc).strip().splitlines()
    return (text[0][:120] if text else exc.__class__.__name__)


def _bad_row(path, body: str, *, first_line: int, sep: str, columns: list[str], exc: Exception) -> InputError:
    """The error for a data block numpy could not read, naming the file line and the column of the
    first field that is not a number (numpy's own message counts data rows, not lines)."""
    for i, line in enumerate(body.replace("\r", "").split("\n")):
        if not line.strip():
            continue
        fields = line.split(sep)
        where = f"line {first_line + i}"
        if len(fields) < len(columns):
            return InputError(path, f"a data row of {len(fields)} fields, where the header names {len(columns)}",
                              where=where, fix="check the file is complete")
        for c, name in enumerate(columns):
            value = fields[c].strip()
            try:
                value and float(value)
            except ValueError:
                return InputError(path, f"{value[:20]!r} is not a number", where=f"{where}, column {c + 1} {name!r}",
                                  fix="missing values must be empty fields")
    return InputError(path, f"bad data row ({_first_line(exc)})", fix="check the file is complete")


def check_rate(path, rate: float, what: str, limits: InputLimits = LIMITS) -> None:
    """A frame rate is a finite number of frames per second in (0, ``limits.max_mocap_rate``]."""
    if not (np.isfinite(rate) and 0 < rate <= limits.max_mocap_rate):
        raise InputError(path, f"{what} {rate!r} is not a frame rate in (0, {limits.max_mocap_rate:g}] Hz",
                         fix="check the header of the capture")


def checked(m: Markers, limits: InputLimits = LIMITS) -> Markers:
    """Refuse infinite or absurd coordinates (|x| > ``limits.max_marker_abs_mm``); NaN stays missing.

    Applied by every marker reader, so nothing non-finite or out of range reaches the FAPs."""
    with np.errstate(invalid="ignore"):
        bad = np.isinf(m.xyz) | (np.abs(m.xyz) > limits.max_marker_abs_mm)
    if bad.any():
        f, k, a = np.argwhere(bad)[0]
        v = m.xyz[f, k, a]
        problem = ("non-finite marker value" if np.isinf(v) else
                   f"marker coordinate {v:.4g} mm is out of range (|x| ≤ {limits.max_marker_abs_mm:g} mm)")
        raise InputError(m.path, problem,
                         where=f"marker {m.labels[k]!r}, frame {f + 1}, axis {'xyz'[a]}",
                         fix="re-export the capture; missing values must be empty fields")
    return m


def read_trc(path: str | Path, *, limits: InputLimits = LIMITS) -> Markers:
    """Motion Analysis TRC: 5 header lines, then ``Frame# Time X1 Y1 Z1 …``; empty = missing."""
    text = read_text(path, limit=limits.max_mocap_bytes, what="marker file", latin1=True)
    lines = text.split("\n", 5)
    if len(lines) < 6 or not lines[0].startswith("PathFileType"):
        raise InputError(path, "not a TRC file (no PathFileType header)", where="line 1",
                         fix="export the capture as Motion Analysis .trc")
    keys = lines[1].split("\t")
    vals = lines[2].split("\t")
    header = {k.strip(): v.strip() for k, v in zip(keys, vals)}
    try:
        rate = float(header["DataRate"])
        n_markers = int(header["NumMarkers"])
    except (KeyError, ValueError, OverflowError):
        raise InputError(path, "header lacks DataRate/NumMarkers", where="line 2–3") from None
    check_rate(path, rate, "DataRate", limits)
    if not 1 <= n_markers <= limits.max_markers:
        raise InputError(path, f"NumMarkers={n_markers} is outside 1…{limits.max_markers}", where="line 3")
    scale = _scale(path, header.get("Units", "mm"))
    names = [s.strip() for s in lines[3].split("\t")[2:]]
    labels = tuple(n for n in names if n)
    if len(labels) != n_markers:
        raise InputError(path, f"{len(labels)} marker names for NumMarkers={n_markers}", where="line 4")
    body = _fill_empty(lines[5].replace("\r", ""), "\t")
    ncol = 2 + 3 * n_markers
    try:
        data = np.loadtxt(io.StringIO(body), delimiter="\t", usecols=range(ncol), ndmin=2)
    except (ValueError, IndexError) as exc:
        columns = ["Frame#", "Time", *(f"{lab} {a}" for lab in labels for a in "XYZ")]
        raise _bad_row(path, lines[5], first_line=6, sep="\t", columns=columns, exc=exc) from None
    if data.shape[0] == 0 or data.shape[1] != ncol:
        raise InputError(path, "no data rows", where="line 6", fix="export the whole take from the capture")
    declared = header.get("NumFrames", "")
    if declared.isdigit() and len(data) < int(declared):       # (more rows than declared: read as they are)
        raise InputError(path, f"the file ends early: its header declares NumFrames={declared}, and it holds "
                         f"{len(data)} frames", where="line 3", fix="it was cut short: copy it again, or export the "
                         "take again from the capture")
    xyz = data[:, 2:].reshape(len(data), n_markers, 3) * scale
    return checked(Markers(labels, rate, xyz, str(path)), limits)


def write_trc(path: str | Path, m: Markers) -> None:
    """Write ``m`` as TRC (mm, tab-separated, missing values as empty fields)."""
    n, k, _ = m.xyz.shape
    head = [f"PathFileType\t4\t(X/Y/Z)\t{Path(path).name}",
            "DataRate\tCameraRate\tNumFrames\tNumMarkers\tUnits\tOrigDataRate\tOrigDataStartFrame\tOrigNumFrames",
            f"{m.rate:.2f}\t{m.rate:.2f}\t{n}\t{k}\tmm\t{m.rate:.2f}\t1\t{n}",
            "Frame#\tTime\t" + "\t".join(f"{lab}\t\t" for lab in m.labels),
            "\t\t" + "\t".join(f"X{i}\tY{i}\tZ{i}" for i in range(1, k + 1)), ""]
    table = np.column_stack([np.arange(1, n + 1), np.arange(n) / m.rate, m.xyz.reshape(n, -1)])
    buf = io.StringIO()
    np.savetxt(buf, table, fmt=["%d", "%.5f"] + ["%.4f"] * (3 * k), delimiter="\t")
    body = buf.getvalue().replace("nan", "")
    Path(path).write_text("\n".join(head) + "\n" + body, encoding="utf-8")


def read_csv(path: str | Path, *, units: str = "mm", limits: InputLimits = LIMITS) -> Markers:
    """CSV: a ``time`` column then ``<label>_x,<label>_y,<label>_z``; empty fields are missing."""
    text = read_text(path, limit=limits.max_mocap_bytes, what="marker file", latin1=True)
    first, _, body = text.partition("\n")
    cols = [c.strip() for c in first.split(",")]
    if not cols or cols[0].lower() != "time" or (len(cols) - 1) % 3 or len(cols) < 4:
        raise InputError(path, "header must be 'time' then <label>_x,<label>_y,<label>_z",
                         where="line 1")
    labels = []
    for i in range(1, len(cols), 3):
        stem = cols[i][:-2]
        if not stem or [cols[i], cols[i + 1], cols[i + 2]] != [f"{stem}_x", f"{stem}_y", f"{stem}_z"]:
            raise InputError(path, f"columns {cols[i:i + 3]} are not one marker's _x,_y,_z",
                             where="line 1")
        labels.append(stem)
    if len(labels) > limits.max_markers:
        raise InputError(path, f"{len(labels)} markers; the limit is {limits.max_markers}", where="line 1")
    if len(set(labels)) != len(labels):
        raise InputError(path, "a marker's columns appear twice", where="line 1")
    scale = _scale(path, units)
    body = _fill_empty(body.replace("\r", ""), ",")
    if not body.strip():
        raise InputError(path, "no data rows", where="line 2", fix="export the whole take from the capture")
    try:
        data = np.loadtxt(io.StringIO(body), delimiter=",", ndmin=2, usecols=range(len(cols)))
    except (ValueError, IndexError) as exc:
        raise _bad_row(path, text.partition("\n")[2], first_line=2, sep=",", columns=cols, exc=exc) from None
    if data.shape[0] == 0 or data.shape[1] != len(cols):
        raise InputError(path, "no data rows", where="line 2", fix="export the whole take from the capture")
    t = data[:, 0]
    if len(t) < 2 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError(path, "time column must be finite and increase over at least 2 rows",
                         where="column 'time'")
    rate = float(np.round((len(t) - 1) / (t[-1] - t[0]), 3))
    check_rate(path, rate, "frame rate (from the time column)", limits)
    xyz = data[:, 1:].reshape(len(data), len(labels), 3) * scale
    return checked(Markers(tuple(labels), rate, xyz, str(path)), limits)


def write_csv(path: str | Path, m: Markers) -> None:
    n, k, _ = m.xyz.shape
    header = "time," + ",".join(f"{lab}_{a}" for lab in m.labels for a in "xyz")
    buf = io.StringIO()
    np.savetxt(buf, np.column_stack([m.times(), m.xyz.reshape(n, -1)]), fmt="%.6f", delimiter=",")
    Path(path).write_text(header + "\n" + buf.getvalue().replace("nan", ""), encoding="utf-8")


def read_c3d(path: str | Path, *, limits: InputLimits = LIMITS) -> Markers:
    """C3D through the ``c3d`` package; residual < 0 marks a missing point."""
    import c3d

    check_file(path, limit=limits.max_mocap_bytes, what="marker file")
    try:
        with open(path, "rb") as fh:
            reader = c3d.Reader(fh)
            labels = tuple(s.strip() for s in reader.point_labels)
            rate = float(reader.point_rate)
            units = reader.get("POINT:UNITS").string_value.strip() if reader.get("POINT:UNITS") else "mm"
            frames = [pts[:, :4].copy() for _, pts, _ in reader.read_frames()]
    except InputError:
        raise
    except Exception as exc:
        raise InputError(path, f"corrupt or unreadable C3D ({exc.__class__.__name__}: {exc})",
                         fix="re-export it from the capture software") from None
    if not frames:
        raise InputError(path, "C3D holds no frames")
    check_rate(path, rate, "POINT:RATE", limits)
    if not 1 <= len(labels) <= limits.max_markers or frames[0].shape[0] != len(labels):
        raise InputError(path, f"{len(labels)} point labels for {frames[0].shape[0]} points per frame",
                         where="POINT:LABELS")
    pts = np.stack(frames)
    xyz = pts[:, :, :3].astype(float)
    xyz[pts[:, :, 3] < 0] = np.nan
    return checked(Markers(labels, rate, xyz * _scale(path, units or "mm"), str(path)), limits)


def write_c3d(path: str | Path, m: Markers) -> None:
    import c3d

    w = c3d.Writer(point_rate=m.rate, point_scale=-1.0)
    w.set_point_labels(list(m.labels))
    frames = []
    for f in m.xyz:
        pts = np.zeros((len(m.labels), 5), dtype=np.float32)
        ok = np.all(np.isfinite(f), axis=1)
        pts[ok, :3] = f[ok]
        pts[~ok, 3] = -1
        frames.append((pts, np.zeros((0, 0), dtype=np.float32)))
    w.add_frames(frames)
    with open(path, "wb") as fh:
        w.write(fh)
