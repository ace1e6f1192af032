"""The candidate pre-filter (DESIGN.md §5 step 1): one SQL query for a batch of utterances.

For every target it returns up to ``prefilter`` training units of the same phone, ranked by
context agreement (same previous / next phone count 2 each, same previous / next class 1 each),
ties broken by a hash of the unit id. A target whose phone the training split lacks backs off to
units of the same phone class (backoff 1), then to any unit (backoff 2).

The query (its SQL in :mod:`avdb.store.prefilter_io`) runs over the training units as integer-coded numpy arrays registered with DuckDB
(zero copy). To keep its cost independent of the corpus size, each context tier — (phone, prev,
next), (phone, prev), (phone, next), (phone, prev class, next class), (phone), (class), (any) —
contributes at most ``prefilter`` units per key, chosen by the same hash.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.store.prefilter_io import TIERS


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
