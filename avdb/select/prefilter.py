"""The candidate pre-filter (DESIGN.md §5 step 1): one SQL query for a batch of utterances.

For every target it returns up to ``prefilter`` training units of the same phone, ranked by
context agreement (same previous / next phone count 2 each, same previous / next class 1 each),
ties broken by a hash of the unit id. A target whose phone the training split lacks backs off to
units of the same phone class (backoff 1), then to any unit (backoff 2).

The query runs over the training units as integer-coded numpy arrays registered with DuckDB
(zero copy). To keep its cost independent of the corpus size, each context tier — (phone, prev,
next), (phone, prev), (phone, next), (phone, prev class, next class), (phone), (class), (any) —
contributes at most ``prefilter`` units per key, chosen by the same hash.
"""

from __future__ import annotations

from dataclasses import dataclass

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


@dataclass(frozen=True)
class CodedUnits:
    """Training units as integer codes (−1 = no neighbour) with a tie-breaking hash."""

    phone: np.ndarray
    cls: np.ndarray
    prev: np.ndarray
    next: np.ndarray
    prevc: np.ndarray
    nextc: np.ndarray
    h: np.ndarray

    def columns(self) -> dict[str, np.ndarray]:
        hrank = np.empty(len(self.h), dtype=np.int64)
        hrank[np.argsort(self.h, kind="stable")] = np.arange(len(self.h))
        return {"row": np.arange(len(self.phone), dtype=np.int64), "phone": self.phone, "cls": self.cls,
                "prev": self.prev, "next": self.next, "prevc": self.prevc, "nextc": self.nextc, "h": self.h,
                "hrank": hrank}


def unit_hash(ids: np.ndarray) -> np.ndarray:
    """A deterministic scramble of unit ids (splitmix64), for spreading ties across takes."""
    x = ids.astype(np.uint64) + np.uint64(0x9E3779B97F4A7C15)
    x = (x ^ (x >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    x = (x ^ (x >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    return (x ^ (x >> np.uint64(31))).astype(np.int64) & np.int64(0x7FFFFFFFFFFFFFFF)


def tier_tables(units: CodedUnits, limit: int) -> dict[str, dict[str, np.ndarray]]:
    """For each tier, at most ``limit`` unit rows per key (lowest hash first)."""
    cols = units.columns()
    out = {}
    for name, keys in TIERS.items():
        if keys:
            key = np.stack([cols[k] for k in keys], axis=1)
            _, group = np.unique(key, axis=0, return_inverse=True)
            group = group.reshape(-1)
        else:
            group = np.zeros(len(units.phone), dtype=np.int64)
        order = np.lexsort((units.h, group))
        g = group[order]
        starts = np.r_[0, np.flatnonzero(np.diff(g)) + 1]
        rank = np.arange(len(g)) - np.repeat(starts, np.diff(np.r_[starts, len(g)]))
        keep = order[rank < limit]
        out[name] = {"row": keep.astype(np.int64),
                     **{k: cols[k][keep] for k in ("phone", "cls", "prev", "next", "prevc", "nextc", "hrank")}}
    return out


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
