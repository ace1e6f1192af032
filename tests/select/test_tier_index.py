"""The pre-filter in numpy (avdb/select/tier_index.py) passes the SQL query's units to every target,
so selection gives the same units and frames either way (issue 26)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from avdb.config import replace
from avdb.select.lockstep import build_selector
from avdb.select.methods import AVDB, PAPER
from avdb.store.prefilter_io import prefilter
from avdb.synthesis.synthesizer import split_items


@pytest.fixture(scope="module")
def selector(built_store):
    store, _ = built_store
    with store.connect() as conn:
        return build_selector(conn, AVDB)


def pairs(res):
    """(target, unit row) pairs in a canonical order (the SQL query's order within a target is its own)."""
    o = np.lexsort((res["row"], res["q"]))
    return np.stack([res["q"][o], res["row"][o]], axis=1)


def every_context(sel) -> dict[str, np.ndarray]:
    """Targets of every kind: each phone the units have (and two they lack, one of a known class and
    one of an unknown class) between neighbours that agree in phone, in class only, or not at all,
    and at utterance edges."""
    phones = sel.phones_present.tolist()
    cls_of = {int(p): int(c) for p, c in zip(sel.phone_code, sel.class_code)}
    known_cls = sel.classes_present.tolist()
    new_known = sel.code(np.array(["zz_unseen_a"]))[0]       # a phone the units lack, of a known class
    new_cls = sel.code(np.array(["zz_unseen_class"]))[0]
    new_other = sel.code(np.array(["zz_unseen_b"]))[0]       # … and one of a class they lack
    cls_of[int(new_known)], cls_of[int(new_other)] = known_cls[0], int(new_cls)
    rows = []
    neighbours = [-1, *phones[:: max(1, len(phones) // 6)], int(new_known)]
    for p in [*phones, int(new_known), int(new_other)]:
        for a, b in itertools.product(neighbours, repeat=2):
            rows.append((p, cls_of[p], a, b, cls_of.get(a, -1), cls_of.get(b, -1)))
        # the unit contexts themselves: neighbours the units do have, so the context tiers fill
        own = np.flatnonzero(sel.coded.phone == p)[:8]
        for r in own:
            rows.append((p, cls_of[p], int(sel.coded.prev[r]), int(sel.coded.next[r]), int(sel.coded.prevc[r]),
                         int(sel.coded.nextc[r])))
            rows.append((p, cls_of[p], int(sel.coded.next[r]), int(sel.coded.prev[r]), int(sel.coded.prevc[r]),
                         int(sel.coded.nextc[r])))     # the classes agree, the phones need not
    t = np.array(rows, dtype=np.int64)
    level = np.where(np.isin(t[:, 0], sel.phones_present), 0, np.where(np.isin(t[:, 1], sel.classes_present), 1, 2))
    return {"q": np.arange(len(t)), "phone": t[:, 0], "cls": t[:, 1], "prev": t[:, 2], "next": t[:, 3],
            "prevc": t[:, 4], "nextc": t[:, 5], "level": level}


@pytest.mark.parametrize("limit", [1, 3, 20, 200])
def test_every_context_gets_the_units_of_the_sql_query(selector, limit):
    """Every phone/context case, with the back-off tiers (a phone the units lack: its class, or any
    unit) and phones with fewer units than the limit (the small demo store has few)."""
    from avdb.select.prefilter import tier_tables
    from avdb.select.tier_index import TierIndex

    sel = selector
    targets = every_context(sel)
    assert set(np.unique(targets["level"]).tolist()) == {0, 1, 2}
    counts = np.bincount(sel.phone_code)
    assert (counts[sel.phones_present] < 200).any()            # phones short of the 200-unit limit
    tiers = tier_tables(sel.coded, limit)
    import duckdb

    from avdb.store.prefilter_io import register_tiers

    duck = duckdb.connect(":memory:")
    register_tiers(duck, tiers)
    want = prefilter(duck, targets, limit=limit)
    got = TierIndex.of(tiers).candidates(targets, limit=limit)
    np.testing.assert_array_equal(got["q"], want["q"])        # ordered by target, as many units each
    np.testing.assert_array_equal(pairs(got), pairs(want))
    # within a target: by context score (descending), then hash rank
    cols = sel.coded.columns()
    score = sum(w * (cols[k][got["row"]] == targets[k][got["q"]]) for k, w in
                (("prev", 2), ("next", 2), ("prevc", 1), ("nextc", 1)))
    key = got["q"] * 10**9 - score * 10**7 + cols["hrank"][got["row"]]
    assert (np.diff(key) > 0).all()


@pytest.mark.parametrize("cfg", [PAPER, AVDB, replace(AVDB, prefilter=5, candidates=3)], ids=["paper", "avdb", "few"])
def test_selection_is_the_same_with_either_prefilter(built_store, cfg):
    """The same units and frames, bit for bit, from the numpy pre-filter and from the SQL query."""
    store, _ = built_store
    with store.connect() as conn:
        sel = build_selector(conn, cfg)
        items = split_items(conn, "validation") + split_items(conn, "test")
    targets, times = [it.targets for it in items], [it.times for it in items]
    b = sel.stack(targets)
    assert (b.level == 0).all()
    a = sel.select(targets, sel.candidates(b, sql=True), times, stacked=b)
    c = sel.select(targets, sel.candidates(b), times, stacked=b)
    for x, y in zip(a, c):
        np.testing.assert_array_equal(x.rows, y.rows)
        np.testing.assert_array_equal(x.frames, y.frames)
        assert x.total == y.total
