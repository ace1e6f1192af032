"""Batch synthesis (DESIGN.md §11): ``avdb synth INPUT -o OUT`` for a WAV, a folder or a TSV manifest.

One :class:`~avdb.synthesis.synthesizer.Synthesizer` (one selector) serves every input. Inputs go in order
in chunks of :data:`CHUNK`; each chunk is one task: read and label its recordings, then one
pre-filter query and one lock-step search over all of them, then write their outputs. The tasks
run in this process, in ``workers`` local processes, or on a Dask cluster (``dask``); the chunks
are the same either way, so the FAP values are identical bit for bit. A failing input is reported
by name and the others still finish.

Labels of a folder input: ``<stem>.TextGrid`` beside the WAV, else ``<stem>.txt`` (a transcript,
forced alignment), else phone recognition (both need ``avdb train-aligner``).
"""

from __future__ import annotations

import csv
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from avdb.config import SelectConfig
from avdb.errors import AvdbError, InputError
from avdb.select.lockstep import CHUNK, one_blas_thread, select_batch
from avdb.synthesis.labels import read_input_labels
from avdb.synthesis.synthesizer import FileResult, Synthesizer, count_speakers, prepare_checked

if TYPE_CHECKING:
    from avdb.featurize.mfcc import AnalysisBasis
    from avdb.select.selector import Selector
    from avdb.synthesis.labelling import FrontEnds

MANIFEST_COLUMNS = ("audio", "labels", "text", "out")
DEFAULT_FORMATS = ("fap",)
WARM_MIN_INPUTS = 8     # from this many inputs in one process, the kernels load in the background


@dataclass(frozen=True)
class BatchItem:
    """One input recording and where its labels come from."""

    name: str                   # output stem (the WAV's stem unless the manifest names ``out``)
    audio: Path
    labels: Path | None = None  # a phone TextGrid
    text: str | None = None     # a transcript (forced alignment); neither → recognition
    out: Path | None = None     # explicit output path (manifest ``out``), else OUT/<name>.<suffix>
    row: str = ""               # where it came from, for messages ("lines.tsv line 3", or the WAV)
    text_file: Path | None = None   # the <stem>.txt the text was read from (a folder batch)
    paths: tuple[Path, ...] = ()  # the output files (:func:`plan_outputs`), set before any work
    index: int = 0              # position in the batch (results come back in this order)


@dataclass(frozen=True)
class ItemResult:
    name: str
    outputs: tuple[str, ...] = ()
    speech_s: float = 0.0
    frames: int = 0
    labels: str = ""            # "labels" | "aligned" | "recognized"
    backoff_targets: int = 0
    error: str | None = None
    warnings: tuple[str, ...] = ()   # e.g. a text that plainly does not cover the speech
    index: int = 0
    fap: np.ndarray | None = field(default=None, repr=False)   # [n_frames, 15] with keep_frames


