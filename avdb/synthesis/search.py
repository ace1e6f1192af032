"""Many configurations of one search, with the numbers each would get alone (``avdb tune``, the
ablation and sweeps of ``avdb evaluate`` and ``avdb demo``).

A configuration's fields fall into three groups (:data:`avdb.select.selector.RENDER_ONLY`,
:data:`SELECTION_TIME`, the rest): the rest builds a selector, so configurations that agree there
share one selector, the split's stacked targets and the pre-filter's candidates; those that also
agree outside ``RENDER_ONLY`` share the search (the lattice and the Viterbi path) and differ only
in how the chosen units are rendered.
"""

from __future__ import annotations

import json
from collections import OrderedDict
from typing import TYPE_CHECKING

from avdb.config import SelectConfig, to_dict
from avdb.select.lockstep import chunks, one_blas_thread
from avdb.select.selector import RENDER_ONLY, Choice, Selection, Selector, Targets

if TYPE_CHECKING:
    import numpy as np

    from avdb.store.db import Store
    from avdb.synthesis.synthesizer import SplitItem, Synthesizer

# Fields a :class:`Selector` reads from its ``cfg`` only while selecting and rendering (costs, lattice,
# Viterbi weights, output post-processing): configurations that differ only in these share one built
# selector, its stacked targets and its pre-filter candidates. Every other field (pre-filter cap, cost
# scales, join_velocity, guide_window, mfcc_normalise, fps, …) gets a selector of its own.
SELECTION_TIME = frozenset({"alpha", "candidates", "backoff_penalty", "add_successors", "smooth_ms", "method",
                            "class_weight", "duration_weight", "guide_weight", "guide_blend", "trajectory_smooth",
                            "warp_natural", "fap_smooth", "lead_ms", "guide_evidence", "contact_keep", "lip_floor"})


def selector_key(cfg: SelectConfig) -> str:
    """What a configuration's selector depends on (every field but :data:`SELECTION_TIME`)."""
    return json.dumps({k: v for k, v in to_dict(cfg).items() if k not in SELECTION_TIME}, sort_keys=True)


def choice_key(cfg: SelectConfig) -> str:
    """What a configuration's search depends on (every field but :data:`RENDER_ONLY`)."""
    return json.dumps({k: v for k, v in to_dict(cfg).items() if k not in RENDER_ONLY}, sort_keys=True)


class SearchMemo:
    """Per selector: each group's lock-step chunks (computed once); per configuration's search
    key: the chunks' :class:`Choice` (the last ``keep``)."""

    def __init__(self, keep: int = 16):
        self.keep = keep
        self._chunks: dict[tuple, tuple[Selector, list]] = {}
        self._choices: OrderedDict[tuple, Choice] = OrderedDict()

    def select(self, sel: Selector, group, targets: list[Targets], times: list[np.ndarray], *,
               exclude_takes=None) -> list[Selection]:
        """:func:`avdb.select.lockstep.select_batch` of ``sel`` (with its current ``cfg``) on the
        utterances of ``group`` (a hashable name: always the same utterances)."""
        key = (id(sel), group)
        held = self._chunks.get(key)
        if held is None or held[0] is not sel:
            with one_blas_thread():
                held = (sel, list(chunks(sel, targets, times, exclude_takes=exclude_takes)))
            self._chunks[key] = held
        ck = choice_key(sel.cfg)
        out: list[Selection] = []
        with one_blas_thread():
            for i, (part, ts, b, c) in enumerate(held[1]):
                k = (id(sel), group, i, ck)
                ch = self._choices.get(k)
                if ch is None:
                    ch = sel.choose(part, c, stacked=b)
                    self._choices[k] = ch
                    while len(self._choices) > self.keep:
                        self._choices.popitem(last=False)
                else:
                    self._choices.move_to_end(k)
                out.extend(sel.render(part, ch, ts))
        return out


class SplitSearch:
    """Split synthesis of many configurations of one store: one :class:`Synthesizer` per selector
    key (its selectors switched to each configuration in turn), each split's takes read once, and a
    :class:`SearchMemo`. ``speaker`` as :class:`Synthesizer`'s."""

    def __init__(self, store: Store, *, speaker: str | None = None):
        self.store, self.speaker = store, speaker
        self.memo = SearchMemo()
        self._synths: dict[str, Synthesizer] = {}
        self._items: dict[str, list[SplitItem]] = {}

    def items(self, split: str) -> list[SplitItem]:
        from avdb.synthesis.synthesizer import split_items

        if split not in self._items:
            with self.store.connect() as conn:
                self._items[split] = split_items(conn, split)
        return self._items[split]

    def synthesizer(self, cfg: SelectConfig) -> Synthesizer:
        """The warm synthesizer of ``cfg``'s selector key, switched to ``cfg``."""
        from avdb.synthesis.synthesizer import Synthesizer

        k = selector_key(cfg)
        if k not in self._synths:
            self._synths[k] = Synthesizer(self.store, cfg, speaker=self.speaker, writes=True)
        syn = self._synths[k]
        syn.cfg = cfg
        for sel in syn._selectors.values():
            sel.cfg = cfg                 # selection-time fields only differ from the cfg it was built with
        return syn

    def selections(self, cfg: SelectConfig, split: str) -> list[Selection]:
        """Every take of ``split`` selected and rendered with ``cfg`` (in memory, in take order)."""
        syn = self.synthesizer(cfg)
        results, _ = syn.split_selections(split, self.items(split), memo=self.memo)
        return results

    def split(self, cfg: SelectConfig, split: str, *, run: str, kind: str = "user", log: dict | None = None):
        """:meth:`Synthesizer.split` of ``cfg``, stored as run ``run``."""
        syn = self.synthesizer(cfg)
        return syn.split(split, run=run, kind=kind, log=log, items=self.items(split), memo=self.memo)
