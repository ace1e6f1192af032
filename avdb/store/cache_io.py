"""The selector cache: named sets of arrays, valid for one content fingerprint of the training data,
kept beside the store (``<store>.cache/``) as derived data that may be deleted at any time.

A new process loads them instead of rebuilding the selector (at 1 h, ≈ 35 MB: ≈ 0.03 s with the
checksum, against ≈ 1.2 s). Why a file and not a BLOB in the store: DuckDB reads a 32 MB BLOB in
0.15–0.4 s (measured at 1 h, the whole budget of a cold ``avdb synth``), a memory-mapped file
costs the check and the pages used. Nothing is unpickled: the arrays are raw bytes read with
``np.frombuffer``.

**The cache is a cache.** A file is used only if it is a regular file (never a link, a FIFO or a
folder: checked with ``lstat`` and opened ``O_NOFOLLOW | O_NONBLOCK``, so nothing blocks and nothing
outside the folder is read), its length is the one its prefix states, and the CRC-32 over its
contents matches. Anything else — unreadable, truncated, extended, a flipped byte, a file of another
layout or of another key — is *discarded* with a one-line note, and the caller rebuilds (and, by
:func:`save_arrays`, replaces) it; the animation is then the one a clean store gives. A file of
other training data (another fingerprint) is the normal end of a cache entry's life: ``None``, no
note. Only ``<store>.cache`` itself being something other than a folder is an error
(:class:`StoreError`): that path is the user's to clear.

File layout (version 2)::

    b"AVDBARR2" | u64 header length n | u64 file length | u32 CRC-32 | 4 zero bytes
    | header JSON (zero-padded: n bytes, the arrays start 64-aligned) | the arrays, each 64-aligned

The CRC covers the two lengths and everything after the prefix; the header is
``{"meta": {...}, "arrays": {name: [dtype, shape, offset]}}`` with offsets from the first array.

Why CRC-32 and not SHA-256: the checksum guards against damage, not against someone who can write
the folder (they could write a matching SHA-256 as easily), and CRC-32 detects every error burst of
up to 32 bits — any one damaged byte — at about twice SHA-256's speed (35 MB in a new process:
map + CRC-32 25–35 ms; SHA-256 adds ≈ 25 ms more). The file is mapped, not read into memory
(75–130 ms for 35 MB of fresh pages). The one thing a map cannot survive is the file being
truncated *in place* by another program while a process uses it (SIGBUS); avdb itself only ever
replaces a cache file by rename, which leaves a mapped file intact.

The caller's contract (:func:`load_arrays` / :func:`load_with`): pass a ``notes`` list and show each
note as one line (stderr); treat ``None`` as "build it", then :func:`save_arrays`.
"""

from __future__ import annotations

import errno
import hashlib
import json
import math
import mmap
import os
import stat
import struct
import zlib
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np

from avdb.errors import StoreError

_ALIGN = 64
_MAGIC = b"AVDBARR2"
PREFIX = struct.Struct("<8sQQI4x")            # magic, header length, file length, CRC-32
_KINDS = "biufcSUmM"                          # dtypes a file may hold (never objects or records)
_OLD = (b"AVDBARR1",)                         # earlier layouts: an ordinary miss, rebuilt without a note
T = TypeVar("T")


class CacheDamaged(ValueError):
    """A cache file that cannot be used; ``str()`` says why in a few words."""


class CacheStale(CacheDamaged):
    """A sound cache file of an earlier layout: rebuilt without a note."""


def cache_dir(store_path: str | os.PathLike) -> Path:
    return Path(str(store_path) + ".cache")


def cache_file(store_path: str | os.PathLike, key: str) -> Path:
    return cache_dir(store_path) / f"selector-{hashlib.sha1(key.encode()).hexdigest()[:16]}.arrays"


def check_cache_dir(store_path: str | os.PathLike) -> Path | None:
    """``<store>.cache`` if it is a folder (a link to one counts), None if absent; anything else
    there (a file, a FIFO, a dangling link) is a :class:`StoreError` naming it."""
    d = cache_dir(store_path)
    try:
        st = os.stat(d)
    except FileNotFoundError:
        if os.path.islink(d):
            raise StoreError(f"{d}: is a link to nothing, where avdb keeps the store's cache folder — "
                             "remove the link (the cache is rebuilt by itself)") from None
        return None
    except OSError as exc:
        raise StoreError(f"{d}: the store's cache folder cannot be read ({exc.strerror or exc}) — "
                         "fix its permissions or remove it (the cache is rebuilt by itself)") from None
    if not stat.S_ISDIR(st.st_mode):
        what = "a file" if stat.S_ISREG(st.st_mode) else "not a folder"
        raise StoreError(f"{d}: is {what}, where avdb keeps the store's cache folder — move or delete it "
                         "(the cache is rebuilt by itself)")
    return d


