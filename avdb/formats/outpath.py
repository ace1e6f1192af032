"""Output paths: checks made before any work is done (so a bad ``-o`` fails in a second, not after
the whole synthesis or report has been computed). Files are written through
:func:`avdb.outputs.atomic_output`."""


from __future__ import annotations

import os
from pathlib import Path

from avdb.errors import InputError
from avdb.formats.suffixes import STREAM_SUFFIXES
from avdb.outputs import refuse_special


def check_output_file(path: str | os.PathLike, *, suffixes: tuple[str, ...] | None = STREAM_SUFFIXES) -> Path:
    """``path`` can be written as a new or replaced file: a known suffix (unless ``suffixes`` is
    None: the caller checked it), an existing writable folder around it, and not itself a folder.
    Raises :class:`InputError` naming the path."""
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in {x.lower() for x in suffixes}:
        raise InputError(p, f"unknown output type {p.suffix or '(none)'!r}",
                         fix=f"use a {', '.join(suffixes)} file name")
    refuse_special(p, example="out" + (suffixes or (".fap",))[0])
    check_output_parent(p)
    if p.exists() and not os.access(p, os.W_OK):
        raise InputError(p, "exists and is not writable", fix="remove it or write elsewhere")
    return p


def check_output_parent(path: str | os.PathLike) -> Path:
    """The folder ``path`` would be written in exists and is writable (:class:`InputError` naming
    ``path`` if not); returns the folder."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        what = "does not exist" if not parent.exists() else "is not a folder"
        raise InputError(p, f"the folder {str(parent)!r} {what}", fix="create it first, or write elsewhere")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(p, f"the folder {str(parent)!r} is not writable", fix="write elsewhere")
    return parent


def check_output_folder(path: str | os.PathLike, *, subfolders: tuple[str, ...] = ()) -> Path:
    """``path`` is (or can be made) a folder, as are its ``subfolders``; creates them."""
    p = Path(path)
    for folder in (p, *(p / s for s in subfolders)):
        if folder.exists() and not folder.is_dir():
            raise InputError(folder, "exists and is not a folder",
                             fix="remove or rename it, or pass another output folder")
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InputError(folder, f"cannot create the folder ({exc.strerror or exc})",
                             fix="pass another output folder") from None
    return p
