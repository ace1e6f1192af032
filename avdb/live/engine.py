"""The online synthesizer: audio in, decided animation frames out (DESIGN §14).

At every update (a chunk of audio has arrived, ``now`` = the audio time reached):

1. features — the new MFCC frames (:class:`avdb.live.features.OnlineMfcc`); the front end
   (:mod:`avdb.live.frontend`) updates its phone hypothesis;
2. targets — the decided phones (fixed: label, interval, unit) followed by the hypothesis after
   them, the last one open up to ``now``; a window of them (two decided phones of context first)
   becomes a :class:`avdb.select.selector.Targets`;
3. lattice — candidates (the SQL pre-filter, memoised per context key) and costs as offline
   (:meth:`Selector.lattice`: Eq. 3, the avdb levers, natural successors);
4. fixed-lag Viterbi — the cheapest path on from the last decided unit
   (:func:`avdb.select.online.viterbi_from_many`); the phones that ended ``lookahead`` ago are decided;
5. frames — every frame up to ``now − lookahead`` not yet sent is rendered as offline
   (concatenation, guide blend), smoothed by :func:`avdb.select.online.min_acceleration_after`
   over the frames up to ``now`` with the frames already sent held — with levers ``contact_keep``
   / ``lip_floor`` by the offline constrained solve the same way
   (:func:`avdb.select.online.constrained_after`: the chosen units' contacts on frames not sent
   yet held, the lip closure bounded) — and mapped to ARKit weights.

When the stream ends everything left is decided with all the audio in. With a look-ahead at least
as long as the stream and true labels, the frames are ``avdb synth --labels``'s with every built-in
lever on (tested).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from avdb.config import FAP_IDS, ImportConfig, LiveConfig, MfccConfig
from avdb.live.features import OnlineMfcc
from avdb.select.online import decided_count, min_acceleration_after

HOP_S = MfccConfig().hop_s
MIN_SEGMENT_S = 1e-4          # hypothesis segments shorter than this are dropped
LABEL_OVERRUN_S = ImportConfig().label_overrun_s
GUIDE_CONTEXT_S = 0.15        # the window reaches back at least this far before the first frame to render


KEY_COLUMNS = ("phone", "cls", "prev", "next", "prevc", "nextc", "level")   # a target's pre-filter key


class CandidateMemo:
    """The pre-filter's candidates per context key (a target's candidates depend on its key alone:
    the SQL query of :func:`avdb.store.prefilter_io.prefilter`, run on the selector's numpy tier
    index as offline synthesis runs it), asked once per key and shared by the streams of one
    selector; thread-safe."""

    def __init__(self):
        self._rows: dict[tuple, np.ndarray] = {}
        self._lock = threading.Lock()
        self._next_phones: list[tuple[int, int]] | None = None

    def rows(self, sel, keys: list[tuple]) -> list[np.ndarray]:
        missing = list(dict.fromkeys(k for k in keys if k not in self._rows))
        if missing:                    # with their siblings: the same phone after the same one, any next
            self._ask(sel, missing + [k for m in missing for k in self._siblings(sel, m)])
        return [self._rows[k] for k in keys]

    def _siblings(self, sel, key: tuple) -> list[tuple]:
        """``key`` with every next phone of the training units (and none): the recognizer's next
        phone changes while a phone is heard, and a new context is asked for in one query."""
        if self._next_phones is None:
            _, first = np.unique(sel.phone_code, return_index=True)
            self._next_phones = [(int(sel.phone_code[i]), int(sel.class_code[i])) for i in first] + [(-1, -1)]
        p, cls, prev, _, prevc, _, level = key
        return [(p, cls, prev, q, prevc, qc, level) for q, qc in self._next_phones]

    def __len__(self) -> int:
        return len(self._rows)

    def to_arrays(self, n_codes: int) -> dict[str, np.ndarray]:
        """The memo as arrays (keys whose codes are all below ``n_codes``: the stored vocabulary's)."""
        with self._lock:
            items = [(k, r) for k, r in self._rows.items() if max(k[:6]) < n_codes]
        keys = np.array([k for k, _ in items], dtype=np.int64).reshape(-1, len(KEY_COLUMNS))
        sizes = np.array([len(r) for _, r in items], dtype=np.int64)
        rows = np.concatenate([r for _, r in items]).astype(np.int32) if items else np.zeros(0, np.int32)
        return {"keys": keys, "offsets": np.r_[0, np.cumsum(sizes)].astype(np.int64), "rows": rows}

    def load(self, arrays: dict[str, np.ndarray]) -> None:
        """Add the keys of :meth:`to_arrays`' arrays (those not asked yet)."""
        keys, off, rows = arrays["keys"], arrays["offsets"], arrays["rows"]
        with self._lock:
            for i, k in enumerate(keys.tolist()):
                self._rows.setdefault(tuple(k), rows[off[i]:off[i + 1]].astype(np.int64))

    def prefill(self, sel, *, most: int = 20_000) -> int:
        """Ask at once for the contexts a stream meets most: every training unit's own context, and the
        same with no next phone (the phone still being heard); at most ``most`` keys. Returns the count."""
        c = sel.coded
        keys = np.stack([c.phone, c.cls, c.prev, c.next, c.prevc, c.nextc, np.zeros_like(c.phone)], 1)
        open_ = keys.copy()
        open_[:, 3] = open_[:, 5] = -1
        keys = np.unique(np.vstack([keys, open_]), axis=0)[:most]
        self._ask(sel, [tuple(int(v) for v in k) for k in keys])
        return len(keys)

    def _ask(self, sel, keys: list[tuple]) -> None:
        with self._lock:
            keys = [k for k in keys if k not in self._rows]
            if not keys:
                return
            table = {c: np.array([m[i] for m in keys], dtype=np.int64) for i, c in enumerate(KEY_COLUMNS)}
            table["q"] = np.arange(len(keys), dtype=np.int64)
            res = sel.tier_index.candidates(table, limit=sel.cfg.prefilter)
            rq, rr = res["q"].astype(np.int64), res["row"].astype(np.int64)
            bounds = np.searchsorted(rq, np.arange(len(keys) + 1))          # the result is ordered by q
            for i, key in enumerate(keys):
                self._rows[key] = rr[bounds[i]:bounds[i + 1]]


@dataclass(frozen=True)
class Frames:
    """Frames decided by one update (n ≥ 0)."""

    k: np.ndarray            # [n] frame numbers (t = k / fps)
    t: np.ndarray            # [n] audio time each frame belongs to (s)
    phone: list[str]         # [n] the phone at t
    faps: np.ndarray         # [n, 15] FAPU
    weights: np.ndarray      # [n, 52] ARKit weights in 0…1 (avdb.retarget.arkit.ARKIT_NAMES order)
    now: float               # audio time (s) that had arrived when they were decided

    def __len__(self) -> int:
        return len(self.k)


class OnlineSynthesizer:
    """One stream's synthesis state. Build with a warm selector (``Synthesizer.selector()``), a
    front end and the store's ARKit calibration; call :meth:`feed` with audio, :meth:`finish` at
    the end. Not thread-safe: one stream, one object."""

    def __init__(self, selector, front_end, *, calibration, basis, cfg: LiveConfig = LiveConfig(),
                 prior_mean: np.ndarray | None = None, candidates: CandidateMemo | None = None):
        self.sel, self.front, self.calibration, self.cfg = selector, front_end, calibration, cfg
        self.lag = cfg.lookahead_ms / 1000.0
        self.fps = float(cfg.fps)
        self.mfcc = OnlineMfcc(basis, prior_mean=prior_mean, prior_frames=cfg.cms_prior_frames)
        self.phones: list[str] = []            # decided phones: label, interval, unit row, back-off
        self.starts: list[float] = []
        self.ends: list[float] = []
        self.rows: list[int] = []
        self.backoff: list[int] = []
        self.sent = 0                          # frames sent: k = 0 … sent − 1
        self.history = np.zeros((0, len(FAP_IDS)))
        self._candidates = candidates if candidates is not None else CandidateMemo()
        self.ended = False
        self.update_seconds: list[float] = []  # wall time of each update that decided frames
        self._durations: dict[str, float] | None = None
        self._chosen: tuple | None = None       # the last search: (window start, phones, starts, rows, back-off, batch)
        self.searches = 0
        self._mask: np.ndarray | None = None    # phone codes with contacts (lever contact_keep)
        self._groups: dict = {}

    # -- the stream ------------------------------------------------------------------------------
    def feed(self, samples: np.ndarray) -> Frames:
        """New audio (16 kHz mono float32, full scale 1) → the frames it lets us decide."""
        self.hear(samples)
        return self._update(final=False)

    def finish(self) -> Frames:
        """The stream has ended: decide and return every frame left (up to floor(duration · fps))."""
        if self.ended:
            return self._none(self.mfcc.audio_s)
        self.hear_end()
        return self._update(final=True)

    def hear(self, samples: np.ndarray) -> None:
        """New audio into the features and the front end, without an update (:func:`update_many`)."""
        if self.ended or self.mfcc.finished:
            raise ValueError("the stream has ended")
        x = np.asarray(samples, dtype=np.float32).reshape(-1)
        self.mfcc.accept(x)
        self.front.accept(x, self.mfcc)

    def hear_end(self) -> None:
        """The end of the audio into the features and the front end (the next update is the last)."""
        if not self.mfcc.finished:
            self.mfcc.finish()
            self.front.finish(self.mfcc)

    def close(self) -> None:
        """The stream is over (finished or abandoned): its front end gives back what it holds."""
        self.front.close()

    @property
    def now(self) -> float:
        return self.mfcc.audio_s

    # -- one update ----------------------------------------------------------------------------------
    def _update(self, *, final: bool) -> Frames:
        return update_many([self], final=final)[0]

    def _plan(self, final: bool) -> _Plan | None:
        """What this update has to do (None: no frame is due yet)."""
        now = self.now
        last_k = int(np.floor(now * self.fps + 1e-9)) if final else int(np.floor((now - self.lag) * self.fps + 1e-9))
        if last_k < self.sent or now <= 0:
            return None
        if not final and now - self.lag - self.sent / self.fps < self.cfg.coalesce_ms / 1000.0:
            return None                          # the first frame due has waited less than coalesce_ms: wait
        t0 = time.perf_counter()
        names, starts, ends = self._hypothesis(now, final)
        n_c = len(self.phones)
        decide = len(names) if final else n_c + decided_count(np.asarray(ends[n_c:]), now, self.lag)
        w = self._window_start(names, starts, n_c)
        search = final or not self._still_stands(names, starts, w)
        return _Plan(self, final, now, last_k, names, starts, ends, n_c, decide, w, search, t0)

    def _decide(self, p: _Plan, r: _Rendered):
        """Smooth this update's frames, send the due ones, fix the phones old enough. Returns (k, t,
        x, phones at t, closure mask) of the frames sent."""
        from avdb.retarget.mouth import closure_mask

        assert self._chosen is not None
        w, _, _, rows, backoff, _ = self._chosen
        x = self._smooth(p, r)[: p.last_k + 1 - self.sent]
        k = np.arange(self.sent, self.sent + len(x))
        t = k / self.fps
        for i in range(p.n_c, p.decide):          # the decided phones: fixed for good
            self.phones.append(p.names[i])
            self.starts.append(p.starts[i])
            self.ends.append(p.ends[i])
            self.rows.append(int(rows[i - w]))
            self.backoff.append(int(backoff[i - w]))
        self.sent += len(x)
        self.history = np.vstack([self.history, x])[-2:]
        if self.ends:
            self.front.release(min(self.ends[-1], self.sent / self.fps) - GUIDE_CONTEXT_S)
        at = np.clip(np.searchsorted(np.asarray(p.starts), t, side="right") - 1, 0, len(p.names) - 1)
        closed = closure_mask(list(zip(p.names[w:], p.starts[w:], p.ends[w:])), t)     # lips shut over bilabials
        return k, t, x, [p.names[i] for i in at], closed

    def _still_stands(self, names: list[str], starts: list[float], w: int) -> bool:
        """Whether the last search still stands for this hypothesis: the same phones from its window's
        first on, no boundary moved more than ``LiveConfig.research_ms``, and its window still starts
        early enough (then its path is the one a new search would decide on, up to those moves)."""
        if self._chosen is None:
            return False
        w0, names0, starts0 = self._chosen[:3]
        if w0 > w or len(names) != w0 + len(names0) or names[w0:] != names0:
            return False
        return float(np.max(np.abs(np.asarray(starts[w0:]) - starts0))) <= self.cfg.research_ms / 1000.0

    def _none(self, now: float) -> Frames:
        return Frames(np.zeros(0, np.int64), np.zeros(0), [], np.zeros((0, len(FAP_IDS))),
                      np.zeros((0, 52)), now)

    def _hypothesis(self, now: float, final: bool) -> tuple[list[str], list[float], list[float]]:
        """Decided phones, then the front end's segments after them; the last reaches ``now``."""
        from avdb.phones import normalise_phone

        names, starts, ends = list(self.phones), list(self.starts), list(self.ends)
        edge = ends[-1] if ends else 0.0
        for p, a, b in self.front.segments(edge):
            a = max(a, edge)
            if b - a < MIN_SEGMENT_S:
                continue
            names.append(normalise_phone(p))
            starts.append(a)
            ends.append(b)
            edge = b
        short = now - (LABEL_OVERRUN_S if final else MIN_SEGMENT_S)   # labels may end a little early
        if edge < short and len(names) > len(self.phones):
            ends[-1] = now                             # the open phone goes on to the audio's end
        elif edge < short or not names:                # nothing heard yet after the decided phones
            names.append("sil")
            starts.append(edge)
            ends.append(now)
        elif not final and len(names) > len(self.phones):
            ends[-1] = now
        young = self.cfg.settle_ms / 1000.0
        if not final and len(names) > len(self.phones) + 1 and now - starts[-1] < young:
            names.pop()                                # a phone heard for less than settle_ms: not yet
            starts.pop()
            ends.pop()
            ends[-1] = now
        if not final and len(names) > len(self.phones) and self.cfg.expect_duration:
            ends[-1] = max(now, starts[-1] + self._typical(names[-1]))   # it lasts as long as usual, at least
        return names, starts, ends

    def _typical(self, phone: str) -> float:
        """The median duration (s) of the training units of ``phone`` (of all units when it has none)."""
        if self._durations is None:
            u = self.sel.units
            dur = np.asarray(u.end_s - u.start_s, np.float64)
            names = np.asarray(u.phone).astype(str)
            order = np.argsort(names, kind="stable")
            uniq, first = np.unique(names[order], return_index=True)
            groups = np.split(dur[order], first[1:])
            self._durations = {str(p): float(np.median(g)) for p, g in zip(uniq, groups)}
            self._durations[""] = float(np.median(dur)) if len(dur) else 0.08
        return self._durations.get(phone, self._durations[""])

    def _window_start(self, names, starts, n_c: int) -> int:
        """First phone of the window: two before the phone of the first frame to render (context of
        Eq. 3 and of the cross-fade), and back far enough for the guide's phone window."""
        t0 = self.sent / self.fps
        first = int(np.clip(np.searchsorted(np.asarray(starts), t0 - GUIDE_CONTEXT_S, side="right") - 1,
                            0, len(names) - 1))
        return max(0, min(first, n_c) - 2)

    # -- selection -----------------------------------------------------------------------------------
    def _targets(self, p: _Plan):
        """The window's targets (phones p.w … with their MFCC thirds) and its decided rows/back-offs."""
        from avdb.synthesis.targets import make_targets

        names, starts, ends = p.names[p.w:], p.starts[p.w:], p.ends[p.w:]
        a = max(0, int(np.floor(starts[0] / HOP_S)) - 2)
        targets = make_targets(names, starts, ends, self.mfcc.frame_times(a), self.mfcc.cms(a))
        n_fixed = p.n_c - p.w
        fixed = (np.asarray(self.rows[len(self.rows) - n_fixed:], np.int64),
                 np.asarray(self.backoff[len(self.backoff) - n_fixed:], np.int64))
        return targets, fixed

    # -- frames -------------------------------------------------------------------------------------
    def _contact_mask(self) -> np.ndarray:
        """[codes] whether a phone code has contacts to keep (lever ``contact_keep``'s groups)."""
        n = len(self.sel.vocab)
        if self._mask is None or len(self._mask) != n:
            self._groups = self.sel.contact_groups()
            self._mask = np.zeros(n, dtype=bool)
            self._mask[[c for c in self._groups if c < n]] = True
        return self._mask

    def _smooth(self, p: _Plan, r: _Rendered) -> np.ndarray:
        """``trajectory_smooth`` as offline, over these frames with the sent ones held fixed; with
        levers ``contact_keep`` / ``lip_floor`` the offline constrained solve the same way: the
        chosen units' contacts that fall on these frames held (:func:`avdb.select.online.contact_pins`),
        the lip closure bounded by the speaker's closed level."""
        from avdb.select.online import constrained_after, contact_pins

        cfg, y = self.sel.cfg, r.frames
        if cfg.contact_keep or cfg.lip_floor:
            assert self._chosen is not None
            w, _, _, rows, _, b = self._chosen
            st, en = np.asarray(p.starts[w:], np.float64), np.asarray(p.ends[w:], np.float64)
            tau = cfg.trajectory_smooth / 1000.0 * self.fps if len(self.history) or len(y) > 4 else 0.0
            taus = tau * (self.sel.fap_tau_ratio ** cfg.fap_smooth if cfg.fap_smooth else np.ones(y.shape[1]))
            pins = contact_pins(b.phone, st, en, r.times, r.units, self._groups, first=r.first, final=p.final) \
                if cfg.contact_keep and self._contact_mask()[b.phone].any() else {}
            cap = None
            if cfg.lip_floor:                # lever lip_floor: the lips never pass through each other
                of = np.clip(np.searchsorted(st, r.times[r.first:], side="right") - 1, 0, len(st) - 1)
                cap = self.sel.lip_level[rows][of]
            return constrained_after(self.history, y, taus, pins, cap)
        if cfg.trajectory_smooth <= 0 or (not len(self.history) and len(y) <= 4):
            return y
        tau = cfg.trajectory_smooth / 1000.0 * self.fps
        if not cfg.fap_smooth:
            return min_acceleration_after(self.history, y, tau)
        out = y.copy()
        for j, r in enumerate(self.sel.fap_tau_ratio ** cfg.fap_smooth):
            out[:, j:j + 1] = min_acceleration_after(self.history[:, j:j + 1], y[:, j:j + 1], tau * r)
        return out


@dataclass(frozen=True)
class _Rendered:
    """One plan's rendering: the frames from the first not sent to the newest audio (before
    smoothing), and for lever ``contact_keep`` the units' own motion (before the guide's blend) from
    ``first`` frames earlier, so a contact that began before the frames sent is found over its whole
    interval."""

    frames: np.ndarray          # [n, 15] frames sent … newest
    units: np.ndarray           # [first + n, 15] the chosen units' motion (no guide blend)
    times: np.ndarray           # [first + n] their times (s, with lead_ms)
    first: int                  # frames rendered before the first not sent


@dataclass
class _Plan:
    """One stream's update: its hypothesis, what is decided and whether the units are searched."""

    eng: OnlineSynthesizer
    final: bool
    now: float
    last_k: int                 # the last frame due
    names: list[str]
    starts: list[float]
    ends: list[float]
    n_c: int                    # phones decided before this update
    decide: int                 # phones decided after it
    w: int                      # the window's first phone
    search: bool
    t0: float


def update_many(engines: list[OnlineSynthesizer], *, final: bool | list[bool] = False) -> list[Frames]:
    """One update of several streams of one selector, in lock-step: their units searched in one
    batch (one lattice, one Viterbi search per kind), their frames rendered in one concatenation and
    guide call, their ARKit weights in one call — the same frames as updating each alone, for the
    cost of about one (``avdb live`` serves its sessions this way)."""
    finals = final if isinstance(final, list) else [final] * len(engines)
    plans = [e._plan(f) for e, f in zip(engines, finals)]
    active = [p for p in plans if p is not None]
    if not active:
        for e, f in zip(engines, finals):
            e.ended = e.ended or f
        return [e._none(e.now) for e in engines]
    sel = active[0].eng.sel
    if any(p.eng.sel is not sel for p in active):
        raise ValueError("update_many: the streams must share one selector")
    searching = [p for p in active if p.search]
    if searching:
        _search(searching)
    ys = _render(active)
    decided = [p.eng._decide(p, y) for p, y in zip(active, ys)]
    from avdb.retarget.arkit import arkit_weights

    W = arkit_weights(np.vstack([d[2] for d in decided]), active[0].eng.calibration,
                      closed=np.concatenate([d[4] for d in decided]))
    out, at = {}, 0
    for p, (k, t, x, phones, _) in zip(active, decided):
        out[id(p.eng)] = Frames(k, t, phones, x, W[at:at + len(x)], p.now)
        at += len(x)
        p.eng.update_seconds.append(time.perf_counter() - p.t0)
    for e, f in zip(engines, finals):
        if f:
            e.ended = True
    return [out.get(id(e)) or e._none(e.now) for e in engines]


def synthesize_step(work: list[tuple[OnlineSynthesizer, list[np.ndarray], bool]]) -> list[Frames | None]:
    """One lock-step update of several sessions (``avdb live``, in its own process or in an engine
    worker): each (engine, audio chunks come in since the last step, the stream has ended?) hears its
    audio, then every one that could is updated by :func:`update_many`. A session whose audio or
    update fails gets None (its session ends), the others their frames."""
    results: list[Frames | None] = [None] * len(work)
    ready, finals, at = [], [], []
    for i, (engine, chunks, end) in enumerate(work):
        try:
            if chunks:
                engine.hear(np.concatenate(chunks))
            if end:
                engine.hear_end()
        except Exception:                     # noqa: BLE001 — this session only
            continue
        ready.append(engine)
        finals.append(end)
        at.append(i)
    if not ready:
        return results
    try:
        frames: list[Frames | None] = list(update_many(ready, final=finals))
    except Exception:                         # noqa: BLE001 — find the session(s) it failed for
        frames = []
        for engine, end in zip(ready, finals):
            try:
                frames.append(update_many([engine], final=end)[0])
            except Exception:                 # noqa: BLE001
                frames.append(None)
    for i, f in zip(at, frames):
        results[i] = f
    return results


def _search(plans: list[_Plan]) -> None:
    """Unit rows of every plan's window: its decided phones as they were, the rest by fixed-lag
    Viterbi on from its last decided unit — all plans in one stacked batch."""
    from avdb.select.online import viterbi_from_many
    from avdb.select.selector import Candidates

    eng0 = plans[0].eng
    sel = eng0.sel
    made = [p.eng._targets(p) for p in plans]
    b = sel.stack([m[0] for m in made])
    first = np.r_[0, np.cumsum(b.lengths)[:-1]]
    qs, rs, bs = [], [], []
    cols = sel.prefilter_targets(b)
    for u, (p, (_, (fixed_rows, fixed_back))) in enumerate(zip(plans, made)):
        nf, q0 = len(fixed_rows), int(first[u])
        qs.append(np.arange(q0, q0 + nf))
        rs.append(fixed_rows)
        bs.append(fixed_back)
        keys = [tuple(int(cols[c][q]) for c in KEY_COLUMNS) for q in range(q0 + nf, q0 + int(b.lengths[u]))]
        for i, r in enumerate(p.eng._candidates.rows(sel, keys)):
            qs.append(np.full(len(r), q0 + nf + i, dtype=np.int64))
            rs.append(r)
            bs.append(np.full(len(r), b.level[q0 + nf + i], dtype=np.int64))
    c = Candidates(np.concatenate(qs).astype(np.int64), np.concatenate(rs).astype(np.int64),
                   np.concatenate(bs).astype(np.int64))
    c = sel.lattice(b, c.take(np.argsort(c.q, kind="stable")))
    slot = _slots(c.q)
    U, N, K = len(plans), int(b.lengths.max()), int(slot.max()) + 1
    R = np.full((U, N, K), -1, dtype=np.int64)
    T = np.full((U, N, K), np.inf)
    B = np.zeros((U, N, K), dtype=np.int64)
    R[b.utt[c.q], b.pos[c.q], slot] = c.row
    T[b.utt[c.q], b.pos[c.q], slot] = sel.cfg.alpha * c.cost / sel.scales.s_a
    B[b.utt[c.q], b.pos[c.q], slot] = c.backoff
    n_fixed = np.array([len(m[1][0]) for m in made])
    lengths = b.lengths - n_fixed
    todo = np.flatnonzero(lengths > 0)
    starts = np.array([int(R[u, n_fixed[u] - 1, 0]) if n_fixed[u] else -1 for u in todo], dtype=np.int64)
    tent = np.full((len(todo), N, K), -1, dtype=np.int64)
    tent_t = np.full((len(todo), N, K), np.inf)
    for i, v in enumerate(todo.tolist()):
        tent[i, : lengths[v]] = R[v, n_fixed[v]: b.lengths[v]]
        tent_t[i, : lengths[v]] = T[v, n_fixed[v]: b.lengths[v]]
    choice = viterbi_from_many(starts, tent, tent_t, sel.last, sel.first, sel.units.next_row,
                               w_join=(1.0 - sel.cfg.alpha) / sel.scales.s_v, lengths=lengths[todo]) \
        if len(todo) else np.zeros((0, N), np.int64)
    slots = {int(u): choice[i] for i, u in enumerate(todo)}
    for u, p in enumerate(plans):
        n, f = int(b.lengths[u]), int(n_fixed[u])
        rows, back = R[u, :n, 0].copy(), B[u, :n, 0].copy()
        if n > f:
            ch = slots[u][: n - f]
            rows[f:], back[f:] = R[u, np.arange(f, n), ch], B[u, np.arange(f, n), ch]
        p.eng._chosen = (p.w, p.names[p.w:], np.asarray(p.starts[p.w:]), rows, back, _sub_batch(b, u))
        p.eng.searches += 1


def _render(plans: list[_Plan]) -> list[_Rendered]:
    """FAP frames of every plan, from the first frame not sent to the newest audio, before smoothing:
    warped and cross-faded units, then the guide blend (as :meth:`Selector.select` renders a batch:
    the plans on one time axis, k · UTTERANCE_SPACING_S apart)."""
    from avdb.select.concatenate import concatenate
    from avdb.select.selector import UTTERANCE_SPACING_S

    eng0 = plans[0].eng
    sel, cfg, u = eng0.sel, eng0.sel.cfg, eng0.sel.units
    lead = cfg.lead_ms / 1000.0
    contact = eng0._contact_mask() if cfg.contact_keep else None
    parts, firsts = [], []
    for i, p in enumerate(plans):
        assert p.eng._chosen is not None
        w, _, _, rows, _, b = p.eng._chosen
        shift = i * UTTERANCE_SPACING_S
        fps, sent = p.eng.fps, p.eng.sent
        horizon = int(np.floor(p.now * fps + 1e-9))
        st, en = np.asarray(p.starts[w:], np.float64), np.asarray(p.ends[w:], np.float64)
        k0 = sent
        if contact is not None and sent:     # a contact under way since before the first frame not sent
            t_sent = sent / fps + lead
            under = contact[b.phone] & (st < t_sent) & (en > t_sent)
            if under.any():
                k0 = max(0, min(sent, int(np.floor((st[under].min() - lead) * fps))))
        k = np.arange(k0, max(horizon, p.last_k) + 1)
        firsts.append(sent - k0)
        parts.append((rows, st + shift, en + shift, k / fps + lead + shift, b))
    rows = np.concatenate([q[0] for q in parts])
    natural = np.concatenate([np.r_[True, u.next_row[q[0][:-1]] == q[0][1:]] for q in parts])
    tstart, tend, t = (np.concatenate([q[j] for q in parts]) for j in (1, 2, 3))
    frames = concatenate(t, tstart, tend, u.start_s[rows], u.end_s[rows], sel.offsets[rows], sel.lo[rows],
                         sel.hi[rows], natural, u.bank_t, sel.unit_bank, smooth_s=cfg.smooth_ms / 1000.0,
                         natural_speed=cfg.warp_natural)
    units = frames
    if cfg.guide_blend > 0:
        b = _concat_batches([q[4] for q in parts])
        target = sel.guide.trajectory(b, tstart, tend, t)
        wgt = cfg.guide_blend
        if cfg.guide_evidence:
            of = np.clip(np.searchsorted(tstart, t, side="right") - 1, 0, len(tstart) - 1)
            wgt = (wgt * sel.guide_trust(b)[of])[:, None]
        frames = np.where(np.isnan(frames), frames, (1 - wgt) * frames + wgt * np.where(np.isnan(frames), 0, target))
    bounds = np.cumsum([0] + [len(q[3]) for q in parts])
    out = []
    for i, (p, f) in enumerate(zip(plans, firsts)):
        a, z = int(bounds[i]), int(bounds[i + 1])
        out.append(_Rendered(frames[a + f:z], units[a:z], np.arange(p.eng.sent - f, p.eng.sent - f + z - a)
                             / p.eng.fps + lead, f))
    return out


_BATCH_ROWS = ("utt", "pos", "norm", "is_vowel", "phone", "cls", "level", "prevc", "nextc", "duration")


def _sub_batch(b, u: int):
    """Utterance ``u`` of a stacked batch as a batch of its own (times back on its own axis)."""
    from avdb.select.selector import UTTERANCE_SPACING_S, Batch

    m = b.utt == u
    rows = {k: getattr(b, k)[m] for k in _BATCH_ROWS}
    rows["utt"] = np.zeros(int(m.sum()), dtype=b.utt.dtype)
    shift = u * UTTERANCE_SPACING_S
    return Batch(lengths=np.array([int(m.sum())]), start_s=b.start_s[m] - shift, end_s=b.end_s[m] - shift, **rows)


def _concat_batches(batches: list):
    """Batches of one utterance each, stacked (utterance k's times shifted by k · UTTERANCE_SPACING_S)."""
    from avdb.select.selector import UTTERANCE_SPACING_S, Batch

    if len(batches) == 1:
        return batches[0]
    rows = {k: np.concatenate([getattr(x, k) for x in batches]) for k in _BATCH_ROWS}
    rows["utt"] = np.concatenate([np.full(len(x.utt), i, dtype=np.int64) for i, x in enumerate(batches)])
    return Batch(lengths=np.concatenate([x.lengths for x in batches]),
                 start_s=np.concatenate([x.start_s + i * UTTERANCE_SPACING_S for i, x in enumerate(batches)]),
                 end_s=np.concatenate([x.end_s + i * UTTERANCE_SPACING_S for i, x in enumerate(batches)]), **rows)


def _slots(q: np.ndarray) -> np.ndarray:
    """Position of each candidate within its run of equal (sorted) ``q``: its lattice slot."""
    if not len(q):
        return q
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    return np.arange(len(q)) - np.repeat(starts, np.diff(np.r_[starts, len(q)]))
