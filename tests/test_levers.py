"""The lever table (avdb/levers.py) is the one place a tunable is named: config's defaults, the
ablation, the tune grid, the sweep and the report all read it, so none can drift from the others."""

from __future__ import annotations

import dataclasses

from avdb import levers
from avdb.config import SelectConfig
from avdb.evaluate.sweep import SWEEPABLE
from avdb.evaluate.tune import GRID
from avdb.select.methods import ALL_LEVERS, AVDB, ON_VALUES, PAPER, ablations, levers_of

# SelectConfig fields that are not tunables (structure of the method, not a weight to choose)
NOT_TUNABLES = {"context_weights", "edge_penalty", "backoff_penalty", "add_successors", "smooth_ms", "fps",
                "brute_force", "method", "window_model", "lip_floor_margin", "detrend_share", "window_min_units"}


def test_every_tunable_of_select_config_has_one_row_and_its_default():
    fields = {f.name: f.default for f in dataclasses.fields(SelectConfig)}
    assert set(fields) - NOT_TUNABLES == set(levers.BY_NAME)
    assert len(levers.BY_NAME) == len(levers.TABLE)                       # each name once
    for t in levers.TABLE:
        assert fields[t.name] == t.paper_value, t.name
        assert t.doc and "\n" not in t.doc


def test_every_lever_is_off_in_paper_and_tried_by_ablation_and_tune():
    assert ALL_LEVERS == levers.LEVER_NAMES and "duration_weight" in ALL_LEVERS
    names = set(ablations())
    for k in ALL_LEVERS:
        lever = levers.BY_NAME[k]
        assert getattr(PAPER, k) == 0.0 and lever.on_value, k
        assert ON_VALUES[k] == lever.on_value
        assert f"avdb-{k}" in names or f"avdb+{k}" in names, k          # the ablation tries it
        if lever.grid:                                                   # tune tries it, and off
            assert k in GRID and 0.0 in GRID[k] and len(GRID[k]) >= 2, k
        else:                    # a constraint (contact_keep, lip_floor): built in, never tuned off
            assert lever.builtin and k not in GRID, k
        assert SWEEPABLE[k] is float
    assert set(levers_of(AVDB)) == {t.name for t in levers.TABLE if t.builtin}


def test_tune_visits_the_table_in_its_order_and_sweeps_parse_by_kind():
    assert list(GRID) == [t.name for t in levers.TABLE if t.grid]
    assert GRID["candidates"] == (15, 30, 60) and all(isinstance(v, int) for v in GRID["candidates"])
    assert SWEEPABLE["candidates"] is int and SWEEPABLE["prefilter"] is int and "prefilter" not in GRID
    for t in levers.TABLE:
        assert all(isinstance(v, (int, float)) for v in t.grid)
        for g in t.through:
            assert levers.BY_NAME[g].is_lever, (t.name, g)


def test_a_lever_that_acts_through_others_is_tried_on_paper_with_them():
    tuned = dataclasses.replace(AVDB, guide_evidence=5.0, fap_smooth=1.0)
    abl = ablations(tuned)
    assert abl["paper+guide_evidence"].guide_weight == tuned.guide_weight
    assert abl["paper+guide_evidence"].guide_blend == tuned.guide_blend
    assert abl["paper+fap_smooth"].trajectory_smooth == tuned.trajectory_smooth
    assert abl["paper+class_weight"].trajectory_smooth == 0.0          # a lever on its own stays alone
