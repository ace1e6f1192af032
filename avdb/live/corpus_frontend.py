"""The corpus front end, incremental: the store's phone HMMs (``avdb train-aligner``) decoding
free phone sequences frame by frame.

Features are the aligner's own (:func:`avdb.align.model.features`: CMS MFCC + Δ + ΔΔ over a
9-frame window), so a frame is decoded once the 4 frames after it are in. The search is the
offline one (:func:`avdb.align.decode.viterbi_graph` over :func:`avdb.align.graphs.loop_graph`)
run one frame at a time: :class:`OnlineGraphViterbi` keeps the scores of every state and the back
pointers, and its hypothesis at any moment is the trace back from the best state. Fed every frame
of an utterance, its final path is ``viterbi_graph``'s (tested).
"""

from __future__ import annotations

import functools

import numpy as np

from avdb.align.decode import NEG_INF as NEG
from avdb.align.decode import Graph
from avdb.config import AlignerConfig, MfccConfig

HOP_S = MfccConfig().hop_s
DELTA_CONTEXT = 4            # frames each side of the aligner's 9-frame Δ / ΔΔ window


def features(cms: np.ndarray) -> np.ndarray:
    """:func:`avdb.align.model.features` of ``cms`` [T, 16] (T ≥ 9): the same Savitzky-Golay Δ and
    ΔΔ as librosa computes (``mode="nearest"`` at both ends), their coefficients made once."""
    if len(cms) < 2 * DELTA_CONTEXT + 1:
        from avdb.align.model import features as offline

        return offline(cms)
    from scipy.ndimage import convolve1d

    c1, c2 = _savgol()
    m = np.asarray(cms, dtype=np.float32).T
    d1 = convolve1d(m, c1, axis=-1, mode="nearest")
    d2 = convolve1d(m, c2, axis=-1, mode="nearest")
    return np.vstack([m, d1, d2]).T


@functools.lru_cache(maxsize=1)
def _savgol() -> tuple[np.ndarray, np.ndarray]:
    from scipy.signal import savgol_coeffs

    width = 2 * DELTA_CONTEXT + 1
    return savgol_coeffs(width, 1, deriv=1), savgol_coeffs(width, 2, deriv=2)


