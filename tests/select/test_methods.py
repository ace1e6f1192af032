"""The named methods: ``paper`` is Eq. 2–4 only; ``avdb``'s levers switch off to ``paper`` exactly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from avdb.config import replace
from avdb.select.lockstep import build_selector
from avdb.select.methods import ALL_LEVERS, AVDB, LEVERS, PAPER, ablations
from avdb.store.cache_io import cache_dir
from avdb.synthesis.synthesizer import synth_file
from tests.select.oracles import join_costs, target_costs_reference, viterbi_reference


@pytest.fixture
def take(demo_corpus):
    return demo_corpus / "t002_r1.wav", demo_corpus / "t002_r1.TextGrid"


def test_paper_is_viterbi_on_equations_2_to_4(built_store, take):
    store, _ = built_store
    r = synth_file(store, *take, cfg=PAPER)
    with store.connect() as conn:
        sel = build_selector(conn, PAPER)
        b = sel.stack([r.targets])
        c = sel.lattice(b, sel.candidates(b))
        q, row, cost, bo = c.q, c.row, c.cost, c.backoff
    s, a = sel.scales, PAPER.alpha
    # Eq. 3 (+ back-off penalty, 0 here) recomputed independently for every lattice candidate
    nb = {m: sel.neighbour_table[m + 2] for m in (-2, -1, 1, 2)}
    eq3 = target_costs_reference(b.norm, b.is_vowel, q, row, sel.norm, nb, weights=PAPER.context_weights,
                                 edge_penalty=PAPER.edge_penalty * s.d_med, groups=b.utt)
    np.testing.assert_allclose(cost, eq3 + PAPER.backoff_penalty * s.d_med * bo, rtol=1e-6)
    steps = [np.flatnonzero(q == j) for j in range(len(r.targets))]
    tgt = [a * cost[i] / s.s_a for i in steps]
    u = sel.units
    jn = [None] + [(1 - a) * join_costs(u.fap_last[row[steps[j - 1]]], u.fap_first[row[steps[j]]],
                                        u.next_row[row[steps[j - 1]]][:, None] == row[steps[j]][None, :]) / s.s_v
                   for j in range(1, len(steps))]
    best = viterbi_reference(tgt, jn)
    chosen = np.array([row[steps[j]][c] for j, c in enumerate(best.choice)])
    assert (chosen == r.selection.rows).all()
    assert r.selection.total == pytest.approx(best.total, rel=1e-6)


def test_every_lever_off_restores_paper_exactly(built_store, take):
    store, _ = built_store
    paper = synth_file(store, *take, cfg=PAPER)
    off = replace(AVDB, method="paper", **{k: 0.0 for k in ALL_LEVERS})
    assert off == PAPER
    again = synth_file(store, *take, cfg=replace(AVDB, **{k: 0.0 for k in ALL_LEVERS}))
    assert (again.selection.rows == paper.selection.rows).all()
    np.testing.assert_array_equal(again.selection.frames, paper.selection.frames)
    improved = synth_file(store, *take, cfg=AVDB)
    assert not np.array_equal(improved.selection.frames, paper.selection.frames)


def test_improved_choices_are_deterministic(built_store, take):
    store, _ = built_store
    first = synth_file(store, *take, cfg=AVDB)
    shutil.rmtree(cache_dir(store.path), ignore_errors=True)   # a selector built anew must choose the same
    second = synth_file(store, *take, cfg=AVDB)
    assert (first.selection.rows == second.selection.rows).all()
    np.testing.assert_array_equal(first.selection.frames, second.selection.frames)


def test_ablation_set_names_each_lever_both_ways():
    names = set(ablations())
    for k in LEVERS:
        assert f"paper+{k}" in names and f"avdb-{k}" in names
    assert {"paper", "avdb"} <= names
    for k in ("guide_window", "join_velocity", "warp_natural", "fap_smooth"):   # off in AVDB: tried on
        if k not in LEVERS:
            assert getattr(ablations()[f"avdb+{k}"], k) == 1.0
    tuned = replace(AVDB, guide_window=1.0, join_velocity=1.0, warp_natural=1.0, fap_smooth=1.0)
    names = ablations(tuned)
    for k in ("guide_window", "join_velocity", "warp_natural", "fap_smooth"):
        assert names[f"avdb-{k}"] == replace(tuned, **{k: 0.0})
        assert getattr(names[f"paper+{k}"], k) == 1.0
    # the window guide acts through guide_weight / guide_blend, so it is added with them
    assert names["paper+guide_window"].guide_blend == tuned.guide_blend


# (window_min_units 0: the test corpus has fewer training units per phone than the window guide asks for)
NEW_LEVERS = {"guide_window": {"guide_window": 1.0, "guide_blend": 0.5, "window_min_units": 0.0}, "join_velocity": {"join_velocity": 3.0},
              "warp_natural": {"warp_natural": 1.0}, "fap_smooth": {"fap_smooth": 1.0, "trajectory_smooth": 25.0},
              "lead_ms": {"lead_ms": 20.0},
              "guide_evidence": {"guide_evidence": 50.0, "guide_weight": 10.0, "guide_blend": 0.5}}


def test_every_lever_is_off_in_paper():
    for k in ALL_LEVERS:
        assert getattr(PAPER, k) == 0.0, k


@pytest.mark.parametrize("lever", sorted(NEW_LEVERS))
def test_each_new_lever_switches_on_and_off(built_store, take, lever):
    """On, it changes the output; off (0), the output is the one without it, exactly."""
    store, _ = built_store
    on = replace(PAPER, method="avdb", **NEW_LEVERS[lever])
    off = replace(on, **{lever: 0.0})
    a, b = synth_file(store, *take, cfg=on), synth_file(store, *take, cfg=off)
    assert np.isfinite(a.selection.frames[:, 0]).all()
    assert not np.array_equal(a.selection.frames, b.selection.frames)
    again = synth_file(store, *take, cfg=replace(off, method="paper", **{k: 0.0 for k in NEW_LEVERS[lever]}))
    np.testing.assert_array_equal(again.selection.frames, synth_file(store, *take, cfg=PAPER).selection.frames)


def test_sweep_arguments_are_checked():
    from avdb.errors import AvdbError
    from avdb.evaluate.sweep import parse_sweep

    assert parse_sweep("alpha=0,0.5,1") == ("alpha", [0.0, 0.5, 1.0])
    assert parse_sweep("candidates=10,30") == ("candidates", [10, 30])
    with pytest.raises(AvdbError, match="KEY=V1,V2"):
        parse_sweep("nonsense=1")
    with pytest.raises(AvdbError, match="must be numbers"):
        parse_sweep("alpha=a,b")


def test_lead_shifts_the_output_by_whole_frames(built_store, take):
    """lead_ms of two frames: frame i shows what frame i + 2 shows without it (and the lag is −2)."""
    from avdb.evaluate.perceptual import lag_frames

    store, _ = built_store
    base = synth_file(store, *take, cfg=PAPER)
    two = 2000.0 / PAPER.fps
    led = synth_file(store, *take, cfg=replace(PAPER, method="avdb", lead_ms=two))
    a, b = led.selection.frames, base.selection.frames
    np.testing.assert_allclose(a[5:-5], b[7:-3], atol=1e-6)
    assert lag_frames(a, b, np.zeros(len(a)))["lag"] == -2


def test_guide_evidence_trusts_a_guide_by_its_units(built_store, take):
    """guide_evidence = k weighs the guide n / (n + k) for a target whose phone has n training units:
    a k far above every n is the guide switched off; a k far below is the full guide."""
    store, _ = built_store
    guided = replace(PAPER, method="avdb", guide_weight=10.0, guide_blend=0.5, trajectory_smooth=25.0)
    unguided = replace(guided, guide_weight=0.0, guide_blend=0.0)
    frames = lambda cfg: synth_file(store, *take, cfg=cfg).selection.frames  # noqa: E731
    np.testing.assert_allclose(frames(replace(guided, guide_evidence=1e-9)), frames(guided), atol=1e-4)
    np.testing.assert_allclose(frames(replace(guided, guide_evidence=1e12)), frames(unguided), atol=1e-4)
    with store.connect() as conn:
        sel = build_selector(conn, replace(guided, guide_evidence=5.0))
    b = sel.stack([synth_file(store, *take, cfg=guided).targets])
    n = sel.phone_counts[b.phone]
    np.testing.assert_allclose(sel.guide_trust(b), n / (n + 5.0))
