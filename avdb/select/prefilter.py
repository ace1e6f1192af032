"""The candidate pre-filter (DESIGN.md §5 step 1): one SQL query for a batch of utterances.

For every target it returns up to ``prefilter`` training units of the same phone, ranked by
context agreement (same previous/next phone counts 2, same class 1). A target whose phone the
training split lacks backs off to units of the same phone class (backoff 1), then to any unit
(backoff 2).
"""

from __future__ import annotations

import numpy as np
import sqlalchemy as sa

from avdb.store.db import fetch_arrays, raw

PREFILTER_SQL = """
WITH t AS (SELECT * FROM {src}),
tu AS (
    SELECT u.id, u.phone, u.phone_class, u.prev_phone, u.next_phone, u.prev_class, u.next_class
    FROM units u JOIN takes k ON k.id = u.take_id
    WHERE k.split = '{split}'
),
cand AS (
    SELECT t.q, tu.id, 0 AS backoff, t.prev_phone AS tp, t.next_phone AS tn, t.prev_class AS tpc,
           t.next_class AS tnc, tu.prev_phone, tu.next_phone, tu.prev_class, tu.next_class
    FROM t JOIN tu ON tu.phone = t.phone
    UNION ALL
    SELECT t.q, tu.id, 1, t.prev_phone, t.next_phone, t.prev_class, t.next_class,
           tu.prev_phone, tu.next_phone, tu.prev_class, tu.next_class
    FROM t JOIN tu ON tu.phone_class = t.phone_class WHERE t.level = 1
    UNION ALL
    SELECT t.q, tu.id, 2, t.prev_phone, t.next_phone, t.prev_class, t.next_class,
           tu.prev_phone, tu.next_phone, tu.prev_class, tu.next_class
    FROM t CROSS JOIN tu WHERE t.level = 2
),
ranked AS (
    SELECT q, id, backoff, row_number() OVER (
        PARTITION BY q ORDER BY
            2 * (prev_phone IS NOT DISTINCT FROM tp)::INT + 2 * (next_phone IS NOT DISTINCT FROM tn)::INT
            + (prev_class IS NOT DISTINCT FROM tpc)::INT + (next_class IS NOT DISTINCT FROM tnc)::INT DESC,
            id) AS rank
    FROM cand
)
SELECT q, id, backoff FROM ranked {limit} ORDER BY q, rank
"""


def prefilter(conn: sa.Connection, targets: dict[str, np.ndarray], *, limit: int | None,
              split: str = "train") -> dict[str, np.ndarray]:
    """Candidates for a batch of targets.

    targets : columns ``q`` (a target's number in the batch), ``phone``, ``phone_class``,
    ``prev_phone``, ``next_phone``, ``prev_class``, ``next_class`` (None at edges) and ``level``
    (0 phone, 1 class, 2 any: the back-off the training split forces).
    limit : at most this many per target; None means no pre-filter (brute force).
    Returns columns ``q``, ``id`` (unit id) and ``backoff``.
    """
    if split not in ("train", "validation", "test", "none"):
        raise ValueError(f"split={split!r}")
    where = f"WHERE rank <= {int(limit)}" if limit else ""
    duck = raw(conn)
    name = "avdb_targets"
    duck.register(name, targets)
    try:
        sql = PREFILTER_SQL.format(src=name, split=split, limit=where)
        return fetch_arrays(conn, sql)
    finally:
        duck.unregister(name)


