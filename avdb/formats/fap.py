"""MPEG-4 FAP files (v2.1): writer and a reader robust to real-world files.

Layout: ``#`` comment lines anywhere; a header ``2.1 <name> <fps> <nframes>`` (the name may hold
spaces: the last two tokens are fps and frame count); then per frame a mask line of 68 flags
(FAP 1…68) and a data line ``frame v…`` with one integer per masked FAP — except FAP 1 (viseme: 4
tokens) and FAP 2 (expression: 6 tokens). Some tools write 69 flags (a slot 0 before FAP 1); the
reader drops that leading flag.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.config import FAP_IDS
from avdb.errors import InputError
from avdb.outputs import write_text

N_FAPS = 68
MULTI_TOKEN = {1: 4, 2: 6}


@dataclass(frozen=True)
class FapStream:
    name: str
    fps: float
    frames: np.ndarray     # [n] frame numbers
    values: np.ndarray     # [n, 68] FAPU, NaN where not masked (FAP k in column k−1)

    def select(self, fap_ids=FAP_IDS) -> np.ndarray:
        """[n, len(fap_ids)] columns for the given FAP numbers."""
        return self.values[:, [f - 1 for f in fap_ids]]


def write_fap(path: str | Path, faps: np.ndarray, *, fps: float, name: str = "avdb",
              fap_ids=FAP_IDS) -> None:
    """Write [n, len(fap_ids)] FAPU values (NaN → unmasked) as an MPEG-4 .fap file (values rounded
    to integers, half to even)."""
    faps = np.asarray(faps, float).reshape(len(faps), len(fap_ids))
    order = np.argsort(fap_ids, kind="stable")
    ids = np.asarray(fap_ids)[order]
    vals = faps[:, order]
    finite = np.isfinite(vals)
    ints = np.where(finite, np.rint(np.where(finite, vals, 0.0)), 0).astype(np.int64).tolist()
    lines = ["# written by avdb: MPEG-4 FAP file v2.1, values in FAPU",
             f"2.1 {name} {fps:g} {len(faps)}"]
    masks: dict[bytes, str] = {}
    same = bool(len(finite)) and bool((finite == finite[0]).all())
    kept = np.flatnonzero(finite[0]).tolist() if same else None
    for k, (row, ok) in enumerate(zip(ints, finite)):
        key = ok.tobytes()
        if key not in masks:                          # one mask line per distinct set of FAPs
            flags = np.zeros(N_FAPS, int)
            flags[ids[ok] - 1] = 1
            masks[key] = " ".join(map(str, flags))
        lines.append(masks[key])
        shown = [row[j] for j in kept] if kept is not None else [v for v, o in zip(row, ok) if o]
        lines.append(" ".join(map(str, [k, *shown])))
    write_text(path, "\n".join(lines) + "\n", encoding="ascii")


def read_fap(path: str | Path) -> FapStream:
    """Read a .fap file (see module doc for what real files vary in)."""
    from avdb.config import LIMITS
    from avdb.corpus.files import read_bytes

    raw = read_bytes(path, limit=LIMITS.max_mocap_bytes, what="FAP file").decode("latin-1").splitlines()
    lines = [(n, ln.split("#", 1)[0].strip()) for n, ln in enumerate(raw, 1)]
    lines = [(n, ln) for n, ln in lines if ln]
    if not lines:
        raise InputError(path, "empty FAP file")
    n0, header = lines[0]
    tok = header.split()
    try:
        fps, nframes = float(tok[-2]), int(float(tok[-1]))
        name = " ".join(tok[1:-2]) if len(tok) > 3 else ""
        float(tok[0])
        if not (math.isfinite(fps) and 0 < fps <= 10000) or nframes < 0:
            raise ValueError
    except (ValueError, IndexError, OverflowError):
        raise InputError(path, f"bad header {header[:60]!r}", where=f"line {n0}",
                         fix="first line: '2.1 <name> <fps> <nframes>' (fps in (0, 10000])") from None
    body = lines[1:]
    if len(body) % 2:
        raise InputError(path, "mask and data lines do not pair up", where=f"line {body[-1][0]}")
    frames, values = [], []
    last = -1
    for i in range(0, len(body), 2):
        (nm, mask_line), (nd, data_line) = body[i], body[i + 1]
        flags = mask_line.split()
        if len(flags) == N_FAPS + 1:
            flags = flags[1:]
        if len(flags) != N_FAPS or any(f not in ("0", "1") for f in flags):
            raise InputError(path, f"mask has {len(flags)} flags; expected 68 (or 69) 0/1 flags",
                             where=f"line {nm}")
        data = data_line.split()
        try:
            frame = int(float(data[0]))
            nums = [float(x) for x in data[1:]]
            if frame < 0 or not all(math.isfinite(x) for x in nums):
                raise ValueError
        except (ValueError, IndexError, OverflowError):
            raise InputError(path, f"bad data line {data_line[:40]!r} (a frame number ≥ 0, then finite values)",
                             where=f"line {nd}") from None
        if frame <= last:
            raise InputError(path, f"frame number {frame} does not increase", where=f"line {nd}")
        last = frame
        row = np.full(N_FAPS, np.nan)
        pos = 0
        for f in range(1, N_FAPS + 1):
            if flags[f - 1] == "1":
                width = MULTI_TOKEN.get(f, 1)
                if pos + width > len(nums):
                    raise InputError(path, f"data line has too few values for its mask (FAP {f})",
                                     where=f"line {nd}")
                row[f - 1] = nums[pos]
                pos += width
        frames.append(frame)
        values.append(row)
    # the header's frame count is not checked: real files often misstate it, and the frames
    # present are what counts
    return FapStream(name, fps, np.array(frames), np.array(values).reshape(-1, N_FAPS))
