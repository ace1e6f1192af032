"""Session folders (the native format, DESIGN.md §3.1): manifest parsing and full validation.

:func:`load_session` reads and validates *everything* of a session folder and returns a
:class:`SessionData` of numpy arrays; nothing is written anywhere. The importer only writes what
this function accepted.
"""

from __future__ import annotations

import hashlib
import math
import re
import tomllib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from avdb.config import LIMITS, SPLITS, FapConfig, ImportConfig, InputLimits
from avdb.corpus.audio import Audio, read_wav
from avdb.corpus.files import exists, read_text
from avdb.corpus.labels import Interval, LabelFile, read_textgrid, validate_tier
from avdb.corpus.mocap import UNIT_SCALE, Markers, read_markers
from avdb.corpus.phones import avdb_phone, is_vowel, phone_class
from avdb.errors import InputError
from avdb.mpeg4 import FAP_FDPS  # noqa: F401  (the FDPs of the paper's 15 FAPs; tests import it from here)

MOCAP_SUFFIXES = (".trc", ".c3d", ".csv")
AXIS_NAMES = ("x", "y", "z")
SESSION_KEYS = {"speaker", "name", "units", "axes", "neutral", "phone_tier", "word_tier",
                "markers", "head", "fapu", "max_gap", "lowpass_hz", "format"}
# session.toml keys that say how features are computed, not what the files hold: an adapter
# session's content hash leaves them out (adding one never makes a stored session look changed)
FEATURIZE_KEYS = ("lowpass_hz",)
_SAFE_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.\- ]{0,127}$")


def check_name(name: str, *, what: str, path) -> str:
    """Names from files are data: no path separators, no '..', no control characters."""
    if not isinstance(name, str) or not _SAFE_NAME.fullmatch(name) or ".." in name:
        raise InputError(path, f"{what} name {name!r} is not allowed",
                         fix="use letters, digits, '_', '-', '.' and spaces only (no '/', '..' "
                             "or control characters)")
    return name


@dataclass(frozen=True)
class SessionSpec:
    """``session.toml`` as parsed and checked."""

    folder: Path
    name: str
    speaker: str
    units: str = "mm"
    axes: tuple[str, str, str] = ("x", "y", "z")
    neutral: str = "silence"
    phone_tier: str = "phones"
    word_tier: str = "words"
    markers: dict[str, str] = field(default_factory=dict)   # FDP id → marker label
    head: tuple[str, ...] = ()
    fapu: dict[str, float] = field(default_factory=dict)    # MNS0/MW0/ENS0/ES0 in `units`
    max_gap: int = ImportConfig.max_gap
    lowpass_hz: float = FapConfig.lowpass_hz   # marker low-pass before FAP extraction (0 = off)
    format: str = "session"
    captured_axes: str = "xyz"   # MPEG-4 axes the capture measures ("yz" for midsagittal EMA)
    phone_map: str = ""          # a corpus symbol map applied before normalising ("mocha", "xrmb")
    files: tuple[str, ...] = ()  # adapters: the corpus files of this session (absolute paths)

    def to_json_dict(self) -> dict:
        return {"name": self.name, "speaker": self.speaker, "units": self.units,
                "axes": list(self.axes), "neutral": self.neutral, "phone_tier": self.phone_tier,
                "markers": self.markers, "head": list(self.head), "fapu": self.fapu,
                "max_gap": self.max_gap, "lowpass_hz": self.lowpass_hz, "format": self.format, "captured_axes": self.captured_axes, "phone_map": self.phone_map}


@dataclass(frozen=True)
class TakeData:
    """One validated take: audio, labels and (gap-filled) markers."""

    name: str
    audio: Audio
    audio_path: str
    phones: list[Interval]
    words: list[Interval]
    markers: Markers                 # gaps filled; NaN only for markers not mapped
    gaps_filled: int
    content_hash: str
    sentence: str | None = None
    repetition: int | None = None
    text: str | None = None
    split: str = "none"
    label_source: str = "textgrid"   # where the phones came from: 'textgrid' (the files) | 'aligned' (avdb)


