"""Unit selection for a batch of utterances: candidates → costs → Viterbi → FAP streams.

Stages (DESIGN.md §5), each vectorised over every target of the batch:
  1. prefilter   — SQL (:mod:`avdb.select.prefilter`), or every same-phone unit when brute force
  2. target cost — Eq. 3 for every (target, candidate) pair; keep the best ``candidates``
  3. successors  — add the training successors of the previous target's candidates (same phone)
  4. join cost   — Eq. 4, computed per step for all utterances at once, 0 for natural successors
  5. Viterbi     — on the normalised total of Eq. 2, lock-step over the utterances
  6. concatenate — warp the chosen units' recorded frames onto the targets, cross-fade joins
:class:`Selector` holds what does not depend on the input; build it once and reuse it (warm).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avdb.config import SelectConfig
from avdb.select.concatenate import concatenate
from avdb.select.costs import neighbour_table, target_costs
from avdb.select.viterbi import viterbi
from avdb.select.prefilter import CodedUnits, tier_tables, unit_hash
from avdb.select.trajectory import TrajectoryGuide, WindowGuide, fap_time_constants, min_acceleration, unit_velocities
from avdb.store.units_io import UnitTable

UTTERANCE_SPACING_S = 100_000.0


@dataclass(frozen=True)
class Targets:
    """The phones of an input utterance with their acoustic vectors."""

    phone: np.ndarray        # [n] object
    phone_class: np.ndarray  # [n] object
    is_vowel: np.ndarray     # [n] bool
    start_s: np.ndarray      # [n]
    end_s: np.ndarray        # [n]
    acoustic: np.ndarray     # [n, 48] CMS MFCC thirds (not std-normalised)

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


@dataclass(frozen=True)
class Batch:
    """Targets of several utterances stacked: q = 0 … Q−1 over all their phones."""

    utt: np.ndarray          # [Q] utterance of each target
    pos: np.ndarray          # [Q] position in its utterance
    lengths: np.ndarray      # [U]
    norm: np.ndarray         # [Q, 48] std-normalised acoustic vectors
    is_vowel: np.ndarray     # [Q]
    phone: np.ndarray        # [Q] int codes (same vocabulary as the units)
    cls: np.ndarray          # [Q] int codes
    level: np.ndarray        # [Q] back-off the training split forces: 0 phone, 1 class, 2 any
    prevc: np.ndarray        # [Q] class code of the previous / next target (−1 at edges)
    nextc: np.ndarray
    duration: np.ndarray     # [Q] s
    start_s: np.ndarray | None = None   # [Q] target intervals on one axis (utterance k shifted by
    end_s: np.ndarray | None = None     # k · UTTERANCE_SPACING_S, as when rendering), s


@dataclass
class Selector:
    units: UnitTable
    scales: Scales
    cfg: SelectConfig
    vocab: dict = field(init=False)

    def __post_init__(self):
        u = self.units
        self.norm = (u.acoustic / np.tile(u.mfcc_std, 3)).astype(np.float32)
        self.neighbour_table = neighbour_table(u.prev_row, u.next_row)   # [5, N] rows m = −2…2 away
        self.offsets = np.array([u.take_offset[int(t)] for t in u.take_id])
        self.lo = np.array([u.take_span[int(t)][0] for t in u.take_id])
        self.hi = np.array([u.take_span[int(t)][1] for t in u.take_id])
        self.first = np.nan_to_num(u.fap_first.astype(np.float64))
        self.last = np.nan_to_num(u.fap_last.astype(np.float64))
        if self.cfg.join_velocity:      # lever: Eq. 4 on [FAPs, w·ΔFAPs] (velocity at each unit edge)
            v_first, v_last = unit_velocities(u, self.offsets, dt=1.0 / self.cfg.fps)
            self.first = np.hstack([self.first, self.cfg.join_velocity * v_first])
            self.last = np.hstack([self.last, self.cfg.join_velocity * v_last])
        self.first_sq = (self.first ** 2).sum(1)
        self.last_sq = (self.last ** 2).sum(1)
        self.vocab = {}
        self.phone_code = self.code(u.phone)
        self.class_code = self.code(u.phone_class)
        prev, nxt = self.neighbour_table[1], self.neighbour_table[3]
        self.coded = CodedUnits(
            self.phone_code, self.class_code, np.where(prev >= 0, self.phone_code[prev], -1),
            np.where(nxt >= 0, self.phone_code[nxt], -1), np.where(prev >= 0, self.class_code[prev], -1),
            np.where(nxt >= 0, self.class_code[nxt], -1), unit_hash(u.id))
        self._tiers = None
        self._guide = None
        self._means_guide = None
        self.phones_present = set(self.phone_code.tolist())
        self.classes_present = set(self.class_code.tolist())

    def code(self, names) -> np.ndarray:
        """Integer codes of phone / class names (one vocabulary, grown as needed)."""
        out = np.empty(len(names), dtype=np.int64)
        for i, n in enumerate(names):
            out[i] = self.vocab.setdefault(str(n), len(self.vocab))
        return out

    @property
    def guide(self) -> TrajectoryGuide | WindowGuide:
        """The trajectory target: the 3-knot means, or the phone_window regressor (``guide_window``)."""
        if self._means_guide is None:
            self._means_guide = TrajectoryGuide.fit(self)
        if self._guide is None:
            self._guide = (WindowGuide.fit(self, self._means_guide, kind=self.cfg.window_model)
                           if self.cfg.guide_window else self._means_guide)
        return self._guide

    @property
    def fap_tau_ratio(self) -> np.ndarray:
        """[15] each FAP's recorded time constant over the median one (1 where not captured)."""
        if getattr(self, "_fap_tau", None) is None:
            self._fap_tau = fap_time_constants(self.units.bank_t, self.units.bank)
        return self._fap_tau

    @property
    def tiers(self):
        if self._tiers is None:
            self._tiers = tier_tables(self.coded, self.cfg.prefilter)
        return self._tiers

    def stack(self, batch: list[Targets]) -> Batch:
        lengths = np.array([len(t) for t in batch], dtype=np.int64)
        utt = np.repeat(np.arange(len(batch)), lengths)
        pos = np.concatenate([np.arange(n) for n in lengths])
        phone = self.code(np.concatenate([t.phone for t in batch]))
        cls = self.code(np.concatenate([t.phone_class for t in batch]))
        level = np.where(np.isin(phone, list(self.phones_present)), 0,
                         np.where(np.isin(cls, list(self.classes_present)), 1, 2))
        norm = (np.vstack([t.acoustic for t in batch]) / np.tile(self.units.mfcc_std, 3)).astype(np.float32)
        first, last = pos == 0, pos == lengths[utt] - 1
        prevc = np.where(first, -1, np.roll(cls, 1))
        nextc = np.where(last, -1, np.roll(cls, -1))
        dur = np.concatenate([t.end_s - t.start_s for t in batch])
        start = np.concatenate([np.asarray(t.start_s, np.float64) + k * UTTERANCE_SPACING_S for k, t in enumerate(batch)])
        end = np.concatenate([np.asarray(t.end_s, np.float64) + k * UTTERANCE_SPACING_S for k, t in enumerate(batch)])
        return Batch(utt, pos, lengths, norm, np.concatenate([t.is_vowel for t in batch]), phone, cls, level,
                     prevc, nextc, dur, start, end)

    def prefilter_targets(self, b: Batch) -> dict[str, np.ndarray]:
        """The integer target table the SQL pre-filter joins on (−1 at utterance edges)."""
        q = np.arange(len(b.utt))
        first, last = b.pos == 0, b.pos == b.lengths[b.utt] - 1
        prev = np.where(first, -1, np.roll(b.phone, 1))
        nxt = np.where(last, -1, np.roll(b.phone, -1))
        return {"q": q, "phone": b.phone, "cls": b.cls, "prev": prev, "next": nxt, "prevc": b.prevc,
                "nextc": b.nextc, "level": b.level}

    def all_candidates(self, b: Batch):
        """Brute force: every unit of the target's phone (or class, or any), no pre-filter."""
        qs, rows, levels = [], [], []
        for q in range(len(b.utt)):
            key = (self.phone_code if b.level[q] == 0 else self.class_code if b.level[q] == 1 else None)
            r = np.arange(len(self.phone_code)) if key is None else \
                np.flatnonzero(key == (b.phone[q] if b.level[q] == 0 else b.cls[q]))
            qs.append(np.full(len(r), q))
            rows.append(r)
            levels.append(np.full(len(r), b.level[q]))
        return np.concatenate(qs), np.concatenate(rows), np.concatenate(levels)

    def costs(self, b: Batch, q: np.ndarray, row: np.ndarray, backoff: np.ndarray) -> np.ndarray:
        """Target cost of each (target, candidate): Eq. 3 + back-off penalty (+ the avdb levers)."""
        cfg, d_med = self.cfg, self.scales.d_med
        c = target_costs(b.norm, b.is_vowel, q, row, self.norm, self.neighbour_table, weights=cfg.context_weights,
                         edge_penalty=cfg.edge_penalty * d_med, groups=b.utt)
        c = c + cfg.backoff_penalty * d_med * backoff
        if cfg.class_weight:
            mismatch = (self.coded.prevc[row] != b.prevc[q]).astype(float) + (self.coded.nextc[row] != b.nextc[q])
            c = c + cfg.class_weight * d_med * mismatch
        if cfg.duration_weight:
            dur = self.units.end_s[row] - self.units.start_s[row]
            c = c + cfg.duration_weight * d_med * np.abs(np.log(np.maximum(dur, 1e-3) / np.maximum(b.duration[q], 1e-3)))
        if cfg.guide_weight:
            c = c + cfg.guide_weight * d_med * self.guide.cost(b, q, row)
        return c

    def lattice(self, b: Batch, q: np.ndarray, row: np.ndarray, backoff: np.ndarray):
        """Candidates per target after cost ranking and successors: flat (q, row, cost, backoff)."""
        cost = self.costs(b, q, row, backoff)
        order = _order(q, cost, row)
        q, row, cost, backoff = q[order], row[order], cost[order], backoff[order]
        if not self.cfg.brute_force:
            keep = _rank_within(q) < self.cfg.candidates
            q, row, cost, backoff = q[keep], row[keep], cost[keep], backoff[keep]
            if self.cfg.add_successors:
                q, row, cost, backoff = self._with_successors(b, q, row, cost, backoff)
        return q, row, cost, backoff

    def _with_successors(self, b: Batch, q, row, cost, backoff):
        u_next = self.units.next_row
        sq, srow = q + 1, u_next[row]
        ok = (srow >= 0) & (sq < len(b.utt))
        sq, srow = sq[ok], srow[ok]
        ok = b.utt[sq] == b.utt[sq - 1]
        sq, srow = sq[ok], srow[ok]
        # only continuations that can stand for the target (as in Festival's clunits): same phone,
        # or the same class where the target itself backs off to its class
        same = np.where(b.level[sq] == 0, self.phone_code[srow] == b.phone[sq], self.class_code[srow] == b.cls[sq])
        sq, srow = sq[same], srow[same]
        n = len(self.phone_code) + 1
        key = np.unique(sq * n + srow)
        key = key[~np.isin(key, q * n + row)]
        if not len(key):
            return q, row, cost, backoff
        sq, srow = key // n, key % n
        sb = np.zeros(len(sq), dtype=np.int64)
        sc = self.costs(b, sq, srow, sb)
        q, row, cost, backoff = (np.r_[a, x] for a, x in ((q, sq), (row, srow), (cost, sc), (backoff, sb)))
        order = _order(q, cost, row)
        return q[order], row[order], cost[order], backoff[order]

    def select(self, batch: list[Targets], q: np.ndarray, row: np.ndarray, backoff: np.ndarray,
               times: list[np.ndarray], stacked: Batch | None = None) -> list[Selection]:
        """Choose units for every utterance of ``batch`` and render each on its ``times``."""
        b = stacked or self.stack(batch)
        cfg, s = self.cfg, self.scales
        q, row, cost, backoff = self.lattice(b, q, row, backoff)
        U, N = len(batch), int(b.lengths.max())
        slot = _rank_within(q)
        K = int(slot.max()) + 1
        R = np.full((U, N, K), -1, dtype=np.int64)
        T = np.full((U, N, K), np.inf)
        B = np.zeros((U, N, K), dtype=np.int64)
        R[b.utt[q], b.pos[q], slot] = row
        T[b.utt[q], b.pos[q], slot] = cfg.alpha * cost / s.s_a
        B[b.utt[q], b.pos[q], slot] = backoff
        w_join = (1.0 - cfg.alpha) / s.s_v
        choice = viterbi(R, T, self.last, self.first, self.units.next_row, w_join=w_join, lengths=b.lengths)
        return self._render(batch, b, R, T, B, choice, times)

    def local_join(self, rows: np.ndarray) -> np.ndarray:
        """(1−α)·C^v/s_v into each unit of a chosen sequence (0 at the start and for natural joins)."""
        d = np.linalg.norm(self.last[rows[:-1]] - self.first[rows[1:]], axis=1)
        d[self.units.next_row[rows[:-1]] == rows[1:]] = 0.0
        return np.r_[0.0, (1.0 - self.cfg.alpha) / self.scales.s_v * d]

    def _render(self, batch, b: Batch, R, T, B, choice, times) -> list[Selection]:
        u = self.units
        out_rows, nat, tstart, tend, t_all, spans = [], [], [], [], [], []
        for k, t in enumerate(batch):
            n = len(t)
            rows = R[k, np.arange(n), choice[k, :n]]
            natural = np.r_[True, u.next_row[rows[:-1]] == rows[1:]]   # utterance start: no fade
            out_rows.append(rows)
            nat.append(natural)
            shift = k * UTTERANCE_SPACING_S
            tstart.append(np.asarray(t.start_s, dtype=np.float64) + shift)   # float64: the shifts are
            tend.append(np.asarray(t.end_s, dtype=np.float64) + shift)       # large, frame steps small
            # lever lead_ms: each output frame shows the selected motion lead_ms later (anticipation)
            t_all.append(np.asarray(times[k], dtype=np.float64) + shift + self.cfg.lead_ms / 1000.0)
            spans.append(len(times[k]))
        rows = np.concatenate(out_rows)
        frames = concatenate(np.concatenate(t_all), np.concatenate(tstart), np.concatenate(tend), u.start_s[rows],
                             u.end_s[rows], self.offsets[rows], self.lo[rows], self.hi[rows], np.concatenate(nat),
                             u.bank_t, u.bank, smooth_s=self.cfg.smooth_ms / 1000.0,
                             natural_speed=self.cfg.warp_natural)
        if self.cfg.guide_blend > 0:
            target = self.guide.trajectory(b, np.concatenate(tstart), np.concatenate(tend), np.concatenate(t_all))
            w = self.cfg.guide_blend
            frames = np.where(np.isnan(frames), frames, (1 - w) * frames + w * np.where(np.isnan(frames), 0, target))
        if self.cfg.trajectory_smooth > 0:
            frames = frames.copy()
            for k, a in enumerate(np.cumsum([0] + spans[:-1])):
                seg = frames[a:a + spans[k]]
                if len(seg) > 4:
                    dt = float(np.median(np.diff(times[k]))) if len(times[k]) > 1 else 1 / 75
                    tau = self.cfg.trajectory_smooth / 1000.0 / dt
                    if self.cfg.fap_smooth:     # lever: each FAP by its own recorded time constant
                        for j, r in enumerate(self.fap_tau_ratio ** self.cfg.fap_smooth):
                            frames[a:a + spans[k], j] = min_acceleration(seg[:, j:j + 1], tau * r)[:, 0]
                    else:
                        frames[a:a + spans[k]] = min_acceleration(seg, tau)
        result, f0 = [], 0
        for k, t in enumerate(batch):
            n = len(t)
            r = out_rows[k]
            natural = nat[k].copy()
            natural[0] = False
            lt, lj = T[k, np.arange(n), choice[k, :n]], self.local_join(r)
            result.append(Selection(r, u.id[r], lt, lj, B[k, np.arange(n), choice[k, :n]], natural,
                                    frames[f0:f0 + spans[k]], float(lt.sum() + lj.sum())))
            f0 += spans[k]
        return result


def _order(q: np.ndarray, cost: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Indices sorting by target, then cost, then unit row (deterministic).

    One float key (target + cost scaled into [0, 1)): a single sort, several times faster than a
    three-key lexsort on a few hundred thousand pairs; exact ties take the lexsort."""
    if not len(q):
        return np.zeros(0, dtype=np.int64)
    span = float(cost.max() - cost.min()) or 1.0
    key = q + 0.999 * (cost - cost.min()) / span
    order = np.argsort(key, kind="stable")
    # exact cost ties (rare) fall back to unit-row order, so the result never depends on input order
    k = key[order]
    tie = np.flatnonzero(k[1:] == k[:-1])
    if len(tie):
        return np.lexsort((row, cost, q))
    return order


def _rank_within(q: np.ndarray) -> np.ndarray:
    """Position of each element within its run of equal ``q`` (``q`` sorted)."""
    if not len(q):
        return q
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    return np.arange(len(q)) - np.repeat(starts, np.diff(np.r_[starts, len(q)]))
