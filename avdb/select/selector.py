"""Unit selection for a batch of utterances: candidates → costs → Viterbi → FAP streams.

Stages (DESIGN.md §5), each vectorised over every target of the batch:
  1. prefilter   — context tiers (:mod:`avdb.select.prefilter`, in numpy: :mod:`avdb.select.tier_index`),
                   or every same-phone unit when brute force
  2. target cost — Eq. 3 for every (target, candidate) pair; keep the best ``candidates``
  3. successors  — add the training successors of the previous target's candidates (same phone)
  4. join cost   — Eq. 4, computed per step for all utterances at once, 0 for natural successors
  5. Viterbi     — on the normalised total of Eq. 2, lock-step over the utterances
  6. concatenate — warp the chosen units' recorded frames onto the targets, cross-fade joins
:class:`Selector` holds what does not depend on the input; build it once and reuse it (warm).
"""

from __future__ import annotations

from dataclasses import InitVar, dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from avdb.config import FAP_IDS, SelectConfig
from avdb.select.banded import use_compiled
from avdb.select.concatenate import concatenate
from avdb.select.costs import join_costs, neighbour_table, target_costs
from avdb.select.prefilter import CodedUnits, tier_tables, unit_hash
from avdb.select.tier_index import TierIndex
from avdb.select.trajectory import (
    TrajectoryGuide,
    WindowGuide,
    closed_level,
    constrained_smoothing,
    contact_frames,
    expected_bank,
    fap_time_constants,
    fit_window_model,
    min_acceleration,
    slow_share,
    take_drift,
    unit_velocities,
)
from avdb.select.viterbi import viterbi
from avdb.store.units_io import UnitTable

if TYPE_CHECKING:
    from avdb.select.phone_window import PhoneWindow

UTTERANCE_SPACING_S = 100_000.0
# lever unit_detrend: the detrended bank of the last training splits (state, units, window, share) → [F, 15]
_UNIT_BANKS: dict[tuple, np.ndarray] = {}
BILABIAL_PHONES = ("p", "b", "m")
# lever contact_keep: (phones, FAPs kept at the unit's peak, the peak's score weights per FAP)
CONTACTS = ((BILABIAL_PHONES, (51, 52), (1.0, 1.0)),
            (("f", "v"), (52, 57, 58), (1.0, 1.0, 1.0)),
            (("uw", "ow", "w"), (16, 17, 53, 54), (1.0, 1.0, -1.0, -1.0)))
UNIT_ARRAYS = ("id", "take_id", "idx", "is_vowel", "start_s", "end_s", "fap_first", "fap_last",
               "prev_row", "next_row", "mfcc_std", "bank_t", "bank")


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

    @property
    def running_cost(self) -> np.ndarray:
        """[n] the path's cost up to and including each chosen unit (Eq. 2 summed over units 0…j:
        target and join costs), as Festival's clunits keeps it: where it climbs, the path got expensive."""
        return np.cumsum(self.target_cost + self.join_cost)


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


@dataclass(frozen=True)
class Candidates:
    """Flat (target, candidate) pairs of a stacked batch, ordered by target ``q``."""

    q: np.ndarray          # [C] target of each pair (position in the :class:`Batch`)
    row: np.ndarray        # [C] training unit row
    backoff: np.ndarray    # [C] 0 phone match, 1 class, 2 any unit
    cost: np.ndarray | None = None   # [C] target cost (after :meth:`Selector.lattice`)

    def take(self, keep: np.ndarray) -> Candidates:
        return Candidates(self.q[keep], self.row[keep], self.backoff[keep],
                          None if self.cost is None else self.cost[keep])


@dataclass(frozen=True)
class Choice:
    """The search's result for a stacked batch (:meth:`Selector.choose`): the lattice as [U, N, K]
    arrays — unit rows ``R`` (−1: none), weighted target costs ``T``, back-off levels ``B`` — and
    the chosen slot of each target (``choice`` [U, N])."""

    batch: Batch
    R: np.ndarray
    T: np.ndarray
    B: np.ndarray
    choice: np.ndarray


# Configuration fields read only by :meth:`Selector.render` (after the search): configurations that
# differ only in these share one :class:`Choice` (tests/select/test_selector.py checks each).
RENDER_ONLY = frozenset({"contact_keep", "fap_smooth", "guide_blend", "lead_ms", "lip_floor", "smooth_ms",
                         "trajectory_smooth", "warp_natural"})


