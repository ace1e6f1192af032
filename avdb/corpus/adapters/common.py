"""Shared pieces of the corpus adapters: label symbol maps, label clipping, session assembly."""

from __future__ import annotations

import hashlib
from pathlib import Path

import numpy as np

from avdb.config import LIMITS, ImportConfig
from avdb.corpus.audio import TARGET_RATE, Audio, check_audio, read_samples, resample
from avdb.corpus.files import check_file
from avdb.corpus.labels import Interval, check_times, validate_tier
from avdb.corpus.mocap import Markers, check_rate, checked
from avdb.corpus.session import (
    FEATURIZE_KEYS,
    SessionData,
    SessionSpec,
    TakeData,
    check_mocap_length,
    check_name,
    fill_gaps,
)
from avdb.errors import InputError


def clip_to_motion(path: str, take: str, phones: list[Interval], motion_end_s: float,
                   warnings: list[str]) -> list[Interval]:
    """Labels that run past the motion track are clipped (with a warning naming the take)."""
    if not phones:
        return phones
    if phones[-1].end_s <= motion_end_s + 1e-6:
        return phones
    if phones[-1].end_s <= motion_end_s + 0.015:     # within a frame or so: clip quietly
        return phones[:-1] + [Interval(phones[-1].start_s, motion_end_s, phones[-1].label)]
    kept = [Interval(iv.start_s, min(iv.end_s, motion_end_s), iv.label) for iv in phones
            if iv.start_s < motion_end_s - 1e-3]
    warnings.append(f"{take}: labels end at {phones[-1].end_s:.3f} s but the motion track at "
                    f"{motion_end_s:.3f} s; {len(phones) - len(kept)} intervals dropped, the last clipped "
                    f"({Path(path).name})")
    return kept


def make_take(name: str, *, samples: np.ndarray, rate: int, audio_path: str, phones: list[Interval],
              words: list[Interval], markers: Markers, needed: list[str], max_gap: int, files: list[Path],
              sentence: str | None = None, repetition: int | None = None, text: str | None = None,
              cfg: ImportConfig = ImportConfig()) -> TakeData:
    check_name(name, what="take", path=files[0])
    check_times(str(files[-1]), "phones", phones + list(words))
    validate_tier(str(files[-1]), "phones", phones, tolerance_s=cfg.tolerance_s)
    mono = check_audio(audio_path, samples, rate)
    audio = Audio(resample(mono, rate, TARGET_RATE), TARGET_RATE, int(rate))
    markers = checked(markers)
    check_rate(markers.path, markers.rate, "frame rate")
    if markers.duration_s > audio.duration_s + cfg.mocap_long_s:   # (shorter is clipped, see above)
        check_mocap_length(markers.path, markers.duration_s, audio.duration_s, cfg)
    filled, gaps = fill_gaps(markers, needed, max_gap=max_gap)
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return TakeData(name=name, audio=audio, audio_path=audio_path, phones=phones, words=words, markers=filled,
                    gaps_filled=gaps, content_hash=h.hexdigest(), sentence=sentence, repetition=repetition,
                    text=text)


def make_session(spec: SessionSpec, takes: list[TakeData], warnings: list[str]) -> SessionData:
    if not takes:
        raise InputError(spec.folder, "no takes found", fix="pass the corpus files or their folder")
    read = {k: v for k, v in spec.to_json_dict().items() if k not in FEATURIZE_KEYS}   # what the files hold
    h = hashlib.sha256(repr(sorted(read.items())).encode())
    for t in takes:
        h.update(t.content_hash.encode())
    return SessionData(spec, takes, h.hexdigest(), tuple(warnings))


def one_speaker(files: list[Path]) -> str:
    """The one speaker of ``files`` (callers group by speaker first: ``adapters.group_by_speaker``)."""
    speakers = sorted({f.stem.split("_")[0] for f in files})
    if len(speakers) != 1:
        raise InputError(files[0] if files else "?", f"expected the files of one speaker, got {', '.join(speakers) or 'none'}",
                         fix="import through `avdb import`, which makes one session per speaker")
    return speakers[0]


def load_lab_corpus(motions: list[Path], cfg: ImportConfig, *, fmt: str, suffix: str, read_motion, needed: list[str],
                    fdps: dict[str, str], axes: tuple[str, str, str], max_gap: int, sentence_of) -> SessionData:
    """MOCHA- and XRMB-style corpora: per utterance a motion file with ``.wav`` and ``.lab`` beside
    it, one speaker per session (the file name's first ``_`` field), midsagittal motion."""
    from avdb.corpus.labels import read_lab

    speaker = one_speaker(motions)
    takes: list[TakeData] = []
    warnings: list[str] = []
    for motion in motions:
        wav, lab = motion.with_suffix(".wav"), motion.with_suffix(".lab")
        for f in (wav, lab):
            if not f.exists():
                raise InputError(motion, f"no {f.name} beside it", fix=f"keep .wav, {suffix} and .lab together")
        check_file(motion, limit=LIMITS.max_mocap_bytes, what="motion file")
        markers = read_motion(motion)
        phones = clip_to_motion(str(lab), motion.stem, read_lab(lab).tier("phones"), markers.duration_s, warnings)
        y, sr = read_samples(wav)
        takes.append(make_take(motion.stem, samples=y, rate=sr, audio_path=str(wav.resolve()), phones=phones,
                               words=[], markers=markers, needed=needed, max_gap=max_gap,
                               files=[wav, motion, lab], sentence=sentence_of(motion), repetition=1, cfg=cfg))
    spec = SessionSpec(folder=motions[0].parent, name=f"{fmt}-{speaker}", speaker=speaker, axes=axes,
                       markers=dict(fdps), format=fmt, captured_axes="yz", max_gap=max_gap, phone_map=fmt,
                       files=tuple(str(m.resolve()) for m in motions))
    return make_session(spec, takes, warnings)
