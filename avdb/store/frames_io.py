"""Per-take reads of MFCC frames, recorded FAP frames and phone labels (one bulk query each, split
by take in numpy).

The takes are chosen by ``split=`` (one split's takes) or ``take_ids=``; the older form, a
``where`` condition on the takes ``t`` with its ``params``, is still taken (callers outside
``store/`` should not write SQL: use the keywords).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from avdb.config import FAP_COLUMNS, MFCC_COLUMNS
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


def takes_where(where: str | None = None, params=(), *, split: str | None = None,
                take_ids=None) -> tuple[str, tuple]:
    """The condition on the takes ``t`` (and its parameters) that ``split`` (a split's takes),
    ``take_ids`` (those takes) or an explicit ``where`` chooses; nothing given: every take."""
    if split is not None:
        return "t.split = ?", (split,)
    if take_ids is not None:
        ids = tuple(int(k) for k in take_ids)
        return (f"t.id IN ({', '.join('?' * len(ids))})", ids) if ids else ("FALSE", ())
    return (where or "TRUE"), tuple(params)


def mfcc_by_take(conn: sa.Connection, where: str | None = None, params=(), *, split: str | None = None,
                 take_ids=None) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """take id → (frame times [n] s, CMS MFCCs [n, 16]) for the chosen takes (see :func:`takes_where`)."""
    where, params = takes_where(where, params, split=split, take_ids=take_ids)
    d = fetch_arrays(conn, "SELECT m.* FROM mfcc_frames m JOIN takes t ON t.id = m.take_id "
                     f"WHERE {where} ORDER BY m.take_id, m.frame", params)
    mat = np.column_stack([d[c] for c in MFCC_COLUMNS])
    return {k: (d["t_s"][sl], mat[sl]) for k, sl in split_by_take(d["take_id"])}


def phones_by_take(conn: sa.Connection, where: str | None = None, params=(), *, split: str | None = None,
                   take_ids=None) -> dict[int, list[tuple[str, float, float]]]:
    """take id → [(normalised phone, start_s, end_s), …] in order, for the chosen takes (see
    :func:`takes_where`)."""
    where, params = takes_where(where, params, split=split, take_ids=take_ids)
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


def split_phones(conn, split: str) -> dict[str, np.ndarray]:
    """The phones of every take of ``split`` as columns ``take_id``, ``phone``, ``phone_class``,
    ``start_s``, ``end_s`` (ordered by take, then position)."""
    return fetch_arrays(conn, """
        SELECT p.take_id, p.phone, p.phone_class, p.start_s, p.end_s
        FROM phones p JOIN takes t ON t.id = p.take_id
        WHERE t.split = ?
        ORDER BY p.take_id, p.idx""", (split,))


def recorded_frames(conn, *, split: str | None = None, take_id: int | None = None) -> dict[str, np.ndarray]:
    """The recorded FAP frames (``fap_frames``) of the takes of ``split``, or of take ``take_id``:
    columns ``take_id``, ``frame``, ``t_s``, ``fap3`` … ``fap60`` (NaN where not captured), ordered
    by take and frame."""
    if (split is None) == (take_id is None):
        raise ValueError("recorded_frames: give exactly one of split= and take_id=")
    where, params = ("t.split = ?", (split,)) if take_id is None else ("t.id = ?", (int(take_id),))
    return fetch_arrays(conn, f"""
        SELECT f.take_id, f.frame, f.t_s, {', '.join(f'f.{c}' for c in FAP_COLUMNS)}
        FROM fap_frames f JOIN takes t ON t.id = f.take_id
        WHERE {where}
        ORDER BY f.take_id, f.frame""", params)
