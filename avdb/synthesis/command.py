"""``avdb synth``: the command's three modes — every take of a split (a stored run), a batch of
recordings (:mod:`avdb.synthesis.batch`), or one recording to a written animation file.

For one recording: labels from ``--labels``, or, without them, from an aligner (forced alignment
with ``--text``, phone recognition without), then select, then write.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from avdb.config import SelectConfig
from avdb.errors import AvdbError, StoreError
from avdb.store.db import Store
from avdb.wording import counted, listing, plural

if TYPE_CHECKING:
    from avdb.synthesis.synthesizer import SplitResult


@dataclass(frozen=True)
class Animated:
    out: Path
    frames: int
    fps: float
    targets: int
    backoff_targets: int
    source_rate: int
    labelled_by: str          # "labels" | "aligned" | "recognized"
    backoff_phones: tuple[str, ...] = ()   # the input's phones the corpus lacks (each once)
    format: str = ".fap"      # the export suffix written (see avdb.formats.animation)
    warnings: tuple[str, ...] = ()   # e.g. a --text that plainly does not cover the speech
    unit_speakers: dict | None = None      # speaker → chosen units
    labelling: dict | None = None          # which front end labelled the audio, why, how confident

    def raise_for_failures(self) -> None:
        return None

    def to_json(self) -> dict:
        return {"out": str(self.out), "format": self.format, "frames": self.frames, "fps": self.fps,
                "targets": self.targets,
                "backoff_targets": self.backoff_targets, "backoff_phones": list(self.backoff_phones),
                "labelled_by": self.labelled_by, "labelling": self.labelling, "unit_speakers": self.unit_speakers,
                "resampled_from": self.source_rate if self.source_rate != 16000 else None}

    def to_text(self) -> str:
        lines = []
        if self.labelled_by != "labels" and self.labelling:
            lines.append(f"no --labels: {self.labelling['text']} ({plural(self.targets, 'phone')})")
        note = f" (audio resampled from {self.source_rate} Hz)" if self.source_rate != 16000 else ""
        lacks = f" ({listing(self.backoff_phones)})" if self.backoff_phones else ""
        lines.append(f"wrote {self.out}: {counted(self.frames, self.format, self.fps)} for "
                     f"{plural(self.targets, 'phone')}; {plural(self.backoff_targets, 'phone')} the corpus lacks"
                     f"{lacks} synthesized by back-off{note}"
                     + (f"; units of {listing([f'{k} ({v})' for k, v in self.unit_speakers.items()])}"
                        if self.unit_speakers else ""))
        return "\n".join(lines)


def animate_file(store: Store, audio: Path, out: Path, *, labels: Path | None = None, text: str | None = None,
                 tier: str = "phones", cfg: SelectConfig = SelectConfig(), fps: float | None = None,
                 speaker: str | None = None, progress=None, aligner: str = "auto", lexicon: Path | None = None,
                 force: bool = False) -> Animated:
    """Synthesize ``audio`` and write ``out`` (its suffix picks the format, ``fps`` its frame rate).

    Without ``labels`` a front end labels the audio (:mod:`avdb.synthesis.labelling`: ``aligner``
    auto | corpus | generic, ``lexicon`` for words its dictionary lacks, ``force`` to write labels
    below the confidence threshold)."""
    from avdb.formats.animation import format_of
    from avdb.formats.outpath import check_output_file
    from avdb.synthesis.output import write_stream

    format_of(out)                      # a wrong suffix fails before any work is done
    check_output_file(out, suffixes=None)   # so does a missing or unwritable folder
    from avdb.outputs import refuse_reads

    refuse_reads(out, {"the store": getattr(store, "path", None), "the recording": audio, "the labels": labels})
    if fps is not None:
        from avdb.formats.suffixes import check_fps

        check_fps(fps)

    from avdb.synthesis.synthesizer import Synthesizer

    synth = Synthesizer(store, cfg, speaker=speaker, progress=progress)
    phones, labelled_by, labelling = None, "labels", None
    warnings: tuple[str, ...] = ()
    if labels is None:
        from avdb.corpus.audio import read_wav
        from avdb.synthesis.labelling import front_ends

        synth.selector(synth.scope())          # (its cache holds the MFCC bases: no librosa import)
        try:
            fe = front_ends(store, choice=aligner, force=force, lexicon=lexicon, need_prons=text is not None,
                            basis=synth.basis)
            labelled = fe.label(read_wav(audio), text=text, where=str(audio))
        except StoreError as exc:
            raise AvdbError(f"{audio}: no --labels given and {exc} (or pass --labels TEXTGRID)") from None
        phones, labelled_by, warnings = labelled.phones, labelled.mode, labelled.warnings
        labelling = {**labelled.to_json(), "text": labelled.describe()}
    elif text is not None:
        raise AvdbError("give --labels or --text, not both")
    else:
        from avdb.synthesis.labelling import file_labelling

        labelling = file_labelling(labels, reason=f"--labels {labels}")
    r = synth.file(audio, labels, tier=tier, phones=phones)
    names = r.take_names
    w = write_stream(out, r, cfg, name=Path(audio).stem, take_names=names, audio=audio, store=store, fps=fps,
                     labelling={k: v for k, v in labelling.items() if k != "text"})
    lacking = tuple(dict.fromkeys(str(p) for p in r.targets.phone[r.selection.backoff > 0]))
    return Animated(Path(out), w["frames"], w["fps"], len(r.targets), r.backoff_targets, r.source_rate,
                    "labels" if labels is not None else labelled_by, lacking, w["format"],
                    (*r.notes, *warnings), r.unit_speakers, labelling)


@dataclass(frozen=True)
class SplitSynthesized:
    """``avdb synth --split``: a stored run of every take of a split."""

    result: SplitResult
    split: str
    warnings: tuple[str, ...] = ()

    def to_json(self) -> dict:
        r = self.result
        return {"run": r.run, "split": self.split, "takes": r.takes, "speech_s": round(r.speech_s, 2),
                "seconds": round(r.seconds, 3), "x_realtime": round(r.speech_s / max(r.seconds, 1e-9), 1),
                "backoff_targets": r.backoff_targets}

    def to_text(self) -> str:
        from avdb import show

        return show.synth_split(self.result, self.split)

    def raise_for_failures(self) -> None:
        return None


def _config(store: Store, method: str, *, alpha: float | None, candidates: int | None) -> SelectConfig:
    """The store's configuration of ``method`` with the options' overrides; a value out of range is
    named by its option (``--alpha 2``), not by the config field."""
    from avdb.errors import ConfigError
    from avdb.select.methods import store_config

    try:
        return store_config(store, method, alpha=alpha, candidates=candidates)
    except ConfigError as exc:
        hints = {"alpha": (alpha, " (0: the join cost alone, 1: the target cost alone; Eq. 2)"),
                 "candidates": (candidates, " (the units kept per target after the pre-filter)")}
        value, hint = hints.get(exc.key or "", (None, ""))
        if value is not None:
            raise AvdbError(f"--{exc.key} {value}: {exc.problem}{hint}") from None
        raise


def synthesize(store: Store, audio: Path | None = None, out: Path | None = None, *, labels: Path | None = None,
               text: str | None = None, tier: str = "phones", split: str | None = None, run: str | None = None,
               method: str = "avdb", alpha: float | None = None, candidates: int | None = None,
               fps: float | None = None, formats: str | None = None, workers: int = 1, dask: str | None = None,
               speaker: str | None = None, progress=None, aligner: str = "auto", lexicon: Path | None = None,
               force: bool = False):
    """``avdb synth``: every take of a ``split``, a folder or manifest of recordings (a batch), or one
    recording. The configuration is the store's default for ``method`` (``avdb tune``), then the
    options. Returns a result with ``to_json``, ``to_text``, ``warnings`` and ``raise_for_failures``."""
    from avdb.config import EVAL_SPLITS, to_json
    from avdb.synthesis.labelling import FRONT_ENDS

    if aligner not in FRONT_ENDS:                # (unchecked where --labels leaves it unused)
        raise AvdbError(f"--aligner {aligner!r}: use one of {', '.join(FRONT_ENDS)}")
    if run is not None and not run.strip():      # ("" became the method's own run, silently)
        raise AvdbError("--run '': give the run a name, or leave --run out (the run is then the method's name)")
    from avdb.config import EvalConfig

    if run in (*EvalConfig().baselines, "train_mean"):     # (its scores then sat beside the baseline's own)
        raise AvdbError(f"--run {run}: that is the name of a baseline in evaluate's tables — give the run "
                        "another name")
    if split:
        if audio is not None:
            raise AvdbError("give either AUDIO (with --labels) or --split, not both")
        if split not in EVAL_SPLITS:              # (train was accepted: its takes are the units themselves)
            raise AvdbError(f"--split {split!r}: use validation or test (the training takes are the units)")
        given = [opt for opt, v in (("-o", out), ("--labels", labels), ("--text", text), ("--format", formats),
                                    ("--fps", fps), ("--workers", workers > 1), ("--dask", dask)) if v]
        if given:
            raise AvdbError(f"--split stores a run in the store and writes no files, so {', '.join(given)} "
                            f"would do nothing — write its takes afterwards with `avdb export --run "
                            f"{run or method} -o DIR/take.arkit.csv` (any export suffix), or leave out --split")
        from avdb.store import runs_io  # (SQLAlchemy: never on the cold one-file path)
        from avdb.synthesis.synthesizer import synth_split

        cfg = _config(store, method, alpha=alpha, candidates=candidates)
        name = run or cfg.method                  # (the run Synthesizer.split writes)
        with store.connect() as conn:
            kind = runs_io.run_kind(conn, name)
            replaced = runs_io.replaces_run(conn, name, to_json(cfg))
        if kind not in (None, "user"):           # (a tune's run became a user run, its takes dropped)
            made_by = "avdb tune" if kind == "tune" else f"avdb evaluate --{kind}"
            raise AvdbError(f"--run {name}: that is a {kind} run, made by `{made_by}` — give your run another name")
        done = synth_split(store, split, run=run, cfg=cfg, speaker=speaker, progress=progress)
        keep = "give another --run NAME" if run else "give --run NAME"
        note = (f"run {name!r} held takes synthesized with other settings; they were replaced ({keep} "
                "to keep both)",) if replaced else ()      # (replaced without a word)
        return SplitSynthesized(done, split, warnings=note)
    if audio is None:
        raise AvdbError("give AUDIO.wav (with --labels AUDIO.TextGrid), or --split validation|test")
    audio = Path(audio)
    if audio.is_dir() or audio.suffix.lower() == ".tsv" or formats or workers > 1 or dask:
        from avdb.synthesis.batch import synth_batch

        if out is None:
            raise AvdbError("-o FOLDER is needed (outputs are FOLDER/<stem>.<suffix>, suffixes from --format)")
        if labels is not None or text is not None:
            what = f"{audio}: is a folder, not a file" if audio.is_dir() else f"{audio}: several recordings"
            raise AvdbError(f"{what} — --labels/--text are for one recording; a folder is synthesized as a batch "
                            "(-o FOLDER) with each WAV's <stem>.TextGrid or <stem>.txt beside it, a manifest with "
                            "its labels or text column")
        cfg = _config(store, method, alpha=alpha, candidates=candidates)
        return synth_batch(store, audio, out, cfg=cfg, formats=formats, fps=fps, tier=tier, speaker=speaker,
                           aligner=aligner, lexicon=lexicon, force=force,
                           workers=workers, dask=dask, progress=progress)
    if not audio.exists():
        raise AvdbError(f"{audio}: no such file")
    if out is None:
        from avdb.formats.suffixes import OUT_HELP

        raise AvdbError("-o FILE is needed; " + OUT_HELP[0].lower() + OUT_HELP[1:])
    cfg = _config(store, method, alpha=alpha, candidates=candidates)
    return animate_file(store, audio, out, labels=labels, text=text, tier=tier, cfg=cfg, fps=fps, speaker=speaker,
                        progress=progress, aligner=aligner, lexicon=lexicon, force=force)