@dataclass(frozen=True)
class SessionData:
    spec: SessionSpec
    takes: list[TakeData]
    content_hash: str
    warnings: tuple[str, ...] = ()


def parse_axes(value, path) -> tuple[str, str, str]:
    if (not isinstance(value, list) or len(value) != 3
            or not all(isinstance(a, str) and re.fullmatch(r"[+-]?[xyz]", a) for a in value)
            or len({a[-1] for a in value}) != 3):
        raise InputError(path, f"axes = {value!r} is not a signed permutation of x, y, z",
                         where="key 'axes'", fix='e.g. axes = ["-y", "z", "x"]')
    return tuple(a if a[0] in "+-" else "+" + a for a in value)


def _str(data: dict, key: str, default: str, path) -> str:
    v = data.get(key, default)
    if not isinstance(v, str):
        raise InputError(path, f"{key} = {v!r} is not a string", where=f"key {key!r}",
                         fix=f'write it in quotes, e.g. {key} = "{default or "name"}"')
    return v


def _fapu_value(key: str, v, path) -> float:
    ok = isinstance(v, (int, float)) and not isinstance(v, bool)
    if not ok or not (math.isfinite(v) and 0 < v <= 10_000):
        raise InputError(path, f"[fapu] {key} = {v!r} is not a distance in (0, 10000] (session units)",
                         where="[fapu]", fix=f"give {key} as a positive number, e.g. {key} = 30.0, or omit it")
    return float(v)


def _max_gap(data: dict, default: int, path, limits: InputLimits) -> int:
    v = data.get("max_gap", default)
    if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= limits.max_gap_frames:
        raise InputError(path, f"max_gap = {v!r} is not a whole number of frames in 0…{limits.max_gap_frames}",
                         where="key 'max_gap'", fix="e.g. max_gap = 10")
    return v


def _lowpass(data: dict, path) -> float:
    v = data.get("lowpass_hz", FapConfig.lowpass_hz)
    if isinstance(v, bool) or not isinstance(v, int | float) or not (math.isfinite(v) and 0 <= v <= 1000):
        raise InputError(path, f"lowpass_hz = {v!r} is not a cut-off frequency in 0…1000 Hz",
                         where="key 'lowpass_hz'", fix="e.g. lowpass_hz = 12, or 0 to keep the markers unfiltered")
    return float(v)