@dataclass(frozen=True)
class BatchResult:
    items: list[ItemResult]
    seconds: float
    engine: str                 # "in-process" | "N local workers" | "dask <address>"
    unit_speakers: dict[str, int]
    notes: tuple[str, ...] = ()  # e.g. a damaged cache file discarded and rebuilt

    @property
    def failed(self) -> list[ItemResult]:
        return [r for r in self.items if r.error]

    @property
    def speech_s(self) -> float:
        return float(sum(r.speech_s for r in self.items))

    def to_json(self) -> dict:
        return {"inputs": len(self.items), "written": len(self.items) - len(self.failed),
                "failed": {f.name: f.error for f in self.failed}, "speech_s": round(self.speech_s, 2),
                "seconds": round(self.seconds, 3), "x_realtime": round(self.speech_s / max(self.seconds, 1e-9), 1),
                "engine": self.engine, "unit_speakers": self.unit_speakers,
                "labelled_by": {r.name: r.labels for r in self.items if not r.error}}

    def labelled(self) -> str:
        """How the written inputs were labelled, counted: "2 from TextGrids, 1 aligned (generic)"."""
        from collections import Counter

        counts = Counter(r.labels for r in self.items if not r.error)
        return ", ".join(f"{n} from TextGrids" if how == "labels" else f"{n} {how}" for how, n in counts.items())

    def to_text(self) -> str:
        from avdb.wording import listing, plural

        ok = len(self.items) - len(self.failed)
        if not ok:                       # (no speed, no speakers: "0.0x real time … units of no speaker")
            lines = [f"synthesized none of {plural(len(self.items), 'input')}"]
        else:
            lines = [f"synthesized {ok} of {plural(len(self.items), 'input')} ({self.speech_s:.1f} s of speech) in "
                     f"{self.seconds:.2f} s ({self.speech_s / max(self.seconds, 1e-9):.1f}x real time, "
                     f"{self.engine}); units of {listing([f'{k} ({v})' for k, v in self.unit_speakers.items()])}",
                     f"labels: {self.labelled()}"]
        lines += [f"failed: {f.error}" for f in self.failed]
        return "\n".join(lines)

    @property
    def warnings(self) -> tuple[str, ...]:
        """The batch's notes, then every input's warnings, each naming its input."""
        return (*self.notes, *(f"{r.name}: {w}" for r in self.items for w in r.warnings))

    def raise_for_failures(self) -> None:
        if self.failed:
            rest = ("the others were written" if len(self.failed) < len(self.items) else "nothing was written")
            more = f" and {len(self.failed) - 5} more" if len(self.failed) > 5 else ""
            raise AvdbError(f"{len(self.failed)} of {len(self.items)} inputs failed (listed above: "
                            f"{', '.join(f.name for f in self.failed[:5])}{more}); {rest}")


# -- gathering inputs ------------------------------------------------------------------------------
# the recordings a folder's batch takes (avdb.corpus.audio reads them all); videos only through a
# manifest, since a folder may hold avdb's own .mp4 exports
AUDIO_SUFFIXES = (".wav", ".flac", ".ogg", ".opus", ".mp3", ".m4a", ".aac")


def gather_inputs(paths: list[Path] | Path) -> list[BatchItem]:
    """The recordings of audio files, folders of them (:data:`AUDIO_SUFFIXES`) and TSV manifests, in
    order (two that would write one output file are refused when the outputs are planned)."""
    items: list[BatchItem] = []
    for p in [paths] if isinstance(paths, (str, Path)) else paths:
        p = Path(p)
        if p.is_dir():
            wavs = sorted(x for x in p.iterdir() if x.suffix.lower() in AUDIO_SUFFIXES)
            if not wavs:
                raise InputError(p, f"the folder holds no recordings ({', '.join(AUDIO_SUFFIXES)})",
                                 fix="give a folder of recordings, or a manifest that lists them (videos too)")
            items.extend(_beside(w) for w in wavs)
        elif p.suffix.lower() in (".tsv", ".txt") and p.exists():
            items.extend(read_manifest(p))
        elif p.exists():
            items.append(_beside(p))
        else:
            raise InputError(p, "does not exist", fix="check the path")
    return items


def _beside(wav: Path) -> BatchItem:
    tg, txt = wav.with_suffix(".TextGrid"), wav.with_suffix(".txt")
    if tg.exists():
        return BatchItem(wav.stem, wav, labels=tg, row=str(wav))
    if txt.exists():
        from avdb.corpus.files import read_text

        text = read_text(txt, limit=1 << 20, what="transcript", fix="give the words of this recording only")
        return BatchItem(wav.stem, wav, text=text.strip(), row=str(wav), text_file=txt)
    return BatchItem(wav.stem, wav, row=str(wav))


