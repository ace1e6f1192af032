"""``avdb import --align --aligner generic``: a session's takes labelled from their text by the
generic English front end (:mod:`avdb.align.generic`) instead of models trained on the session
itself (:mod:`avdb.align.selflabel`, the default). For a session of few takes of a real voice the
generic models know more English than a flat start can learn; each take's labels must pass the
front end's confidence, or the import is refused naming the takes."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

from avdb.align.selflabel import AlignPlan, _silence
from avdb.config import GenericConfig
from avdb.errors import InputError


def label_session_generic(plan: AlignPlan, *, cfg: GenericConfig = GenericConfig(),
                          say: Callable[[str], None] | None = None):
    """(the SessionData with every take of ``plan`` labelled, a one-line summary)."""
    from avdb.align.generic import align_text

    data = plan.data
    say = say or (lambda _m: None)
    out, refused, fallbacks = [], [], 0
    say(f"generic front end: aligning {len(plan.to_align)} takes")
    for t in data.takes:
        if t.name in plan.silent:
            out.append(dataclasses.replace(t, phones=_silence(t), words=[], label_source="aligned"))
            continue
        if t.name not in plan.to_align:
            out.append(t)
            continue
        words, labels = plan.transcripts[t.name]
        lexicon = {str(w).lower(): [list(alt) for alt in alts] for w, alts in zip(words, labels)}
        g = align_text(t.audio.samples, " ".join(map(str, words)), lexicon=lexicon, cfg=cfg,
                       source=f"{t.audio_path} (take {t.name})")
        if not g.confidence.ok:
            refused.append(f"{t.name} ({g.confidence.describe()})")
            continue
        fallbacks += g.phone_pass == "split"
        out.append(dataclasses.replace(t, phones=g.phone_intervals(), words=g.word_intervals(), label_source="aligned"))
    if refused:
        raise InputError(data.spec.folder / "takes.tsv",
                         f"the generic front end cannot vouch for the labels of {len(refused)} "
                         f"take{'s' if len(refused) > 1 else ''}: {'; '.join(refused[:4])}{' …' if len(refused) > 4 else ''}",
                         fix="check the texts, or label the session with its own models (--aligner corpus)")
    notes = list(plan.notes)
    if fallbacks:
        notes.append(f"{fallbacks} takes: pocketsphinx's phone pass failed, phones split within the aligned words")
    summary = f"labelled {len(plan.to_align) + len(plan.silent)} takes with the generic English front end (pocketsphinx)"
    return dataclasses.replace(data, takes=out, warnings=tuple(data.warnings) + tuple(notes)), summary
