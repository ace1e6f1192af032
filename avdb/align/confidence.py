"""How far labels of one utterance can be trusted (issue 23: "never write garbage silently").

Forced alignment always returns *a* path, however wrong the text or the voice. Four checks of the
result, each on evidence the aligner did not choose:

- ``reached_end``: the alignment got through the whole text (pocketsphinx gives up, or stops
  early, on a text the audio does not hold or a voice it cannot follow);
- ``explained``: of the frames of clear speech found on the audio itself (loud and voiced), the
  share that lies inside non-silence phones (a text that leaves speech out labels it as a pause);
- ``implausible``: the share of the phones' time spent in phones longer than their class allows
  (``GenericConfig.max_phone_s``: a 1.7 s vowel is a text stretched over speech it does not hold);
- ``fit``: the mean log-likelihood per speech frame of the aligned phones' model states, in nats
  below the best-scoring state of each frame (a wrong text forces states that explain the frames
  poorly);
- ``agreement`` (recognition with a given text): 1 − the word error rate of the recognized words.

Each check maps to a score in [0, 1] that is 0.5 at its threshold; ``score`` is the smallest, so
``ok`` ⇔ ``score ≥ 0.5`` ⇔ no check failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from avdb.config import GenericConfig
from avdb.corpus.phones import phone_class


@dataclass(frozen=True)
class Confidence:
    """The confidence of one utterance's labels (see the module docstring)."""

    ok: bool
    score: float                       # 0 … 1; ≥ 0.5 when every check passes
    reached_end: bool
    speech_s: float                    # clear (loud, voiced) speech found in the audio
    explained: float | None            # share of those frames inside non-silence phones (None: no speech)
    implausible: float                 # share of the phones' time in phones of implausible duration
    implausible_phones: tuple[str, ...]  # e.g. "'aa' 1.70 s at 2.44 s"
    fit: float | None                  # nats per speech frame below the best state (None: not measured)
    agreement: float | None            # recognition vs a given text: 1 − WER (None: no text given)
    problems: tuple[str, ...] = field(default=())   # one readable sentence per failed check

    def describe(self) -> str:
        """One line: what looks wrong, or how confident the labels are."""
        if self.problems:
            return "; ".join(self.problems)
        return f"confidence {self.score:.2f}"

    def to_dict(self) -> dict:
        return {"ok": self.ok, "score": round(self.score, 3), "reached_end": self.reached_end,
                "speech_s": round(self.speech_s, 3),
                "explained": None if self.explained is None else round(self.explained, 3),
                "implausible": round(self.implausible, 3), "implausible_phones": list(self.implausible_phones),
                "fit": None if self.fit is None else round(self.fit, 3),
                "agreement": None if self.agreement is None else round(self.agreement, 3),
                "problems": list(self.problems)}


