"""Does a transcript cover the speech? (issue 13 point 6: ``--text`` with 2 of 7 words.)

Forced alignment always finds *a* path, however wrong the text. Free phone recognition over the
same frames is what the models would say without the text. Where the text is right the two
explain the frames about equally well; where speech is missing from the text, the forced path has
to label it as silence or stretch a phone over it, and scores far worse. Per frame

    d_t = log b_free(x_t) − log b_forced(x_t)     (emission log-likelihoods of the two paths)

averaged over ``window_s``; frames of speech (non-silence on either path) with a mean d above
``threshold`` (nats per frame) are *unexplained*. Their share of the speech is the warning signal.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from avdb.align.decode import viterbi_graph
from avdb.align.graphs import HOP_S, loop_graph


@dataclass(frozen=True)
class Coverage:
    share: float                          # unexplained speech / speech (0 … 1)
    speech_s: float
    unexplained_s: float
    spans: list[tuple[float, float]]      # unexplained stretches, s
    of: str = "speech"                    # "take": a silence text, measured against the whole take

    def describe(self) -> str:
        where = ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in self.spans[:4]) + (" …" if len(self.spans) > 4 else "")
        if self.of == "take":
            return (f"{100 * self.share:.0f}% of the take is as loud as the session's speech "
                    f"({self.unexplained_s:.2f} of {self.speech_s:.2f} s: {where})")
        return (f"the text leaves {100 * self.share:.0f}% of the speech unexplained "
                f"({self.unexplained_s:.2f} of {self.speech_s:.2f} s: {where})")


def text_coverage(hmm, feats: np.ndarray, forced_states: np.ndarray, *, window_s: float = 0.3,
                  threshold: float = 4.0, hop_s: float = HOP_S, forced_ll: np.ndarray | None = None) -> Coverage:
    """How much of the speech in ``feats`` [T, D] the forced path (global states [T], model · 3 + k)
    fails to explain, against free phone recognition (see the module docstring). ``forced_ll`` [T]:
    the forced path's own emission log-likelihoods, when it was scored with states the free
    recognition does not use (context-dependent ones)."""
    T = len(feats)
    emit = hmm.emissions(feats)                                           # [T, P, 3]
    free = viterbi_graph(emit, loop_graph(hmm))
    free_states = np.repeat(free.nodes, free.end - free.start) * 3 + free.states
    flat = emit.reshape(T, -1)
    forced = flat[np.arange(T), forced_states] if forced_ll is None else forced_ll
    d = flat[np.arange(T), free_states] - forced
    k = max(1, int(round(window_s / hop_s)))
    smooth = np.convolve(d, np.ones(k) / k, mode="same")
    sil = hmm.phones.index("sil") if "sil" in hmm.phones else -1
    speech = (free_states // 3 != sil) | (forced_states // 3 != sil)
    bad = speech & (smooth > threshold)
    spans: list[tuple[float, float]] = []
    if bad.any():
        edges = np.diff(np.r_[0, bad.astype(np.int8), 0])
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            spans.append((round(float(a) * hop_s, 2), round(float(b) * hop_s, 2)))
    n_speech = int(speech.sum())
    return Coverage(float(bad.sum() / max(n_speech, 1)), n_speech * hop_s, float(bad.sum() * hop_s), spans)




def session_levels(takes_samples, *, rate: int = 16000, quantiles: tuple[float, float] = (0.05, 0.95)
                   ) -> tuple[float, float] | None:
    """(pause level, speech level) of a session, dB: the medians over its takes of speech (their
    samples) of each take's low and high ``quantiles`` of frame energy
    (:func:`frame_energy_db`); None without a take of speech."""

    qs = [np.quantile(frame_energy_db(x, rate=rate), quantiles) for x in takes_samples if len(x)]
    if not qs:
        return None
    lo, hi = np.median(np.array(qs), axis=0)
    return float(lo), float(hi)


def silence_coverage(energy_db: np.ndarray, *, levels: tuple[float, float], min_span_s: float = 0.1,
                     hop_s: float = HOP_S) -> Coverage:
    """How much of a take whose text says only silence (``sil``) sounds like speech: its frames of
    energy ``energy_db`` [T] (dB) nearer the session's speech level than its pause level
    (``levels``, :func:`session_levels`), in stretches of at least ``min_span_s``; ``share`` is their
    part of the take.

    Absolute levels, not the aligner's models: those see every take relative to its own loudest
    frame (energy, the log-mel floor, CMS), so a silent take's room noise looks like a fricative."""
    pause_db, speech_db = levels
    loud = np.asarray(energy_db) > (pause_db + speech_db) / 2
    k = max(1, int(round(min_span_s / hop_s)))
    spans: list[tuple[float, float]] = []
    kept = 0
    if loud.any():
        edges = np.diff(np.r_[0, loud.astype(np.int8), 0])
        for a, b in zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)):
            if b - a >= k:
                spans.append((round(float(a) * hop_s, 2), round(float(b) * hop_s, 2)))
                kept += int(b - a)
    T = max(len(loud), 1)
    return Coverage(kept / T, T * hop_s, kept * hop_s, spans, of="take")


def frame_energy_db(samples, *, rate: int = 16000) -> np.ndarray:
    """Frame energies [T] in dB (RMS over the MFCC window, at the MFCC hop: the self-labelling
    aligner's frames)."""
    from avdb.config import MfccConfig

    cfg = MfccConfig()                  # the self-labelling features' hop is the MFCC hop
    hop = int(round(cfg.hop_s * rate))
    win = 1 << (int(round(cfg.window_s * rate)) - 1).bit_length()
    return 20 * np.log10(np.maximum(frame_rms(samples, frame_length=win, hop=hop), 1e-10))


def frame_rms(samples, *, frame_length: int, hop: int) -> np.ndarray:
    """RMS of each centred frame [n_frames] (zero padding): librosa.feature.rms(y, frame_length,
    hop_length, center=True) step for step, the same numbers (tested); librosa's framing module
    compiles numba kernels on its first import (≈ 15 s on a fresh install) that avdb never uses."""
    y = np.pad(np.asarray(samples, np.float32), frame_length // 2)
    frames = np.lib.stride_tricks.sliding_window_view(y, frame_length)[::hop].T   # [frame_length, n_frames]
    return np.sqrt(np.mean(np.square(frames, dtype=np.float32), axis=-2))
