"""Reads of the stored label tiers (``phones`` and ``words``), as the files had them.

Every function takes either connection kind (see :func:`avdb.store.db.duck`) and returns plain
tuples or numpy columns; the callers make their own intervals (the store imports no corpus code).
"""

from __future__ import annotations

import numpy as np

from avdb.store.db import duck, fetch_arrays
from avdb.store.frames_io import split_by_take

LABEL_TABLES = ("phones", "words")


def session_labels(conn, session_id: int, table: str) -> dict[int, list[tuple[str, float, float]]]:
    """take id → [(label as in the file, start_s, end_s), …] in tier order, for every take of
    session ``session_id`` that has labels in ``table`` (``"phones"`` or ``"words"``).

    What ``avdb export-labels`` writes back as TextGrids and what ``avdb featurize`` restores for
    an aligned session."""
    if table not in LABEL_TABLES:
        raise ValueError(f"table={table!r} must be one of {', '.join(LABEL_TABLES)}")
    d = fetch_arrays(conn, f"""
        SELECT x.take_id, x.label, x.start_s, x.end_s
        FROM {table} x JOIN takes t ON t.id = x.take_id
        WHERE t.session_id = ?
        ORDER BY x.take_id, x.idx""", (session_id,))
    return {k: list(zip(map(str, d["label"][sl]), map(float, d["start_s"][sl]), map(float, d["end_s"][sl])))
            for k, sl in split_by_take(d["take_id"])}


def words(conn) -> dict[str, np.ndarray]:
    """Every non-empty word label of the store: columns ``take_id``, ``label``, ``start_s``,
    ``end_s``, ordered by take and position."""
    return fetch_arrays(conn, """
        SELECT take_id, label, start_s, end_s FROM words
        WHERE label <> ''
        ORDER BY take_id, idx""")


def sessions(conn) -> list[tuple[int, str, str]]:
    """Every session as (id, name, config_json), in id order."""
    return [(int(i), str(n), c) for i, n, c in duck(conn).execute(
        "SELECT id, name, config_json FROM sessions ORDER BY id").fetchall()]


def session_takes(conn, session_id: int) -> dict[str, np.ndarray]:
    """The takes of session ``session_id`` in id order: columns ``id``, ``name``, ``duration_s``."""
    return fetch_arrays(conn, "SELECT id, name, duration_s FROM takes WHERE session_id = ? ORDER BY id",
                        (session_id,))


def split_texts(conn, split: str) -> dict[str, np.ndarray]:
    """The takes of ``split`` in id order with their sentence's text: columns ``id``,
    ``duration_s``, ``text`` (None for a take without a sentence)."""
    return fetch_arrays(conn, """
        SELECT t.id, t.duration_s, se.text
        FROM takes t LEFT JOIN sentences se ON se.id = t.sentence_id
        WHERE t.split = ? ORDER BY t.id""", (split,))


def _take_filter(split: str | None, session: str | None) -> tuple[str, list]:
    where, params = ["TRUE"], []
    if split:
        where.append("t.split = ?")
        params.append(split)
    if session:
        where.append("s.name = ?")
        params.append(session)
    return " AND ".join(where), params


def labelled_takes(conn, *, split: str | None = None, session: str | None = None) -> dict[str, np.ndarray]:
    """The takes (of ``split``, of session ``session``, or all) in id order: columns ``id``,
    ``name``, ``session`` and the session's ``config_json``."""
    where, params = _take_filter(split, session)
    return fetch_arrays(conn, f"""
        SELECT t.id, t.name, s.name AS session, s.config_json
        FROM takes t JOIN sessions s ON s.id = t.session_id
        WHERE {where} ORDER BY t.id""", params)


def phones_with_source(conn, *, split: str | None = None, session: str | None = None) -> dict[str, np.ndarray]:
    """The stored phones of those takes with where they came from: columns ``take_id``, ``phone``,
    ``start_s``, ``end_s``, ``source`` ('textgrid' or 'aligned'), ordered by take and position."""
    where, params = _take_filter(split, session)
    return fetch_arrays(conn, f"""
        SELECT p.take_id, p.phone, p.start_s, p.end_s, coalesce(p.source, 'textgrid') AS source
        FROM phones p JOIN takes t ON t.id = p.take_id JOIN sessions s ON s.id = t.session_id
        WHERE {where} ORDER BY p.take_id, p.idx""", params)
