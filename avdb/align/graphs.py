"""Decoding graphs over the phone HMMs and alignment → interval conversion (pure, no I/O).

:func:`text_graph` composes a transcript: optional silence, word 1 (one chain per alternative
pronunciation), optional short pause (a ``sil`` node), …, word n, optional silence. A phone the
models lack backs off to a modelled phone of its class (:data:`avdb.corpus.phones.PHONE_CLASSES`);
when its class has none either, the error names the phone and the word that needs it.
:func:`loop_graph` is free phone recognition (every phone after every phone, bigram weighted).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avdb.align.decode import NEG_INF, Graph
from avdb.config import MfccConfig
from avdb.corpus.labels import Interval
from avdb.corpus.phones import PHONE_CLASSES, phone_class
from avdb.errors import AvdbError

HOP_S = MfccConfig().hop_s


@dataclass(frozen=True)
class TextGraph:
    """A composed transcript graph. Per node: the phone it stands for (``labels``, what is written
    out), the model it is scored with (``models``: differs from the label after back-off), the word
    index (−1 for silences) and the phone's position in its pronunciation."""

    graph: Graph
    labels: list[str]
    models: list[str]
    word_of: list[int]
    pos_of: list[int]
    alt_of: list[int]
    backoff: dict[str, str] = field(default_factory=dict)   # phone without a model → model used
    rows: np.ndarray | None = None     # [N, 3] the emission rows of each node's states (context-dependent)

    def emissions(self, hmm, xx: np.ndarray) -> np.ndarray:
        """Log emissions [T, N, 3] of every node's states for ``xx`` ([x², x] of standardised features)."""
        from avdb.align.model import logsumexp_components

        rows = self.rows
        assert rows is not None, "text_graph always sets the emission rows"
        uniq, inv = np.unique(rows, return_inverse=True)
        tot = logsumexp_components(hmm.gaussians().scores(xx, uniq))
        return tot[:, inv.reshape(-1)].reshape(len(xx), *rows.shape).astype(np.float64)


def backoff_phone(phone: str, modelled) -> str | None:
    """A modelled phone of ``phone``'s class (the class's own order), or None."""
    for q in PHONE_CLASSES.get(phone_class(phone), ()):
        if q in modelled and q != phone:
            return q
    return None


def text_graph(hmm, prons: list, optional_silence: float = -2.0, *, words: list[str] | None = None,
               where: str = "") -> TextGraph:
    """The forced-alignment graph of a transcript.

    ``prons[w]`` is word w's pronunciation (a list of phones) or its alternatives (a list of such
    lists). Silence nodes are used only when the models have ``sil``; a pause between words costs
    ``optional_silence`` (log weight). ``words`` and ``where`` (e.g. "take s001_r1") name what needs a
    phone that neither has a model nor a modelled phone of its class.
    """
    have = set(hmm.phones)
    sil = "sil" if "sil" in have else None
    labels: list[str] = []
    models: list[str] = []
    word_of: list[int] = []
    pos_of: list[int] = []
    alt_of: list[int] = []
    arcs: list[tuple[int, int, float]] = []
    backoff: dict[str, str] = {}

    def add(phone: str, word: int, pos: int, alt: int) -> int:
        model = phone
        if phone not in have:
            found = backoff_phone(phone, have)
            if found is None:
                wname = f" in word {words[word]!r}" if words and word >= 0 else ""
                raise AvdbError(
                    f"phone {phone!r}{wname}{' of ' + where if where else ''} has no model, nor does any phone "
                    f"of its class ({phone_class(phone)}) — train the aligner on takes that contain it, "
                    "or give phone labels")
            backoff[phone] = model = found
        labels.append(phone)
        models.append(model)
        word_of.append(word)
        pos_of.append(pos)
        alt_of.append(alt)
        return len(labels) - 1

    starts: list[int] = []
    exits: list[int] = []          # nodes a following word may be entered from
    if sil:
        n = add(sil, -1, 0, 0)
        starts.append(n)
        exits = [n]
    for w, alts in enumerate(prons):
        if alts and isinstance(alts[0], str):
            alts = [alts]
        lasts = []
        for k, pron in enumerate(alts):
            first = len(labels)
            for i, p in enumerate(pron):
                add(p, w, i, k)
                if i:
                    arcs.append((first + i - 1, first + i, 0.0))
            arcs += [(src, first, 0.0) for src in exits]
            if w == 0:
                starts.append(first)
            lasts.append(len(labels) - 1)
        exits = list(lasts)
        if sil:
            sn = add(sil, -1, 0, 0)
            weight = optional_silence if w < len(prons) - 1 else 0.0
            arcs += [(last, sn, weight) for last in lasts]
            exits.append(sn)
    if getattr(hmm, "contexts", None):
        keep, arcs, starts, exits, rows = _in_context(hmm, models, arcs, starts, exits)
        labels, models = [labels[n] for n in keep], [models[n] for n in keep]
        word_of, pos_of, alt_of = [word_of[n] for n in keep], [pos_of[n] for n in keep], [alt_of[n] for n in keep]
    else:
        rows = np.array([hmm.index(p) for p in models])[:, None] * 3 + np.arange(3)[None, :]
    N = len(labels)
    a = np.full((N, N), NEG_INF)
    for i, j, wt in arcs:
        a[i, j] = wt
    start = np.full(N, NEG_INF)
    start[starts] = 0.0
    final = np.full(N, NEG_INF)
    final[exits] = 0.0
    idx = [hmm.index(p) for p in models]
    return TextGraph(Graph(a, start, final, hmm.loop[idx], hmm.step[idx]), labels, models, word_of, pos_of,
                     alt_of, backoff, rows)