def read_manifest(path: Path) -> list[BatchItem]:
    """A TSV with a header: ``audio`` (required), ``labels``, ``text``, ``out``; paths relative to
    the manifest's folder (``out`` relative to the output folder)."""
    try:
        with open(path, encoding="utf-8-sig", newline="") as f:      # (Excel and Notepad save a BOM)
            rows = list(csv.reader(f, delimiter="\t"))
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(path, f"cannot read the manifest ({exc})") from None
    if not rows or "audio" not in [h.strip() for h in rows[0]]:
        raise InputError(path, "the first line must be a header with an 'audio' column",
                         where="line 1", fix=f"columns: {', '.join(MANIFEST_COLUMNS)} (tab-separated)")
    head = [h.strip() for h in rows[0]]
    unknown = [h for h in head if h not in MANIFEST_COLUMNS]
    if unknown:
        raise InputError(path, f"unknown column(s) {', '.join(unknown)}", where="line 1",
                         fix=f"use {', '.join(MANIFEST_COLUMNS)}")
    base, out = path.parent, []
    for n, row in enumerate(rows[1:], start=2):
        if not any(c.strip() for c in row):
            continue
        if len(row) > len(head):
            raise InputError(path, f"{len(row)} fields, the header has {len(head)}", where=f"line {n}")
        d = {h: (row[i].strip() if i < len(row) else "") for i, h in enumerate(head)}
        if not d["audio"]:
            raise InputError(path, "the audio field is empty", where=f"line {n}", fix="name the recording")
        audio = base / d["audio"]
        o = Path(d["out"]) if d.get("out") else None
        labels = base / d["labels"] if d.get("labels") else None
        text = d.get("text") or None
        if labels is None and text is None and ("labels" in head or "text" in head):
            empty = " and ".join(f"the {h} field" for h in ("labels", "text") if h in head)
            raise InputError(path, f"{empty} {'are' if ' and ' in empty else 'is'} empty", where=f"line {n}",
                             fix="give a phone TextGrid or the words said (or drop the column for recognition)")
        out.append(BatchItem(_stem(o) if o else audio.stem, audio, labels=labels, text=text, out=o,
                             row=f"{path} line {n}"))
    return out


def _stem(p: Path) -> str:
    """The output stem of a manifest ``out`` (its export suffix, if any, removed)."""
    from avdb.formats.suffixes import suffix_of

    name = p.name
    sfx = suffix_of(name)
    if sfx is not None:
        return name[:-len(sfx)]
    return p.stem if p.suffix else name


def plan_outputs(items: list[BatchItem], out: Path, formats: tuple[str, ...]) -> list[BatchItem]:
    """Every input's output files, checked before any work (issue 29): each resolves inside ``out``
    (no ``..``, no absolute path, no symlink leading out), no existing symlink is written through,
    and no two inputs end on the same file. Raises InputError naming the row(s)."""
    root = out.resolve()
    plans: list[BatchItem] = []
    owner: dict[Path, BatchItem] = {}
    reads = {Path(f).resolve(): (it, what) for it in items       # every file the batch reads
             for f, what in ((it.audio, "recording"), (it.labels, "TextGrid")) if f is not None}
    for it in items:
        if it.out is not None:
            o = it.out
            if o.is_absolute() or ".." in o.parts:
                raise InputError(it.row or it.audio, f"out {str(o)!r} leaves the output folder {str(out)!r}",
                                 fix="give a file name inside it (no '..', no absolute path)")
            o = out / o
            paths = [o] if _has_suffix(o) else [o.with_name(f"{o.name}.{f}") for f in formats]
        else:
            paths = [out / f"{it.name}.{f}" for f in formats]
        for p in paths:
            if p.is_symlink():
                raise InputError(it.row or it.audio, f"the output {str(p)!r} is a symbolic link",
                                 fix="remove the link; avdb never writes through one")
            real = p.resolve()
            if real != root and root not in real.parents:
                raise InputError(it.row or it.audio, f"the output {str(p)!r} resolves to {str(real)!r}, outside "
                                 f"the output folder", fix="remove the symbolic link in the path")
            if real in reads:          # (a manifest row's out could name its own input, or another row's)
                other, what = reads[real]
                whose = f"its own {what}" if other is it else f"the {what} of {other.row or other.audio}"
                raise InputError(it.row or it.audio, f"the output {str(p)!r} is {whose}",
                                 fix="writing it would destroy it: set another out, or write into another folder (-o)")
            if real in owner:
                other = owner[real]
                listed = it.row != str(it.audio) or other.row != str(other.audio)      # a manifest row
                raise InputError(it.row or it.audio, f"writes the same file {str(p)!r} as {other.row or other.audio}",
                                 fix="rename one, or set the manifest's out column" if listed
                                 else "rename one of the recordings (they share a name), or list them in a "
                                      "manifest with an out column")
            owner[real] = it
        plans.append(replace(it, paths=tuple(paths)))
    return plans


