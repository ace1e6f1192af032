"""Every tunable of avdb, one frozen dataclass per group, with the defaults of DESIGN.md.

A run stores its configuration with :func:`to_json`; :func:`from_dict` rebuilds it and refuses
keys it does not know (a misspelled key is an error, never a silent default).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any, TypeVar

from avdb.errors import ConfigError

FAP_IDS: tuple[int, ...] = (3, 14, 15, 16, 17, 51, 52, 53, 54, 55, 56, 57, 58, 59, 60)
FAP_COLUMNS: tuple[str, ...] = tuple(f"fap{i}" for i in FAP_IDS)
N_MFCC = 16
MFCC_COLUMNS: tuple[str, ...] = tuple(f"c{i}" for i in range(1, N_MFCC + 1))


@dataclass(frozen=True)
class MfccConfig:
    """MFCC analysis (paper §2.3): 16 kHz, 27 ms window, c1…c16, 10 ms hop."""

    sample_rate: int = 16000
    window_s: float = 0.027
    hop_s: float = 0.010
    n_mfcc: int = N_MFCC
    n_mels: int = 40
    fmin: float = 60.0
    fmax: float = 7600.0


@dataclass(frozen=True)
class ImportConfig:
    """Validation limits applied when sessions are imported (DESIGN.md §3.3)."""

    max_gap: int = 10            # longest marker gap (frames) filled by interpolation
    label_overrun_s: float = 0.05  # labels may end this far past the audio
    tolerance_s: float = 1e-4    # TextGrid interval gap/overlap tolerance
    mocap_short_s: float = 0.05  # mocap may end this much before the audio


@dataclass(frozen=True)
class SelectConfig:
    """Unit selection (DESIGN.md §5, paper Eq. 2–4).

    ``method`` is ``"paper"`` (Eq. 2–4 only) or ``"avdb"`` (the improved selection; its levers
    are the fields below ``method``, each of which can be switched off).
    """

    alpha: float = 0.5
    candidates: int = 30
    prefilter: int = 200
    context_weights: tuple[float, float, float] = (1.0, 0.5, 0.25)  # w0, w±1, w±2
    edge_penalty: float = 1.0    # cost of a missing context neighbour (units of d_med, the median
    backoff_penalty: float = 1.0  # one-phone acoustic distance); added cost per back-off level
    add_successors: bool = True
    smooth_ms: float = 20.0
    fps: float = 75.0
    brute_force: bool = False    # no pre-filter and no candidate limit (bench only)
    method: str = "paper"
    # avdb levers (all 0 in "paper"; each one off restores the paper's selection exactly):
    class_weight: float = 0.0    # cost per neighbour whose phone class (viseme) differs (× d_med)
    duration_weight: float = 0.0  # cost of |log(unit duration / target duration)| (× d_med)
    guide_weight: float = 0.0    # distance of the unit's FAPs to the mean trajectory of its phone in
                                 # this class context (the statistical trajectory target), × d_med
    guide_blend: float = 0.0     # share of the statistical trajectory target mixed into the output
    trajectory_smooth: float = 0.0  # min-acceleration smoothing of the output, time constant in ms

    def __post_init__(self):
        if not 0.0 <= self.alpha <= 1.0:
            raise ConfigError(f"alpha={self.alpha} must be between 0 and 1")
        if self.candidates < 1 or self.prefilter < 1:
            raise ConfigError("candidates and prefilter must be at least 1")
        if self.method not in ("paper", "avdb"):
            raise ConfigError(f"method={self.method!r} must be 'paper' or 'avdb'")
        if self.fps <= 0:
            raise ConfigError(f"fps={self.fps} must be positive")


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation (DESIGN.md §6): baselines and their settings."""

    baselines: tuple[str, ...] = ("phone_mean", "frame_knn", "ridge_context")
    knn_k: int = 5
    knn_context: int = 2          # ± MFCC frames stacked for frame_knn
    ridge_context: int = 5        # ± MFCC frames stacked for ridge_context
    ridge_lambda: float = 10.0


@dataclass(frozen=True)
class SelfLabelConfig:
    """Self-labelling of transcript-only sessions (``avdb import --align``, DESIGN.md §12): a flat
    start on the transcripts, then embedded (Baum-Welch) re-estimation over whole utterances,
    Viterbi realignment rounds and mixture splitting. ``schedule`` is read left to right:
    ``em`` one re-estimation pass, ``realign`` Viterbi realignment (choosing pauses and
    pronunciations), ``split<M>`` split every state's mixture up to M Gaussians."""

    schedule: tuple[str, ...] = ("em", "em", "em", "em", "realign", "em", "em", "split2", "em", "em",
                                 "realign", "split4", "em", "em", "realign", "split8", "em", "em",
                                 "realign", "em", "em")
    optional_silence: float = -2.0   # log weight of a pause between words
    var_floor: float = 0.01          # variance floor, × the global variance of each feature
    min_occupancy: float = 12.0      # frames a Gaussian needs to be re-estimated (and split)
    coverage_refuse: float = 0.25    # refuse a take whose text leaves this share of its speech unexplained


T = TypeVar("T")


def to_dict(cfg) -> dict[str, Any]:
    return dataclasses.asdict(cfg)


def to_json(cfg) -> str:
    return json.dumps(to_dict(cfg), sort_keys=True)


def from_dict(cls: type[T], data: dict[str, Any]) -> T:
    """Build ``cls`` from ``data``, refusing unknown keys."""
    names = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ConfigError(
            f"unknown {cls.__name__} key(s): {', '.join(unknown)}; known: {', '.join(names)}"
        )
    kwargs = {}
    for k, v in data.items():
        default = names[k].default
        if isinstance(default, tuple) and isinstance(v, list):
            v = tuple(v)
        kwargs[k] = v
    return cls(**kwargs)


def replace(cfg: T, **changes) -> T:
    return from_dict(type(cfg), {**to_dict(cfg), **changes})


