"""The flat start seeded by the generic front end (issue 30, ``SelfLabelConfig.seed``).

Where the generic front end follows the voice (real speech), its alignment segments the flat start
instead of the uniform segmentation; where it cannot (the demo's synthetic voice) a probe of a few
takes finds that out cheaply and the flat start is today's."""

from __future__ import annotations

import dataclasses

import pytest

from avdb.config import SelfLabelConfig
from avdb.errors import ConfigError
from tests.conftest import REAL

M01 = REAL / "hprc" / "M01_B01_S01_R01_N.mat"


def _one_take_session(path):
    """An HPRC file as a transcript-only session (its phones kept apart as the reference)."""
    from avdb.align.selflabel import plan_alignment
    from avdb.config import ImportConfig
    from avdb.corpus.adapters.hprc import load_hprc

    data = load_hprc([path], ImportConfig())
    ref = [(iv.label, iv.start_s, iv.end_s) for iv in data.takes[0].phones]
    bare = dataclasses.replace(data, takes=[dataclasses.replace(t, phones=[], words=[]) for t in data.takes])
    return plan_alignment(bare), ref


def _within_20ms(data, ref) -> float:
    from avdb.evaluate.boundaries import boundary_errors

    err, _ = boundary_errors([(iv.label, iv.start_s, iv.end_s) for iv in data.takes[0].phones], ref)
    return float((err <= 0.02).mean())


def test_an_unknown_seed_is_a_config_error():
    with pytest.raises(ConfigError, match="seed"):
        SelfLabelConfig(seed="uniform")
    with pytest.raises(ConfigError, match="seed_probe"):
        SelfLabelConfig(seed_probe=0)


@pytest.mark.real
@pytest.mark.skipif(not M01.exists(), reason="../shared/data/real is not present")
def test_a_real_voice_seeded_by_the_generic_front_end_lands_nearer_its_corpus_labels():
    """HPRC M01's sentence alone (a session of one take, too little for a flat start to learn the
    phones from): seeded, more of its boundaries fall within 20 ms of the corpus's own labels
    (measured 70 % against 48 % from the uniform segmentation)."""
    from avdb.align.selflabel import label_session

    plan, ref = _one_take_session(M01)
    lines: list[str] = []
    seeded, _ = label_session(plan, cfg=SelfLabelConfig(seed="auto"), say=lines.append)
    flat, _ = label_session(plan, cfg=SelfLabelConfig(seed="flat"))
    assert any("1 takes segmented by the generic front end" in ln for ln in lines), lines
    assert _within_20ms(seeded, ref) > _within_20ms(flat, ref) + 0.1


@pytest.mark.real
@pytest.mark.skipif(not M01.exists(), reason="../shared/data/real is not present")
def test_seeds_are_the_generic_phones_in_order_on_the_takes_frames():
    from avdb.align.seed import generic_seeds
    from avdb.align.selflabel import FEATURE_HOP_S, takes_to_align

    plan, _ = _one_take_session(M01)
    take = plan.data.takes[0]
    seeds = generic_seeds(takes_to_align(plan), plan.transcripts, hop_s=FEATURE_HOP_S)
    spans = seeds[take.name]
    T = int(take.audio.duration_s / FEATURE_HOP_S) + 1
    words, prons = plan.transcripts[take.name]
    said = {p.lower().rstrip("012") for alts in prons for alt in alts for p in alt} | {"sil"}
    assert {p for p, _, _ in spans} <= said
    assert all(0 <= a < b <= T for _, a, b in spans)
    assert all(b0 <= a1 for (_, _, b0), (_, a1, _) in zip(spans, spans[1:]))
    assert spans[-1][2] >= T - 2 and spans[0][1] <= 1                       # the whole take


def test_a_voice_the_generic_front_end_cannot_follow_is_probed_then_segmented_uniformly(demo_corpus, monkeypatch):
    """The demo's synthetic voice: no seed after the probe's few takes, and the rest are not tried."""
    from avdb.align import seed
    from avdb.align.selflabel import FEATURE_HOP_S, plan_alignment, takes_to_align
    from avdb.corpus.session import load_session

    data = load_session(demo_corpus)
    plan = plan_alignment(dataclasses.replace(data, takes=[dataclasses.replace(t, phones=[], words=[])
                                                           for t in data.takes]))
    tried = []
    real = seed.align_generic
    monkeypatch.setattr(seed, "align_generic", lambda t, tr, cfg: tried.append(t.name) or real(t, tr, cfg))
    lines: list[str] = []
    assert seed.generic_seeds(takes_to_align(plan), plan.transcripts, hop_s=FEATURE_HOP_S, probe=2,
                              say=lines.append) == {}
    assert len(tried) == 2 and len(plan.to_align) > 2
    assert any("vouches for none of the first 2 takes" in ln for ln in lines), lines