def _has_suffix(p: Path) -> bool:
    from avdb.formats.suffixes import suffix_of

    return suffix_of(p.name) is not None or bool(p.suffix)


# -- one task: a chunk of inputs -------------------------------------------------------------------
@dataclass
class Context:
    """What every task needs, shipped once to each worker: the selector and the settings."""

    selector: Selector
    basis: AnalysisBasis
    cfg: SelectConfig
    out: Path
    formats: tuple[str, ...]
    tier: str = "phones"
    front: FrontEnds | None = None  # when some input has no labels
    keep_frames: bool = False
    take_speaker: dict = field(default_factory=dict)
    take_names: dict = field(default_factory=dict)
    calibration: dict | None = None  # ARKit calibration, when a calibrated format is asked for
    fps: float | None = None        # --fps of every stream output (None: each format's default)


def run_chunk(ctx: Context, items: list[BatchItem]) -> tuple[list[ItemResult], dict[str, int]]:
    """Label, select (one lock-step batch) and write the outputs of ``items``."""
    with one_blas_thread():
        return _run_chunk(ctx, items)


def _run_chunk(ctx: Context, items: list[BatchItem]) -> tuple[list[ItemResult], dict[str, int]]:
    from avdb.corpus.audio import read_wav
    from avdb.synthesis.output import write_stream

    prepared: list[tuple] = []
    results: list[ItemResult | None] = [None] * len(items)
    for k, it in enumerate(items):
        try:
            if not it.audio.is_file():
                raise InputError(it.audio, "no such file", fix="check the path (manifest paths are relative "
                                 "to the manifest's folder)")
            wav = read_wav(it.audio)
            phones, mode, warns, labelling = _labels(ctx, it, wav)
            targets, times = _prepare(ctx, wav, phones, it)
            prepared.append((k, it, wav, (mode, labelling), warns, targets, times))
        except AvdbError as exc:
            results[k] = ItemResult(it.name, error=str(exc), index=it.index)
        except Exception as exc:  # noqa: BLE001 — one unreadable input must not stop the batch
            results[k] = ItemResult(it.name, error=f"{it.audio}: {type(exc).__name__}: {exc}", index=it.index)
    used: dict[str, int] = {}
    if prepared:
        sel = ctx.selector
        sels = select_batch(sel, [p[5] for p in prepared], [p[6] for p in prepared], chunk=CHUNK)
        for (k, it, wav, (mode, labelling), warns, targets, times), s in zip(prepared, sels):
            r = FileResult(times, s, targets, int((s.backoff > 0).sum()), wav.source_rate, sel.units, {})
            outs: list[str] = []
            try:
                for path in it.paths:
                    path.parent.mkdir(parents=True, exist_ok=True)
                    write_stream(path, r, ctx.cfg, name=it.name, take_names=ctx.take_names, audio=it.audio,
                                 calibration=ctx.calibration, fps=ctx.fps, labelling=labelling)
                    outs.append(str(path))
            except (AvdbError, OSError) as exc:
                results[k] = ItemResult(it.name, error=str(exc) if isinstance(exc, AvdbError)
                                        else f"{it.name}: cannot write ({exc})", index=it.index)
                continue
            results[k] = ItemResult(it.name, tuple(outs), wav.duration_s, len(times), mode, r.backoff_targets,
                                    fap=s.frames if ctx.keep_frames else None, warnings=tuple(warns),
                                    index=it.index)
            for name, n in count_speakers(sel.units.take_id[s.rows], ctx.take_speaker).items():
                used[name] = used.get(name, 0) + n
    return [r for r in results if r is not None], used


