"""The one way every output file is written (the bottom of the house: any layer may use it).

:func:`atomic_output`: a writer writes a new temporary file in the output's own folder
(``.<name>.<pid>-<random>.tmp<suffix>``), which is renamed over the output only once it is complete.
A failure — a full disk, a read-only folder, a folder where the file should be, an exception in the
writer — removes the temporary file and leaves the output as it was (absent, or the old file), and
is one :class:`InputError` naming the output. A kill (``kill -9``) cannot clean up after itself: the
hidden temporary file it leaves is removed by the next write into that folder (its process is gone).
An output path that is a symbolic link, or anything but a regular file, is refused: avdb never writes
through a link.
"""

from __future__ import annotations

import errno
import os
import re
import stat
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from avdb.errors import InputError


def refuse_special(path: Path, *, example: str = "out.fap") -> None:
    """An :class:`InputError` if ``path`` exists as a folder, a symbolic link (dangling or not) or
    anything but a regular file: an output replaces a regular file only."""
    try:
        st = os.lstat(path)
    except FileNotFoundError:
        return
    except OSError:
        return                        # (an unreadable folder around it is reported by the write)
    if stat.S_ISLNK(st.st_mode):
        raise InputError(path, "is a symbolic link; avdb does not write through links",
                         fix="remove the link, or give another file name")
    if stat.S_ISDIR(st.st_mode):
        raise InputError(path, "is a folder", fix=f"give a file name, e.g. {example}")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(path, "exists and is not a regular file", fix="remove it, or give another file name")


def refuse_reads(path: str | os.PathLike, reads: dict[str, str | os.PathLike | None]) -> None:
    """An :class:`InputError` if the output ``path`` is one of the files the command reads
    (``reads``: what each is → its path, e.g. ``{"the store": db, "the recording": wav}``): writing
    it would destroy the input (the store, too, is only a file to ``open``)."""
    p = Path(path)
    for what, q in reads.items():
        if q is None or str(q) == "-":
            continue
        for other in (Path(q), Path(f"{q}.wal")) if what == "the store" else (Path(q),):
            try:
                same = p.exists() and other.exists() and os.path.samefile(p, other)
            except OSError:
                same = False
            if same:
                raise InputError(p, f"is {what} this command reads ({other}); writing it would destroy it",
                                 fix="give the output another file name")


def write_error(path: Path, exc: OSError) -> InputError:
    """The one-line :class:`InputError` of an output ``path`` that could not be written."""
    parent = str(path.parent) if str(path.parent) else "."
    code = exc.errno
    if code in (errno.ENOSPC, errno.EDQUOT):
        return InputError(path, "cannot be written: the disk is full", fix="free some space, or write elsewhere")
    if code == errno.EFBIG:
        return InputError(path, "cannot be written: the file is larger than the disk or a file-size limit allows",
                          fix="free some space, or write elsewhere")
    if code in (errno.EACCES, errno.EPERM, errno.EROFS):
        return InputError(path, f"cannot be written: the folder {parent!r} is not writable", fix="write elsewhere")
    if code == errno.EISDIR:
        return InputError(path, "is a folder", fix="give a file name")
    if code in (errno.ENOENT, errno.ENOTDIR):
        return InputError(path, f"cannot be written: the folder {parent!r} does not exist",
                          fix="create it first, or write elsewhere")
    return InputError(path, f"cannot be written ({exc.strerror or exc})", fix="write elsewhere")


_SWEPT: set[str] = set()
_TMP = re.compile(r"\.(?P<name>.+)\.(?P<pid>\d+)-[0-9a-f]{8}\.tmp[^/]*")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError, ValueError):
        return True
    return True


def sweep_stale(folder: Path) -> int:
    """Remove the temporary files of killed writers in ``folder`` (once per folder and process);
    returns how many."""
    key = os.path.abspath(folder)
    if key in _SWEPT:
        return 0
    _SWEPT.add(key)
    n = 0
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return 0
    for e in entries:
        m = _TMP.fullmatch(e.name)
        if m is None or int(m["pid"]) == os.getpid() or _alive(int(m["pid"])):
            continue
        try:
            if e.is_file(follow_symlinks=False):
                os.unlink(e.path)
                n += 1
        except OSError:
            pass
    return n


@contextmanager
def atomic_output(path: str | os.PathLike) -> Iterator[Path]:
    """Yields a new, empty temporary file beside ``path`` for a writer to write (by name); renames it
    to ``path`` when the block ends normally, removes it when it does not. An :class:`OSError` (of
    the block or the rename) becomes one :class:`InputError` naming ``path``; other exceptions pass
    unchanged (after the clean-up). Refuses a ``path`` that is a link, a folder or not a regular file.

    Example::

        with atomic_output("x.fap") as tmp:
            tmp.write_text(text, encoding="ascii")
    """
    p = Path(path)
    refuse_special(p)
    folder = p.parent if str(p.parent) else Path(".")
    sweep_stale(folder)
    tmp = folder / f".{p.name}.{os.getpid()}-{os.urandom(4).hex()}.tmp{p.suffix}"
    try:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o666)
        os.close(fd)
    except OSError as exc:
        raise write_error(p, exc) from None
    try:
        yield tmp
        refuse_special(p)                     # (made a link or a folder while we wrote)
        os.replace(tmp, p)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError):
            raise write_error(p, exc) from None
        raise


def write_text(path: str | os.PathLike, text: str, *, encoding: str = "utf-8") -> None:
    """``path`` holds ``text`` (written by :func:`atomic_output`)."""
    with atomic_output(path) as tmp:
        with open(tmp, "w", encoding=encoding) as f:
            f.write(text)


def write_bytes(path: str | os.PathLike, data: bytes) -> None:
    """``path`` holds ``data`` (written by :func:`atomic_output`)."""
    with atomic_output(path) as tmp:
        with open(tmp, "wb") as f:
            f.write(data)
