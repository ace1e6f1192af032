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


def load(path: Path, fmt: str, cfg: ImportConfig):
    if fmt == "hprc":
        from avdb.corpus.adapters.hprc import load_hprc as loader
    elif fmt == "mocha":
        from avdb.corpus.adapters.mocha import load_mocha as loader
    elif fmt == "xrmb":
        from avdb.corpus.adapters.xrmb import load_xrmb as loader
    else:
        raise InputError(path, f"unknown format {fmt!r}", fix=f"use one of {', '.join(FORMATS)}")
    return loader(path, cfg), DEFAULT_FAPU_MM
