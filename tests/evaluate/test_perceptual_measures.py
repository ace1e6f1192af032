"""The perceptual measures of issue 25 (labiodental contact, rounding, interpenetration, silence
stillness, jitter) on constructed streams, and in the evaluation JSON of the small demo store."""

from __future__ import annotations

import numpy as np

from avdb.evaluate.perceptual import (
    DEFINITIONS,
    closed_levels,
    interpenetration,
    jitter,
    labiodental_contact,
    rounding,
    silence_stillness,
)
from tests.evaluate.talkers import COL, talker


def args(ph):
    return ph["take_id"], ph["phone"], ph["start_s"], ph["end_s"]


def test_labiodental_contact_counts_the_lower_lip_reaching_the_teeth():
    rec, take, t, ph = talker()
    full = labiodental_contact(rec, rec, take, t, *args(ph))
    assert full["phones"] > 5 and full["share"] == 1.0
    low = rec.copy()
    low[:, [COL[52], COL[57], COL[58]]] *= 0.6        # the lower lip stops short of the teeth
    assert labiodental_contact(low, rec, take, t, *args(ph))["share"] == 0.0


def test_rounding_needs_both_narrowing_and_protrusion():
    rec, take, t, ph = talker()
    assert rounding(rec, rec, take, t, *args(ph))["share"] == 1.0
    flat = rec.copy()
    flat[:, [COL[16], COL[17]]] = 0.0                 # corners together but no protrusion
    r = rounding(flat, rec, take, t, *args(ph))
    assert r["phones"] > 5 and r["share"] == 0.0
    midsagittal = rec.copy()                          # corners not captured: protrusion alone counts
    midsagittal[:, [COL[53], COL[54]]] = np.nan
    assert rounding(midsagittal, midsagittal, take, t, *args(ph))["share"] == 1.0


def test_interpenetration_flags_lips_pressed_past_the_closed_level():
    rec, take, t, ph = talker()
    levels = closed_levels(rec, take, t, *args(ph))
    level, rng = levels[""]
    assert 180 < level < 220 and rng > 200            # mid-bilabial closure ≈ 200 FAPU, open ≈ −100
    assert interpenetration(rec, take, levels)["share"] < 0.02
    through = rec.copy()
    through[:, COL[51]] = level + 0.3 * rng - rec[:, COL[52]]   # every frame far past the closed lips
    assert interpenetration(through, take, levels)["share"] == 1.0
    through[:, COL[51]] = level + 0.05 * rng - rec[:, COL[52]]  # within the 10 % tolerance
    assert interpenetration(through, take, levels)["share"] == 0.0
    by_speaker = closed_levels(rec, take, t, *args(ph), {0: "a", 1: "b", 2: "b"})
    assert set(by_speaker) == {"a", "b"}


def test_silence_stillness_and_jitter_compare_with_the_recording():
    rec, take, t, ph = talker()
    assert silence_stillness(rec, rec, take, t, *args(ph))["ratio"] == 1.0
    assert jitter(rec, rec, take)["ratio"] == 1.0
    noisy = rec + np.random.default_rng(1).normal(0, 5, rec.shape)
    assert silence_stillness(noisy, rec, take, t, *args(ph))["ratio"] > 2
    assert jitter(noisy, rec, take)["ratio"] > 1.5


def test_the_evaluation_reports_every_measure_for_the_run_and_each_baseline(built_store):
    _, ev = built_store
    keys = ("bilabial_closure", "labiodental_contact", "rounding", "interpenetration", "silence_stillness",
            "jitter", "lag_frames")
    assert set(keys) <= set(DEFINITIONS)
    for sp, d in ev["splits"].items():
        p = d["perceptual"]
        assert all(k in p for k in keys)
        assert p["interpenetration"] is not None and 0.0 <= p["interpenetration"] <= 1.0
        assert p["jitter"] is not None and p["jitter"] > 0
        pw = ev["baselines"]["phone_window"][sp]["perceptual"]
        assert all(k in pw for k in keys)


def test_the_evaluation_states_the_unit_share(built_store):
    """paper's frames are all units; avdb's built-in keeps at least half of every frame from units."""
    from avdb.select.methods import AVDB, PAPER, unit_share

    _, ev = built_store
    assert ev["unit_share"] == 1.0 == unit_share(PAPER)
    assert unit_share(AVDB) >= 0.5