# -- the file format ---------------------------------------------------------------------------

def pack_arrays(arrays: dict[str, np.ndarray], meta: dict) -> list[bytes]:
    """``arrays`` (numeric or fixed-width str, no objects) and ``meta`` as the chunks of one file."""
    header, chunks, offset = {}, [], 0
    for name, a in arrays.items():
        shape = [int(n) for n in np.shape(a)]
        a = np.ascontiguousarray(a)                  # (0-d arrays come back 1-d: shape kept above)
        if a.dtype.kind not in _KINDS or a.dtype.fields is not None:
            raise TypeError(f"{name}: {a.dtype} arrays are not stored (convert to str or numbers)")
        pad = (-offset) % _ALIGN
        chunks.append(b"\0" * pad)
        offset += pad
        header[name] = [a.dtype.str, shape, offset]
        chunks.append(a.tobytes())
        offset += a.nbytes
    head = json.dumps({"meta": meta, "arrays": header}).encode()
    head += b"\0" * ((-(PREFIX.size + len(head))) % _ALIGN)
    total = PREFIX.size + len(head) + offset
    crc = zlib.crc32(head, zlib.crc32(struct.pack("<QQ", len(head), total)))
    for c in chunks:
        crc = zlib.crc32(c, crc)
    return [PREFIX.pack(_MAGIC, len(head), total, crc) + head] + chunks


