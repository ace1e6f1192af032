"""The candidate pre-filter's query (DESIGN.md §5 step 1; the algorithm is :mod:`avdb.select.prefilter`).

The training units' context tiers are integer-coded numpy arrays registered with an in-memory
DuckDB connection (zero copy); one query ranks the candidates of a whole batch of targets.
"""

from __future__ import annotations

import numpy as np

TIERS: dict[str, tuple[str, ...]] = {
    "ppn": ("phone", "prev", "next"), "pp": ("phone", "prev"), "pn": ("phone", "next"),
    "pcc": ("phone", "prevc", "nextc"), "p": ("phone",), "c": ("cls",), "any": (),
}
LEVEL_OF_TIER = {"ppn": 0, "pp": 0, "pn": 0, "pcc": 0, "p": 0, "c": 1, "any": 2}

# Tiers are made disjoint by their conditions, so no unit reaches a target twice; each target
# keeps its top ``limit`` by (context score, hash rank) with DuckDB's top-N ``max_by``.
DISJOINT = {"ppn": "", "pp": " AND x.next <> t.next", "pn": " AND x.prev <> t.prev",
            "pcc": " AND x.prev <> t.prev AND x.next <> t.next",
            "p": " AND x.prev <> t.prev AND x.next <> t.next AND NOT (x.prevc = t.prevc AND x.nextc = t.nextc)",
            "c": "", "any": ""}
SCORE = ("2 * (x.prev = t.prev)::BIGINT + 2 * (x.next = t.next)::BIGINT"
         " + (x.prevc = t.prevc)::BIGINT + (x.nextc = t.nextc)::BIGINT")
PREFILTER_SQL = """
WITH cand AS (
{unions}
)
SELECT q, unnest(max_by("row", score * 4294967296 - hrank, {limit})) AS "row"
FROM cand GROUP BY q ORDER BY q
"""


def register_tiers(duck, tiers: dict[str, dict[str, np.ndarray]]) -> None:
    """Register the tier tables with a DuckDB connection once (zero copy); see :func:`prefilter`."""
    for tier in TIERS:
        duck.register(f"avdb_pf_tier_{tier}", tiers[tier])


def prefilter(duck, targets: dict[str, np.ndarray], *, limit: int) -> dict[str, np.ndarray]:
    """Candidates for a batch of targets, on a DuckDB connection holding :func:`register_tiers`.

    targets : integer columns ``q`` (a target's number in the batch), ``phone``, ``cls``, ``prev``,
    ``next``, ``prevc``, ``nextc`` (−1 at utterance edges) and ``level`` (0 phone, 1 class, 2 any:
    the back-off the training split forces).
    Returns columns ``q`` and ``row`` (unit row), ordered by ``q``.
    """
    unions = []
    for tier, keys in TIERS.items():
        on = " AND ".join(f"x.{k} = t.{k}" for k in keys) or "TRUE"
        unions.append(f'    SELECT t.q, x."row", {SCORE} AS score, x.hrank FROM avdb_pf_targets t '
                      f"JOIN avdb_pf_tier_{tier} x ON {on}{DISJOINT[tier]} WHERE t.level = {LEVEL_OF_TIER[tier]}")
    duck.register("avdb_pf_targets", targets)
    try:
        sql = PREFILTER_SQL.format(unions="\n    UNION ALL\n".join(unions), limit=int(limit))
        res = duck.execute(sql).fetchnumpy()
        return {k: np.asarray(v) for k, v in res.items()}
    finally:
        duck.unregister("avdb_pf_targets")
