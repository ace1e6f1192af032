"""Corpus adapters for public articulography corpora (DESIGN.md §3.2).

Each adapter turns its corpus's files into the same :class:`avdb.corpus.session.SessionData`
that session folders give, plus the default FAPU (mm) for captures without the FDPs that define
them. ``detect_format`` picks the format of a path for ``--format auto``.
"""

from __future__ import annotations

from pathlib import Path

from avdb.config import ImportConfig
from avdb.errors import InputError

FORMATS = ("session", "hprc", "mocha", "xrmb")

# Default FAPU for captures without the FDPs that define them (mm, before /1024): an adult
# face's mouth-nose separation, mouth width, eye-nose separation and eye separation.
DEFAULT_FAPU_MM = {"MNS0": 30.0, "MW0": 50.0, "ENS0": 35.0, "ES0": 65.0}


def detect_format(path: Path) -> str:
    paths = [path] if path.is_file() else list(path.glob("*")) if path.is_dir() else []
    if path.is_dir() and (path / "session.toml").exists():
        return "session"
    suffixes = {p.suffix.lower() for p in paths}
    if ".mat" in suffixes:
        return "hprc"
    if ".ema" in suffixes:
        return "mocha"
    if ".txy" in suffixes:
        return "xrmb"
    if not path.exists():
        raise InputError(path, "no such file or folder")
    raise InputError(path, "cannot tell the format (no session.toml, .mat, .ema or .txy)",
                     fix="pass --format session|hprc|mocha|xrmb")


SUFFIXES = {"hprc": ".mat", "mocha": ".ema", "xrmb": ".txy"}


def speaker_of(path: Path) -> str:
    """The speaker of a corpus file: its name's first ``_`` field (``M01_B01_…``, ``fsew0_001``)."""
    return path.stem.split("_")[0]


def group_by_speaker(paths: list[Path], fmt: str) -> list[list[Path]]:
    """The corpus files under ``paths`` (files or folders), one list per speaker in first-seen
    order: each list is one session, however the files were given on the command line."""
    groups: dict[str, list[Path]] = {}
    for path in paths:
        files = sorted(p for p in path.iterdir() if p.suffix.lower() == SUFFIXES[fmt]) if path.is_dir() else [path]
        if not files:
            raise InputError(path, f"no {SUFFIXES[fmt]} files", fix=f"pass {fmt} {SUFFIXES[fmt]} files or their folder")
        for f in files:
            group = groups.setdefault(speaker_of(f), [])
            if f not in group:
                group.append(f)
    return list(groups.values())


def load(files: list[Path], fmt: str, cfg: ImportConfig):
    """One speaker's ``files`` of corpus ``fmt`` as a session, and the default FAPU (mm)."""
    if fmt == "hprc":
        from avdb.corpus.adapters.hprc import load_hprc as loader
    elif fmt == "mocha":
        from avdb.corpus.adapters.mocha import load_mocha as loader
    elif fmt == "xrmb":
        from avdb.corpus.adapters.xrmb import load_xrmb as loader
    else:
        raise InputError(files[0], f"unknown format {fmt!r}", fix=f"use one of {', '.join(FORMATS)}")
    return loader(files, cfg), DEFAULT_FAPU_MM
