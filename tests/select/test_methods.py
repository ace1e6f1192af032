"""The named methods: ``paper`` is Eq. 2–4 only; ``avdb``'s levers switch off to ``paper`` exactly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from avdb.config import replace
from avdb.store.cache_io import cache_dir
from avdb.select.methods import AVDB, LEVERS, PAPER, ablations
from avdb.select.synth import build_selector, synth_file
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
    off = replace(AVDB, method="paper", **{k: 0.0 for k in LEVERS})
    assert off == PAPER
    again = synth_file(store, *take, cfg=replace(AVDB, **{k: 0.0 for k in LEVERS}))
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


def test_sweep_arguments_are_checked():
    from avdb.errors import AvdbError
    from avdb.evaluate.sweep import parse_sweep

    assert parse_sweep("alpha=0,0.5,1") == ("alpha", [0.0, 0.5, 1.0])
    assert parse_sweep("candidates=10,30") == ("candidates", [10, 30])
    with pytest.raises(AvdbError, match="KEY=V1,V2"):
        parse_sweep("nonsense=1")
    with pytest.raises(AvdbError, match="must be numbers"):
        parse_sweep("alpha=a,b")
