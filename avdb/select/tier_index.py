"""The candidate pre-filter in numpy (DESIGN.md §5 step 1), equal to the SQL query of
:mod:`avdb.store.prefilter_io` unit for unit (the same units for every target; within a target the
SQL query's list has an order of its own, this one is by score, then hash), without leaving numpy.
Selection does not depend on that order: it ranks each target's candidates by cost, then unit row.

The SQL query joins each target with the context tiers of :func:`avdb.select.prefilter.tier_tables`
(at most ``limit`` units per tier key, lowest hash first), keeps the tiers disjoint and ranks the
union by (context score, hash rank). Here every tier is one sorted integer key array, so a target's
share of a tier is one ``searchsorted`` range, and the ranking needs no sort of the big tier:

- the tiers matching a phone and its previous or next phone, or both of its neighbours' classes
  (ppn, pp, pn, pcc), all score ≥ 2 — they are few, and sorted;
- the phone-only tier (p) scores 0 or 1 once the units of the other tiers are taken out, and its
  range is already in hash order, so its units follow the sorted ones, score 1 before score 0,
  with positions counted by a running sum; it is not read at all for a context whose sorted tiers
  already fill the ``limit`` (count-aware);
- the class (c) and any-unit tiers hold at most ``limit`` units per key: all of them are kept.

The work is done once per distinct target context (phone, class, neighbours' phones and classes,
back-off level) of a batch, and copied to the targets that share it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.store.prefilter_io import TIERS

_COLS = ("phone", "cls", "prev", "next", "prevc", "nextc")
_SORTED = ("ppn", "pp", "pn", "pcc")   # the tiers scoring ≥ 2 (level 0), ranked by a sort


@dataclass(frozen=True)
class TierIndex:
    """The pre-filter's tier tables with one sorted integer key per tier (build: :meth:`of`)."""

    base: int                                  # radix of the key encoding (codes + 1 < base)
    tiers: dict[str, dict[str, np.ndarray]]    # tier → columns (row, phone, …, hrank), key order
    keys: dict[str, np.ndarray]                # tier → [n] int64 encoded key, non-decreasing

    @classmethod
    def of(cls, tiers: dict[str, dict[str, np.ndarray]]) -> TierIndex:
        """Index ``tiers`` (as :func:`avdb.select.prefilter.tier_tables` ordered them: by key, then hash)."""
        top = max((int(t[c].max(initial=-1)) for t in tiers.values() for c in _COLS if c in t), default=-1)
        base = top + 3            # codes −1 … top, and top + 1 for a code the units never have
        keys = {name: _encode([tiers[name][k] for k in TIERS[name]], base, len(tiers[name]["row"])) for name in TIERS}
        small = {name: {k: (v.astype(np.int32) if k in _COLS else v) for k, v in cols.items()}
                 for name, cols in tiers.items()}
        return cls(base, small, keys)

    def candidates(self, targets: dict[str, np.ndarray], *, limit: int) -> dict[str, np.ndarray]:
        """The candidates of a batch of targets (columns as :func:`avdb.store.prefilter_io.prefilter`
        takes them); returns ``q`` and ``row``, ordered by ``q`` and, within a target, by (score
        descending, hash rank): the SQL query's units, each target as many."""
        q_all = np.asarray(targets["q"], dtype=np.int64)
        cols = {k: np.minimum(np.asarray(targets[k], dtype=np.int64), self.base - 2) for k in _COLS}
        level = np.asarray(targets["level"], dtype=np.int64)
        ctx, inv = _unique_rows(np.stack([level] + [cols[k] for k in _COLS], axis=1), self.base)
        t = {k: ctx[:, i + 1].astype(np.int32) for i, k in enumerate(_COLS)}
        lev = ctx[:, 0]
        parts = [self._level0(t, np.flatnonzero(lev == 0), limit),
                 self._whole(t, np.flatnonzero(lev == 1), "c"), self._whole(t, np.flatnonzero(lev == 2), "any")]
        owner = np.concatenate([p[0] for p in parts])
        count = np.bincount(owner, minlength=len(ctx))
        start = np.cumsum(count) - count
        rows = np.empty(len(owner), np.int64)          # each context's units at their positions
        rows[start[owner] + np.concatenate([p[2] for p in parts])] = np.concatenate([p[1] for p in parts])
        order_q = np.argsort(q_all, kind="stable")
        qs = q_all[order_q]
        n = count[inv[order_q]]
        out_q = np.repeat(qs, n)
        out_row = rows[_ranges(start[inv[order_q]], n)]
        return {"q": out_q, "row": out_row}

    def _range(self, tier: str, t: dict[str, np.ndarray], sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(start, count) of each context ``sel``'s range of ``tier``."""
        k = _encode([t[c][sel] for c in TIERS[tier]], self.base, len(sel))
        keys = self.keys[tier]
        lo = np.searchsorted(keys, k, side="left")
        return lo, np.searchsorted(keys, k, side="right") - lo

    def _gather(self, tier: str, t: dict[str, np.ndarray], sel: np.ndarray):
        """The units of each context's range of ``tier``: (context, position in the tier)."""
        lo, n = self._range(tier, t, sel)
        return np.repeat(sel, n), _ranges(lo, n)

    def _level0(self, t: dict[str, np.ndarray], sel: np.ndarray, limit: int) -> tuple[np.ndarray, ...]:
        """Contexts whose phone the units have: the sorted tiers, then the phone tier.
        Returns (context, unit row, position in the context's list) of every unit passed."""
        if not len(sel):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
        own, row, score, hrank = [], [], [], []
        for tier in _SORTED:
            c, i = self._gather(tier, t, sel)
            x = self.tiers[tier]
            m = _matches(x, i, t, c)
            keep = _disjoint(tier, m)
            c, i = c[keep], i[keep]
            own.append(c)
            row.append(x["row"][i])
            score.append(_score(tuple(v[keep] for v in m)))
            hrank.append(x["hrank"][i])
        c, r, s, h = (np.concatenate(v) for v in (own, row, score, hrank))
        order = np.argsort(_rank_key(c, s, h), kind="stable")
        c, r = c[order], r[order]
        rank = _rank_within(c)
        ok = rank < limit
        c, r, rank = c[ok], r[ok], rank[ok]
        high = np.bincount(c, minlength=len(t["phone"]))       # sorted units per context (≤ limit)
        need = sel[high[sel] < limit]                           # contexts the phone tier must fill
        pc, pi = self._gather("p", t, need)
        x = self.tiers["p"]
        m = _matches(x, pi, t, pc)
        keep = _disjoint("p", m)
        pc, pi = pc[keep], pi[keep]
        one = (m[2] | m[3])[keep]                               # score 1 (else 0)
        ones = np.bincount(pc[one], minlength=len(t["phone"]))
        pos = high[pc] + np.where(one, _rank_within(pc, one), ones[pc] + _rank_within(pc, ~one))
        fits = pos < limit
        return (np.concatenate([c, pc[fits]]), np.concatenate([r, x["row"][pi[fits]]]),
                np.concatenate([rank, pos[fits]]))

    def _whole(self, t: dict[str, np.ndarray], sel: np.ndarray, tier: str) -> tuple[np.ndarray, ...]:
        """Back-off contexts: every unit of the tier's key (at most ``limit``), by (score, hash rank)."""
        if not len(sel):
            return np.zeros(0, np.int64), np.zeros(0, np.int64), np.zeros(0, np.int64)
        c, i = self._gather(tier, t, sel)
        x = self.tiers[tier]
        order = np.argsort(_rank_key(c, _score(_matches(x, i, t, c)), x["hrank"][i]), kind="stable")
        c = c[order]
        return c, x["row"][i[order]], _rank_within(c)


def _encode(cols: list[np.ndarray], base: int, n: int) -> np.ndarray:
    """[n] one int64 per row of integer columns (codes ≥ −1; none: all 0): a radix-``base`` number,
    ordered as the rows are lexicographically."""
    if not cols:
        return np.zeros(n, np.int64)
    k = np.asarray(cols[0], np.int64) + 1
    for col in cols[1:]:
        k = k * base + (np.asarray(col, np.int64) + 1)
    return k


def _unique_rows(rows: np.ndarray, base: int) -> tuple[np.ndarray, np.ndarray]:
    """(unique rows, index of each row's) of small non-negative-or-−1 integer rows, in row order
    (one int64 key per row when it fits, else ``np.unique(axis=0)``)."""
    if float(base) ** rows.shape[1] < 2.0**62:
        key = _encode(list(rows.T), base, len(rows))
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        return rows[first], inv.reshape(-1)
    uniq, inv = np.unique(rows, axis=0, return_inverse=True)
    return uniq, inv.reshape(-1)


def _rank_key(c: np.ndarray, score: np.ndarray, hrank: np.ndarray) -> np.ndarray:
    """One int64 ordering by context ``c``, then score descending (0 … 6), then hash rank."""
    return (c.astype(np.int64) << 36) | ((7 - score.astype(np.int64)) << 32) | hrank.astype(np.int64)


def _matches(x: dict[str, np.ndarray], i: np.ndarray, t: dict[str, np.ndarray], c: np.ndarray):
    """Whether unit ``i`` of a tier agrees with context ``c`` in its previous and next phone and class."""
    return tuple(x[k][i] == t[k][c] for k in ("prev", "next", "prevc", "nextc"))


def _score(m) -> np.ndarray:
    """The SQL query's context score: 2 per neighbour phone that agrees, 1 per neighbour class."""
    prev, nxt, prevc, nextc = m
    return 2 * prev.astype(np.int64) + 2 * nxt + prevc + nextc


def _disjoint(tier: str, m) -> np.ndarray:
    """The SQL query's conditions that keep the tiers disjoint (``prefilter_io.DISJOINT``)."""
    prev, nxt, prevc, nextc = m
    if tier == "ppn":
        return np.ones(len(prev), dtype=bool)
    if tier == "pp":
        return ~nxt
    if tier == "pn":
        return ~prev
    if tier == "pcc":
        return ~prev & ~nxt
    return ~prev & ~nxt & ~(prevc & nextc)


def _ranges(start: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Concatenated ``arange(start[k], start[k] + n[k])``."""
    total = int(n.sum())
    if not total:
        return np.zeros(0, np.int64)
    ends = np.cumsum(n)
    return np.arange(total, dtype=np.int64) + np.repeat(start - (ends - n), n)


def _rank_within(c: np.ndarray, mask: np.ndarray | None = None) -> np.ndarray:
    """Position of each element among the earlier ones of its run of equal ``c`` (``c`` grouped in
    runs); with ``mask``, among the earlier masked ones (the value is meaningful where ``mask``)."""
    if not len(c):
        return np.zeros(0, np.int64)
    m = np.ones(len(c), np.int64) if mask is None else mask.astype(np.int64)
    run = np.r_[0, np.flatnonzero(np.diff(c)) + 1]
    csum = np.cumsum(m) - m                                 # masked ones before each element
    return csum - np.repeat(csum[run], np.diff(np.r_[run, len(c)]))