def _in_context(hmm, models: list[str], arcs, starts, exits):
    """The graph with each node copied once per (previous, next) neighbour context that changes its
    entry or exit state, and arcs only between copies that agree on each other's phone: (node of
    each copy, arcs, starts, exits, rows [N', 3]). An utterance's edges count as silence."""
    from avdb.align.model import ENTRY, EXIT, context_of

    N = len(models)
    preds: list[list[int]] = [[] for _ in range(N)]
    succs: list[list[int]] = [[] for _ in range(N)]
    for i, j, _ in arcs:
        preds[j].append(i)
        succs[i].append(j)
    edge = context_of("sil")
    start_set, exit_set = set(starts), set(exits)

    def eff(n: int, k: int, c: str) -> str | None:          # the context that matters (None: the phone's state)
        return c if (models[n], k, c) in hmm.contexts else None

    copies: dict[tuple[int, str | None, str | None], int] = {}
    keep: list[int] = []
    rows: list[np.ndarray] = []
    for n in range(N):
        lefts = {eff(n, ENTRY, context_of(models[p])) for p in preds[n]} | ({eff(n, ENTRY, edge)} if n in start_set else set())
        rights = {eff(n, EXIT, context_of(models[q])) for q in succs[n]} | ({eff(n, EXIT, edge)} if n in exit_set else set())
        for lc in sorted(lefts, key=str):
            for rc in sorted(rights, key=str):
                copies[(n, lc, rc)] = len(keep)
                keep.append(n)
                rows.append(hmm.node_rows(models[n], lc, rc))
    by_node: dict[int, list[tuple[int, str | None, str | None]]] = {}
    for key in copies:
        by_node.setdefault(key[0], []).append(key)
    new_arcs = []
    for i, j, wt in arcs:
        for (_, li, ri) in by_node[i]:
            if ri != eff(i, EXIT, context_of(models[j])):
                continue
            for (_, lj, rj) in by_node[j]:
                if lj == eff(j, ENTRY, context_of(models[i])):
                    new_arcs.append((copies[(i, li, ri)], copies[(j, lj, rj)], wt))
    new_starts = [copies[(n, lc, rc)] for (n, lc, rc) in copies if n in start_set and lc == eff(n, ENTRY, edge)]
    new_exits = [copies[(n, lc, rc)] for (n, lc, rc) in copies if n in exit_set and rc == eff(n, EXIT, edge)]
    return keep, new_arcs, new_starts, new_exits, np.array(rows, dtype=np.int64)


