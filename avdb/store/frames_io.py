"""Per-take reads of MFCC frames and phone labels (one bulk query each, split by take in numpy)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from avdb.config import MFCC_COLUMNS
from avdb.store.db import fetch_arrays

if TYPE_CHECKING:
    import sqlalchemy as sa


def split_by_take(take_id: np.ndarray) -> list[tuple[int, slice]]:
    """(take, rows) runs of a take-ordered column."""
    if not len(take_id):
        return []
    starts = np.r_[0, np.flatnonzero(np.diff(take_id)) + 1]
    ends = np.r_[starts[1:], len(take_id)]
    return [(int(take_id[a]), slice(a, b)) for a, b in zip(starts, ends)]


def mfcc_by_take(conn: sa.Connection, where: str, params=()) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """take id → (frame times [n] s, CMS MFCCs [n, 16]) for the takes ``t`` matching ``where``."""
    d = fetch_arrays(conn, "SELECT m.* FROM mfcc_frames m JOIN takes t ON t.id = m.take_id "
                     f"WHERE {where} ORDER BY m.take_id, m.frame", params)
    mat = np.column_stack([d[c] for c in MFCC_COLUMNS])
    return {k: (d["t_s"][sl], mat[sl]) for k, sl in split_by_take(d["take_id"])}


def phones_by_take(conn: sa.Connection, where: str, params=()) -> dict[int, list[tuple[str, float, float]]]:
    """take id → [(normalised phone, start_s, end_s), …] in order, for the takes matching ``where``."""
    d = fetch_arrays(conn, "SELECT p.take_id, p.phone, p.start_s, p.end_s FROM phones p JOIN takes t "
                     f"ON t.id = p.take_id WHERE {where} ORDER BY p.take_id, p.idx", params)
    return {k: list(zip(map(str, d["phone"][sl]), map(float, d["start_s"][sl]), map(float, d["end_s"][sl])))
            for k, sl in split_by_take(d["take_id"])}


def split_takes(conn, split: str) -> dict[str, np.ndarray]:
    """The takes of ``split`` in id order: columns ``id``, ``name``, ``speaker``."""
    return fetch_arrays(conn, "SELECT t.id, t.name, sp.name AS speaker FROM takes t JOIN sessions s "
                        "ON s.id = t.session_id JOIN speakers sp ON sp.id = s.speaker_id "
                        "WHERE t.split = ? ORDER BY t.id", (split,))


def fap_times_by_take(conn, split: str) -> dict[str, np.ndarray]:
    """The recorded motion frame times of the takes of ``split``: columns ``take_id``, ``t_s``
    (ordered by take, then frame)."""
    return fetch_arrays(conn, "SELECT f.take_id, f.t_s FROM fap_frames f JOIN takes t ON t.id = f.take_id "
                        "WHERE t.split = ? ORDER BY f.take_id, f.frame", (split,))