def _labels(ctx: Context, it: BatchItem, wav):
    """(phone intervals, how they were made, warnings, the ``labelling`` of its ``.json`` outputs, as
    one-file synth writes it) of one input."""
    if it.labels is not None:
        from avdb.synthesis.labelling import file_labelling

        labelling = file_labelling(it.labels)
        return read_input_labels(it.labels, wav.duration_s, tier=ctx.tier), "labels", (), labelling
    assert ctx.front is not None        # synth_batch loads the front ends when an input has no labels
    if it.text is not None:
        from avdb.align.lexicon import words_of

        if not words_of(it.text):       # (the error named the WAV, never the transcript beside it)
            raise InputError(it.text_file or it.row, "the transcript holds no words",
                             fix="write the words said, or remove it to have the speech recognized")
    lab = ctx.front.label(wav, text=it.text, where=str(it.audio))
    return lab.phones, f"{lab.mode} ({lab.front_end})", lab.warnings, lab.to_json()


def _prepare(ctx: Context, wav, phones, it: BatchItem):
    return prepare_checked(wav, phones, ctx.selector, basis=ctx.basis, fps=ctx.cfg.fps, labels=it.labels or it.audio,
                           tier=ctx.tier)


# -- running the tasks ------------------------------------------------------------------------------
_WORKER_CTX: dict = {}


def _init_worker(ctx: Context) -> None:
    _WORKER_CTX["ctx"] = ctx


def _run_in_worker(items: list[BatchItem]):
    return run_chunk(_WORKER_CTX["ctx"], items)


def parse_formats(formats: str | list[str] | tuple[str, ...] | None) -> tuple[str, ...]:
    """``"fap,csv"`` → ("fap", "csv"); suffixes without the leading dot, lower case, each once; each
    checked against the output suffixes (:data:`avdb.formats.suffixes.SUFFIXES`) before any work is done."""
    from avdb.formats.suffixes import SUFFIXES

    if formats is None:
        return DEFAULT_FORMATS
    parts = formats.split(",") if isinstance(formats, str) else list(formats)
    out = tuple(dict.fromkeys(p.strip().lstrip(".").lower() for p in parts if p.strip()))
    if not out:
        raise AvdbError("--format: give at least one output suffix, e.g. fap,csv")
    for suffix in out:
        if f".{suffix}" not in SUFFIXES:       # (a check through format_of named an -o x.SUFFIX never typed)
            raise AvdbError(f"--format {suffix}: not an output suffix; use any of "
                            f"{', '.join(x.lstrip('.') for x in SUFFIXES)}")
    return out


def synth_batch(store, inputs, out: str | Path, *, cfg: SelectConfig = SelectConfig(),
                formats=None, fps: float | None = None, tier: str = "phones", speaker: str | None = None, workers: int = 1,
                dask: str | None = None, chunk: int = CHUNK, keep_frames: bool = False, aligner: str = "auto",
                lexicon: Path | None = None, force: bool = False,
                progress: Callable[[str, int, int], None] | None = None) -> BatchResult:
    """Synthesize every input recording into ``out`` (a folder): ``out/<stem>.<suffix>`` per format.

    inputs : a WAV, a folder of WAVs, a TSV manifest, or a list of them (see :func:`gather_inputs`).
    workers : local processes (1 = this process). dask : a scheduler address, or ``"local"`` for a
    Dask ``LocalCluster`` of ``workers`` processes. progress(done, total) is called as inputs finish.
    fps : the frame rate of every stream output (None: each format's default).
    aligner, lexicon, force : how inputs without a TextGrid are labelled (:mod:`avdb.synthesis.labelling`).
    keep_frames : also return each input's FAP frames (tests, bench)."""
    t0 = time.perf_counter()
    items = inputs if isinstance(inputs, list) and inputs and isinstance(inputs[0], BatchItem) \
        else gather_inputs(inputs)
    if not dask and workers <= 1 and len(items) >= WARM_MIN_INPUTS:
        from avdb.synthesis import warmup

        warmup.start()             # the compiled kernels load while the inputs are read
    fmts = parse_formats(formats)
    out = Path(out)
    if out.suffix and not out.is_dir():
        raise AvdbError(f"-o {out}: with several inputs -o is a folder (outputs are <stem>.<suffix>; "
                        "choose suffixes with --format)")
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder", fix="pass a folder for the outputs")
    from avdb.formats.animation import format_of
    from avdb.formats.suffixes import READS_CALIBRATION

    items = plan_outputs([replace(it, index=k) for k, it in enumerate(items)], out, fmts)
    for it in items:                   # every output's suffix is known before any work
        for p in it.paths:
            try:
                format_of(p)
            except AvdbError as exc:
                raise InputError(it.row or it.audio, f"out {p.name!r}: {str(exc).split(': ', 1)[-1]}",
                                 fix="or leave out empty and choose suffixes with --format") from None
    synth = Synthesizer(store, cfg, speaker=speaker, progress=progress)
    sel = synth.selector(synth.scope())
    names = synth.take_names
    calibration = None
    if any(format_of(p) in READS_CALIBRATION for it in items for p in it.paths):
        from avdb.calibration import calibration_of

        calibration = calibration_of(store)
    ctx = Context(sel, synth.basis, cfg, out, fmts, tier=tier, keep_frames=keep_frames,
                  take_speaker=synth.take_speaker, take_names=names, calibration=calibration, fps=fps)
    if any(it.labels is None for it in items):
        from avdb.synthesis.labelling import front_ends

        ctx.front = front_ends(store, choice=aligner, force=force, lexicon=lexicon, basis=synth.basis,
                               need_prons=any(it.text for it in items if it.labels is None), command="batch")
    chunks = [items[a:a + chunk] for a in range(0, len(items), chunk)]
    done, results = 0, []
    used: dict[str, int] = {}

    def collect(part):
        nonlocal done
        rs, u = part
        results.extend(rs)
        for k, v in u.items():
            used[k] = used.get(k, 0) + v
        done += len(rs)
        if progress:
            progress("synthesizing", done, len(items))

    if dask:
        engine = _run_dask(dask, ctx, chunks, workers, collect)
    elif workers > 1:
        engine = _run_local(ctx, chunks, workers, collect)
    else:
        engine = "in-process"
        for c in chunks:
            collect(run_chunk(ctx, c))
    results.sort(key=lambda r: r.index)
    return BatchResult(results, time.perf_counter() - t0, engine, dict(sorted(used.items())), tuple(synth.notes))