class OnlineGraphViterbi:
    """:func:`avdb.align.decode.viterbi_graph` one frame at a time (same recursion, same ties)."""

    def __init__(self, g: Graph):
        self.g = g
        self.delta: np.ndarray | None = None
        self.back: list[np.ndarray] = []       # back[t − t0]: [N, 3] pointers of frame t (as offline)
        self.t0 = 0
        self.frames = 0

    def step(self, emit: np.ndarray) -> None:
        """Add one frame of log emission scores [N, 3]."""
        g = self.g
        N = len(g.start)
        if self.delta is None:
            self.delta = np.full((N, 3), NEG)
            self.delta[:, 0] = g.start + emit[:, 0]
            self.back.append(np.full((N, 3), -1, dtype=np.int32))
            self.frames = 1
            return
        delta = self.delta
        into = (delta[:, 2] + g.step[:, 2])[:, None] + g.arcs
        src = np.argmax(into, axis=0)
        move = np.empty_like(delta)                  # into each state: from the node before, or the state before
        move[:, 0] = into[src, self._nodes(N)]
        np.add(delta[:, :2], g.step[:, :2], out=move[:, 1:])
        stay = delta + g.loop
        moved = move > stay
        back = np.where(moved, -2, -1).astype(np.int32)
        back[:, 0] = np.where(moved[:, 0], src, -1)
        self.delta = np.maximum(stay, move) + emit
        self.back.append(back)
        self.frames += 1

    def _nodes(self, N: int) -> np.ndarray:
        a = getattr(self, "_arange", None)
        if a is None or len(a) != N:
            a = self._arange = np.arange(N)
        return a

    def trace(self, since: int = 0, *, final: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(node, start frame, end frame) segments of the best path from frame ``since`` to now.

        final : the path must end in a node's last state (as offline); otherwise the best state of
        any kind (a phone in progress). Raises ValueError when no path exists (as offline)."""
        if self.delta is None:
            return (np.zeros(0, np.int64),) * 3
        if final:
            end = self.delta[:, 2] + self.g.final
            n, k = int(np.argmax(end)), 2
            if end[n] <= NEG / 2:
                raise ValueError("no path through the graph (too few frames for its phones?)")
        else:
            n, k = (int(v) for v in np.unravel_index(int(np.argmax(self.delta)), self.delta.shape))
        T = self.frames
        lo = max(since, self.t0)
        node_of = np.empty(T - lo, dtype=np.int64)
        state_of = np.empty(T - lo, dtype=np.int64)
        for t in range(T - 1, lo - 1, -1):
            node_of[t - lo], state_of[t - lo] = n, k
            if t == 0:
                break
            b = self.back[t - self.t0][n, k]
            if b == -2:
                k -= 1
            elif b >= 0:
                n, k = int(b), 2
        change = np.r_[True, (np.diff(node_of) != 0) | (np.diff(state_of) < 0)]
        starts = np.flatnonzero(change)
        return node_of[starts], starts + lo, np.r_[starts[1:], len(node_of)] + lo

    def trace_ahead(self, emits: np.ndarray, since: int = 0):
        """:meth:`trace` as if the frames ``emits`` [n, N, 3] followed, without keeping them (their
        scores are provisional: the next call starts again from the frames stepped for good)."""
        saved = (self.delta, len(self.back), self.frames)
        try:
            for e in emits:
                self.step(e)
            return self.trace(since)
        finally:
            self.delta, self.frames = saved[0], saved[2]
            del self.back[saved[1]:]

    def release(self, before: int) -> None:
        """Drop the back pointers of frames before ``before`` (no trace goes back that far)."""
        k = min(max(0, before - self.t0), max(len(self.back) - 1, 0))
        if k:
            del self.back[:k]
            self.t0 += k


class CorpusFrontEnd:
    """Free phone recognition with the corpus-trained HMMs, as the audio arrives."""

    name = "corpus"

    def __init__(self, hmm, *, cfg: AlignerConfig | None = None):
        from avdb.align.graphs import loop_graph

        cfg = cfg or AlignerConfig()
        self.hmm = hmm
        self.decoder = OnlineGraphViterbi(loop_graph(hmm, cfg.lm_weight, cfg.insertion_penalty))
        self.done = 0                 # frames decoded for good
        self._mfcc = None
        self._ahead_at = -1
        self._ahead_emit = np.zeros((0, len(hmm.phones), 3))
        self.ended = False
        self.duration_s = 0.0

    def accept(self, samples: np.ndarray, mfcc) -> None:
        self._decode(mfcc, mfcc.n_frames - DELTA_CONTEXT)

    def finish(self, mfcc) -> None:
        self.ended, self.duration_s = True, mfcc.audio_s
        self._decode(mfcc, mfcc.n_frames)

    def _decode(self, mfcc, ready: int) -> None:
        """Decode frames done … ready−1 for good (their Δ windows are complete, or the stream has
        ended). The newer frames are scored in the same pass, their Δ windows edge-padded at the
        newest frame (:meth:`_ahead`): one feature and one emission computation per chunk."""
        n = mfcc.n_frames
        self._mfcc = mfcc
        if n <= self.done or (not self.ended and n < 2 * DELTA_CONTEXT + 1):
            return
        ready = max(ready, self.done)
        if ready > self.done:
            a = max(0, self.done - DELTA_CONTEXT)
            b = n if not self.ended else min(n, ready + DELTA_CONTEXT)
            emit = self.hmm.emissions(features(mfcc.cms(a, b))[self.done - a:])
            for e in emit[: ready - self.done]:
                self.decoder.step(e)
            if not self.ended:              # frames ready … n−1: the hypothesis's provisional ones
                self._ahead_emit, self._ahead_at = emit[ready - self.done:], n
            self.done = ready

    def _ahead(self) -> np.ndarray:
        """Emissions of the frames after the decoded ones, their Δ windows edge-padded at the newest
        frame as if the stream ended there: the hypothesis reaches the newest frame, and a later
        update scores those frames again with their full windows."""
        mfcc = self._mfcc
        if self.ended or mfcc is None or mfcc.n_frames <= self.done or not self.done:
            return np.zeros((0, len(self.hmm.phones), 3))
        if self._ahead_at != mfcc.n_frames:
            a = max(0, self.done - 2 * DELTA_CONTEXT)
            self._ahead_emit = self.hmm.emissions(features(mfcc.cms(a, mfcc.n_frames))[self.done - a:])
            self._ahead_at = mfcc.n_frames
        return self._ahead_emit

    @property
    def frontier_s(self) -> float:
        if self.ended:
            return self.duration_s
        n = self._mfcc.n_frames if self._mfcc is not None else self.done
        return max(0.0, (max(n, self.done) - 0.5) * HOP_S) if self.done else 0.0

    def segments(self, since_s: float) -> list[tuple[str, float, float]]:
        if not self.done:
            return []
        since = max(0, int(np.floor(since_s / HOP_S + 0.5)) - 1)
        ahead = self._ahead()
        try:
            if len(ahead):
                nodes, f0, f1 = self.decoder.trace_ahead(ahead, since)
            else:
                nodes, f0, f1 = self.decoder.trace(since, final=self.ended)
        except ValueError:
            nodes, f0, f1 = self.decoder.trace(since)
        out = []
        end = self.done + len(ahead)
        for node, a, b in zip(nodes, f0, f1):
            t0 = 0.0 if a == 0 else (a - 0.5) * HOP_S
            t1 = self.frontier_s if b == end else (b - 0.5) * HOP_S
            out.append((self.hmm.phones[int(node)], round(t0, 5), round(min(t1, self.frontier_s), 5)))
        return [s for s in out if s[2] > s[1]]

    def release(self, before_s: float) -> None:
        self.decoder.release(int(np.floor(before_s / HOP_S)) - 2)

    def close(self) -> None:
        return None
