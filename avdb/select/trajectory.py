"""The avdb method's trajectory levers (DESIGN §5 leaves them out; ``--method paper`` never uses them).

- :class:`TrajectoryGuide` — the statistical trajectory target: the training mean of each unit's
  FAPs at ¼, ½, ¾ of its interval per (phone, previous class, next class), as a target-cost term
  (``guide_weight``) and as a trajectory blended into the output (``guide_blend``), in the spirit of
  HMM-trajectory-guided sample selection (Wang et al., LIPS 2009).
- :func:`min_acceleration` — minimum-acceleration smoothing of the output (``trajectory_smooth``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from avdb.select.kernels import row_distances

if TYPE_CHECKING:
    from avdb.select.phone_window import PhoneWindow
    from avdb.select.selector import Batch, Selector


@dataclass
class TrajectoryGuide:
    """The statistical trajectory target: each training unit's FAPs at 3 knots, and their mean
    per (phone, previous class, next class), backing off to the phone's mean. A candidate's guide
    cost is its distance to the mean of the target's key, in units of the median such distance."""

    vis: np.ndarray                      # [N, 45] float32
    means: dict[tuple[int, int, int], np.ndarray]
    phone_means: dict[int, np.ndarray]
    scale: float
    _cache: dict = field(default_factory=dict, repr=False)

    @classmethod
    def fit(cls, sel: Selector) -> TrajectoryGuide:
        from avdb.select.concatenate import sample_bank

        u = sel.units
        frac = np.array([0.25, 0.5, 0.75])
        vis = np.empty((len(u), 3 * u.bank.shape[1]), dtype=np.float32)
        for a in range(0, len(u), 50_000):           # in chunks: bounded memory for many-hour corpora
            sl = slice(a, a + 50_000)
            t = u.start_s[sl, None] + (u.end_s[sl] - u.start_s[sl])[:, None] * frac[None, :] + sel.offsets[sl, None]
            vis[sl] = np.nan_to_num(sample_bank(u.bank_t, u.bank, t.reshape(-1)).reshape(len(t), -1))
        keys = np.stack([sel.phone_code, sel.coded.prevc, sel.coded.nextc], 1)
        uniq, inv, mean_rows = _group_means(keys, vis)
        means = {(int(k[0]), int(k[1]), int(k[2])): m for k, m in zip(uniq, mean_rows)}
        pu, _, pm = _group_means(keys[:, :1], vis)
        phone_means = {int(k[0]): m for k, m in zip(pu, pm)}
        scale = float(np.median(np.linalg.norm(vis - mean_rows[inv], axis=1))) or 1.0
        return cls(vis, means, phone_means, scale)

    def targets(self, b: Batch) -> tuple[np.ndarray, np.ndarray]:
        """[Q, 45] mean knots of each target's key (phone, prev class, next class) and whether known
        (computed once per batch)."""
        cached = self._cache.get(id(b))
        if cached is not None and cached[0] is b:
            return cached[1], cached[2]
        keys = np.stack([b.phone, b.prevc, b.nextc], 1).tolist()
        zero = np.zeros(self.vis.shape[1], dtype=np.float32)
        target = np.array([self.means.get(tuple(k), self.phone_means.get(k[0], zero)) for k in keys], dtype=np.float32)
        known = np.array([tuple(k) in self.means or k[0] in self.phone_means for k in keys])
        self._cache.clear()
        self._cache[id(b)] = (b, target, known)
        return target, known

    def cost(self, b: Batch, q: np.ndarray, row: np.ndarray) -> np.ndarray:
        target, known = self.targets(b)
        d = row_distances(self.vis, row, target, q) / self.scale
        return np.where(known[q], d, 0.0)

    def trajectory(self, b: Batch, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The statistical trajectory target on ``times``: knots at ¼, ½, ¾ of each target,
        joined linearly. [n_frames, 15]."""
        target, _ = self.targets(b)
        knots = target.reshape(len(target), 3, -1)
        kt = (start_s[:, None] + (end_s - start_s)[:, None] * np.array([0.25, 0.5, 0.75])[None, :]).reshape(-1)
        vals = knots.reshape(-1, knots.shape[2])
        i = np.clip(np.searchsorted(kt, times, side="right") - 1, 0, len(kt) - 2)
        w = np.clip((times - kt[i]) / np.maximum(kt[i + 1] - kt[i], 1e-9), 0.0, 1.0)[:, None]
        return (1 - w) * vals[i] + w * vals[i + 1]


def _group_means(keys: np.ndarray, x: np.ndarray):
    """(unique keys, group of each row, [n_groups, d] float32 means)."""
    uniq, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    sums = np.zeros((len(uniq), x.shape[1]))
    np.add.at(sums, inv, x)
    counts = np.bincount(inv, minlength=len(uniq))[:, None]
    return uniq, inv, (sums / counts).astype(np.float32)


DENSE_MAX = 320   # frames: up to here :func:`avdb.select.online.min_acceleration_after` solves densely


def min_acceleration(y: np.ndarray, tau_frames: float, w: np.ndarray | None = None, *,
                     compiled: bool = False) -> np.ndarray:
    """Minimum-acceleration smoothing of each column: argmin_x Σ_i w_i (x_i − y_i)² + λ‖D²x‖², λ = τ⁴
    (τ in frames; ``w`` per-frame weights [n], or [n, d] one set per column, default 1: a heavy
    weight pins a frame to its y). [n, d] → [n, d]; NaN columns stay NaN. The pentadiagonal system
    is solved in O(n) (:mod:`avdb.select.banded`; ``compiled``: its numba loop, the same numbers)."""
    from avdb.select.banded import smooth_lanes

    y = np.asarray(y, dtype=float)
    n, d = y.shape
    out = np.array(y, dtype=float, copy=True)
    ok = np.isfinite(out).all(axis=0)
    if not ok.any() or not n:
        return out
    w = np.ones((n, 1)) if w is None else np.asarray(w, dtype=float).reshape(n, -1)
    w = np.broadcast_to(w, (n, d))[:, ok]
    lam = np.full(int(ok.sum()), float(tau_frames) ** 4)
    out[:, ok] = smooth_lanes(y[:, ok], w, lam, compiled=compiled)
    return out


PIN_WEIGHT = 1e6    # the point weight of a pinned frame (≈ an equality constraint of the solve)
_C51, _C52 = 5, 6   # FAP 51 and 52 in FAP_IDS order (avdb.mpeg4)


def constrained_smoothing(y: np.ndarray, tau_frames: np.ndarray, pins: dict[int, dict[int, float]],
                          cap: np.ndarray | None = None, *, iterations: int = 6, compiled: bool = False) -> np.ndarray:
    """Minimum-acceleration smoothing (:func:`min_acceleration`) with constraints.

    y : [n, 15] the signal; tau_frames : [15] each column's time constant (frames; 0: no smoothing).
    pins : column → {frame: value}: equality constraints (each a point weight of :data:`PIN_WEIGHT`).
    cap : [n] the most the lip closure c = FAP 51 + FAP 52 may reach (NaN: no bound), an inequality
    constraint solved by an active set: frames above it are pinned, the excess taken half from each
    lip, and the solve repeated (``iterations`` at most, then the remainder, a numerical residue,
    is taken off the same way). The systems are solved in O(n) (:mod:`avdb.select.banded`; equal
    to the dense solve to rounding); ``compiled``: by its numba loop (the same numbers).
    Returns [n, 15]."""
    from avdb.select.banded import smooth_lanes

    y = np.asarray(y, dtype=float)
    n = len(y)
    pins = {j: dict(p) for j, p in pins.items()}
    out = y.copy()

    def solve(cols):
        cols = list(cols)
        w, yc = np.ones((n, len(cols))), y[:, cols].copy()
        for k, j in enumerate(cols):
            p = pins.get(j)
            if p:
                idx = np.fromiter(p, dtype=np.int64)
                w[idx, k], yc[idx, k] = PIN_WEIGHT, np.fromiter(p.values(), dtype=float)
        tau = np.asarray(tau_frames, dtype=float)[cols]
        live = (tau > 0) & np.isfinite(yc).all(axis=0)      # NaN columns and τ = 0 stay as given
        if live.any():
            lam = np.array([float(t) ** 4 for t in tau[live]])
            yc[:, live] = smooth_lanes(yc[:, live], w[:, live], lam, compiled=compiled)
        out[:, cols] = yc

    return lip_floor_active_set(solve, out, pins, cap, iterations=iterations)


def lip_floor_active_set(solve, out: np.ndarray, pins: dict[int, dict[int, float]], cap: np.ndarray | None, *,
                         iterations: int = 6) -> np.ndarray:
    """The solve of :func:`constrained_smoothing` (and of its online form) with ``cap``'s inequality:
    ``solve(cols)`` fills ``out``'s columns ``cols`` from ``pins`` (column → {frame: value}, changed
    here). Kept closures above the cap are lowered to it; frames whose closure c = FAP 51 + 52 still
    exceeds the cap are pinned at it, the excess taken half from each lip, and the two lips solved
    again (``iterations`` at most; the remainder, a numerical residue, is taken off the same way).
    Returns ``out``."""
    if cap is not None:               # a kept closure above the closed level: kept at the level
        p51, p52 = pins.get(_C51, {}), pins.get(_C52, {})
        for i in set(p51) & set(p52):
            e = p51[i] + p52[i] - cap[i]
            if np.isfinite(e) and e > 0:
                p51[i] -= 0.5 * e
                p52[i] -= 0.5 * e
    solve(range(out.shape[1]))
    if cap is None or not np.isfinite(out[:, [_C51, _C52]]).all():
        return out
    bound = np.where(np.isfinite(cap), cap, np.inf)
    for _ in range(iterations):
        excess = out[:, _C51] + out[:, _C52] - bound
        over = np.flatnonzero(excess > 1e-6 * (1.0 + np.abs(bound[np.isfinite(bound)]).max(initial=0.0)))
        if not len(over):
            break
        for j in (_C51, _C52):
            pj = pins.setdefault(j, {})
            for i in over.tolist():
                pj[i] = float(out[i, j] - 0.5 * excess[i])
        solve((_C51, _C52))
    excess = np.maximum(out[:, _C51] + out[:, _C52] - bound, 0.0)
    out[:, _C51] -= 0.5 * excess
    out[:, _C52] -= 0.5 * excess
    return out


def contact_frames(phone: np.ndarray, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray,
                   unit_frames: np.ndarray, groups: dict[int, tuple[tuple[int, ...], np.ndarray]]) -> dict:
    """The equality constraints of ``contact_keep``: for each target whose phone code is in a group,
    the frame where the chosen unit's stream ``unit_frames`` [n, 15] peaks in that group's score, and
    the unit's values of the group's columns there. ``groups``: phone code → (columns, score weights
    [15]: the score is unit_frames · weights). → column → {frame: value}."""
    pins: dict[int, dict[int, float]] = {}
    if not len(times):
        return pins
    F = np.nan_to_num(unit_frames)
    qs = np.flatnonzero(np.isin(phone, list(groups)))
    if not len(qs):
        return pins
    lo = np.searchsorted(times, start_s[qs], side="left")
    hi = np.searchsorted(times, end_s[qs], side="left")
    for q, a, b in zip(qs.tolist(), lo.tolist(), hi.tolist()):
        cols, weights = groups[int(phone[q])]
        if b > a:
            i = a + int(np.argmax(F[a:b] @ weights))
        else:          # no frame inside the target: the frame nearest its middle
            i = min(int(np.argmin(np.abs(times - 0.5 * (start_s[q] + end_s[q])))), len(times) - 1)
        for j in cols:
            v = unit_frames[i, j]
            if np.isfinite(v):
                pins.setdefault(j, {})[i] = float(v)
    return pins


def closed_level(units, offsets: np.ndarray, phone_code: np.ndarray, bilabial_codes: list[int],
                 speaker: np.ndarray | None = None, *, open_percentile: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Each training unit's speaker's closed lip level: (level [N], range [N], FAPU of closure c = FAP 51 + 52).

    The level is the median c at the middle of the speaker's /p b m/ units (the outer mid-lips
    pressed together: thickness remains, so the lip gap g = g₀ − c is not 0 there); the range is the
    level minus the ``open_percentile`` percentile of c over the bank (the opening range). NaN where
    a speaker has no bilabial (or 51/52 are not captured). ``speaker`` [N] codes (None: one speaker)."""
    from avdb.select.concatenate import sample_bank

    bank_c = units.bank[:, _C51].astype(float) + units.bank[:, _C52]
    mid = 0.5 * (units.start_s + units.end_s) + offsets
    c_mid = sample_bank(units.bank_t, units.bank[:, [_C51, _C52]], mid).sum(axis=1)
    spk = np.zeros(len(phone_code), dtype=np.int64) if speaker is None else np.asarray(speaker)
    level, rng = np.full(len(phone_code), np.nan), np.full(len(phone_code), np.nan)
    bil = np.isin(phone_code, bilabial_codes) & np.isfinite(c_mid)
    finite = np.isfinite(bank_c)
    if not finite.any():
        return level, rng
    lo = float(np.percentile(bank_c[finite], open_percentile))
    for k in np.unique(spk):
        m = spk == k
        if (bil & m).any():
            level[m] = float(np.median(c_mid[bil & m]))
            rng[m] = max(level[m][0] - lo, 0.0)
    return level, rng