@dataclass(frozen=True)
class Prebuilt:
    """The parts of a :class:`Selector` that are costly to recompute, as :meth:`Selector.to_arrays`
    stored them: the units' normalised acoustic vectors and integer codes (with their vocabulary),
    the pre-filter's tier rows and the 3-knot trajectory guide."""

    vocab: dict[str, int]
    norm: np.ndarray                   # [N, 48] float32
    phone_code: np.ndarray             # [N]
    class_code: np.ndarray             # [N]
    tier_rows: dict[str, np.ndarray]   # tier → unit rows, as ``tier_tables`` ordered them
    means_guide: TrajectoryGuide
    unit_bank: np.ndarray | None = None   # [F, 15] :attr:`Selector.unit_bank` of this configuration, if kept


@dataclass
class Selector:
    """Everything selection needs that does not depend on the input: the training units, their
    cost scales, integer codes, the pre-filter's tier tables and the trajectory guide. Build it
    once (:class:`avdb.synthesis.synthesizer.Synthesizer`), or load it from its :meth:`to_arrays`
    (:meth:`from_arrays`: the same constructor, given the stored parts as ``prebuilt``)."""

    units: UnitTable
    scales: Scales
    cfg: SelectConfig
    prebuilt: InitVar[Prebuilt | None] = None
    vocab: dict = field(init=False)

    def __post_init__(self, prebuilt: Prebuilt | None = None):
        u = self.units
        if prebuilt is None:
            self.norm = (u.acoustic / np.tile(u.mfcc_std, 3)).astype(np.float32)
            self.vocab = {}
            self.phone_code = self.code(u.phone)
            self.class_code = self.code(u.phone_class)
        else:
            self.norm, self.vocab = prebuilt.norm, dict(prebuilt.vocab)
            self.phone_code, self.class_code = prebuilt.phone_code, prebuilt.class_code
        self._derive()
        self._tiers = None if prebuilt is None else self._tiers_of(prebuilt.tier_rows)
        self._guide: TrajectoryGuide | WindowGuide | None = None
        self._means_guide: TrajectoryGuide | None = None if prebuilt is None else prebuilt.means_guide
        self.window_fit: PhoneWindow | None = None   # the fitted phone_window model of guide_window (None: fit on use)
        self.unit_speaker: np.ndarray | None = None  # [N] speaker code of each unit (mfcc_normalise; None: one speaker)
        self._eq3: dict[int, tuple] = {}             # Eq. 3 of recent candidate sets (see :meth:`costs`)
        self._finish(None if prebuilt is None else prebuilt.unit_bank)

    def _tiers_of(self, tier_rows: dict[str, np.ndarray]) -> dict[str, dict[str, np.ndarray]]:
        """The pre-filter's tier tables from their stored unit rows (the columns gathered again)."""
        cols = self.coded.columns()
        return {t: {"row": rows.astype(np.int64),
                    **{k: cols[k][rows] for k in ("phone", "cls", "prev", "next", "prevc", "nextc", "hrank")}}
                for t, rows in tier_rows.items()}

    def _derive(self) -> None:
        """Neighbour rows, take offsets and the integer-coded context (from units and codes)."""
        u = self.units
        self.neighbour_table = neighbour_table(u.prev_row, u.next_row)   # [5, N] rows m = −2…2 away
        takes = np.array(sorted(u.take_offset), dtype=np.int64)
        at = np.searchsorted(takes, u.take_id)
        self.offsets = np.array([u.take_offset[int(t)] for t in takes], dtype=np.float64)[at]
        self.lo = np.array([u.take_span[int(t)][0] for t in takes], dtype=np.float64)[at]
        self.hi = np.array([u.take_span[int(t)][1] for t in takes], dtype=np.float64)[at]
        prev, nxt = self.neighbour_table[1], self.neighbour_table[3]
        self.coded = CodedUnits(
            self.phone_code, self.class_code, np.where(prev >= 0, self.phone_code[prev], -1),
            np.where(nxt >= 0, self.phone_code[nxt], -1), np.where(prev >= 0, self.class_code[prev], -1),
            np.where(nxt >= 0, self.class_code[nxt], -1), unit_hash(u.id))

    def _finish(self, unit_bank: np.ndarray | None = None) -> None:
        """Cheap derived arrays (recomputed rather than stored; ``unit_bank`` the detrended bank
        when it was kept, :meth:`unit_bank_arrays`)."""
        u = self.units
        self.first = np.nan_to_num(u.fap_first.astype(np.float64))
        self.last = np.nan_to_num(u.fap_last.astype(np.float64))
        if self.cfg.join_velocity:      # lever: Eq. 4 on [FAPs, w·ΔFAPs] (velocity at each unit edge)
            v_first, v_last = unit_velocities(u, self.offsets, dt=1.0 / self.cfg.fps)
            self.first = np.hstack([self.first, self.cfg.join_velocity * v_first])
            self.last = np.hstack([self.last, self.cfg.join_velocity * v_last])
        self.phones_present = np.unique(self.phone_code)
        self.phone_counts = np.bincount(self.phone_code)     # training units per phone code
        self.classes_present = np.unique(self.class_code)
        self._fap_tau: np.ndarray | None = None
        self._duck = None
        self._tier_index: TierIndex | None = None
        self._unit_norm: np.ndarray | None = None
        self._lip_level: np.ndarray | None = None
        self._unit_bank: np.ndarray | None = unit_bank if self.cfg.unit_detrend else None
        self.unit_bank_kept = self._unit_bank is not None
        self._unit_round: np.ndarray | None = None
        if self.cfg.unit_detrend:       # lever: the joins compare the units without their takes' drift
            from avdb.select.concatenate import sample_bank

            u = self.units
            d = np.nan_to_num(u.bank - self.unit_bank)
            self.first[:, :15] -= sample_bank(u.bank_t, d, u.start_s + self.offsets)
            self.last[:, :15] -= sample_bank(u.bank_t, d, u.end_s + self.offsets)

    @property
    def unit_bank(self) -> np.ndarray:
        """[F, 15] the recorded motion the units are played from: the bank, or with ``unit_detrend``
        the bank less each take's slow departure from what its phones predict
        (:func:`avdb.select.trajectory.take_drift`)."""
        if not self.cfg.unit_detrend:
            return self.units.bank
        if self._unit_bank is None:
            u = self.units
            key = (str(u.state), len(u), float(self.cfg.unit_detrend), float(self.cfg.detrend_share))
            cached = _UNIT_BANKS.get(key)      # selectors of one training split (tune's variants) share it
            if cached is None:
                if self._means_guide is None:
                    self._means_guide = TrajectoryGuide.fit(self)
                expected = expected_bank(self._means_guide, self)
                drift = take_drift(u.bank_t, u.bank, expected, window_s=self.cfg.unit_detrend)
                slow = slow_share(u.bank, expected, drift) >= self.cfg.detrend_share   # FAPs whose residual is a posture
                cached = (u.bank - drift * slow).astype(u.bank.dtype)
                while len(_UNIT_BANKS) >= 2:
                    _UNIT_BANKS.pop(next(iter(_UNIT_BANKS)))
                _UNIT_BANKS[key] = cached
            self._unit_bank = cached
        return self._unit_bank

    def unit_bank_arrays(self) -> dict[str, np.ndarray]:
        """:attr:`unit_bank` to keep beside the store: only the FAP columns the detrend changed."""
        b, bank = self.unit_bank, self.units.bank
        cols = np.array([j for j in range(b.shape[1]) if not np.array_equal(b[:, j], bank[:, j], equal_nan=True)],
                        dtype=np.int64)
        return {"columns": cols, "values": b[:, cols]}

    @staticmethod
    def unit_bank_from(bank: np.ndarray, arrays: dict[str, np.ndarray] | None) -> np.ndarray | None:
        """The detrended bank :meth:`unit_bank_arrays` kept, on the recorded ``bank`` [F, 15] (None
        when there is none or it does not fit)."""
        if arrays is None or "columns" not in arrays or "values" not in arrays:
            return None
        cols, values = arrays["columns"].astype(np.int64), arrays["values"]
        if values.shape != (len(bank), len(cols)) or (len(cols) and not 0 <= cols.min() <= cols.max() < bank.shape[1]):
            return None
        out = bank.copy()
        out[:, cols] = values.astype(bank.dtype)
        return out

    def set_unit_speakers(self, speaker_of_take: dict[int, str]) -> None:
        """Tell the selector whose voice each unit is (lever ``mfcc_normalise``)."""
        names = sorted(set(speaker_of_take.values()))
        code = {n: i for i, n in enumerate(names)}
        self.unit_speaker = np.array([code.get(speaker_of_take.get(int(t), ""), -1) for t in self.units.take_id],
                                     dtype=np.int64)
        self._unit_norm = None
        self._lip_level = None

    @property
    def unit_norm(self) -> np.ndarray:
        """[N, 48] the units' acoustic vectors as Eq. 3 compares them: std-normalised, and with
        ``mfcc_normalise`` mapped per speaker onto the corpus's distribution (avdb/select/normalise.py)."""
        if not self.cfg.mfcc_normalise:
            return self.norm
        if self._unit_norm is None:
            from avdb.select.normalise import cmvn_map, group_stats

            u = self.units
            speech = u.phone.astype(str) != "sil"
            ref_mean, ref_std, _ = group_stats(u.acoustic, speech)
            groups = self.unit_speaker if self.unit_speaker is not None else np.zeros(len(u), dtype=np.int64)
            self._unit_norm = (cmvn_map(u.acoustic, groups, speech, ref_mean=ref_mean, ref_std=ref_std, shrink=0.0)
                               / np.tile(u.mfcc_std, 3)).astype(np.float32)
            self._ref = (ref_mean, ref_std)
        return self._unit_norm

    @property
    def phone_names(self) -> set[str]:
        """The phones the training units have."""
        codes = set(self.phones_present.tolist())
        return {k for k, v in self.vocab.items() if v in codes}

    def code(self, names) -> np.ndarray:
        """Integer codes of phone / class names (one vocabulary, grown as needed: a new name gets the
        next code, in the order the names first appear)."""
        if not len(names):
            return np.zeros(0, dtype=np.int64)
        uniq, first, inv = np.unique(np.asarray(names).astype(str), return_index=True, return_inverse=True)
        for k in np.argsort(first, kind="stable").tolist():
            self.vocab.setdefault(str(uniq[k]), len(self.vocab))
        return np.array([self.vocab[str(n)] for n in uniq.tolist()], dtype=np.int64)[inv.reshape(-1)]

    @property
    def guide(self) -> TrajectoryGuide | WindowGuide:
        """The trajectory target: the 3-knot means, or the phone_window regressor (``guide_window``)."""
        if self._means_guide is None:
            self._means_guide = TrajectoryGuide.fit(self)
        if self._guide is None:
            if self.cfg.guide_window and self.window_supported:
                if self.window_fit is None:         # the Synthesizer gives a stored one when it has it
                    self.window_fit = fit_window_model(self, self.cfg.window_model)
                self._guide = WindowGuide.fit(self, self._means_guide, self.window_fit)
            else:
                self._guide = self._means_guide
        return self._guide

    @property
    def window_supported(self) -> bool:
        """Whether the training split is large enough for the ``guide_window`` regressor: its phones have
        a median of at least ``window_min_units`` training units each (below that, the 3-knot means guide)."""
        present = self.phone_counts[self.phones_present]
        return bool(len(present)) and float(np.median(present)) >= self.cfg.window_min_units

    @property
    def fap_tau_ratio(self) -> np.ndarray:
        """[15] each FAP's recorded time constant over the median one (1 where not captured)."""
        tau = getattr(self, "_fap_tau", None)
        if tau is None:
            tau = self._fap_tau = fap_time_constants(self.units.bank_t, self.units.bank)
        return tau

    @property
    def lip_level(self) -> np.ndarray:
        """[N] the most lip closure (FAPU of FAP 51 + 52) lever ``lip_floor`` lets each training unit's
        speaker reach: their closed level + ``lip_floor_margin`` × their opening range (one level for
        all when the selector does not know its units' speakers)."""
        cached = getattr(self, "_lip_level", None)
        if cached is None:
            codes = [self.vocab[p] for p in BILABIAL_PHONES if p in self.vocab]
            level, rng = closed_level(self.units, self.offsets, self.phone_code, codes,
                                      getattr(self, "unit_speaker", None))
            cached = self._lip_level = level + self.cfg.lip_floor_margin * rng
        return cached

    def contact_groups(self) -> dict[int, tuple[tuple[int, ...], np.ndarray]]:
        """Phone code → (columns kept, score weights [15]) of lever ``contact_keep``."""
        out = {}
        for names, cols, signs in CONTACTS:
            w = np.zeros(len(FAP_IDS))
            for f, sg in zip(cols, signs):
                w[FAP_IDS.index(f)] = sg
            idx = tuple(FAP_IDS.index(f) for f in cols)
            out.update({self.vocab[p]: (idx, w) for p in names if p in self.vocab})
        return out

    @property
    def tiers(self):
        if self._tiers is None:
            self._tiers = tier_tables(self.coded, self.cfg.prefilter)
        return self._tiers

    # -- persistence: plain arrays (an ``.npz``, no pickle) ------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """The arrays this selector cannot cheaply recompute (units, codes, tier rows, guide), for
        :meth:`from_arrays`; the rest is derived again there."""
        if self._means_guide is None:
            self._means_guide = TrajectoryGuide.fit(self)
        u, g = self.units, self._means_guide          # (the phone_window model is kept by trajectory.py)
        out = {f"u_{k}": getattr(u, k) for k in UNIT_ARRAYS}
        out["u_phone"] = u.phone.astype(str)
        out["u_phone_class"] = u.phone_class.astype(str)
        takes = np.array(sorted(u.take_offset), dtype=np.int64)
        out["take_ids"] = takes
        out["take_offset"] = np.array([u.take_offset[int(t)] for t in takes], dtype=np.float64)
        out["take_span"] = np.array([u.take_span[int(t)] for t in takes], dtype=np.float64).reshape(-1, 2)
        out["scales"] = np.array([self.scales.s_a, self.scales.s_v, self.scales.d_med])
        out["vocab"] = np.array(list(self.vocab), dtype=str)
        out["norm"] = self.norm
        out["phone_code"], out["class_code"] = self.phone_code, self.class_code
        for tier, cols in self.tiers.items():
            out[f"tier_{tier}"] = cols["row"].astype(np.int32)
        keys = np.array(list(g.means), dtype=np.int64).reshape(-1, 3)
        out.update(guide_vis=g.vis, guide_keys=keys,
                   guide_means=np.array([g.means[(k[0], k[1], k[2])] for k in keys.tolist()], dtype=np.float32).reshape(
                       len(keys), -1),
                   guide_phones=np.array(list(g.phone_means), dtype=np.int64),
                   guide_phone_means=np.array(list(g.phone_means.values()), dtype=np.float32).reshape(
                       len(g.phone_means), -1), guide_scale=np.array(g.scale))
        return out

    @classmethod
    def from_arrays(cls, a: dict[str, np.ndarray], cfg: SelectConfig, *, state: str,
                    unit_bank: dict[str, np.ndarray] | None = None) -> Selector:
        """The selector :meth:`to_arrays` wrote (``cfg.prefilter`` must be the one it was built with),
        with ``unit_bank`` the detrended bank :meth:`unit_bank_arrays` kept for ``cfg``, if any."""
        from avdb.store.prefilter_io import TIERS

        takes = a["take_ids"].tolist()
        std = a["u_mfcc_std"]
        units = UnitTable(**{k: a[f"u_{k}"] for k in UNIT_ARRAYS}, acoustic=a["norm"] * np.tile(std, 3),
                          phone=a["u_phone"].astype(object), phone_class=a["u_phone_class"].astype(object),
                          take_offset=dict(zip(takes, a["take_offset"].tolist())),
                          take_span={t: (float(lo), float(hi)) for t, (lo, hi) in zip(takes, a["take_span"])},
                          state=state)
        guide = TrajectoryGuide(a["guide_vis"], {tuple(k): m for k, m in zip(a["guide_keys"].tolist(), a["guide_means"])},
                                dict(zip(a["guide_phones"].tolist(), a["guide_phone_means"])), float(a["guide_scale"]))
        prebuilt = Prebuilt({str(k): i for i, k in enumerate(a["vocab"])}, a["norm"], a["phone_code"], a["class_code"],
                            {t: a[f"tier_{t}"] for t in TIERS}, guide, cls.unit_bank_from(units.bank, unit_bank))
        return cls(units, Scales(*(float(x) for x in a["scales"])), cfg, prebuilt=prebuilt)

    def __getstate__(self):            # pickled to workers: the in-memory DuckDB stays behind
        d = dict(self.__dict__)
        d["_duck"], d["_eq3"] = None, {}
        return d

    # -- stage 1: candidates ----------------------------------------------------------------
    @property
    def duck(self):
        """An in-memory DuckDB holding the tier tables (registered once): the pre-filter runs here,
        so selection needs no store connection (workers get the arrays only)."""
        if self._duck is None:
            import duckdb

            from avdb.store.prefilter_io import register_tiers

            self._duck = duckdb.connect(":memory:")
            register_tiers(self._duck, self.tiers)
        return self._duck

    @property
    def tier_index(self) -> TierIndex:
        """The tier tables with sorted keys: the pre-filter in numpy (:mod:`avdb.select.tier_index`)."""
        if self._tier_index is None:
            self._tier_index = TierIndex.of(self.tiers)
        return self._tier_index

    def candidates(self, b: Batch, *, sql: bool = False) -> Candidates:
        """Pre-filtered candidates of a stacked batch, ordered by q, for the whole batch at once: in
        numpy (the same units as the SQL query of :mod:`avdb.store.prefilter_io`, which ``sql`` runs
        instead); with ``brute_force`` every same-phone unit instead."""
        if self.cfg.brute_force:
            return self.all_candidates(b)
        if sql:
            from avdb.store.prefilter_io import prefilter

            res = prefilter(self.duck, self.prefilter_targets(b), limit=self.cfg.prefilter)
        else:
            res = self.tier_index.candidates(self.prefilter_targets(b), limit=self.cfg.prefilter)
        q = res["q"].astype(np.int64)
        return Candidates(q, res["row"].astype(np.int64), b.level[q].astype(np.int64))

    def stack(self, batch: list[Targets]) -> Batch:
        lengths = np.array([len(t) for t in batch], dtype=np.int64)
        utt = np.repeat(np.arange(len(batch)), lengths)
        pos = np.concatenate([np.arange(n) for n in lengths])
        phone = self.code(np.concatenate([t.phone for t in batch]))
        cls = self.code(np.concatenate([t.phone_class for t in batch]))
        level = np.where(np.isin(phone, self.phones_present), 0, np.where(np.isin(cls, self.classes_present), 1, 2))
        acoustic = np.vstack([t.acoustic for t in batch])
        if self.cfg.mfcc_normalise:           # each input utterance onto the units' distribution
            from avdb.select.normalise import cmvn_map

            self.unit_norm                    # noqa: B018  (computes the reference statistics)
            speech = np.concatenate([t.phone.astype(str) != "sil" for t in batch])
            acoustic = cmvn_map(acoustic, utt, speech, ref_mean=self._ref[0], ref_std=self._ref[1])
        norm = (acoustic / np.tile(self.units.mfcc_std, 3)).astype(np.float32)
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

    def all_candidates(self, b: Batch) -> Candidates:
        """Brute force: every unit of the target's phone (or class, or any), no pre-filter."""
        qs, rows, levels = [], [], []
        for q in range(len(b.utt)):
            key = (self.phone_code if b.level[q] == 0 else self.class_code if b.level[q] == 1 else None)
            r = np.arange(len(self.phone_code)) if key is None else \
                np.flatnonzero(key == (b.phone[q] if b.level[q] == 0 else b.cls[q]))
            qs.append(np.full(len(r), q))
            rows.append(r)
            levels.append(np.full(len(r), b.level[q]))
        return Candidates(np.concatenate(qs), np.concatenate(rows), np.concatenate(levels))

    # -- stage 2: target costs ----------------------------------------------------------------
    def costs(self, b: Batch, c: Candidates) -> np.ndarray:
        """Target cost of each (target, candidate): Eq. 3 + back-off penalty (+ the avdb levers)."""
        cfg, d_med = self.cfg, self.scales.d_med
        q, row, backoff = c.q, c.row, c.backoff
        memo = self._eq3.get(id(q))
        if memo is not None and memo[0] is q and memo[1] is row and memo[2] is b:
            cost = memo[3]         # the same pairs again (another configuration of one search, as in tune)
        else:
            # Eq. 3 depends on the batch, the pairs and construction-time settings only
            cost = target_costs(b.norm, b.is_vowel, q, row, self.unit_norm, self.neighbour_table,
                                weights=cfg.context_weights, edge_penalty=cfg.edge_penalty * d_med, groups=b.utt)
            if len(self._eq3) >= 4:
                self._eq3.pop(next(iter(self._eq3)))
            self._eq3[id(q)] = (q, row, b, cost)      # held: the ids stay unique while remembered
        cost = cost + cfg.backoff_penalty * d_med * backoff
        if cfg.class_weight:
            mismatch = (self.coded.prevc[row] != b.prevc[q]).astype(float) + (self.coded.nextc[row] != b.nextc[q])
            cost = cost + cfg.class_weight * d_med * mismatch
        if cfg.duration_weight:
            dur = self.units.end_s[row] - self.units.start_s[row]
            cost = cost + cfg.duration_weight * d_med * np.abs(np.log(np.maximum(dur, 1e-3)
                                                                      / np.maximum(b.duration[q], 1e-3)))
        if cfg.round_weight:          # lever: rounded targets prefer units that round as much as the guide
            cost = cost + cfg.round_weight * d_med * self.round_shortfall(b, q, row)
        if cfg.guide_weight:
            guide = self.guide.cost(b, q, row)
            if cfg.guide_evidence:
                guide = guide * self.guide_trust(b)[q]
            cost = cost + cfg.guide_weight * d_med * guide
        return cost

    def round_shortfall(self, b: Batch, q: np.ndarray, row: np.ndarray) -> np.ndarray:
        """[C] lever ``round_weight``: for a /uw ow w/ target, how far the candidate's peak corner narrowing
        and peak protrusion (over its knots at ¼, ½, ¾) fall short of the trajectory target's there, in
        units of the guide's scale (0 when the unit rounds as much or more, and for other phones)."""
        rounded = np.zeros(max(len(self.vocab), int(b.phone.max(initial=0)) + 1), dtype=bool)
        rounded[[self.vocab[p] for p in CONTACTS[2][0] if p in self.vocab]] = True
        out = np.zeros(len(q))
        hit = np.flatnonzero(rounded[b.phone[q]])
        if not len(hit):
            return out
        guide = self.guide
        if self._unit_round is None:     # [N, 2] each unit's peaks (once per selector)
            self._unit_round = round_peaks(guide.vis)
        target, _ = guide.targets(b)
        need = round_peaks(target)                          # [Q, 2] (the guide caches its targets per batch)
        out[hit] = np.maximum(need[q[hit]] - self._unit_round[row[hit]], 0.0).sum(axis=1) / guide.scale
        return out

    def guide_trust(self, b: Batch) -> np.ndarray:
        """[Q] share of the guide's weight each target gets (lever ``guide_evidence`` = k > 0):
        n / (n + k), n = training units of the target's phone."""
        k = self.cfg.guide_evidence
        n = self.phone_counts[np.clip(b.phone, 0, len(self.phone_counts) - 1)] * (b.phone < len(self.phone_counts))
        return n / (n + k)

    def lattice(self, b: Batch, c: Candidates) -> Candidates:
        """Candidates per target after cost ranking and successors, with their target costs."""
        cost = self.costs(b, c)
        if self.cfg.brute_force:
            order = _order(c.q, cost, c.row)
        else:                  # the best ``candidates`` of each target, as a full sort would keep them
            order = _best_per_target(c.q, cost, c.row, self.cfg.candidates)
        c = Candidates(c.q[order], c.row[order], c.backoff[order], cost[order])
        if not self.cfg.brute_force:
            if self.cfg.add_successors:
                c = self._with_successors(b, c)
        return c

    def _with_successors(self, b: Batch, c: Candidates) -> Candidates:
        u_next = self.units.next_row
        sq, srow = c.q + 1, u_next[c.row]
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
        key = key[~np.isin(key, c.q * n + c.row)]
        if not len(key):
            return c
        s = Candidates(key // n, key % n, np.zeros(len(key), dtype=np.int64))
        sc = self.costs(b, s)
        q, row, cost, backoff = (np.r_[x, y] for x, y in ((c.q, s.q), (c.row, s.row), (c.cost, sc),
                                                            (c.backoff, s.backoff)))
        order = _order(q, cost, row)
        return Candidates(q[order], row[order], backoff[order], cost[order])

    # -- stages 4–6: joins, Viterbi, concatenation ---------------------------------------------
    def select(self, batch: list[Targets], c: Candidates, times: list[np.ndarray],
               stacked: Batch | None = None) -> list[Selection]:
        """Choose units for every utterance of ``batch`` and render each on its ``times``."""
        return self.render(batch, self.choose(batch, c, stacked), times)

    def choose(self, batch: list[Targets], c: Candidates, stacked: Batch | None = None) -> Choice:
        """Stages 2–5: the lattice of ``c`` and the Viterbi path of every utterance. Depends on no
        field of :data:`RENDER_ONLY`, so configurations that differ only there share it."""
        b = stacked or self.stack(batch)
        cfg, s = self.cfg, self.scales
        c = self.lattice(b, c)
        assert c.cost is not None               # lattice() fills the target costs
        U, N = len(batch), int(b.lengths.max())
        slot = _rank_within(c.q)
        K = int(slot.max()) + 1
        R = np.full((U, N, K), -1, dtype=np.int64)
        T = np.full((U, N, K), np.inf)
        B = np.zeros((U, N, K), dtype=np.int64)
        R[b.utt[c.q], b.pos[c.q], slot] = c.row
        T[b.utt[c.q], b.pos[c.q], slot] = cfg.alpha * c.cost / s.s_a
        B[b.utt[c.q], b.pos[c.q], slot] = c.backoff
        w_join = (1.0 - cfg.alpha) / s.s_v
        choice = viterbi(R, T, self.last, self.first, self.units.next_row, w_join=w_join, lengths=b.lengths)
        return Choice(b, R, T, B, choice)

    def local_join(self, rows: np.ndarray) -> np.ndarray:
        """(1−α)·C^v/s_v into each unit of a chosen sequence (0 at the start and for natural joins)."""
        d = join_costs(self.last[rows[:-1]], self.first[rows[1:]], self.units.next_row[rows[:-1]] == rows[1:],
                       weight=(1.0 - self.cfg.alpha) / self.scales.s_v)
        return np.r_[0.0, d]

    def render(self, batch: list[Targets], ch: Choice, times: list[np.ndarray]) -> list[Selection]:
        """Stage 6: the chosen units warped, joined, blended and smoothed on each utterance's ``times``."""
        b, R, T, B, choice = ch.batch, ch.R, ch.T, ch.B, ch.choice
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
                             u.bank_t, self.unit_bank, smooth_s=self.cfg.smooth_ms / 1000.0,
                             natural_speed=self.cfg.warp_natural)
        unit_frames = frames                  # the chosen units' own motion (before the guide's blend)
        if self.cfg.guide_blend > 0:
            starts, t_frames = np.concatenate(tstart), np.concatenate(t_all)
            target = self.guide.trajectory(b, starts, np.concatenate(tend), t_frames)
            w: float | np.ndarray = self.cfg.guide_blend
            if self.cfg.guide_evidence:      # each frame by the trust of the target it falls in
                of = np.clip(np.searchsorted(starts, t_frames, side="right") - 1, 0, len(starts) - 1)
                w = (w * self.guide_trust(b)[of])[:, None]
            frames = np.where(np.isnan(frames), frames, (1 - w) * frames + w * np.where(np.isnan(frames), 0, target))
        keep = bool(self.cfg.contact_keep or self.cfg.lip_floor)
        if self.cfg.trajectory_smooth > 0 or keep:
            frames = frames.copy()
            q0 = np.r_[0, np.cumsum(b.lengths)]
            groups = self.contact_groups() if self.cfg.contact_keep else {}
            level = self.lip_level[rows] if self.cfg.lip_floor else None
            compiled = use_compiled(len(frames))                # the solve's numba loop (the same numbers)
            for k, a in enumerate(np.cumsum([0] + spans[:-1])):
                seg = frames[a:a + spans[k]]
                dt = float(np.median(np.diff(times[k]))) if len(times[k]) > 1 else 1 / 75
                tau = self.cfg.trajectory_smooth / 1000.0 / dt if len(seg) > 4 else 0.0
                taus = tau * (self.fap_tau_ratio ** self.cfg.fap_smooth if self.cfg.fap_smooth else np.ones(seg.shape[1]))
                if keep:       # levers contact_keep / lip_floor: the solve with constraints (trajectory.py)
                    tk, st, en = t_all[k], tstart[k], tend[k]
                    pins = contact_frames(b.phone[q0[k]:q0[k + 1]], st, en, tk, unit_frames[a:a + spans[k]],
                                          groups) if groups else {}
                    cap = None
                    if level is not None:
                        of = np.clip(np.searchsorted(st, tk, side="right") - 1, 0, len(st) - 1)
                        cap = level[q0[k]:q0[k + 1]][of]
                    frames[a:a + spans[k]] = constrained_smoothing(seg, taus, pins, cap, compiled=compiled)
                elif tau > 0:
                    if self.cfg.fap_smooth:     # lever: each FAP by its own recorded time constant
                        for j, tj in enumerate(taus):
                            frames[a:a + spans[k], j] = min_acceleration(seg[:, j:j + 1], tj, compiled=compiled)[:, 0]
                    else:
                        frames[a:a + spans[k]] = min_acceleration(seg, tau, compiled=compiled)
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


