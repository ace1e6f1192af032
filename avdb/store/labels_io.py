"""Reads of the stored label tiers (``phones`` and ``words``), as the files had them.

Every function takes either connection kind (see :func:`avdb.store.db.duck`) and returns plain
tuples or numpy columns; the callers make their own intervals (the store imports no corpus code).
"""

from __future__ import annotations

import numpy as np

from avdb.store.db import fetch_arrays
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