def window_stat_key(kind: str, fps: float) -> str:
    """The statistics-cache key of the guide's fitted phone_window model (per training split)."""
    return f"phone_window:{kind}:{float(fps):g}"


def fit_window_model(sel: Selector, kind: str = "mlp"):
    """The phone_window regressor fitted on ``sel``'s training units' frames (≈ 26 s at 1 h: the
    synthesizer keeps it in the store's statistics cache, so it is fitted once per training split)."""
    from avdb.select.phone_window import fit_phone_window

    u, off = sel.units, sel.offsets
    return fit_phone_window(u.phone, u.phone_class, u.start_s + off, u.end_s + off, u.bank_t, u.bank,
                            kind=kind, fps=sel.cfg.fps)


@dataclass
class WindowGuide:
    """The ``phone_window`` regressor (Taylor et al. 2017) as the trajectory target (lever
    ``guide_window``): its prediction at ¼, ½, ¾ of each target stands for the 3-knot means in the
    guide cost, and its prediction on the output frames is the trajectory blended in."""

    vis: np.ndarray                      # [N, 45] each training unit's FAPs at 3 knots (as TrajectoryGuide)
    scale: float
    model: PhoneWindow
    vocab: dict                          # the selector's name → code vocabulary (grows with inputs)
    _cache: dict = field(default_factory=dict, repr=False)
    _recent: list = field(default_factory=list, repr=False)    # the last trajectories (see :meth:`trajectory`)

    @classmethod
    def fit(cls, sel: Selector, base: TrajectoryGuide, model) -> WindowGuide:
        """The guide of a fitted ``model`` (:func:`fit_window_model`); ``base`` gives the units' knots."""
        return cls(base.vis, base.scale, model, sel.vocab)

    def _segments(self, b: Batch, start_s: np.ndarray, end_s: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        names = np.array(list(self.vocab), dtype=object)       # code i is the i-th name inserted
        return names[b.phone], names[b.cls], start_s, end_s

    def targets(self, b: Batch) -> tuple[np.ndarray, np.ndarray]:
        """[Q, 45] predicted knots of every target (computed once per batch), all known."""
        from avdb.select.phone_window import predict_phone_window

        cached = self._cache.get(id(b))
        if cached is not None and cached[0] is b:
            return cached[1], cached[2]
        start, end = b.start_s, b.end_s
        assert start is not None and end is not None   # Selector.stack gives a batch its intervals
        kt = (start[:, None] + (end - start)[:, None] * np.array([0.25, 0.5, 0.75])[None, :]).reshape(-1)
        pred = predict_phone_window(self.model, *self._segments(b, start, end), kt)
        target = np.nan_to_num(pred).reshape(len(start), -1).astype(np.float32)
        known = np.ones(len(start), dtype=np.bool_)
        self._cache.clear()
        self._cache[id(b)] = (b, target, known)
        return target, known

    def cost(self, b: Batch, q: np.ndarray, row: np.ndarray) -> np.ndarray:
        target, _ = self.targets(b)
        return row_distances(self.vis, row, target, q) / self.scale

    def trajectory(self, b: Batch, start_s: np.ndarray, end_s: np.ndarray, times: np.ndarray) -> np.ndarray:
        """The regressor's prediction on ``times`` (the batch's targets on one axis). [n, 15], read-only:
        the last few are remembered (configurations of one search render the same batch again)."""
        from avdb.select.phone_window import predict_phone_window

        recent = self._recent
        for held in recent:
            if held[0] is b and all(np.array_equal(x, y) for x, y in zip(held[1:4], (start_s, end_s, times))):
                return held[4]
        out = np.nan_to_num(predict_phone_window(self.model, *self._segments(b, start_s, end_s), times))
        out.flags.writeable = False
        recent.insert(0, (b, np.array(start_s), np.array(end_s), np.array(times), out))
        del recent[4:]
        return out


def unit_velocities(units, offsets: np.ndarray, *, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Velocity (Δ FAP per output frame of ``dt`` s) at each unit's start and end, from the recorded
    bank: (f(start + dt) − f(start), f(end) − f(end − dt)). [N, 15] each, NaN → 0."""
    from avdb.select.concatenate import sample_bank

    s, e = units.start_s + offsets, units.end_s + offsets
    b = units.bank
    v_first = sample_bank(units.bank_t, b, s + dt) - sample_bank(units.bank_t, b, s)
    v_last = sample_bank(units.bank_t, b, e) - sample_bank(units.bank_t, b, e - dt)
    return np.nan_to_num(v_first), np.nan_to_num(v_last)


def fap_time_constants(bank_t: np.ndarray, bank: np.ndarray) -> np.ndarray:
    """Each FAP's time constant τ_j = sqrt(σ(x_j) / σ(Δ²x_j)) (frames) over their median. [15].

    A sinusoid of ω rad/frame has τ = 1/ω: slow FAPs get a larger ratio (more smoothing)."""
    x = np.asarray(bank, dtype=np.float64)
    ok = np.r_[np.diff(bank_t) < 1.0, False]             # second differences inside one take
    ok2 = ok[:-1] & ok[1:] if len(ok) > 1 else ok[:0]
    d2 = x[2:] - 2 * x[1:-1] + x[:-2]
    with np.errstate(all="ignore"):
        sd = np.nanstd(x, axis=0)
        s2 = np.nanstd(d2[ok2[: len(d2)]], axis=0) if len(d2) else np.full(x.shape[1], np.nan)
        tau = np.sqrt(sd / s2)
    good = np.isfinite(tau) & (tau > 0)
    if not good.any():
        return np.ones(x.shape[1])
    return np.where(good, tau / np.median(tau[good]), 1.0)


def take_drift(bank_t: np.ndarray, bank: np.ndarray, expected: np.ndarray, *, window_s: float,
               gap_s: float = 1.0) -> np.ndarray:
    """Each training take's slow departure from the phone-conditioned expectation (lever ``unit_detrend``).

    bank_t [F] global times, bank [F, 15] the recorded FAPs, expected [F, 15] what the phones predict
    there (the 3-knot phone-in-context means); the residual r = bank − expected is low-passed inside
    each take (a frame more than ``gap_s`` after the previous starts a new take) by a centred moving
    average of ``window_s`` applied twice (a triangle of twice that support; edges averaged over the
    frames there are). What speech explains changes within a phone or two; what is left after a
    window of many phones (the take's own posture: a drift of the mouth corners or the jaw, a marker
    that sits differently) is in no input, so a unit carrying its take's drift moves the output off
    by it. → [F, 15] the drift (0 where not captured or ``window_s`` ≤ 0)."""
    r = np.asarray(bank, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    n = len(bank_t)
    if window_s <= 0 or n < 2:
        return np.zeros_like(r)
    starts = np.r_[0, np.flatnonzero(np.diff(bank_t) > gap_s) + 1]
    ends = np.r_[starts[1:], n]
    take = np.repeat(np.arange(len(starts)), ends - starts)          # every frame's take
    step = np.r_[np.diff(bank_t), np.nan]
    step[ends - 1] = np.nan                                         # (no step across takes)
    dt = np.array([np.nanmedian(step[a:b]) if b - a > 1 else 1.0 for a, b in zip(starts, ends)])
    half = np.maximum(1, np.round(0.5 * window_s / np.where(np.isfinite(dt), dt, 1.0))).astype(np.int64)[take]
    i = np.arange(n)
    lo, hi = np.maximum(i - half, starts[take]), np.minimum(i + half + 1, ends[take])
    ok = np.isfinite(r)
    x = np.where(ok, r, 0.0)
    for _ in range(2):
        x = _box(x, ok, lo, hi)
    return np.where(ok, x, 0.0)


def _box(x: np.ndarray, ok: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Each frame's mean of the finite entries (``ok``) of each column over frames ``lo`` … ``hi`` − 1."""
    cs = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(np.where(ok, x, 0.0), axis=0)])
    cn = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(ok, axis=0)])
    return (cs[hi] - cs[lo]) / np.maximum(cn[hi] - cn[lo], 1)