_NARROW = (FAP_IDS.index(53), FAP_IDS.index(54))
_PROTRUDE = (FAP_IDS.index(16), FAP_IDS.index(17))


def round_peaks(knots: np.ndarray) -> np.ndarray:
    """[n, 2] peak corner narrowing −(FAP 53 + 54)/2 and peak protrusion (FAP 16 + 17)/2 over 3 knots;
    ``knots`` [n, 45] (3 knots × 15 FAPs, NaN read as 0)."""
    k = np.nan_to_num(np.asarray(knots, dtype=np.float64)).reshape(len(knots), 3, -1)
    narrowing = -(k[:, :, _NARROW[0]] + k[:, :, _NARROW[1]]) / 2.0
    protrusion = (k[:, :, _PROTRUDE[0]] + k[:, :, _PROTRUDE[1]]) / 2.0
    return np.column_stack([narrowing.max(axis=1), protrusion.max(axis=1)])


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


def _best_per_target(q: np.ndarray, cost: np.ndarray, row: np.ndarray, k: int) -> np.ndarray:
    """Indices of the ``k`` best pairs of each target by (cost, unit row), ordered by (target, cost,
    row): what ``_order`` then the first ``k`` of each target give, without sorting every pair
    (a partition per target; ties at the k-th cost go to the lower rows). ``q`` in runs."""
    n = len(q)
    if not n or not np.isfinite(cost).all() or (np.diff(q) < 0).any():
        order = _order(q, cost, row)
        return order[_rank_within(q[order]) < k]
    start = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    count = np.diff(np.r_[start, n])
    if count.max() <= k:
        return _order(q, cost, row)
    g = np.repeat(np.arange(len(start)), count)
    m = np.full((len(start), int(count.max())), np.inf)
    m[g, np.arange(n) - start[g]] = cost
    kth = np.partition(m, k - 1, axis=1)[:, k - 1]            # the k-th smallest cost (inf: fewer than k)
    below = cost < kth[g]
    tie = np.flatnonzero(cost == kth[g])
    room = k - np.bincount(g[below], minlength=len(start))     # places left for ties at the k-th cost
    tie = tie[np.lexsort((row[tie], g[tie]))]
    keep = below
    keep[tie[_rank_within(g[tie]) < room[g[tie]]]] = True
    idx = np.flatnonzero(keep)
    return idx[_order(q[idx], cost[idx], row[idx])]


def _rank_within(q: np.ndarray) -> np.ndarray:
    """Position of each element within its run of equal ``q`` (``q`` sorted)."""
    if not len(q):
        return q
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    return np.arange(len(q)) - np.repeat(starts, np.diff(np.r_[starts, len(q)]))
