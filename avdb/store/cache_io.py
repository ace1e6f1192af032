"""The selector cache: named sets of arrays, valid for one content fingerprint of the training data,
kept beside the store (``<store>.cache/``) as derived data that may be deleted at any time.

A new process maps them instead of rebuilding the selector (at 1 h: ≈ 0.02 s against ≈ 1.2 s).
Why a file and not a BLOB in the store: DuckDB reads a 32 MB BLOB in 0.15–0.4 s (measured at 1 h,
the whole budget of a cold ``avdb synth``), a memory-mapped file only the pages used. The file is
a JSON header (fingerprint; name → dtype, shape, offset) and the raw arrays: zero-copy
(``np.frombuffer`` on the map), nothing is unpickled.
"""

from __future__ import annotations

import hashlib
import json
import mmap
import os
import struct
from pathlib import Path

import numpy as np

_ALIGN = 64
_MAGIC = b"AVDBARR1"


def cache_dir(store_path: str | os.PathLike) -> Path:
    return Path(str(store_path) + ".cache")


def cache_file(store_path: str | os.PathLike, key: str) -> Path:
    return cache_dir(store_path) / f"selector-{hashlib.sha1(key.encode()).hexdigest()[:16]}.arrays"


def pack_arrays(arrays: dict[str, np.ndarray], meta: dict) -> list[bytes]:
    """``arrays`` (numeric or fixed-width str, no objects) and ``meta`` as the chunks of one file."""
    header, chunks, offset = {}, [], 0
    for name, a in arrays.items():
        shape = list(np.shape(a))
        a = np.ascontiguousarray(a)                  # (0-d arrays come back 1-d: shape kept above)
        if a.dtype.kind == "O":
            raise TypeError(f"{name}: object arrays are not stored (convert to str)")
        pad = (-offset) % _ALIGN
        chunks.append(b"\0" * pad)
        offset += pad
        header[name] = [a.dtype.str, shape, offset]
        chunks.append(a.tobytes())
        offset += a.nbytes
    head = json.dumps({"meta": meta, "arrays": header}).encode()
    lead = _MAGIC + struct.pack("<Q", len(head)) + head
    return [lead + b"\0" * ((-len(lead)) % _ALIGN)] + chunks


def unpack_arrays(buf) -> tuple[dict, dict[str, np.ndarray]]:
    """(meta, arrays) of a :func:`pack_arrays` buffer; the arrays are read-only views into ``buf``."""
    if bytes(buf[:8]) != _MAGIC:
        raise ValueError("not an avdb array file")
    (n,) = struct.unpack_from("<Q", buf, 8)
    doc = json.loads(bytes(buf[16:16 + n]))
    base = 16 + n + ((-(16 + n)) % _ALIGN)
    out = {}
    for name, (dtype, shape, offset) in doc["arrays"].items():
        count = int(np.prod(shape)) if shape else 1
        out[name] = np.frombuffer(buf, dtype=np.dtype(dtype), count=count, offset=base + offset).reshape(tuple(shape))
    return doc["meta"], out


def load_arrays(store_path, key: str, fingerprint: str) -> dict[str, np.ndarray] | None:
    """The arrays cached under ``key`` if they were built from ``fingerprint``, else None."""
    path = cache_file(store_path, key)
    try:
        with open(path, "rb") as f:
            buf = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
        meta, arrays = unpack_arrays(buf)
    except (OSError, ValueError, KeyError, json.JSONDecodeError):
        return None                        # absent, unreadable or from another version: rebuild
    if meta.get("key") != key or meta.get("fingerprint") != fingerprint:
        return None
    return arrays


def save_arrays(store_path, key: str, fingerprint: str, arrays: dict[str, np.ndarray]) -> int:
    """Write ``arrays`` under ``key`` atomically (temporary file, then rename); returns bytes written,
    0 when the folder is not writable (the cache is an optimisation, never required)."""
    path = cache_file(store_path, key)
    chunks = pack_arrays(arrays, {"key": key, "fingerprint": fingerprint})
    tmp = path.with_name(f"{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with open(tmp, "wb") as f:
            for c in chunks:
                f.write(c)
        os.replace(tmp, path)
    except OSError:
        tmp.unlink(missing_ok=True)
        return 0
    return sum(len(c) for c in chunks)