def read_spec(folder: Path, cfg: ImportConfig = ImportConfig(), limits: InputLimits = LIMITS) -> SessionSpec:
    path = folder / "session.toml"
    if not exists(path):
        raise InputError(folder, "no session.toml in this folder",
                         fix="add one (see README: session folders), or pass --format hprc|mocha|xrmb")
    text = read_text(path, limit=limits.max_text_bytes, what="session.toml",
                     fix="it holds settings only: check what was written into it")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML ({exc})") from None
    unknown = sorted(set(data) - SESSION_KEYS)
    if unknown:
        raise InputError(path, f"unknown key(s) {', '.join(unknown)}",
                         fix=f"known keys: {', '.join(sorted(SESSION_KEYS))}")
    if "speaker" not in data:
        raise InputError(path, "missing key 'speaker'", fix='add speaker = "<name>"')
    fmt = _str(data, "format", "session", path)
    if fmt != "session":
        raise InputError(path, f"format = {fmt!r}: a session folder is format \"session\"",
                         where="key 'format'",
                         fix=f"remove the key; import {fmt} corpus files with --format {fmt}")
    units = _str(data, "units", "mm", path)
    if units.strip().lower() not in UNIT_SCALE:
        raise InputError(path, f"units = {units!r} is not a length unit", where="key 'units'",
                         fix=f"use one of {', '.join(UNIT_SCALE)}")
    markers = data.get("markers", {})
    if not isinstance(markers, dict) or not all(isinstance(v, str) for v in markers.values()):
        raise InputError(path, "[markers] must map FDP ids to marker labels", where="[markers]")
    if not set(markers) & set(FAP_FDPS):
        raise InputError(path, "[markers] maps none of the FDPs the 15 FAPs are measured at "
                         f"({', '.join(FAP_FDPS)})", where="[markers]",
                         fix='map them to your marker labels, e.g. "8.1" = "LIP_TOP"')
    if len(markers) > limits.max_markers:
        raise InputError(path, f"[markers] maps {len(markers)} FDPs; the limit is {limits.max_markers}",
                         where="[markers]")
    head = data.get("head", [])
    if not isinstance(head, list) or not all(isinstance(h, str) for h in head):
        raise InputError(path, f"head = {head!r} is not a list of marker labels", where="key 'head'",
                         fix='e.g. head = ["HEAD_1", "HEAD_2", "HEAD_3"]')
    if len(head) > limits.max_markers:
        raise InputError(path, f"head lists {len(head)} markers; the limit is {limits.max_markers}",
                         where="key 'head'", fix="list the 5 rigid head markers")
    if head and len(head) < 3:
        raise InputError(path, f"head lists {len(head)} markers; at least 3 are needed",
                         where="key 'head'", fix="list the 5 rigid head markers, or omit head")
    fapu = data.get("fapu", {})
    if not isinstance(fapu, dict):
        raise InputError(path, f"fapu = {fapu!r} is not a table", where="key 'fapu'",
                         fix="write a [fapu] table with MNS0, MW0, ENS0, ES0")
    bad = sorted(set(fapu) - {"MNS0", "MW0", "ENS0", "ES0"})
    if bad:
        raise InputError(path, f"unknown [fapu] key(s) {', '.join(bad)}", where="[fapu]",
                         fix="use MNS0, MW0, ENS0, ES0")
    fapu = {k: _fapu_value(k, v, path) for k, v in fapu.items()}
    name = _str(data, "name", folder.resolve().name, path)
    return SessionSpec(
        folder=folder, name=check_name(name, what="session", path=path),
        speaker=check_name(_str(data, "speaker", "", path), what="speaker", path=path),
        units=units, axes=parse_axes(data.get("axes", ["x", "y", "z"]), path),
        neutral=_str(data, "neutral", "silence", path), phone_tier=_str(data, "phone_tier", "phones", path),
        word_tier=_str(data, "word_tier", "words", path), markers={str(k): v for k, v in markers.items()},
        head=tuple(head), fapu=fapu, max_gap=_max_gap(data, cfg.max_gap, path, limits),
        lowpass_hz=_lowpass(data, path), format=fmt)


def read_takes_tsv(folder: Path, limits: InputLimits = LIMITS) -> dict[str, dict]:
    """Optional ``takes.tsv``: take, sentence, repetition, text, split (header row)."""
    path = folder / "takes.tsv"
    if not exists(path):
        return {}
    fix = "first line: take<TAB>sentence<TAB>repetition<TAB>text<TAB>split"
    text = read_text(path, limit=limits.max_text_bytes, what="takes.tsv",
                     fix="it holds one short row per take: check what was written into it")
    numbered = [(n, ln) for n, ln in enumerate(text.splitlines(), 1) if ln.strip()]
    if not numbered:
        raise InputError(path, "takes.tsv is empty", fix=f"{fix}, or delete the file")
    header = [h.strip() for h in numbered[0][1].split("\t")]
    if "take" not in header:
        raise InputError(path, "header has no 'take' column", where=f"line {numbered[0][0]}", fix=fix)
    rows = {}
    line_of: dict[str, int] = {}
    for n, line in numbered[1:]:
        row: dict[str, Any] = dict(zip(header, (c.strip() for c in line.split("\t"))))
        if not row.get("take"):
            raise InputError(path, "row has no take name", where=f"line {n}", fix="fill the 'take' column")
        if row["take"] in line_of:          # (the last row won, silently)
            raise InputError(path, f"take {row['take']!r} has a row already, on line {line_of[row['take']]}",
                             where=f"line {n}", fix="keep one row per take")
        line_of[row["take"]] = n
        if row.get("split", "none") not in SPLITS:
            raise InputError(path, f"split {row['split']!r} is not one of {', '.join(SPLITS)}",
                             where=f"line {n}")
        if row.get("repetition"):
            rep = row["repetition"]
            if not re.fullmatch(r"[0-9]{1,9}", rep) or not 1 <= int(rep) <= limits.max_repetition:
                raise InputError(path, f"repetition {rep!r} is not a whole number in 1…{limits.max_repetition}",
                                 where=f"line {n}") from None
            row["repetition"] = int(rep)
        rows[row["take"]] = row
    return rows


