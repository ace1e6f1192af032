"""MFCC frames computed as the audio arrives: the offline analysis (:mod:`avdb.featurize.mfcc`)
frame by frame, causally.

Frame k (centred at k · hop) is computed once the samples up to k · hop + n_fft / 2 are in, with
the offline bases and dtypes. Two offline steps look at the whole take and become running ones:
the log-mel floor (``top_db`` below the maximum *so far*) and the cepstral mean subtraction (the
mean of the frames *so far*, optionally started from a prior mean worth ``prior_frames`` frames).
When the stream ends (:meth:`OnlineMfcc.finish`) the end is zero-padded as offline, so a take read
to its end has the offline frames; with no prior, its mean-subtracted frames are the offline ones.
"""

from __future__ import annotations

import numpy as np

from avdb.config import MfccConfig


class _Grow:
    """A [n, d] float array that grows at the end (amortised doubling)."""

    def __init__(self, d: int, dtype=np.float32):
        self.a = np.zeros((256, d), dtype=dtype)
        self.n = 0

    def extend(self, rows: np.ndarray) -> None:
        need = self.n + len(rows)
        if need > len(self.a):
            bigger = np.zeros((max(need, 2 * len(self.a)), self.a.shape[1]), dtype=self.a.dtype)
            bigger[:self.n] = self.a[:self.n]
            self.a = bigger
        self.a[self.n:need] = rows
        self.n = need

    def view(self, a: int = 0, b: int | None = None) -> np.ndarray:
        return self.a[a:self.n if b is None else min(b, self.n)]


class OnlineMfcc:
    """Incremental MFCCs c1…c16 of a 16 kHz stream.

    basis : the offline :class:`avdb.featurize.mfcc.AnalysisBasis` (window, mel, DCT, hop).
    top_db : the log-mel floor below the loudest value so far (offline: below the take's maximum).
    prior_mean : [16] raw cepstral mean to start the running mean from, worth ``prior_frames``
    frames (0: the plain mean of the frames so far, which at the end is the offline take mean).
    """

    def __init__(self, basis, *, cfg: MfccConfig = MfccConfig(), top_db: float = 80.0,
                 prior_mean: np.ndarray | None = None, prior_frames: float = 0.0):
        self.basis, self.cfg, self.top_db = basis, cfg, float(top_db)
        self.n_fft, self.hop = len(basis.window), int(basis.hop)
        self.pad = self.n_fft // 2
        self._buf = np.zeros(self.pad, dtype=np.float32)     # the zero padding before sample 0
        self._buf_start = 0          # padded index of _buf[0]
        self.samples_in = 0
        self.db = _Grow(basis.mel.shape[0])          # [T, n_mels] log-mel dB, not floored
        self.gmax = -np.inf
        self.gmin = np.inf
        self._sum = np.zeros(cfg.n_mfcc)             # Σ coefficients of every frame (floor of ``_sum_floor``)
        self._sum_floor = -np.inf
        self.prior_mean = None if prior_mean is None else np.asarray(prior_mean, np.float64)
        self.prior_frames = float(prior_frames) if prior_mean is not None else 0.0
        self.finished = False

    @property
    def n_frames(self) -> int:
        return self.db.n

    @property
    def audio_s(self) -> float:
        return self.samples_in / self.cfg.sample_rate

    def frame_times(self, a: int = 0, b: int | None = None) -> np.ndarray:
        b = self.n_frames if b is None else min(b, self.n_frames)
        return np.arange(a, b) * self.hop / self.cfg.sample_rate

    def accept(self, samples: np.ndarray) -> int:
        """Append float samples (16 kHz mono, full scale 1); returns how many frames became ready."""
        if self.finished:
            raise ValueError("the stream has ended")
        x = np.asarray(samples, dtype=np.float32).reshape(-1)
        self.samples_in += len(x)
        self._buf = np.concatenate([self._buf, x])
        return self._frames()

    def finish(self) -> int:
        """The end of the stream: zero-pad as the offline centred analysis does; returns new frames."""
        if self.finished:
            return 0
        self._buf = np.concatenate([self._buf, np.zeros(self.pad, dtype=np.float32)])
        self.finished = True
        return self._frames()

    def _frames(self) -> int:
        k0 = self.n_frames
        end = self._buf_start + len(self._buf)                 # padded samples held so far
        k1 = (end - self.n_fft) // self.hop + 1 if end >= self.n_fft else 0
        if self.finished:
            k1 = min(k1, self.samples_in // self.hop + 1)      # the offline count, 1 + n // hop
        if k1 <= k0:
            return 0
        b = self.basis
        a0 = k0 * self.hop - self._buf_start
        frames = np.lib.stride_tricks.sliding_window_view(self._buf[a0:], self.n_fft)[::self.hop][:k1 - k0]
        spec = np.fft.rfft(b.window * frames, axis=1).astype(np.complex64)
        power = (np.abs(spec) ** 2).T
        db = (10.0 * np.log10(np.maximum(1e-10, b.mel @ power))).T      # [new, n_mels]
        self.db.extend(db)
        self.gmax = max(self.gmax, float(db.max()))
        self.gmin = min(self.gmin, float(db.min()))
        self._sum += self.coeffs(k0, k1).astype(np.float64).sum(axis=0)
        drop = k1 * self.hop - self._buf_start                  # samples no later frame needs
        self._buf, self._buf_start = self._buf[drop:], self._buf_start + drop
        return k1 - k0

    @property
    def floor(self) -> float:
        return self.gmax - self.top_db

    def coeffs(self, a: int = 0, b: int | None = None) -> np.ndarray:
        """Raw coefficients c1…c16 [b − a, 16] float32 of frames a…b−1 (floor: the current one)."""
        db = np.maximum(self.db.view(a, b), np.float32(self.floor)).T
        return (self.basis.dct @ db)[1:].T.astype(np.float32)

    def mean(self) -> np.ndarray:
        """[16] the running cepstral mean (the prior's weight first, then every frame so far)."""
        if self.floor != self._sum_floor:
            if self.gmin < self.floor:                        # the floor changed some stored frame
                self._sum = self.coeffs().astype(np.float64).sum(axis=0)
            self._sum_floor = self.floor
        n = self.n_frames + self.prior_frames
        if n <= 0:
            return np.zeros(self.cfg.n_mfcc)
        prior = self.prior_mean * self.prior_frames if self.prior_mean is not None and self.prior_frames else 0.0
        return (self._sum + prior) / n

    def cms(self, a: int = 0, b: int | None = None) -> np.ndarray:
        """Mean-subtracted coefficients [b − a, 16] float32 of frames a…b−1."""
        return (self.coeffs(a, b) - self.mean()).astype(np.float32)
