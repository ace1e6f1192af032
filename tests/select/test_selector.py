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
