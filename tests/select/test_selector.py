"""The selector's one construction path: loaded from its stored arrays, it is the same selector."""

from __future__ import annotations

import numpy as np

from avdb.select.lockstep import build_selector, select_batch
from avdb.select.methods import AVDB
from avdb.select.selector import Selector
from avdb.synthesis.synthesizer import split_items


def test_a_selector_loaded_from_its_arrays_is_the_one_that_wrote_them(built_store):
    store, _ = built_store
    with store.connect() as conn:
        built = build_selector(conn, AVDB)
        items = split_items(conn, "validation")[:3]
    loaded = Selector.from_arrays(built.to_arrays(), AVDB, state=built.units.state)
    # built by the same constructor: the same attributes, the same derived arrays
    assert set(vars(loaded)) == set(vars(built))
    assert loaded.vocab == built.vocab and loaded.scales == built.scales
    for k in ("norm", "phone_code", "class_code", "offsets", "lo", "hi", "first", "last", "neighbour_table"):
        np.testing.assert_array_equal(getattr(loaded, k), getattr(built, k), err_msg=k)
    assert set(loaded.tiers) == set(built.tiers)
    for t in built.tiers:
        for col in built.tiers[t]:
            np.testing.assert_array_equal(loaded.tiers[t][col], built.tiers[t][col], err_msg=f"{t}.{col}")
    targets, times = [it.targets for it in items], [it.times for it in items]
    a, b = select_batch(built, targets, times), select_batch(loaded, targets, times)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x.rows, y.rows)
        np.testing.assert_array_equal(x.frames, y.frames)
        np.testing.assert_array_equal(x.running_cost, y.running_cost)


def test_the_running_cost_sums_the_local_costs():
    from avdb.select.selector import Selection

    s = Selection(np.arange(3), np.arange(3), np.array([1.0, 0.5, 2.0]), np.array([0.0, 0.25, 0.0]),
                  np.zeros(3, int), np.ones(3, bool), np.zeros((4, 15)), 3.75)
    np.testing.assert_allclose(s.running_cost, [1.0, 1.75, 3.75])
    assert s.running_cost[-1] == s.total


def test_render_only_levers_leave_the_search_as_it_was(built_store):
    """Configurations that differ only in RENDER_ONLY fields share one search (tune relies on it):
    changing any of them leaves the lattice and the Viterbi path untouched, and the rendering
    alone tells them apart."""
    from avdb.config import replace
    from avdb.levers import TABLE
    from avdb.select.lockstep import chunks
    from avdb.select.selector import RENDER_ONLY

    store, _ = built_store
    with store.connect() as conn:
        sel = build_selector(conn, AVDB)
        items = split_items(conn, "validation")[:4]
    targets, times = [it.targets for it in items], [it.times for it in items]
    ((part, ts, b, c),) = list(chunks(sel, targets, times))
    base = sel.choose(part, c, stacked=b)
    first = sel.render(part, base, ts)
    alt = {lv.name: next(v for v in lv.grid if v != getattr(AVDB, lv.name)) for lv in TABLE
           if lv.name in RENDER_ONLY and any(v != getattr(AVDB, lv.name) for v in lv.grid)}
    alt.update(contact_keep=0.0, lip_floor=0.0, smooth_ms=AVDB.smooth_ms + 20.0)
    assert set(alt) == set(RENDER_ONLY)
    for name, value in alt.items():
        sel.cfg = replace(AVDB, **{name: value})
        ch = sel.choose(part, c, stacked=b)
        for k in ("R", "T", "B", "choice"):
            np.testing.assert_array_equal(getattr(ch, k), getattr(base, k), err_msg=f"{name}: {k}")
        moved = [not np.array_equal(x.frames, y.frames, equal_nan=True) for x, y in zip(sel.render(part, ch, ts), first)]
        if name != "lip_floor":          # (the demo's lips never reach lip_floor's bound: no change to see)
            assert any(moved), f"{name}={value} changes nothing it renders"
    sel.cfg = replace(AVDB, alpha=0.2)                         # a search lever does change the search
    assert not np.array_equal(sel.choose(part, c, stacked=b).T, base.T)
