"""Safe opening of input files: only regular files, each kind with its own size limit.

Every reader goes through :func:`check_file` (or :func:`read_bytes` / :func:`read_text`) before
it opens anything, so a FIFO never blocks, a symlink to ``/dev/zero`` is never read, a folder
given as a file is named as a folder, and a huge file is refused with its size and the limit.
"""

from __future__ import annotations

import os
import stat
from pathlib import Path

from avdb.errors import InputError


def _mb(n: int) -> str:
    return f"{n / 2**20:.1f} MiB" if n >= 2**20 else f"{n} bytes"


def check_file(path: str | os.PathLike, *, limit: int, what: str = "file",
               fix: str = "split the recording into shorter takes") -> int:
    """Raise :class:`InputError` unless ``path`` is a regular file of at most ``limit`` bytes.

    Symlinks are followed (a link to a regular file is fine). Returns the size in bytes."""
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise InputError(path, "no such file", fix=f"check the path of the {what}") from None
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(path, "is a folder, not a file", fix=f"pass the {what} itself")
    if not stat.S_ISREG(st.st_mode):
        kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode) else "a device" if stat.S_ISCHR(st.st_mode)
                or stat.S_ISBLK(st.st_mode) else "a socket" if stat.S_ISSOCK(st.st_mode) else "not a file")
        raise InputError(path, f"is {kind}, not a regular file", fix=f"pass a regular {what}")
    if st.st_size > limit:
        raise InputError(path, f"{what} is {_mb(st.st_size)}, over the limit of {_mb(limit)}", fix=fix)
    return int(st.st_size)


def read_bytes(path: str | os.PathLike, *, limit: int, what: str = "file",
               fix: str = "split the recording into shorter takes") -> bytes:
    """The bytes of a regular file of at most ``limit`` bytes (never more are read)."""
    check_file(path, limit=limit, what=what, fix=fix)
    try:
        with open(path, "rb") as fh:
            data = fh.read(limit + 1)
    except OSError as exc:
        raise InputError(path, f"cannot read ({exc.strerror or exc})") from None
    if len(data) > limit:   # grew since the check
        raise InputError(path, f"{what} is over the limit of {_mb(limit)}")
    return data


def decode_text(data: bytes, path, *, what: str = "file", latin1: bool = False) -> str:
    """UTF-8 (with or without BOM) or UTF-16 with a BOM; ``latin1`` accepts any byte as a fallback."""
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return data.decode("utf-16")
        except UnicodeDecodeError:
            raise InputError(path, f"{what} starts with a UTF-16 mark but is not valid UTF-16",
                             fix="save it as UTF-8") from None
    try:
        return data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if latin1:
            return data.decode("latin-1")
        line = data[:exc.start].count(b"\n") + 1
        raise InputError(path, f"{what} is not UTF-8 text (byte {data[exc.start]:#04x})",
                         where=f"line {line}", fix="save it as UTF-8") from None


def read_text(path: str | os.PathLike, *, limit: int, what: str = "file", latin1: bool = False,
              fix: str = "split the recording into shorter takes") -> str:
    """A regular text file of at most ``limit`` bytes, decoded by :func:`decode_text`."""
    return decode_text(read_bytes(path, limit=limit, what=what, fix=fix), path, what=what, latin1=latin1)


def exists(path: Path) -> bool:
    """``path`` exists (a dangling symlink counts, so that its reader names it)."""
    return path.exists() or path.is_symlink()
