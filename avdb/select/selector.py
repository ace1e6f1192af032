"""Unit selection for one utterance: pre-filtered candidates → costs → Viterbi → FAP stream.

Stages (DESIGN.md §5): prefilter (SQL, batched, in :mod:`avdb.select.prefilter`) → target cost
(Eq. 3) → keep the best ``candidates`` + add the successors of the previous step's candidates →
join cost (Eq. 4) → Viterbi on the normalised total (Eq. 2) → concatenate.
:class:`Selector` holds everything that does not depend on the input (built once, reused warm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avdb.config import SelectConfig
from avdb.select.concatenate import concatenate
from avdb.select.costs import join_costs, neighbour_rows, target_costs
from avdb.select.viterbi import viterbi
from avdb.store.units_io import UnitTable


@dataclass(frozen=True)
class Targets:
    """The phones of an input utterance with their acoustic vectors."""

    phone: np.ndarray       # [n] object
    phone_class: np.ndarray  # [n] object
    is_vowel: np.ndarray    # [n] bool
    start_s: np.ndarray     # [n]
    end_s: np.ndarray       # [n]
    acoustic: np.ndarray    # [n, 48] CMS MFCC thirds (not std-normalised)

    def __len__(self) -> int:
        return len(self.phone)


@dataclass(frozen=True)
class Scales:
    """Cost normalisers: s_a, s_v of Eq. 2 and d_med (median one-phone acoustic distance)."""

    s_a: float
    s_v: float
    d_med: float


@dataclass(frozen=True)
class Selection:
    rows: np.ndarray          # [n] chosen UnitTable rows
    unit_id: np.ndarray       # [n]
    target_cost: np.ndarray   # [n] normalised α·C^a/s_a of each chosen unit
    join_cost: np.ndarray     # [n] normalised (1−α)·C^v/s_v into each chosen unit
    backoff: np.ndarray       # [n] 0 phone match, 1 class, 2 any unit
    natural: np.ndarray       # [n] unit j directly follows unit j−1 in its take
    frames: np.ndarray        # [n_frames, 15] FAPU
    total: float


@dataclass
class Selector:
    units: UnitTable
    scales: Scales
    cfg: SelectConfig
    norm: np.ndarray = field(init=False)
    neighbours: dict[int, np.ndarray] = field(init=False)

    def __post_init__(self):
        self.norm = (self.units.acoustic / np.tile(self.units.mfcc_std, 3)).astype(np.float32)
        self.neighbours = {m: neighbour_rows(self.units.prev_row, self.units.next_row, m)
                           for m in (-2, -1, 1, 2)}
        self.offsets = np.array([self.units.take_offset[int(t)] for t in self.units.take_id])
        self.lo = np.array([self.units.take_span[int(t)][0] for t in self.units.take_id])
        self.hi = np.array([self.units.take_span[int(t)][1] for t in self.units.take_id])

    def normalise(self, acoustic: np.ndarray) -> np.ndarray:
        return (acoustic / np.tile(self.units.mfcc_std, 3)).astype(np.float32)

    def costs_for(self, tgt_norm, targets: Targets, cand_target, cand_row, backoff) -> np.ndarray:
        cfg = self.cfg
        c = target_costs(tgt_norm, targets.is_vowel, cand_target, cand_row, self.norm, self.neighbours,
                         weights=cfg.context_weights, edge_penalty=cfg.edge_penalty * self.scales.d_med)
        return c + cfg.backoff_penalty * self.scales.d_med * backoff

    def lattice(self, targets: Targets, cand_target: np.ndarray, cand_row: np.ndarray,
                cand_backoff: np.ndarray):
        """Per step: candidate rows, their raw target costs and back-off levels."""
        cfg = self.cfg
        tgt_norm = self.normalise(targets.acoustic)
        cost = self.costs_for(tgt_norm, targets, cand_target, cand_row, cand_backoff)
        order = np.lexsort((cost, cand_target))
        cand_target, cand_row, cost, cand_backoff = (a[order] for a in (cand_target, cand_row, cost, cand_backoff))
        bounds = np.searchsorted(cand_target, np.arange(len(targets) + 1))
        keep = None if cfg.brute_force else cfg.candidates
        steps = []
        for j in range(len(targets)):
            a, b = bounds[j], bounds[j + 1] if keep is None else min(bounds[j + 1], bounds[j] + keep)
            steps.append([cand_row[a:b], cost[a:b], cand_backoff[a:b]])
        if cfg.add_successors and not cfg.brute_force:
            self._add_successors(steps, tgt_norm, targets)
        return steps

    def _add_successors(self, steps, tgt_norm, targets: Targets) -> None:
        extra_t, extra_r = [], []
        u = self.units
        for j in range(1, len(steps)):
            succ = u.next_row[steps[j - 1][0]]
            succ = np.setdiff1d(succ[succ >= 0], steps[j][0])
            # Only continuations that can stand for this target (as in Festival's clunits):
            # the same phone, or the same class when the target itself backs off.
            same = u.phone[succ] == targets.phone[j]
            if not same.any() and len(steps[j][2]) and steps[j][2].min() > 0:
                same = u.phone_class[succ] == targets.phone_class[j]
            succ = succ[same]
            extra_t.append(np.full(len(succ), j))
            extra_r.append(succ)
        if not extra_t:
            return
        et, er = np.concatenate(extra_t), np.concatenate(extra_r)
        if not len(er):
            return
        ec = self.costs_for(tgt_norm, targets, et, er, np.zeros(len(er)))
        for j in range(1, len(steps)):
            m = et == j
            if m.any():
                rows, cost, bo = steps[j]
                steps[j] = [np.r_[rows, er[m]], np.r_[cost, ec[m]], np.r_[bo, np.zeros(m.sum())]]

    def select(self, targets: Targets, cand_target, cand_row, cand_backoff, times: np.ndarray) -> Selection:
        """Choose units for ``targets`` and render their FAP stream on ``times``."""
        cfg, u = self.cfg, self.units
        steps = self.lattice(targets, cand_target, cand_row, cand_backoff)
        a, s = cfg.alpha, self.scales
        tcost = [a * st[1] / s.s_a for st in steps]
        jcost: list[np.ndarray | None] = [None]
        for j in range(1, len(steps)):
            prev, cur = steps[j - 1][0], steps[j][0]
            natural = u.next_row[prev][:, None] == cur[None, :]
            jcost.append((1 - a) * join_costs(u.fap_last[prev], u.fap_first[cur], natural) / s.s_v)
        path = viterbi(tcost, jcost)
        rows = np.array([steps[j][0][c] for j, c in enumerate(path.choice)], dtype=np.int64)
        backoff = np.array([steps[j][2][c] for j, c in enumerate(path.choice)], dtype=np.int64)
        natural = np.r_[False, u.next_row[rows[:-1]] == rows[1:]]
        frames = concatenate(times, targets.start_s, targets.end_s, u.start_s[rows], u.end_s[rows],
                             self.offsets[rows], self.lo[rows], self.hi[rows], natural,
                             u.bank_t, u.bank, smooth_s=cfg.smooth_ms / 1000.0)
        return Selection(rows, u.id[rows], path.target, path.join, backoff, natural, frames, path.total)