def file_hash(*paths: Path) -> str:
    h = hashlib.sha256()
    for p in paths:
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def fill_gaps(m: Markers, needed: list[str], *, max_gap: int) -> tuple[Markers, int]:
    """Linearly interpolate missing runs of ≤ ``max_gap`` frames of the ``needed`` markers.

    Runs at the ends are held at the nearest seen value. Longer runs, non-finite values and
    markers never seen are :class:`InputError` naming the marker and frames.
    """
    xyz = m.xyz.copy()
    if np.isinf(xyz).any():
        f, k, _ = np.argwhere(np.isinf(xyz))[0]
        raise InputError(m.path, "non-finite marker value", where=f"marker {m.labels[k]!r}, frame {f + 1}",
                         fix="re-export the capture; missing values must be empty fields")
    filled = 0
    for label in needed:
        k = m.index(label)
        miss = np.isnan(xyz[:, k, :]).any(axis=1)
        if not miss.any():
            continue
        if miss.all():
            raise InputError(m.path, "marker is never seen", where=f"marker {label!r}",
                             fix="check the [markers] map in session.toml")
        edges = np.diff(np.concatenate([[0], miss.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
        longest = int(np.argmax(ends - starts))
        if ends[longest] - starts[longest] > max_gap:
            raise InputError(
                m.path, f"gap of {ends[longest] - starts[longest]} frames is longer than "
                f"max_gap={max_gap}", where=f"marker {label!r}, frames {starts[longest] + 1}–{ends[longest]}",
                fix="fill the gap in the capture software, or raise max_gap in session.toml")
        seen = np.flatnonzero(~miss)
        for a in range(3):
            xyz[miss, k, a] = np.interp(np.flatnonzero(miss), seen, xyz[seen, k, a])
        filled += int(miss.sum())
    return Markers(m.labels, m.rate, xyz, m.path), filled


def find_takes(folder: Path, listed: dict[str, dict]) -> list[str]:
    names = sorted(p.stem for p in folder.glob("*.wav"))
    for t in listed:
        if t not in names:
            raise InputError(folder / "takes.tsv", f"take {t!r} has no {t}.wav", fix="add the file or the row")
    if not names:
        raise InputError(folder, "no .wav takes in this session folder")
    return names


def load_take(spec: SessionSpec, name: str, meta: dict, cfg: ImportConfig, *,
              require_labels: bool = True) -> TakeData:
    """One take; without ``require_labels`` a take with no TextGrid gets no phones (to be aligned)."""
    folder = spec.folder
    check_name(name, what="take", path=folder / f"{name}.wav")
    wav = folder / f"{name}.wav"
    tg_path = folder / f"{name}.TextGrid"
    if not tg_path.exists() and require_labels:
        raise InputError(wav, f"no label file {name}.TextGrid beside it",
                         fix="add the TextGrid, or pass --align to label it from its text in takes.tsv")
    mocap_path = next((folder / f"{name}{s}" for s in MOCAP_SUFFIXES if (folder / f"{name}{s}").exists()), None)
    if mocap_path is None:
        raise InputError(wav, f"no marker file {name}.trc/.c3d/.csv beside it", fix="add the capture")
    audio = read_wav(wav)
    phones: list[Interval] = []
    words: list[Interval] = []
    if tg_path.exists():
        labels = read_textgrid(tg_path)
        phones = labels.tier(spec.phone_tier)
        validate_tier(str(tg_path), spec.phone_tier, phones, tolerance_s=cfg.tolerance_s)
        words = labels.tier(spec.word_tier, required=False) or []
    markers = read_markers(mocap_path, units=spec.units)
    if phones:                     # a take to be labelled by --align has none yet
        check_labels_end(str(tg_path), spec.phone_tier, phones, audio.duration_s, cfg,
                         wav=str(wav), mocap_s=markers.duration_s)
        spoken = sum(avdb_phone(iv.label, spec.phone_map, spoken_noise="spn") != "sil" for iv in phones)
        if spoken and not np.any(audio.samples):       # (imported as units with no sound to match)
            raise InputError(wav, f"the audio is digital silence (every sample 0), but {tg_path.name} labels "
                             f"{spoken} phones", fix="export the microphone's track again (a muted or wrong "
                             "channel?)")
    needed = list(dict.fromkeys(list(spec.markers.values()) + list(spec.head)))
    for label in needed:
        if label not in markers.labels:
            raise InputError(mocap_path, f"marker {label!r} named in session.toml is not in the file",
                             where="[markers]" if label in spec.markers.values() else "head",
                             fix=f"markers present: {', '.join(markers.labels)}")
    check_mocap_length(str(mocap_path), markers.duration_s, audio.duration_s, cfg)
    markers, filled = fill_gaps(markers, needed, max_gap=spec.max_gap)
    rep = meta.get("repetition")
    return TakeData(name=name, audio=audio, audio_path=str(wav.resolve()), phones=phones, words=words,
                    markers=markers, gaps_filled=filled,
                    content_hash=file_hash(*(p for p in (wav, tg_path, mocap_path) if p.exists())),
                    sentence=meta.get("sentence") or None, repetition=rep if rep != "" else None,
                    text=meta.get("text") or None, split=meta.get("split") or "none")


def check_labels_end(path: str, tier: str, phones: list[Interval], duration_s: float,
                     cfg: ImportConfig, *, wav: str | None = None, mocap_s: float | None = None) -> None:
    """Labels may not end past the audio. When the motion capture runs as long as the labels,
    the WAV is the odd one out (truncated): the message names the WAV, else the label file."""
    end = phones[-1].end_s
    if end <= duration_s + cfg.label_overrun_s:
        return
    if wav is not None and mocap_s is not None and mocap_s >= end - cfg.label_overrun_s:
        raise InputError(wav, f"audio ({duration_s:.3f} s) is shorter than its labels (ending at {end:.3f} s "
                         f"in {Path(path).name}) and its motion capture ({mocap_s:.3f} s)",
                         fix="the WAV looks truncated: copy or export it again")
    raise InputError(path, f"labels end at {end:.3f} s, past the audio end "
                     f"({duration_s:.3f} s)", where=f"tier {tier!r}, interval {len(phones)}",
                     fix="align the labels to this recording")


def check_mocap_length(path: str, mocap_s: float, audio_s: float, cfg: ImportConfig) -> None:
    """Motion capture must cover the audio, and not run far past it."""
    if mocap_s < audio_s - cfg.mocap_short_s:
        raise InputError(path, f"mocap ({mocap_s:.2f} s) is shorter than the audio "
                         f"({audio_s:.2f} s)", fix="export the whole take from the capture")
    if mocap_s > audio_s + cfg.mocap_long_s:
        raise InputError(path, f"mocap ({mocap_s:.2f} s) runs {mocap_s - audio_s:.2f} s past the audio "
                         f"({audio_s:.2f} s; at most {cfg.mocap_long_s:g} s allowed)",
                         fix="trim the capture to the take, or check it belongs to this recording")


def check_rates(takes: list[TakeData], what: str = "mocap") -> None:
    """All takes of a session share one mocap frame rate and one source audio rate."""
    for attr, label in (("markers", "mocap frame rate"), ("audio", "audio sample rate")):
        get = (lambda t: t.markers.rate) if attr == "markers" else (lambda t: t.audio.source_rate)
        first = takes[0]
        for t in takes[1:]:
            if abs(get(t) - get(first)) > 1e-6:
                path = t.markers.path if attr == "markers" else t.audio_path
                raise InputError(path, f"{label} {get(t):g} differs from {get(first):g} in take "
                                 f"{first.name!r} of the same session",
                                 fix="resample it to the session's rate, or import it as its own session")


PARALLEL_TAKES = 24     # sessions of at least this many takes are read by worker processes


def _load_take(args: tuple) -> TakeData:
    spec, name, meta, cfg, require_labels = args
    return load_take(spec, name, meta, cfg, require_labels=require_labels)


def read_takes(spec: SessionSpec, names: list[str], listed: dict, cfg: ImportConfig, *,
               require_labels: bool = True, progress: Callable[[int, int], None] | None = None) -> list[TakeData]:
    """Every take of ``names``, in order; the first problem in that order is the one raised.

    Parsing holds the GIL, so a session of :data:`PARALLEL_TAKES` takes or more is read by up to
    two worker processes (``corpus/workers.py``; 1.4 s → 0.9 s for 207 takes); a crashed worker,
    or a system where none can start, means the takes are read here instead."""
    from concurrent.futures.process import BrokenProcessPool

    from avdb.corpus.workers import cores, drop, pool_map

    jobs = [(spec, n, listed.get(n, {}), cfg, require_labels) for n in names]
    takes: list[TakeData] = []
    workers = min(2, cores())
    if len(jobs) >= PARALLEL_TAKES and workers > 1:
        try:
            for take in pool_map("takes", _load_take, jobs, workers=workers, preload=(__name__,), chunksize=8):
                takes.append(take)
                if progress:
                    progress(len(takes), len(jobs))
            return takes
        except (BrokenProcessPool, OSError):    # a worker died, or none could start (no forkserver)
            drop("takes")
            takes = []
    for job in jobs:
        takes.append(_load_take(job))
        if progress:
            progress(len(takes), len(jobs))
    return takes


def load_session(folder: str | Path, cfg: ImportConfig = ImportConfig(), *,
                 progress: Callable[[int, int], None] | None = None,
                 require_labels: bool = True) -> SessionData:
    """Read and validate a whole session folder; raises :class:`InputError` on the first problem.

    ``progress(done, total)`` is called after each take (for a progress bar). Without
    ``require_labels`` takes may lack a TextGrid (``avdb import --align`` labels them)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(folder, "not a folder", fix="pass a session folder")
    spec = read_spec(folder, cfg)
    listed = read_takes_tsv(folder)
    names = find_takes(folder, listed)
    if progress:
        progress(0, len(names))
    takes = read_takes(spec, names, listed, cfg, require_labels=require_labels, progress=progress)
    check_rates(takes)
    if spec.neutral not in ("silence", "silence-per-take") and spec.neutral not in {t.name for t in takes}:
        raise InputError(folder / "session.toml", f"neutral take {spec.neutral!r} is not in the session",
                         where="key 'neutral'", fix="name a take, or use \"silence\"")
    h = hashlib.sha256((folder / "session.toml").read_bytes())
    if (folder / "takes.tsv").exists():
        h.update((folder / "takes.tsv").read_bytes())
    for t in takes:
        h.update(t.content_hash.encode())
    return SessionData(spec, takes, h.hexdigest())


def phone_rows(phones: list[Interval], phone_map: str = "") -> list[tuple[str, str, str, bool, float, float]]:
    """(label, phone, class, is_vowel, start_s, end_s) per interval; label as in the file."""
    out = []
    for iv in phones:
        p = avdb_phone(iv.label, phone_map, spoken_noise="spn")
        out.append((iv.label, p, phone_class(p), is_vowel(p), iv.start_s, iv.end_s))
    return out


__all__ = ["SessionSpec", "SessionData", "TakeData", "load_session", "LabelFile", "phone_rows"]