def frame_energy_db(samples: np.ndarray, *, rate: int = 16000, window_s: float = 0.025,
                    hop_s: float = 0.010) -> np.ndarray:
    """Energy (dB, mean square) of each frame of ``samples`` [shape=(n,)]; frame k starts at k·hop."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    win, hop = max(1, int(round(window_s * rate))), max(1, int(round(hop_s * rate)))
    if len(x) < win:
        x = np.pad(x, (0, win - len(x)))
    n = 1 + (len(x) - win) // hop
    c = np.concatenate([[0.0], np.cumsum(x * x)])
    starts = np.arange(n) * hop
    return 10 * np.log10((c[starts + win] - c[starts]) / win + 1e-12)


def highpass(samples: np.ndarray, *, rate: int = 16000, cutoff_hz: float = 70.0) -> np.ndarray:
    """``samples`` less their centred moving average over one period of ``cutoff_hz``, twice: a
    zero-phase high-pass in numpy alone (scipy.signal costs seconds of import on a cold start)."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    n = max(3, int(round(rate / cutoff_hz)) | 1)
    if len(x) <= n:
        return x - x.mean()
    for _ in range(2):
        c = np.concatenate([[0.0], np.cumsum(np.pad(x, n // 2, mode="reflect"))])
        x = x - (c[n:] - c[:-n]) / n
    return x


def periodicity(samples: np.ndarray, *, rate: int = 16000, window_s: float = 0.04, hop_s: float = 0.010,
                fmin: float = 60.0, fmax: float = 400.0) -> np.ndarray:
    """Voicing strength of each frame [shape=(n_frames,)] in [0, 1]: the highest normalised
    autocorrelation at a lag of one pitch period (``fmin`` … ``fmax``), Hann-windowed and corrected
    for the window's own autocorrelation (Boersma 1993). Voiced speech ≈ 0.7–1; noise ≈ 0.2."""
    x = np.asarray(samples, dtype=np.float64).reshape(-1)
    win, hop = int(round(window_s * rate)), max(1, int(round(hop_s * rate)))
    x = np.pad(x, (0, max(0, win - len(x))))
    n = 1 + (len(x) - win) // hop
    frames = x[np.arange(win)[None, :] + hop * np.arange(n)[:, None]]
    frames = (frames - frames.mean(axis=1, keepdims=True)) * np.hanning(win)
    nfft = 1 << (2 * win - 1).bit_length()
    ac = np.fft.irfft(np.abs(np.fft.rfft(frames, nfft)) ** 2, nfft)[:, :win]
    wac = np.fft.irfft(np.abs(np.fft.rfft(np.hanning(win), nfft)) ** 2, nfft)[:win]
    lo, hi = int(rate / fmax), min(int(rate / fmin), win // 2)
    r = (ac[:, lo:hi] / wac[lo:hi]).max(axis=1) / np.maximum(ac[:, 0] / wac[0], 1e-20)
    return np.clip(r, 0.0, 1.0)


def speech_mask(samples: np.ndarray, *, rate: int = 16000, cfg: GenericConfig = GenericConfig()) -> np.ndarray:
    """Frames of clear speech [shape=(n_frames,)] bool, frame k centred at k·hop + window/2: voiced
    (:func:`periodicity` ≥ ``vad_voicing``: breaths, clicks and noise are not), above the noise
    floor (a low percentile of the frame energies) by ``vad_margin_db`` and within ``vad_range_db``
    of the loudest frames, all after a high-pass at ``vad_highpass_hz`` (rumble and microphone thumps
    are loud, slow and look periodic). Steady noise and silence have no speech frames."""
    samples = highpass(samples, rate=rate, cutoff_hz=cfg.vad_highpass_hz)
    e = frame_energy_db(samples, rate=rate, window_s=cfg.vad_window_s, hop_s=cfg.vad_hop_s)
    floor, peak = np.percentile(e, cfg.vad_floor_percentile), np.percentile(e, 99)
    loud = (e > floor + cfg.vad_margin_db) & (e > peak - cfg.vad_range_db)
    voiced = periodicity(samples, rate=rate, window_s=cfg.vad_window_s, hop_s=cfg.vad_hop_s) >= cfg.vad_voicing
    return loud & voiced[:len(loud)]


def explained_share(mask: np.ndarray, phones: list[tuple[str, float, float]], *, window_s: float = 0.04,
                    hop_s: float = 0.010) -> float | None:
    """Share of the speech frames of ``mask`` (frame k centred at k·hop + window/2) that lie
    inside a non-silence phone of ``phones`` [(label, start_s, end_s)]; None without speech."""
    if not mask.any():
        return None
    t = np.flatnonzero(mask) * hop_s + window_s / 2
    inside = np.zeros(len(t), bool)
    for label, a, b in phones:
        if label != "sil":
            inside |= (t >= a) & (t < b)
    return float(inside.mean())


def implausible_durations(phones: list[tuple[str, float, float]], *, cfg: GenericConfig = GenericConfig()
                          ) -> tuple[float, list[str]]:
    """(share of the non-silence phones' time in phones longer than their class's limit, and a
    readable line for each such phone)."""
    limits = dict(cfg.max_phone_s)
    total, bad, lines = 0.0, 0.0, []
    for label, a, b in phones:
        if label == "sil":
            continue
        d = b - a
        total += d
        if d > limits.get(phone_class(label), cfg.max_other_s):
            bad += d
            lines.append(f"{label!r} {d:.2f} s at {a:.2f} s")
    return (bad / total if total > 0 else 0.0), lines


def word_errors(hyp: list[str], ref: list[str]) -> int:
    """Word edit distance (substitutions, insertions, deletions) of ``hyp`` against ``ref``."""
    d = np.arange(len(ref) + 1)
    for i, x in enumerate(hyp, 1):
        prev, d = d, np.empty_like(d)
        d[0] = i
        for j, y in enumerate(ref, 1):
            d[j] = min(prev[j] + 1, d[j - 1] + 1, prev[j - 1] + (x != y))
    return int(d[-1])


def word_agreement(hyp: list[str], ref: list[str]) -> float:
    """1 − word error rate of ``hyp`` against ``ref``, floored at 0 (1 for two empty lists)."""
    if not ref:
        return 1.0 if not hyp else 0.0
    return max(0.0, 1.0 - word_errors(hyp, ref) / len(ref))


def _above(value: float, threshold: float, top: float = 1.0) -> float:
    """0.5 at ``threshold``, 1 at ``top``, 0 at 0 (for checks where higher is better, in [0, top])."""
    if value >= threshold:
        return 0.5 + 0.5 * (value - threshold) / max(top - threshold, 1e-9)
    return 0.5 * max(value, 0.0) / max(threshold, 1e-9)


def confidence(*, phones: list[tuple[str, float, float]], samples: np.ndarray, reached_end: bool,
               fit: float | None = None, agreement: float | None = None, rate: int = 16000,
               cfg: GenericConfig = GenericConfig()) -> Confidence:
    """The :class:`Confidence` of ``phones`` [(label, start_s, end_s), silences ``sil``] aligned on
    ``samples`` [shape=(n,)] at ``rate``; ``fit`` and ``agreement`` as measured by the front end."""
    mask = speech_mask(samples, rate=rate, cfg=cfg)
    speech_s = float(mask.sum() * cfg.vad_hop_s)
    explained = explained_share(mask, phones, window_s=cfg.vad_window_s, hop_s=cfg.vad_hop_s)
    implausible, lines = implausible_durations(phones, cfg=cfg)
    scores, problems = [1.0 if reached_end else 0.0], []
    if not reached_end:
        problems.append("the alignment did not reach the end of the text (the audio does not hold it, "
                        "or the voice is one the generic model cannot follow)")
    if explained is None:
        scores.append(0.0)
        problems.append("no speech found in the audio (nothing loud and voiced: noise or silence?)")
    else:
        scores.append(_above(explained, cfg.min_explained))
        if explained < cfg.min_explained:
            problems.append(f"the labels leave {100 * (1 - explained):.0f}% of the speech unexplained "
                            f"(at most {100 * (1 - cfg.min_explained):.0f}% allowed)")
    scores.append(_above(1 - implausible, 1 - cfg.max_implausible))
    if implausible > cfg.max_implausible:
        shown = ", ".join(lines[:3]) + (" …" if len(lines) > 3 else "")
        problems.append(f"{100 * implausible:.0f}% of the speech is in phones of implausible duration ({shown})")
    if fit is not None:
        # 1 at a perfect fit (0), 0.5 at the threshold, towards 0 far below it
        scores.append(0.5 + 0.5 * (1 - fit / cfg.min_fit) if fit >= cfg.min_fit else 0.5 * cfg.min_fit / fit)
        if fit < cfg.min_fit:
            problems.append(f"the phones explain the sound poorly ({fit:.1f} nats per frame below the best "
                            f"model state; {cfg.min_fit:.1f} allowed): is it the right text?")
    if agreement is not None:
        scores.append(_above(agreement, cfg.min_agreement))
        if agreement < cfg.min_agreement:
            problems.append(f"the recognized words agree with the given text for only {100 * agreement:.0f}% "
                            f"({100 * cfg.min_agreement:.0f}% needed)")
    score = float(min(scores))
    return Confidence(not problems, score, reached_end, speech_s, explained, implausible, tuple(lines), fit,
                      agreement, tuple(problems))