def _run_local(ctx: Context, chunks, workers: int, collect) -> str:
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # spawn: fresh interpreters (no inherited DuckDB or BLAS threads); the context is sent once each
    with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                             initializer=_init_worker, initargs=(ctx,)) as pool:
        for f in as_completed([pool.submit(_run_in_worker, c) for c in chunks]):
            collect(f.result())
    return f"{workers} local workers"


def _run_dask(address: str, ctx: Context, chunks, workers: int, collect) -> str:
    try:
        from dask.distributed import Client, LocalCluster, as_completed
    except ImportError:
        raise AvdbError("--dask needs Dask: pip install 'avdb[dask]'") from None
    cluster = None
    try:
        if address == "local":
            cluster = LocalCluster(n_workers=max(1, workers), threads_per_worker=1, processes=True,
                                   dashboard_address=None)
            client = Client(cluster)
        else:
            client = Client(address, timeout="10s")
    except OSError as exc:
        raise AvdbError(f"--dask {address}: cannot reach the scheduler ({exc})") from None
    except (ValueError, TypeError) as exc:          # (a traceback from Dask's address parser)
        raise AvdbError(f"--dask {address}: not a scheduler address ({exc}) — give tcp://HOST:PORT, "
                        "or local for a cluster on this machine") from None
    try:
        shared = client.scatter(ctx, broadcast=True)          # the selector's arrays go once per worker
        futures = [client.submit(run_chunk, shared, c, pure=False) for c in chunks]
        for f in as_completed(futures):
            collect(f.result())
        n = len(client.scheduler_info().get("workers", {}))
    except BaseException:
        if cluster is not None:                  # stopped (Ctrl-C, SIGTERM) or failed: the cluster is ours, and
            _quiet_dask(client)                  # its cancelled tasks and killed workers are no news to the user
        raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return f"dask {address} ({n} workers)"


def _quiet_logs() -> None:
    import logging

    logging.getLogger("distributed").setLevel(logging.ERROR)


def _quiet_dask(client) -> None:
    """Dask's warnings of a local cluster being stopped, here (its nannies) and in its workers, off."""
    _quiet_logs()
    try:
        client.run(_quiet_logs, wait=True)
    except Exception:               # a worker already gone: nothing to quiet there
        pass
