"""Phone and word labels: Praat TextGrids (long and short forms, UTF-8/UTF-16) and ``.lab`` files.

Readers return :class:`Intervals`; :func:`validate_tier` checks that a tier tiles its span
(no gaps or overlaps beyond a tolerance) and names the interval that does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, overload

from avdb.config import LIMITS, InputLimits
from avdb.corpus.files import check_file, read_text
from avdb.errors import InputError


@dataclass(frozen=True)
class Interval:
    start_s: float
    end_s: float
    label: str


@dataclass(frozen=True)
class LabelFile:
    """Tiers of one label file, by name, each a list of intervals in time order."""

    path: str
    tiers: dict[str, list[Interval]]

    @overload
    def tier(self, name: str, *, required: Literal[True] = ..., fix: str = ...) -> list[Interval]: ...
    @overload
    def tier(self, name: str, *, required: bool, fix: str = ...) -> list[Interval] | None: ...

    def tier(self, name: str, *, required: bool = True,
             fix: str = "set phone_tier in session.toml to one of them") -> list[Interval] | None:
        if name in self.tiers:
            return self.tiers[name]
        lowered = {k.lower(): k for k in self.tiers}
        if name.lower() in lowered:
            return self.tiers[lowered[name.lower()]]
        if not required:
            return None
        present = ", ".join(repr(k) for k in self.tiers) or "none"
        raise InputError(self.path, f"no tier named {name!r}; tiers present: {present}", fix=fix)


def read_textgrid(path: str | Path, *, limits: InputLimits = LIMITS) -> LabelFile:
    """Read a Praat TextGrid (long or short form, UTF-8 or UTF-16) with the ``textgrid`` package.

    Only a regular file within the label size limit is opened. Times are read at full precision
    (the package's default 10 µs rounding would merge short intervals); every time must be
    finite and ≥ 0, and a tier may hold at most ``limits.max_intervals`` intervals."""
    import textgrid

    check_file(path, limit=limits.max_label_bytes, what="TextGrid")
    tg = textgrid.TextGrid(strict=False)
    try:
        tg.read(str(path), round_digits=12, encoding=_textgrid_encoding(path))
    except ValueError as exc:
        if _is_number(str(exc)):   # the package's IntervalTier/TextGrid range checks
            raise InputError(path, f"an interval or tier lies outside its tier's or grid's xmin…xmax "
                             f"(at {str(exc)} s)", fix="open and re-save it in Praat") from None
        raise InputError(path, f"not a readable Praat TextGrid (ValueError: {_short(exc)})",
                         fix="open and re-save it in Praat") from None
    except Exception as exc:
        raise InputError(path, f"not a readable Praat TextGrid ({exc.__class__.__name__}: {_short(exc)})",
                         fix="open and re-save it in Praat") from None
    tiers: dict[str, list[Interval]] = {}
    for tier in tg.tiers:
        if tier.__class__.__name__ != "IntervalTier":
            continue
        name = str(tier.name)
        if len(tier.intervals) > limits.max_intervals:
            raise InputError(path, f"tier holds {len(tier.intervals)} intervals; the limit is {limits.max_intervals}",
                             where=f"tier {name!r}", fix="split the recording into shorter takes")
        ivs = [Interval(float(iv.minTime), float(iv.maxTime), str(iv.mark or "")) for iv in tier.intervals]
        check_times(str(path), name, ivs)
        tiers[name] = ivs
    return LabelFile(str(path), tiers)


def _textgrid_encoding(path) -> str:
    """UTF-16 with its byte-order mark, else UTF-8 (with or without one): the rule of
    :func:`avdb.corpus.files.decode_text`, told to the package (its own guess opens the file twice
    more, a third of its reading time)."""
    with open(path, "rb") as fh:
        return "utf-16" if fh.read(2) in (b"\xff\xfe", b"\xfe\xff") else "utf-8-sig"


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _short(exc: Exception) -> str:
    text = " ".join(str(exc).split())
    return text[:120] + ("…" if len(text) > 120 else "")


def check_times(path: str, tier: str, intervals: list[Interval]) -> None:
    """Every interval time is a finite number of seconds ≥ 0."""
    for i, iv in enumerate(intervals):
        for t in (iv.start_s, iv.end_s):
            if not math.isfinite(t) or t < 0:
                raise InputError(path, f"time {t!r} s is not a finite time ≥ 0",
                                 where=f"tier {tier!r}, interval {i + 1} ({iv.label[:20]!r})",
                                 fix="times are seconds from the start of the recording")


def read_lab(path: str | Path, *, tier: str = "phones", scale: float = 1.0,
             limits: InputLimits = LIMITS) -> LabelFile:
    """Read a ``start end label`` per line file (MOCHA/XRMB ``.lab``); times × ``scale`` → s."""
    out = []
    lines = read_text(path, limit=limits.max_label_bytes, what="label file", latin1=True).splitlines()
    for n, line in enumerate(lines, 1):
        parts = line.split()
        if not parts or parts[0].startswith("#"):
            continue
        if len(parts) < 3:
            raise InputError(path, "expected 'start end label'", where=f"line {n}")
        try:
            t0, t1 = float(parts[0]) * scale, float(parts[1]) * scale
        except ValueError:
            raise InputError(path, f"times are not numbers: {line.strip()!r}",
                             where=f"line {n}") from None
        out.append(Interval(t0, t1, " ".join(parts[2:])))
        if len(out) > limits.max_intervals:
            raise InputError(path, f"more than {limits.max_intervals} intervals", where=f"line {n}",
                             fix="split the recording into shorter takes")
    check_times(str(path), tier, out)
    return LabelFile(str(path), {tier: out})


def validate_tier(path: str, tier_name: str, intervals: list[Interval], *,
                  tolerance_s: float = 1e-4) -> None:
    """Intervals must be non-empty, increasing, and tile without gaps or overlaps."""
    if not intervals:
        raise InputError(path, "the phone tier is empty", where=f"tier {tier_name!r}",
                         fix="label the phones of this take")
    for i, iv in enumerate(intervals):
        where = f"tier {tier_name!r}, interval {i + 1} ({iv.label[:20]!r} {iv.start_s:.3f}–{iv.end_s:.3f} s)"
        if not iv.end_s > iv.start_s:
            raise InputError(path, "interval ends before it starts", where=where)
        if i:
            prev = intervals[i - 1]
            d = iv.start_s - prev.end_s
            if d > tolerance_s:
                raise InputError(path, f"gap of {d * 1000:.1f} ms after the previous interval",
                                 where=where, fix="close the gap (label it 'sil' if it is silence)")
            if d < -tolerance_s:
                raise InputError(path, f"overlaps the previous interval by {-d * 1000:.1f} ms",
                                 where=where, fix="move the boundary so intervals do not overlap")


def write_textgrid(path: str | Path, tiers: dict[str, list[Interval]], *, xmax: float) -> None:
    """Write a long-form UTF-8 TextGrid that Praat opens."""
    def q(s: str) -> str:
        return '"' + s.replace('"', '""') + '"'

    lines = ['File type = "ooTextFile"', 'Object class = "TextGrid"', "",
             "xmin = 0", f"xmax = {xmax:.6f}", "tiers? <exists>", f"size = {len(tiers)}", "item []:"]
    for k, (name, ivs) in enumerate(tiers.items(), 1):
        lines += [f"    item [{k}]:", '        class = "IntervalTier"', f"        name = {q(name)}",
                  "        xmin = 0", f"        xmax = {xmax:.6f}",
                  f"        intervals: size = {len(ivs)}"]
        for i, iv in enumerate(ivs, 1):
            lines += [f"        intervals [{i}]:", f"            xmin = {iv.start_s:.6f}",
                      f"            xmax = {iv.end_s:.6f}", f"            text = {q(iv.label)}"]
    from avdb.outputs import write_text

    write_text(path, "\n".join(lines) + "\n", encoding="utf-8")