def unpack_arrays(buf) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a :func:`pack_arrays` buffer, checked end to end (length, CRC-32, header,
    every array inside the buffer); the arrays are read-only views into ``buf``. Raises
    :class:`CacheDamaged` with the reason."""
    view = memoryview(buf).toreadonly()
    if len(view) < PREFIX.size:
        raise CacheDamaged(f"is too short ({len(view)} bytes)")
    magic, n, total, crc = PREFIX.unpack_from(view, 0)
    if magic in _OLD:
        raise CacheStale("is of an earlier avdb version")
    if magic != _MAGIC:
        raise CacheDamaged("is not an avdb cache file of this version")
    if total != len(view) or n > total - PREFIX.size:
        raise CacheDamaged(f"has {len(view)} bytes where its header says {total} (truncated or extended)")
    if zlib.crc32(view[PREFIX.size:], zlib.crc32(struct.pack("<QQ", n, total))) != crc \
            or any(view[PREFIX.size - 4:PREFIX.size]):
        raise CacheDamaged("fails its checksum (damaged)")
    try:
        doc = json.loads(bytes(view[PREFIX.size:PREFIX.size + n]).rstrip(b"\0"))
        meta, layout = doc["meta"], doc["arrays"]
        if not isinstance(meta, dict) or not isinstance(layout, dict):
            raise TypeError
        base = PREFIX.size + n
        out = {}
        for name, (dtype, shape, offset) in layout.items():
            dt = np.dtype(dtype)
            if dt.kind not in _KINDS or dt.fields is not None or not all(isinstance(k, int) and k >= 0
                                                                         for k in (*shape, offset)):
                raise TypeError
            count = math.prod(shape) if shape else 1
            if base + offset + count * dt.itemsize > total:
                raise TypeError
            out[name] = np.frombuffer(view, dtype=dt, count=count, offset=base + offset).reshape(tuple(shape))
    except (ValueError, TypeError, KeyError, AttributeError, RecursionError, OverflowError, MemoryError):
        raise CacheDamaged("has a header avdb cannot read") from None
    return meta, out


# -- reading and writing -----------------------------------------------------------------------

def read_regular(path: Path) -> mmap.mmap:
    """A read-only map of ``path`` if it is a regular file, opened without following a link or
    waiting on a FIFO; :class:`CacheDamaged` (the reason) otherwise. FileNotFoundError when absent."""
    st = os.lstat(path)
    if stat.S_ISLNK(st.st_mode):
        raise CacheDamaged("is a symbolic link (not followed)")
    if not stat.S_ISREG(st.st_mode):
        raise CacheDamaged("is not a regular file")
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_NONBLOCK", 0))
    except OSError as exc:                       # replaced by a link or a FIFO since the lstat
        if exc.errno == errno.ENOENT:
            raise
        raise CacheDamaged(f"cannot be opened ({exc.strerror or exc})") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise CacheDamaged("is not a regular file")
        if st.st_size == 0:
            raise CacheDamaged("is empty")
        return mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError) as exc:
        raise CacheDamaged(f"cannot be read ({getattr(exc, 'strerror', None) or exc})") from None
    finally:
        os.close(fd)


def read_arrays_file(path: Path, *, key: str, fingerprint: str) -> tuple[dict[str, np.ndarray] | None, str | None]:
    """(arrays, None) when ``path`` holds ``key``'s arrays built from ``fingerprint``; (None, None)
    when it is absent or of other training data; (None, note) when it is damaged or not a regular
    file — the note is one line naming the file."""
    try:
        meta, arrays = unpack_arrays(read_regular(path))
    except FileNotFoundError:
        return None, None
    except NotADirectoryError:
        return None, None                        # (the folder itself is checked by check_cache_dir)
    except CacheStale:
        return None, None
    except CacheDamaged as exc:
        return None, f"cache file {path} {exc}; discarded, the selector is rebuilt"
    except OSError as exc:
        return None, f"cache file {path} cannot be read ({exc.strerror or exc}); the selector is rebuilt"
    if meta.get("key") != key:
        return None, f"cache file {path} holds another entry; discarded, the selector is rebuilt"
    if meta.get("fingerprint") != fingerprint:
        return None, None                        # built from other training data: an ordinary miss
    return arrays, None


def load_arrays(store_path, key: str, fingerprint: str, *, notes: list[str] | None = None
                ) -> dict[str, np.ndarray] | None:
    """The arrays cached under ``key`` if they were built from ``fingerprint``, else None (build
    them, then :func:`save_arrays`). A damaged or non-regular file adds one line to ``notes``.
    Raises :class:`StoreError` only when ``<store>.cache`` exists and is not a folder."""
    if check_cache_dir(store_path) is None:
        return None
    arrays, note = read_arrays_file(cache_file(store_path, key), key=key, fingerprint=fingerprint)
    if note is not None and notes is not None:
        notes.append(note)
    return arrays


def load_with(store_path, key: str, fingerprint: str, use: Callable[[dict[str, np.ndarray]], T], *,
              notes: list[str] | None = None) -> T | None:
    """``use(arrays)`` of the cached arrays, or None when there are none — or when ``use`` raises
    (a file whose checksum holds but whose arrays do not fit the reader, e.g. written by another
    version): that is a note too, never an error of the command."""
    arrays = load_arrays(store_path, key, fingerprint, notes=notes)
    if arrays is None:
        return None
    try:
        return use(arrays)
    except Exception as exc:                     # noqa: BLE001 — any misfit means: rebuild
        if notes is not None:
            notes.append(f"cache file {cache_file(store_path, key)} does not fit this version of avdb "
                         f"({type(exc).__name__}); discarded, the selector is rebuilt")
        return None


def save_arrays(store_path, key: str, fingerprint: str, arrays: dict[str, np.ndarray], *,
                notes: list[str] | None = None) -> int:
    """Write ``arrays`` under ``key`` atomically (a new temporary file, then rename over whatever is
    there, a damaged file or a link included — a link is replaced, never written through); returns
    bytes written, 0 when the folder is not writable (the cache is an optimisation, never required;
    a note says so when the folder exists). Raises :class:`StoreError` if ``<store>.cache`` is not a
    folder."""
    check_cache_dir(store_path)
    path = cache_file(store_path, key)
    chunks = pack_arrays(arrays, {"key": key, "fingerprint": fingerprint})
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{os.urandom(4).hex()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o644)
        try:
            with os.fdopen(fd, "wb") as f:
                for c in chunks:
                    f.write(c)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        os.replace(tmp, path)
    except OSError as exc:
        try:
            tmp.unlink(missing_ok=True)
        except OSError:
            pass
        if notes is not None and path.parent.is_dir():
            notes.append(f"cache file {path} cannot be written ({exc.strerror or exc}); the selector is "
                         "rebuilt on each run until it can")
        return 0
    return sum(len(c) for c in chunks)
