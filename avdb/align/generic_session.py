"""``avdb import --align --aligner generic``: a session's takes labelled from their text by the
generic English front end (:mod:`avdb.align.generic`) instead of models trained on the session
itself (:mod:`avdb.align.selflabel`, the default). For a session of few takes of a real voice the
generic models know more English than a flat start can learn; each take's labels must pass the
front end's confidence, or the import is refused naming the takes. :func:`generic_seeds` gives the
same alignments to the flat start as its initial segmentation (``SelfLabelConfig.seed``)."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from avdb.align.selflabel import AlignPlan, takes_to_align, with_labels
from avdb.config import GenericConfig
from avdb.errors import InputError


def align_generic(t, plan: AlignPlan, cfg: GenericConfig = GenericConfig()):
    """The generic front end's :class:`~avdb.align.generic.GenericLabels` of take ``t`` of ``plan``
    (its words, their pronunciations from the plan's lexicon)."""
    from avdb.align.generic import align_text

    words, labels = plan.transcripts[t.name]
    lexicon = {str(w).lower(): [list(alt) for alt in alts] for w, alts in zip(words, labels)}
    return align_text(t.audio.samples, " ".join(map(str, words)), lexicon=lexicon, cfg=cfg,
                      source=f"{t.audio_path} (take {t.name})")


def generic_seeds(plan: AlignPlan, *, hop_s: float, probe: int | None = None, cfg: GenericConfig = GenericConfig(),
                  say: Callable[[str], None] | None = None) -> dict[str, list[tuple[str, int, int]]]:
    """Per take of ``plan`` to align, the generic front end's phones as frame spans (phone, first
    frame, end frame; frames of ``hop_s``): the flat start's initial segmentation. Takes the front
    end cannot vouch for (its confidence) get none and are segmented uniformly. With ``probe``,
    when it vouches for none of the first ``probe`` takes the voice is one it cannot follow (a
    synthetic voice such as the demo's): the rest are not tried and no take is seeded."""
    say = say or (lambda _m: None)
    todo = takes_to_align(plan)
    out: dict[str, list[tuple[str, int, int]]] = {}
    for k, t in enumerate(todo):
        if probe is not None and k == probe and not out:
            say(f"aligner: the generic front end vouches for none of the first {probe} takes: uniform segmentation")
            return {}
        g = align_generic(t, plan, cfg)
        if not g.confidence.ok:
            continue
        T = int(t.audio.duration_s / hop_s) + 1
        spans = []
        for p, a, b in g.phones:
            i, j = min(T - 1, int(round(a / hop_s))), min(T, int(round(b / hop_s)))
            if j > i:
                spans.append((p, i, j))
        if spans:
            out[t.name] = spans
    say(f"aligner: the generic front end segments {len(out)} of {len(todo)} takes for the flat start")
    return out


def label_session_generic(plan: AlignPlan, *, cfg: GenericConfig = GenericConfig(),
                          say: Callable[[str], None] | None = None):
    """(the SessionData with every take of ``plan`` labelled, a one-line summary)."""
    data = plan.data
    say = say or (lambda _m: None)
    todo = takes_to_align(plan)
    done, refused, fallbacks = {}, [], 0
    say(f"generic front end: aligning {len(todo)} takes")
    for t in todo:
        g = align_generic(t, plan, cfg)
        if not g.confidence.ok:
            refused.append(f"{t.name} ({g.confidence.describe()})")
            continue
        fallbacks += g.phone_pass == "split"
        done[t.name] = dataclasses.replace(t, phones=g.phone_intervals(), words=g.word_intervals(),
                                           label_source="aligned")
    if refused:
        raise InputError(data.spec.folder / "takes.tsv",
                         f"the generic front end cannot vouch for the labels of {len(refused)} "
                         f"take{'s' if len(refused) > 1 else ''}: {'; '.join(refused[:4])}{' …' if len(refused) > 4 else ''}",
                         fix="check the texts, or label the session with its own models (--aligner corpus)")
    notes = list(plan.notes)
    if fallbacks:
        notes.append(f"{fallbacks} takes: pocketsphinx's phone pass failed, phones split within the aligned words")
    summary = f"labelled {len(plan.to_align) + len(plan.silent)} takes with the generic English front end (pocketsphinx)"
    return dataclasses.replace(data, takes=with_labels(plan, done), warnings=tuple(data.warnings) + tuple(notes)), summary
