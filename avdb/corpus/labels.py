"""Phone and word labels: Praat TextGrids (long and short forms, UTF-8/UTF-16) and ``.lab`` files.

Readers return :class:`Intervals`; :func:`validate_tier` checks that a tier tiles its span
(no gaps or overlaps beyond a tolerance) and names the interval that does not.
"""

from __future__ import annotations

import math
import re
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
        _refuse_cut_short(path, limits=limits)
        raise InputError(path, f"not a readable Praat TextGrid (ValueError: {_short(exc)})",
                         fix="open and re-save it in Praat") from None
    except Exception as exc:
        _refuse_cut_short(path, limits=limits)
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


_DECLARED = re.compile(r"^\s*(intervals|points): size = (\d+)\s*$")
_ENTRY = re.compile(r"^\s*(intervals|points) \[\d+\]:?\s*$")
_ENTRY_LAST = re.compile(r"^\s*(text|mark) = ")


def _refuse_cut_short(path, *, limits: InputLimits) -> None:
    cut = _cut_short(path, limits=limits)
    if cut is not None:
        what, last_line = cut
        raise InputError(path, f"the file ends early: {what}", where=f"line {last_line}, its last",
                         fix="it was cut short: copy it again, or re-save it from Praat")


def _cut_short(path, *, limits: InputLimits) -> tuple[str, int] | None:
    """For a long-form TextGrid the package could not read: (what is missing, the file's line
    count) when the file holds fewer tiers, intervals or points than its own header declares, or
    its last entry lacks its label line; else None (some other fault, or the short form)."""
    text = read_text(path, limit=limits.max_label_bytes, what="TextGrid")
    lines = text.splitlines()
    m = re.search(r"^\s*size = (\d+)\s*$", text, flags=re.M)
    short_form = any(ln.strip() in ("<exists>", '"IntervalTier"', '"TextTier"') for ln in lines)
    if short_form:
        return None
    if text.lstrip("\ufeff").startswith('File type = "ooTextFile"') and "item [" not in text:
        return "its header stops before the first tier", len(lines)
    if m is None or "item [" not in text:
        return None
    tiers: list[list] = []                 # [name, kind, declared, held, last entry complete]
    for line in lines:
        if (d := _DECLARED.match(line)) and tiers:
            tiers[-1][1:4] = [d.group(1), int(d.group(2)), 0]
        elif re.match(r"^\s*item \[\d+\]:\s*$", line):
            tiers.append(["?", "intervals", -1, 0, True])
        elif (n := re.match(r'^\s*name = "(.*)"\s*$', line)) and tiers:
            tiers[-1][0] = n.group(1)
        elif _ENTRY.match(line) and tiers:
            tiers[-1][3] += 1
            tiers[-1][4] = False
        elif _ENTRY_LAST.match(line) and tiers:
            tiers[-1][4] = True
    declared = int(m.group(1))
    if not tiers:
        return (f"the header declares {declared} tiers, and the file holds 0", len(lines)) if declared else None
    name, kind, size, held, complete = tiers[-1]
    tier = f"tier {name!r}" if name != "?" else f"tier {len(tiers)}"
    if size >= 0 and (held < size or not complete):
        return f"{tier} declares {size} {kind}, and the file holds {held - (not complete)} of them whole", len(lines)
    if size < 0:
        return f"{tier} stops before its {kind} count", len(lines)
    if len(tiers) < declared:
        return f"the header declares {declared} tiers, and the file holds {len(tiers)}", len(lines)
    return None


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
            pair = (f"tier {tier_name!r}, between interval {i} ({prev.label[:20]!r} ends {prev.end_s:.3f} s) "
                    f"and interval {i + 1} ({iv.label[:20]!r} starts {iv.start_s:.3f} s)")
            if d > tolerance_s:
                raise InputError(path, f"gap of {d * 1000:.1f} ms after the previous interval",
                                 where=pair, fix="close the gap (label it 'sil' if it is silence)")
            if d < -tolerance_s:
                raise InputError(path, f"overlaps the previous interval by {-d * 1000:.1f} ms",
                                 where=pair, fix="move the boundary so intervals do not overlap")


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
