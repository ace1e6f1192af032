"""Every tunable of avdb, one frozen dataclass per group, with the defaults of DESIGN.md.

A run stores its configuration with :func:`to_json`; :func:`from_dict` rebuilds it and refuses
keys it does not know (a misspelled key is an error, never a silent default).
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from avdb.errors import ConfigError
from avdb.levers import TABLE as _LEVERS
from avdb.levers import paper_value as _paper
from avdb.mpeg4 import FAP_COLUMNS, FAP_IDS  # noqa: F401  (defined in avdb.mpeg4; many modules import them from here)

if TYPE_CHECKING:
    from _typeshed import DataclassInstance

N_MFCC = 16
MFCC_COLUMNS: tuple[str, ...] = tuple(f"c{i}" for i in range(1, N_MFCC + 1))
SPLITS: tuple[str, ...] = ("train", "validation", "test", "none")   # takes.split
EVAL_SPLITS: tuple[str, ...] = ("validation", "test")               # scored by ``avdb evaluate``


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
    mocap_long_s: float = 2.0    # mocap may run this much past the audio (longer: refused)


@dataclass(frozen=True)
class FapConfig:
    """Marker → FAP extraction (DESIGN.md §4): the low-pass applied to every marker coordinate
    before head motion is removed (``featurize/lowpass.py``)."""

    lowpass_hz: float = 12.0     # zero-phase Butterworth cut-off (Hz); 0 = off; session.toml ``lowpass_hz``
    lowpass_order: int = 2       # per pass (forward + backward: order 4 in all)


@dataclass(frozen=True)
class InputLimits:
    """Resource limits on input files (issue 19): each gives its own message when exceeded."""

    max_text_bytes: int = 1 << 20          # session.toml, takes.tsv (1 MiB)
    max_label_bytes: int = 16 << 20        # one TextGrid / .lab (16 MiB)
    max_mocap_bytes: int = 512 << 20       # one TRC / C3D / CSV / EMA / TXY / MAT (512 MiB)
    max_audio_bytes: int = 2 << 30         # one WAV (2 GiB)
    max_take_s: float = 1800.0             # longest take (s of audio)
    min_audio_rate: int = 4000             # Hz; below this a WAV is not speech
    max_audio_rate: int = 384000           # Hz
    max_sample_abs: float = 100.0          # |sample| of float audio (full scale is 1)
    max_intervals: int = 100_000           # intervals in one label tier
    max_markers: int = 1000                # markers in one capture / [markers] / head list
    max_mocap_rate: float = 10000.0        # frames per second
    max_marker_abs_mm: float = 1e6         # |coordinate| (mm) — larger is a broken export
    max_repetition: int = 1_000_000        # repetition number in takes.tsv
    max_gap_frames: int = 100_000          # largest max_gap accepted in session.toml


LIMITS = InputLimits()


@dataclass(frozen=True)
class SelectConfig:
    """Unit selection (DESIGN.md §5, paper Eq. 2–4).

    ``method`` is ``"paper"`` (Eq. 2–4 only) or ``"avdb"`` (the improved selection; its levers
    are the fields below ``method``, each of which can be switched off). The defaults of ``alpha``,
    ``candidates``, ``prefilter`` and every lever, and what each one does, are their rows of the
    lever table :data:`avdb.levers.TABLE` (the ``paper`` values).
    """

    alpha: float = _paper("alpha")
    candidates: int = _paper("candidates")
    prefilter: int = _paper("prefilter")
    context_weights: tuple[float, float, float] = (1.0, 0.5, 0.25)  # w0, w±1, w±2
    edge_penalty: float = 1.0    # cost of a missing context neighbour (units of d_med, the median
    backoff_penalty: float = 1.0  # one-phone acoustic distance); added cost per back-off level
    add_successors: bool = True
    smooth_ms: float = 20.0
    fps: float = 75.0
    brute_force: bool = False    # no pre-filter and no candidate limit (bench only)
    method: str = "paper"
    # avdb levers (all 0 in "paper"; each one off restores the paper's selection exactly; see avdb.levers):
    class_weight: float = _paper("class_weight")
    duration_weight: float = _paper("duration_weight")
    guide_weight: float = _paper("guide_weight")
    guide_blend: float = _paper("guide_blend")
    trajectory_smooth: float = _paper("trajectory_smooth")
    guide_window: float = _paper("guide_window")
    join_velocity: float = _paper("join_velocity")
    warp_natural: float = _paper("warp_natural")
    fap_smooth: float = _paper("fap_smooth")
    lead_ms: float = _paper("lead_ms")
    guide_evidence: float = _paper("guide_evidence")
    mfcc_normalise: float = _paper("mfcc_normalise")
    contact_keep: float = _paper("contact_keep")
    lip_floor: float = _paper("lip_floor")
    unit_detrend: float = _paper("unit_detrend")
    round_weight: float = _paper("round_weight")
    detrend_share: float = 0.3       # unit_detrend: only FAPs whose residual from the phones is at least this slow
                                     # (variance share of its low-passed part; not a lever)
    lip_floor_margin: float = 0.1    # lip_floor: closure allowed past the closed level, × the opening range
                                     # (the 10 % the interpenetration measure tolerates; not a lever)
    window_model: str = "mlp"    # phone_window model of guide_window: "ridge" | "mlp" (not a lever)
    window_min_units: float = 10.0   # guide_window needs a median of this many training units per phone (a
                                     # regressor over ±7 frames of phones is not fitted on a take or two); fewer:
                                     # the 3-knot means guide (not a lever)

    def __post_init__(self):
        if not 0.0 <= self.alpha <= 1.0:
            raise ConfigError(f"alpha={self.alpha} must be between 0 and 1", key="alpha",
                              problem="must be between 0 and 1")
        for name in ("candidates", "prefilter"):
            if getattr(self, name) < 1:
                raise ConfigError(f"{name}={getattr(self, name)} must be at least 1", key=name,
                                  problem="must be at least 1")
        for lever in _LEVERS:                # each lever within the values that mean something
            lo, hi = lever.bounds
            v = getattr(self, lever.name)
            if lever.is_lever and not (lo <= v <= hi and abs(v) != float("inf")):    # (nan compares false)
                within = f"a finite number ≥ {lo:g}" if hi == float("inf") else f"between {lo:g} and {hi:g}"
                raise ConfigError(f"{lever.name}={v} must be {within}", key=lever.name, problem=f"must be {within}")
        if self.method not in ("paper", "avdb"):
            raise ConfigError(f"method={self.method!r} must be 'paper' or 'avdb'")
        if self.window_model not in ("ridge", "mlp"):
            raise ConfigError(f"window_model={self.window_model!r} must be 'ridge' or 'mlp'")
        if not self.fps > 0 or self.fps == float("inf"):      # (nan compares false)
            raise ConfigError(f"fps={self.fps} must be a positive finite number")


@dataclass(frozen=True)
class EvalConfig:
    """Evaluation (DESIGN.md §6): baselines and their settings."""

    baselines: tuple[str, ...] = ("phone_mean", "phone_window", "frame_knn", "ridge_context")
    knn_k: int = 5
    knn_context: int = 2          # ± MFCC frames stacked for frame_knn
    ridge_context: int = 5        # ± MFCC frames stacked for ridge_context
    ridge_lambda: float = 10.0
    window_context: int = 7       # ± output frames of phones seen by phone_window (Taylor et al. 2017)
    window_model: str = "auto"    # phone_window model: "ridge" | "mlp" | "auto" (the higher validation CC)
    window_lambda: float = 1.0    # its ridge penalty


@dataclass(frozen=True)
class ExportConfig:
    """Animation exports (DESIGN.md §10): frame rates, mouth-cue timing, video size."""

    fps: float = 75.0             # every stream output, unless --fps
    arkit_fps: float = 60.0       # the Live Link CSV's own default
    video_fps: float = 30.0       # .mp4 (players and editors expect a video rate)
    timecode_fps: float = 60.0    # Live Link Face timecode frames (FF) per second
    video_size: tuple[int, int] = (960, 480)   # width, height in pixels (front + profile)
    anticipation_s: float = 0.04  # mouth cues and visemes start this much before their phone (Rhubarb-style)
    tween_s: float = 0.06         # in-between cue length (C between A/B and D, E between C/D and F), room allowing
    min_tween_s: float = 0.05     # an in-between that cannot last this long is left out (24 fps: 0.0417 s a frame)
    min_cue_s: float = 0.07       # every other cue lasts at least this long (Rhubarb's own); a closure A is kept
    viseme_fade_s: float = 0.04   # visemes cross-fade over this long around each phone boundary
    long_l_s: float = 0.09        # an L at least this long is shape H
    open_d: float = 0.55          # JawOpen over a vowel at or above which C becomes D
    open_c: float = 0.15          # … below which an open vowel is only B

    def __post_init__(self):
        for k in ("fps", "arkit_fps", "video_fps", "timecode_fps", "min_tween_s", "min_cue_s"):
            if getattr(self, k) <= 0:
                raise ConfigError(f"{k}={getattr(self, k)} must be positive")
        if self.tween_s < self.min_tween_s:
            raise ConfigError(f"tween_s={self.tween_s} must be at least min_tween_s={self.min_tween_s}")


@dataclass(frozen=True)
class AlignerConfig:
    """The phone aligner/recognizer (``avdb train-aligner``, ``avdb align``): 3-state HMMs with
    GMM emissions over MFCC + Δ + ΔΔ frames."""

    components: int = 4          # Gaussians per state
    rounds: int = 2              # Viterbi re-estimation rounds after the flat start
    lm_weight: float = 1.0       # bigram weight in free recognition
    insertion_penalty: float = -4.0   # log penalty per recognized phone
    optional_silence: float = -2.0    # log weight of an optional pause between words


@dataclass(frozen=True)
class SelfLabelConfig:
    """Self-labelling of transcript-only sessions (``avdb import --align``, DESIGN.md §12): a flat
    start on the transcripts, then embedded (Baum-Welch) re-estimation over whole utterances,
    Viterbi realignment rounds, mixture splitting and context-dependent states. ``schedule`` is
    read left to right: ``em`` one re-estimation pass, ``realign`` Viterbi realignment (choosing
    pauses and pronunciations), ``split<M>`` split every state's mixture up to M Gaussians,
    ``context`` give phones' first / last states their own models per neighbouring phone class,
    the tying chosen by the log-likelihood of held-out takes (align/flatstart.choose_contexts).

    The schedule holds on three generated talkers (boundaries within 20 ms of the generator's,
    refinement on; issue 30): the demo (seed 0) 94.7 %, seed 1 speaking 25 % faster 98.0 %, seed
    2 speaking 15 % slower 95.3 % (the last not used to choose it); the previous 15-pass
    schedule without contexts gave 93.4, 97.6, 94.3 % in more time (fewer passes per mixture size
    measured better on every talker)."""

    schedule: tuple[str, ...] = ("em", "em", "realign", "em", "split2", "em", "realign", "split4", "em",
                                 "realign", "split8", "em", "realign", "context", "em")
    optional_silence: float = -2.0   # log weight of a pause between words
    var_floor: float = 0.01          # variance floor, × the global variance of each feature
    min_occupancy: float = 12.0      # frames a Gaussian needs to be re-estimated (and split)
    coverage_refuse: float = 0.25    # refuse a take whose text leaves this share of its speech unexplained
    silence_speech_s: float = 1.0    # … or, for a text that says silence, this much sound as loud as speech
    refine_boundaries: bool = True   # move each boundary to the steepest spectral change within ±½ frame (align/refine.py)
    seed: str = "auto"               # the flat start's initial segmentation: "flat" (uniform inside the speech span),
                                     # "generic" (the generic front end's alignment of each take it vouches for), or
                                     # "auto" (generic, unless it vouches for none of the first seed_probe takes)
    seed_probe: int = 3              # takes the generic front end must follow one of for "auto" to seed (a cost bound)

    def __post_init__(self):
        if self.seed not in ("flat", "generic", "auto"):
            raise ConfigError(f"SelfLabelConfig.seed {self.seed!r}: use 'flat', 'generic' or 'auto'")
        if self.seed_probe < 1:
            raise ConfigError(f"SelfLabelConfig.seed_probe {self.seed_probe}: must be at least 1")


@dataclass(frozen=True)
class LiveConfig:
    """Online synthesis (``avdb stream``, ``avdb live``, DESIGN.md §14)."""

    lookahead_ms: float = 100.0   # a frame (and a phone's unit) is decided once this much later audio is in
    fps: float = 60.0             # frames out per second of audio
    chunk_ms: float = 20.0        # audio handed to the synthesizer at a time (a WAV read at real time)
    drop_margin_ms: float = 50.0  # a frame sent later than look-ahead + this after its audio time is dropped
    cms_prior_frames: float = 300.0  # weight (frames) of the training audio's mean cepstrum in the running CMS mean
    expect_duration: bool = True  # the phone still being heard lasts its training median (at least to now)
    settle_ms: float = 0.0        # a phone the front end has heard for less than this is not yet in the hypothesis
    coalesce_ms: float = 0.0      # a frame due may wait up to this long for the next (fewer updates, more frames each)
    research_ms: float = 20.0     # the units are searched again when a phone boundary moves more than this
                                  # (or a phone appears, goes or changes)
    decide_s: float = 1.0         # --aligner auto: seconds of audio both front ends hear before one is chosen
    max_message_bytes: int = 1 << 20   # one WebSocket message (1 MiB)
    max_sessions: int = 4         # live sessions served at once; more are refused (1013)
    workers: int = 0              # `avdb live`'s engine processes (sessions split between them): 0 = one per
                                  # core up to max_sessions; 1 = the server's own process, one synthesis thread
    send_queue_s: float = 2.0     # a client that takes no frame for this long while frames wait is too slow
    idle_timeout_s: float = 30.0  # a live session that sends nothing this long is closed

    def __post_init__(self):
        if not 0.0 <= self.lookahead_ms <= 5000.0:
            raise ConfigError(f"--lookahead-ms {self.lookahead_ms:g}: must be between 0 and 5000")
        if not 0.0 < self.fps <= 240.0:
            raise ConfigError(f"--fps {self.fps:g}: must be more than 0 and at most 240")
        if not 1.0 <= self.chunk_ms <= 1000.0:
            raise ConfigError(f"chunk_ms={self.chunk_ms:g} must be between 1 and 1000")
        if self.max_sessions < 1:
            raise ConfigError(f"--max-sessions {self.max_sessions}: must be at least 1")
        if self.max_message_bytes < 1024:
            raise ConfigError(f"max_message_bytes={self.max_message_bytes}: must be at least 1024")
        if not 0 <= self.workers <= 64:
            raise ConfigError(f"--workers {self.workers}: must be 0 (one per core) to 64")


T = TypeVar("T", bound="DataclassInstance")   # a config dataclass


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




@dataclass(frozen=True)
class GenericConfig:
    """The generic English front end for voices outside the corpus (``--aligner generic``, DESIGN.md
    §13, ``align/generic.py``): pocketsphinx's en-us model, and the confidence that refuses labels it
    cannot vouch for (``align/confidence.py``; each threshold below was set on generated cases, see
    issue 23's notes)."""

    # pocketsphinx search (alignment of one known text is a small search: wide beams cost little and
    # keep fast speech from being pruned away; pocketsphinx's own defaults are 1e-48 / 7e-29)
    beam: float = 1e-100          # every frame, and phone transitions
    word_beam: float = 1e-80      # word exits
    silence_prob: float = 0.005   # probability of a pause between two words (pocketsphinx ``silprob``)
    phone_pass: bool = True       # False: skip pocketsphinx's phone pass, split phones within words
    # speech detector (loud, voiced frames of the audio itself, for the share of speech explained)
    vad_window_s: float = 0.04    # analysis window (two periods of a 50 Hz voice)
    vad_hop_s: float = 0.010      # hop
    vad_floor_percentile: float = 10.0  # the noise floor: this percentile of the frame energies (dB)
    vad_margin_db: float = 12.0   # a frame is speech when its energy is this far above the floor …
    vad_range_db: float = 35.0    # … and no further than this below the loudest frames (99th percentile)
    vad_highpass_hz: float = 70.0  # the detector hears the audio above this (rumble and thumps are not speech)
    vad_voicing: float = 0.5      # … and voiced: normalised autocorrelation at the pitch period (noise ≈ 0.2)
    # confidence: labels are refused (``Confidence.ok`` false) when any check fails; set on the
    # generated cases of tools/measure_generic.py (flite and espeak-ng voices, noise)
    min_explained: float = 0.80   # share of the speech frames inside non-silence phones (right texts ≥ 0.855)
    max_implausible: float = 0.15  # share of the phones' speech time in phones longer than their limit
    min_fit: float = -3.9         # mean log-likelihood per speech frame of the aligned phones, nats below
                                  # the best-scoring model state of that frame (generated right texts
                                  # −0.8 … −3.8, another sentence's text −4.0 … −8.0)
    min_agreement: float = 0.5    # recognition against a given text: 1 − word error rate
    # the longest plausible phone per phone class (avdb/corpus/phones.py), s
    max_phone_s: tuple[tuple[str, float], ...] = (
        ("rounded_vowel", 0.6), ("open_vowel", 0.6), ("front_vowel", 0.6), ("central_vowel", 0.6),
        ("bilabial", 0.4), ("labiodental", 0.4), ("dental", 0.3), ("alveolar", 0.45),
        ("postalveolar", 0.4), ("palatal", 0.3), ("labiovelar", 0.3), ("velar", 0.35), ("glottal", 0.3))
    max_other_s: float = 0.4      # a phone of no class above
    # speaker detection for --aligner auto (align/speaker.py): one diagonal GMM per store speaker
    speaker_components: int = 8   # Gaussians per speaker (fewer for a speaker of few frames)
    speaker_max_frames: int = 20000  # frames per speaker the mixtures are fitted on (a seeded sample)
    speaker_holdout: int = 4      # every 4th take of a speaker is held out to calibrate its threshold
    speaker_margin: float = 3.0   # threshold = lowest held-out score − margin × their spread (MAD) …
    speaker_min_spread: float = 1.0  # … the spread taken as at least this (nats per frame)
    speaker_segment_s: float = 1.0   # held-out takes are scored in stretches this long (s)
    speaker_max_spread: float = 0.3  # |mean log(cepstral std / the speaker's)| a recording of the speaker may
                                     # show (held-out demo takes: within ±0.06; white noise −0.57)

    @property
    def speaker_segment_frames(self) -> int:
        return max(10, int(round(self.speaker_segment_s / 0.01)))

    def __post_init__(self):
        # a config read back from JSON holds lists: keep the pairs hashable
        object.__setattr__(self, "max_phone_s", tuple((str(c), float(v)) for c, v in self.max_phone_s))
        for k in ("min_explained", "max_implausible", "min_agreement"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ConfigError(f"{k}={getattr(self, k)} must be between 0 and 1")
        if self.min_fit >= 0:
            raise ConfigError(f"min_fit={self.min_fit} must be negative (nats per frame below the best state)")
        if self.speaker_components < 1 or self.speaker_holdout < 2 or self.speaker_max_frames < 100:
            raise ConfigError("speaker_components ≥ 1, speaker_holdout ≥ 2 and speaker_max_frames ≥ 100 are needed")
        if not 0 < self.beam < 1 or not 0 < self.word_beam < 1:
            raise ConfigError("beam and word_beam must be between 0 and 1 (pocketsphinx beam widths)")