def loop_graph(hmm, lm_weight: float = 1.0, insertion_penalty: float = -4.0) -> Graph:
    """Free phone recognition: every phone after every phone, weighted by the bigram."""
    arcs = lm_weight * hmm.bigram + insertion_penalty
    return Graph(arcs, lm_weight * hmm.initial, np.zeros(len(hmm.phones)), hmm.loop, hmm.step)


def segments(a, labels: list[str], duration_s: float, T: int, hop_s: float = HOP_S) -> list[Interval]:
    """Node segments → phone intervals in seconds (frame k is centred at k · ``hop_s``)."""
    out = []
    for n, f0, f1 in zip(a.nodes, a.start, a.end):
        t0 = 0.0 if f0 == 0 else (f0 - 0.5) * hop_s
        t1 = duration_s if f1 == T else (f1 - 0.5) * hop_s
        out.append(Interval(round(t0, 5), round(min(t1, duration_s), 5), labels[int(n)]))
    return out


def fill_words(words: list[Interval], duration_s: float) -> list[Interval]:
    """Word intervals with empty intervals in the gaps, tiling 0 … ``duration_s``."""
    out, t = [], 0.0
    for w in words:
        if w.start_s > t + 1e-6:
            out.append(Interval(t, w.start_s, ""))
        out.append(w)
        t = w.end_s
    if t < duration_s - 1e-6:
        out.append(Interval(t, duration_s, ""))
    return out


def word_intervals(a, tg: TextGraph, phones: list[Interval], words: list[str], duration_s: float) -> list[Interval]:
    """Word tier of an alignment through ``tg``: each word spans its phones; gaps are empty."""
    out = []
    for w, word in enumerate(words):
        mine = [iv for iv, n in zip(phones, a.nodes) if tg.word_of[int(n)] == w]
        if mine:
            out.append(Interval(mine[0].start_s, mine[-1].end_s, word))
    return fill_words(out, duration_s)


@dataclass(frozen=True)
class ForcedAlignment:
    phones: list[Interval]       # labels as the pronunciations write them (e.g. ``AH0``), ``sil``
    words: list[Interval]        # the word tier, gaps as empty intervals
    models: list[str]            # the model each phone interval was scored with
    backoff: dict[str, str]      # phone without a model → phone of its class used instead
    states: np.ndarray           # [T] global state index (model · 3 + k) of every frame
    score: float
    frame_ll: np.ndarray | None = None   # [T] emission log-likelihood of the path's state (context rows included)


def force_align(hmm, feats: np.ndarray, duration_s: float, words: list[str], prons: list, *,
                labels: list | None = None, optional_silence: float = -2.0, where: str = "",
                standardised: bool = False, hop_s: float = HOP_S) -> ForcedAlignment:
    """Viterbi forced alignment of ``words`` (their ``prons``: normalised phones, alternatives
    allowed) over ``feats`` [T, D]. ``labels`` mirrors ``prons`` with the labels to write out
    (default: the normalised phones). Raises ValueError when the frames are too few."""
    from avdb.align.decode import viterbi_graph
    from avdb.align.model import squares

    tg = text_graph(hmm, prons, optional_silence, words=words, where=where)
    x = feats if standardised else (feats - hmm.feat_mean) / hmm.feat_std
    emit = tg.emissions(hmm, squares(x))
    a = viterbi_graph(emit, tg.graph)
    out = list(tg.labels)                                   # the label written for each node
    if labels is not None:
        for n, (w, k, i) in enumerate(zip(tg.word_of, tg.alt_of, tg.pos_of)):
            if w >= 0:
                alts = labels[w] if labels[w] and not isinstance(labels[w][0], str) else [labels[w]]
                out[n] = alts[k][i]
    T = len(feats)
    phones = segments(a, out, duration_s, T, hop_s)
    states = np.repeat(np.array([hmm.index(tg.models[int(n)]) for n in a.nodes]), a.end - a.start) * 3 + a.states
    # (the phone states of the path, context rows or not: what avdb.align.coverage compares with recognition)
    node_of = np.repeat(a.nodes, a.end - a.start)
    return ForcedAlignment(phones, word_intervals(a, tg, phones, words, duration_s),
                           [tg.models[int(n)] for n in a.nodes], dict(tg.backoff), states, a.score,
                           emit[np.arange(T), node_of, a.states])
