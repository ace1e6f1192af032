"""The flat start's initial segmentation from the generic front end (``SelfLabelConfig.seed``, issue 30).

Where pocketsphinx's en-us models follow the voice (real speech), their alignment of a take is a far
better first segmentation than the uniform one: on the shared real samples 56–92 % of boundaries
within 20 ms of the corpora's labels against 3–67 % (README, ``tools/measure_seed.py``). Each take
is seeded only when the front end vouches for its alignment (its confidence); a probe of the first
few takes finds a voice it cannot follow (the demo's synthetic one) at the cost of those few.
"""

from __future__ import annotations

from collections.abc import Callable

from avdb.config import GenericConfig


def align_generic(t, transcripts: dict, cfg: GenericConfig = GenericConfig()):
    """The generic front end's :class:`~avdb.align.generic.GenericLabels` of take ``t``, its words and
    their pronunciations from ``transcripts`` (an alignment plan's: take → (words, per word its
    alternative pronunciations))."""
    from avdb.align.generic import align_text

    words, labels = transcripts[t.name]
    lexicon = {str(w).lower(): [list(alt) for alt in alts] for w, alts in zip(words, labels)}
    return align_text(t.audio.samples, " ".join(map(str, words)), lexicon=lexicon, cfg=cfg,
                      source=f"{t.audio_path} (take {t.name})")


def generic_seeds(todo: list, transcripts: dict, *, hop_s: float, probe: int | None = None,
                  cfg: GenericConfig = GenericConfig(),
                  say: Callable[[str], None] | None = None) -> dict[str, list[tuple[str, int, int]]]:
    """Per take of ``todo`` (those to align, with their ``transcripts``), the generic front end's phones as frame spans (phone, first
    frame, end frame; frames of ``hop_s``): the flat start's initial segmentation. Takes the front
    end cannot vouch for (its confidence) get none and are segmented uniformly. With ``probe``,
    when it vouches for none of the first ``probe`` takes the voice is one it cannot follow (a
    synthetic voice such as the demo's): the rest are not tried and no take is seeded."""
    say = say or (lambda _m: None)
    out: dict[str, list[tuple[str, int, int]]] = {}
    for k, t in enumerate(todo):
        if probe is not None and k == probe and not out:
            say(f"aligner: the generic front end vouches for none of the first {probe} takes: uniform segmentation")
            return {}
        g = align_generic(t, transcripts, cfg)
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
