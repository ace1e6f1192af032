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
   (:func:`avdb.select.online.viterbi_from`); the phones that ended ``lookahead`` ago are decided;
5. frames — every frame up to ``now − lookahead`` not yet sent is rendered as offline
   (concatenation, guide blend), smoothed by :func:`avdb.select.online.min_acceleration_after`
   over the frames up to ``now`` with the frames already sent held, and mapped to ARKit weights.

When the stream ends everything left is decided with all the audio in. With a look-ahead at least
as long as the stream and true labels, the frames are ``avdb synth --labels``'s (tested).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from avdb.config import FAP_IDS, ImportConfig, LiveConfig, MfccConfig
from avdb.live.features import OnlineMfcc
from avdb.select.online import decided_count, min_acceleration_after, viterbi_from

HOP_S = MfccConfig().hop_s
MIN_SEGMENT_S = 1e-4          # hypothesis segments shorter than this are dropped
LABEL_OVERRUN_S = ImportConfig().label_overrun_s
GUIDE_CONTEXT_S = 0.15        # the window reaches back at least this far before the first frame to render


KEY_COLUMNS = ("phone", "cls", "prev", "next", "prevc", "nextc", "level")   # a target's pre-filter key


class CandidateMemo:
    """The SQL pre-filter's candidates per context key (a target's candidates depend on its key
    alone, :func:`avdb.select.prefilter.prefilter`), asked once per key and shared by the streams of
    one selector; thread-safe (the selector's DuckDB connection serves one query at a time)."""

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
        from avdb.store.prefilter_io import prefilter

        with self._lock:
            keys = [k for k in keys if k not in self._rows]
            if not keys:
                return
            table = {c: np.array([m[i] for m in keys], dtype=np.int64) for i, c in enumerate(KEY_COLUMNS)}
            table["q"] = np.arange(len(keys), dtype=np.int64)
            res = prefilter(sel.duck, table, limit=sel.cfg.prefilter)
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

    # -- the stream ------------------------------------------------------------------------------
    def feed(self, samples: np.ndarray) -> Frames:
        """New audio (16 kHz mono float32, full scale 1) → the frames it lets us decide."""
        if self.ended:
            raise ValueError("the stream has ended")
        x = np.asarray(samples, dtype=np.float32).reshape(-1)
        self.mfcc.accept(x)
        self.front.accept(x, self.mfcc)
        return self._update(final=False)

    def finish(self) -> Frames:
        """The stream has ended: decide and return every frame left (up to floor(duration · fps))."""
        if self.ended:
            return self._none(self.mfcc.audio_s)
        self.mfcc.finish()
        self.front.finish(self.mfcc)
        out = self._update(final=True)
        self.ended = True
        return out

    def close(self) -> None:
        """The stream is over (finished or abandoned): its front end gives back what it holds."""
        self.front.close()

    @property
    def now(self) -> float:
        return self.mfcc.audio_s

    # -- one update ----------------------------------------------------------------------------------
    def _update(self, *, final: bool) -> Frames:
        now = self.now
        last_k = int(np.floor(now * self.fps + 1e-9)) if final else int(np.floor((now - self.lag) * self.fps + 1e-9))
        if last_k < self.sent or now <= 0:
            return self._none(now)
        t0 = time.perf_counter()
        names, starts, ends = self._hypothesis(now, final)
        n_c = len(self.phones)
        decide = len(names) if final else n_c + decided_count(np.asarray(ends[n_c:]), now, self.lag)
        w = self._window_start(names, starts, n_c)
        if final or not self._still_stands(names, starts, w):
            self._chosen = (w, names[w:], np.asarray(starts[w:]), *self._choose(names[w:], starts[w:], ends[w:], n_c - w))
            self.searches += 1
        assert self._chosen is not None
        w, _, _, rows, backoff, b = self._chosen
        horizon = int(np.floor(now * self.fps + 1e-9))
        k = np.arange(self.sent, max(horizon, last_k) + 1)
        y = self._render(b, np.asarray(starts[w:]), np.asarray(ends[w:]), rows, k / self.fps)
        x = self._smooth(y)[: last_k + 1 - self.sent]
        k, t = k[: len(x)], k[: len(x)] / self.fps
        for i in range(n_c, decide):              # the decided phones: fixed for good
            self.phones.append(names[i])
            self.starts.append(starts[i])
            self.ends.append(ends[i])
            self.rows.append(int(rows[i - w]))
            self.backoff.append(int(backoff[i - w]))
        self.sent += len(x)
        self.history = np.vstack([self.history, x])[-2:]
        if self.ends:
            self.front.release(min(self.ends[-1], self.sent / self.fps) - GUIDE_CONTEXT_S)
        from avdb.retarget.arkit import arkit_weights
        from avdb.retarget.mouth import closure_mask

        at = np.clip(np.searchsorted(np.asarray(starts), t, side="right") - 1, 0, len(names) - 1)
        closed = closure_mask(list(zip(names[w:], starts[w:], ends[w:])), t)     # lips shut over bilabials
        out = Frames(k, t, [names[i] for i in at], x, arkit_weights(x, self.calibration, closed=closed), now)
        self.update_seconds.append(time.perf_counter() - t0)
        return out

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
    def _choose(self, names, starts, ends, n_fixed: int):
        """Unit rows of the window's phones: the decided ones as they were, the rest by Viterbi on
        from the last decided unit. Returns (rows, back-off levels, the stacked batch)."""
        from avdb.select.selector import Candidates
        from avdb.synthesis.targets import make_targets

        sel = self.sel
        a = max(0, int(np.floor(starts[0] / HOP_S)) - 2)
        targets = make_targets(names, starts, ends, self.mfcc.frame_times(a), self.mfcc.cms(a))
        b = sel.stack([targets])
        fixed_q = np.arange(n_fixed)
        q, rows = self._prefiltered(b, n_fixed)
        c = Candidates(np.r_[fixed_q, q].astype(np.int64), np.r_[np.asarray(self.rows[len(self.rows) - n_fixed:],
                                                                          np.int64), rows].astype(np.int64),
                       np.r_[np.asarray(self.backoff[len(self.backoff) - n_fixed:], np.int64),
                             b.level[q]].astype(np.int64))
        order = np.argsort(c.q, kind="stable")
        c = sel.lattice(b, c.take(order))
        slot = _slots(c.q)
        N, K = len(names), int(slot.max()) + 1
        R = np.full((N, K), -1, dtype=np.int64)
        T = np.full((N, K), np.inf)
        B = np.zeros((N, K), dtype=np.int64)
        R[c.q, slot], T[c.q, slot], B[c.q, slot] = c.row, sel.cfg.alpha * c.cost / sel.scales.s_a, c.backoff
        out_rows = R[:, 0].copy()
        out_back = B[:, 0].copy()
        if N > n_fixed:
            start_row = int(R[n_fixed - 1, 0]) if n_fixed else -1
            w_join = (1.0 - sel.cfg.alpha) / sel.scales.s_v
            slots = viterbi_from(start_row, R[n_fixed:], T[n_fixed:], sel.last, sel.first, sel.units.next_row,
                                 w_join=w_join)
            out_rows[n_fixed:] = R[np.arange(n_fixed, N), slots]
            out_back[n_fixed:] = B[np.arange(n_fixed, N), slots]
        return out_rows, out_back, b

    def _prefiltered(self, b, n_fixed: int) -> tuple[np.ndarray, np.ndarray]:
        """(q, row) candidates of the undecided targets (see :class:`CandidateMemo`)."""
        cols = self.sel.prefilter_targets(b)
        keys = [tuple(int(cols[k][q]) for k in KEY_COLUMNS) for q in range(n_fixed, len(b.utt))]
        found = self._candidates.rows(self.sel, keys)
        qs = [np.full(len(r), n_fixed + i, dtype=np.int64) for i, r in enumerate(found)]
        return (np.concatenate(qs) if qs else np.zeros(0, np.int64)), \
            (np.concatenate(found) if found else np.zeros(0, np.int64))

    # -- frames -------------------------------------------------------------------------------------
    def _render(self, b, tstart: np.ndarray, tend: np.ndarray, rows: np.ndarray, times: np.ndarray) -> np.ndarray:
        """FAP frames [n, 15] of the window's units (phones ``tstart`` … ``tend``) on ``times``: warped
        and cross-faded units, then the guide blend (as :meth:`Selector.select` renders them, before
        smoothing)."""
        from avdb.select.concatenate import concatenate

        sel, cfg, u = self.sel, self.sel.cfg, self.sel.units
        tstart, tend = np.asarray(tstart, np.float64), np.asarray(tend, np.float64)
        t = np.asarray(times, np.float64) + cfg.lead_ms / 1000.0
        natural = np.r_[True, u.next_row[rows[:-1]] == rows[1:]]
        frames = concatenate(t, tstart, tend, u.start_s[rows], u.end_s[rows], sel.offsets[rows], sel.lo[rows],
                             sel.hi[rows], natural, u.bank_t, u.bank, smooth_s=cfg.smooth_ms / 1000.0,
                             natural_speed=cfg.warp_natural)
        if cfg.guide_blend > 0:
            target = sel.guide.trajectory(b, tstart, tend, t)
            wgt = cfg.guide_blend
            if cfg.guide_evidence:
                of = np.clip(np.searchsorted(tstart, t, side="right") - 1, 0, len(tstart) - 1)
                wgt = (wgt * sel.guide_trust(b)[of])[:, None]
            frames = np.where(np.isnan(frames), frames, (1 - wgt) * frames + wgt * np.where(np.isnan(frames), 0, target))
        return frames

    def _smooth(self, y: np.ndarray) -> np.ndarray:
        """``trajectory_smooth`` as offline, over these frames with the sent ones held fixed."""
        cfg = self.sel.cfg
        if cfg.trajectory_smooth <= 0 or (not len(self.history) and len(y) <= 4):
            return y
        tau = cfg.trajectory_smooth / 1000.0 * self.fps
        if not cfg.fap_smooth:
            return min_acceleration_after(self.history, y, tau)
        out = y.copy()
        for j, r in enumerate(self.sel.fap_tau_ratio ** cfg.fap_smooth):
            out[:, j:j + 1] = min_acceleration_after(self.history[:, j:j + 1], y[:, j:j + 1], tau * r)
        return out


def _slots(q: np.ndarray) -> np.ndarray:
    """Position of each candidate within its run of equal (sorted) ``q``: its lattice slot."""
    if not len(q):
        return q
    starts = np.r_[0, np.flatnonzero(np.diff(q)) + 1]
    return np.arange(len(q)) - np.repeat(starts, np.diff(np.r_[starts, len(q)]))