def expected_bank(guide: TrajectoryGuide, sel: Selector) -> np.ndarray:
    """[F, 15] the 3-knot phone-in-context means of every training unit, joined linearly, on the
    recorded bank's frames (what the phones alone predict for the training takes)."""
    u = sel.units
    keys = np.stack([sel.phone_code, sel.coded.prevc, sel.coded.nextc], 1).tolist()
    zero = np.zeros(guide.vis.shape[1], dtype=np.float32)
    knots = np.array([guide.means.get(tuple(k), guide.phone_means.get(k[0], zero)) for k in keys],
                     dtype=np.float64).reshape(len(keys) * 3, -1)
    kt = (u.start_s[:, None] + (u.end_s - u.start_s)[:, None] * np.array([0.25, 0.5, 0.75])[None, :]
          + sel.offsets[:, None]).reshape(-1)
    order = np.argsort(kt, kind="stable")
    kt, knots = kt[order], knots[order]
    return np.column_stack([np.interp(u.bank_t, kt, knots[:, j]) for j in range(knots.shape[1])])


def slow_share(bank: np.ndarray, expected: np.ndarray, drift: np.ndarray) -> np.ndarray:
    """[15] the share of each FAP's residual from the phones (bank − expected) that is slow: the variance
    of its low-passed part (``drift``, :func:`take_drift`) over the residual's (0 where not captured).
    Lips that close, touch and round depart from the phone means fast (a phone at a time): a low share;
    a posture (the corners' or jaw's drift) is slow: a high share."""
    r = np.asarray(bank, dtype=np.float64) - np.asarray(expected, dtype=np.float64)
    with np.errstate(all="ignore"):
        v = np.nanvar(r, axis=0)
        out = np.nanvar(np.where(np.isfinite(r), drift, np.nan), axis=0) / v
    return np.where(np.isfinite(out) & (v > 0), out, 0.0)
