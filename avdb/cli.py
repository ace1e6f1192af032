"""The ``avdb`` command line: parses options, calls one library function, prints.

Errors of the project's own type (:class:`avdb.errors.AvdbError`) become one line on stderr
and exit code 1; ``--debug`` shows the traceback. Heavy modules are imported inside commands so
that ``avdb --help`` starts fast.
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path
from typing import List, Optional

import typer

from avdb.errors import AvdbError

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  pretty_exceptions_enable=False,
                  help="avdb: speech-driven face animation by audio-visual unit selection.\n\n"
                       "Example: avdb demo --out avdb-demo")

DB_HELP = "Store file (default ./avdb.duckdb, or $AVDB_DB)."
DbOpt = typer.Option(None, "--db", envvar="AVDB_DB", help=DB_HELP)
JsonOpt = typer.Option(False, "--json", help="Print one JSON object instead of a table.")
STATE = {"debug": False}


@app.callback()
def _main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks on errors.")):
    STATE["debug"] = debug


def _echo_json(obj) -> None:
    typer.echo(json.dumps(obj, indent=2, sort_keys=False))


@app.command()
def init(db: Optional[Path] = DbOpt):
    """Create an empty store (idempotent).

    Example: avdb init --db corpus.duckdb
    """
    from avdb.store import init_store

    store = init_store(db)
    typer.echo(f"store ready: {store.path}")


@app.command("import")
def import_(paths: List[Path] = typer.Argument(..., help="Session folders (or corpus files/folders)."),
            fmt: str = typer.Option("auto", "--format", help="auto | session | hprc | mocha | xrmb"),
            replace: bool = typer.Option(False, "--replace", help="Swap in changed sessions atomically."),
            align: bool = typer.Option(False, "--align", help="Label takes without a TextGrid from their text "
                                       "in takes.tsv (CMUdict + the session's lexicon.txt)."),
            db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Validate and import sessions, one transaction each (features computed on the way).

    Example: avdb import sessions/alice_01 sessions/alice_02 ; avdb import sessions/bob_01 --align
    """
    from avdb.corpus.adapters import FORMATS
    from avdb.corpus.importer import import_path
    from avdb.store import init_store

    if fmt not in ("auto",) + FORMATS:
        raise AvdbError(f"--format {fmt!r}: use one of auto, {', '.join(FORMATS)}")
    store = init_store(db)
    results, failed = [], None
    show = not as_json and sys.stderr.isatty()
    for p in paths:
        bar = None

        def progress(done: int, total: int, _p=p) -> None:   # a bar per session, on a terminal only
            nonlocal bar
            if bar is None:
                bar = typer.progressbar(length=total, label=f"reading {_p.name}", file=sys.stderr)
                bar.__enter__()
            bar.update(1)

        try:
            r = import_path(store, p, fmt=fmt, replace=replace, progress=progress if show else None, align=align,
                            say=(lambda m: typer.echo(m, err=True)) if show else None)
        except AvdbError as exc:
            failed = exc
            break
        finally:
            if bar is not None:
                bar.__exit__(None, None, None)
        results.append(r)
        if not as_json:
            typer.echo(r.message)
    if as_json:
        _echo_json([r.__dict__ for r in results])
    if failed:
        raise failed


@app.command()
def info(db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Speakers, sessions, takes per split, phones, hours and frames.

    Example: avdb info --json
    """
    from avdb.store import open_store
    from avdb.store.corpus_ops import corpus_info

    store = open_store(db)
    with store.connect() as conn:
        d = corpus_info(conn)
    if as_json:
        d.pop("session_list")
        _echo_json(d)
        return
    t = d["takes"]
    typer.echo(f"store {store.path}")
    typer.echo(f"speakers {d['speakers']}  sessions {d['sessions']}  sentences {d['sentences']}")
    typer.echo(f"takes {t['total']} (train {t['train']}, validation {t['validation']}, test {t['test']}, "
               f"none {t['none']})  hours {d['hours']:.3f}")
    typer.echo(f"phones {d['phones']}  mfcc frames {d['mfcc_frames']}  fap frames {d['fap_frames']}")
    for s in d["session_list"]:
        typer.echo(f"  session {s['name']} (speaker {s['speaker']}, {s['format']}, {s['takes']} takes, "
                   f"{s['mocap_rate']:g} Hz, FAPU: {s['fapu_source']}, labels: {s['labels']})")
    inv = " ".join(f"{p}:{n}" for p, n in d["phone_inventory"].items())
    typer.echo(f"phone inventory: {inv}")


@app.command()
def split(scheme: str = typer.Option("paper", "--scheme", help="paper: reps 1..R-1 train, R validation."),
          test_sentences: Optional[int] = typer.Option(None, "--test-sentences",
                                                       help="Hold out N more whole sentences as test."),
          set_: List[str] = typer.Option([], "--set", help="TAKE=SPLIT (repeatable)."),
          db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Assign takes to train / validation / test.

    Example: avdb split --scheme paper --test-sentences 9
    """
    from avdb.store import open_store
    from avdb.store.corpus_ops import paper_split, set_split, split_counts

    if scheme != "paper":
        raise AvdbError(f"--scheme {scheme!r}: the only scheme is 'paper' (use --set for manual splits)")
    store = open_store(db)
    with store.begin() as conn:
        if set_:
            for item in set_:
                take, sep, sp = item.partition("=")
                if not sep:
                    raise AvdbError(f"--set {item!r}: write TAKE=SPLIT")
                set_split(conn, take, sp)
            counts = split_counts(conn)
        else:
            counts = paper_split(conn, test_sentences=test_sentences)
    if as_json:
        _echo_json(counts)
    else:
        typer.echo("takes: " + ", ".join(f"{k} {v}" for k, v in counts.items()))


@app.command()
def remove(session: str = typer.Argument(..., help="Session name (see avdb info)."),
           yes: bool = typer.Option(False, "--yes", help="Do not ask."), db: Optional[Path] = DbOpt):
    """Remove a session and everything derived from it, atomically.

    Example: avdb remove alice_01 --yes
    """
    from avdb.store import open_store
    from avdb.store.corpus_ops import remove_session

    if not yes:
        if not sys.stdin.isatty():
            raise AvdbError(f"removing session {session!r} needs confirmation: pass --yes")
        typer.confirm(f"Remove session {session!r} and all its takes?", abort=True)
    store = open_store(db)
    with store.begin() as conn:
        n = remove_session(conn, session)
    typer.echo(f"removed session {session!r} ({n} takes)")


@app.command()
def featurize(take: List[str] = typer.Option([], "--take", help="Only these takes' sessions."),
              db: Optional[Path] = DbOpt):
    """Recompute features from the sessions' source files (idempotent).

    Example: avdb featurize
    """
    from avdb.corpus.importer import refresh_features
    from avdb.store import open_store

    for line in refresh_features(open_store(db), takes=take or None):
        typer.echo(line)


def _select_cfg(method: str, alpha, candidates, smooth_ms=None):
    from avdb.config import replace
    from avdb.select.methods import method_config

    cfg = method_config(method)
    changes = {k: v for k, v in (("alpha", alpha), ("candidates", candidates), ("smooth_ms", smooth_ms))
               if v is not None}
    return replace(cfg, **changes) if changes else cfg


@app.command()
def synth(audio: Optional[Path] = typer.Argument(None, help="A new recording (any rate)."),
          labels: Optional[Path] = typer.Option(None, "--labels", help="Its phone TextGrid."),
          out: Optional[Path] = typer.Option(None, "-o", "--out", help="OUT.fap | OUT.csv | OUT.json"),
          split_: Optional[str] = typer.Option(None, "--split", help="validation | test: every take."),
          run: Optional[str] = typer.Option(None, "--run", help="Run name (default: the method)."),
          method: str = typer.Option("avdb", "--method", help="avdb (improved) | paper (Eq. 2-4 only)."),
          alpha: Optional[float] = typer.Option(None, "--alpha", help="Eq. 2 weight of the target cost."),
          candidates: Optional[int] = typer.Option(None, "--candidates", help="Candidates kept per target."),
          tier: str = typer.Option("phones", "--tier", help="Phone tier name in --labels."),
          text: Optional[str] = typer.Option(None, "--text", help="Without --labels: align this text."),
          db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Animate speech: one recording, or every take of a split (from training units only).

    Without --labels the corpus-trained aligner labels the audio (forced alignment with --text,
    phone recognition without).

    Examples: avdb synth hello.wav --labels hello.TextGrid -o hello.fap
              avdb synth --split test --run paper --method paper
    """
    from avdb.store import open_store

    cfg = _select_cfg(method, alpha, candidates)
    store = open_store(db)
    if split_:
        if audio is not None:
            raise AvdbError("give either AUDIO (with --labels) or --split, not both")
        from avdb.select.synth import synth_split

        r = synth_split(store, split_, run=run, cfg=cfg)
        msg = {"run": r.run, "split": split_, "takes": r.takes, "speech_s": round(r.speech_s, 2),
               "seconds": round(r.seconds, 3), "x_realtime": round(r.speech_s / max(r.seconds, 1e-9), 1),
               "backoff_targets": r.backoff_targets}
        if as_json:
            _echo_json(msg)
        else:
            typer.echo(f"run {r.run!r}: synthesized {r.takes} {split_} takes ({r.speech_s:.1f} s of speech) in "
                       f"{r.seconds:.2f} s ({msg['x_realtime']}x real time); "
                       f"{r.backoff_targets} targets used back-off")
        return
    if audio is None:
        raise AvdbError("give AUDIO.wav with --labels AUDIO.TextGrid, or --split validation|test")
    if out is None:
        raise AvdbError("-o OUT.fap|OUT.csv|OUT.json is needed")
    from avdb.select.output import write_stream
    from avdb.select.synth import synth_file

    phones = None
    if labels is None:
        from avdb.align.service import align_audio

        from avdb.errors import StoreError

        try:
            labelled = align_audio(store, audio, text=text)
            phones, mode = labelled.phones, labelled.mode
            for w in labelled.warnings:
                typer.echo(f"warning: {w}", err=True)
        except StoreError as exc:
            raise AvdbError(f"{audio}: no --labels given and {exc} (or pass --labels TEXTGRID)") from None
        if not as_json:
            typer.echo(f"no --labels: {'forced-aligned the --text' if mode == 'aligned' else 'recognized the phones'} "
                       f"with the corpus-trained aligner ({len(phones)} phones)")
    r = synth_file(store, audio, labels, cfg=cfg, tier=tier, phones=phones)
    write_stream(out, r, cfg, name=audio.stem)
    msg = {"out": str(out), "frames": len(r.times), "fps": cfg.fps, "targets": len(r.targets),
           "backoff_targets": r.backoff_targets, "resampled_from": r.source_rate if r.source_rate != 16000 else None}
    if as_json:
        _echo_json(msg)
    else:
        note = f" (audio resampled from {r.source_rate} Hz)" if msg["resampled_from"] else ""
        typer.echo(f"wrote {out}: {len(r.times)} frames at {cfg.fps:g} fps for {len(r.targets)} phones; "
                   f"{r.backoff_targets} phones the corpus lacks synthesized by back-off{note}")


@app.command()
def evaluate(run: Optional[str] = typer.Option(None, "--run", help="Run name (default: newest)."),
             sweep: Optional[str] = typer.Option(None, "--sweep", help="alpha=0,0.5,1 or candidates=10,30"),
             method: str = typer.Option("avdb", "--method", help="Method for --sweep."),
             ablation: bool = typer.Option(False, "--ablation", help="Score each lever of the avdb method."),
             labels: bool = typer.Option(False, "--labels", help="Score the aligner (needs avdb train-aligner)."),
             split_: Optional[str] = typer.Option(None, "--split", help="Split for --labels (default: test; "
                                                  "with --reference: every take)."),
             reference: Optional[Path] = typer.Option(None, "--reference", help="With --labels: score the store's "
                                                      "labels against the TextGrids in this folder."),
             session: Optional[str] = typer.Option(None, "--session", help="With --reference: only this session."),
             db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Per-FAP CC (Eq. 5) and RMSE of a run and the baselines on validation and test.

    Example: avdb evaluate --json ; avdb evaluate --sweep alpha=0,0.25,0.5,0.75,1
    """
    from avdb.evaluate.tables import cc_table
    from avdb.store import open_store

    store = open_store(db)
    if labels and reference is not None:
        from avdb.evaluate.labels import evaluate_reference

        res = evaluate_reference(store, reference, split=split_, session=session)
        if as_json:
            _echo_json(res)
        else:
            def line(r):
                return (f"{r['boundaries']} boundaries: {100 * r['within_20ms']:.1f}% within 20 ms, "
                        f"{100 * r['within_50ms']:.1f}% within 50 ms, mean error {r['mean_ms']:.1f} ms")
            typer.echo(f"{res['takes']} takes against {reference}: {line(res)}; "
                       f"{res['unmatched_phones']} of {res['reference_phones']} reference phones unmatched")
            for src, r in res["by_source"].items():
                typer.echo(f"  labels from {src}: {line(r)}")
        return
    if labels:
        from avdb.evaluate.labels import evaluate_labels

        res = evaluate_labels(store, split=split_ or "test", method=method)
        if as_json:
            _echo_json(res)
        else:
            typer.echo(f"{res['split']}: {res['takes']} takes, {res['boundaries']} boundaries: "
                       f"{100 * res['within_20ms']:.1f}% within 20 ms, {100 * res['within_50ms']:.1f}% within 50 ms; "
                       f"recognition phone error rate {100 * res['phone_error_rate']:.1f}%; "
                       f"forced alignment {res['aligner_x_realtime']}x, recognition "
                       f"{res['recognizer_x_realtime']}x real time")
            typer.echo("FAP CC from labels: " + ", ".join(f"{k} {v:.3f}" for k, v in res["cc"].items()))
        return
    if ablation:
        from avdb.evaluate.sweep import run_ablation

        res = run_ablation(store)
        if as_json:
            _echo_json(res)
        else:
            typer.echo(f"{'method':<28} validation  test")
            for name, r in res.items():
                typer.echo(f"{name:<28} {r['validation']:.3f}       {r['test']:.3f}")
        return
    if sweep:
        from avdb.evaluate.sweep import parse_sweep, run_sweep

        key, values = parse_sweep(sweep)
        res = run_sweep(store, key, values, method=method)
        if as_json:
            _echo_json(res)
        else:
            typer.echo(f"{key:>10}  validation  test")
            for row in res["points"]:
                typer.echo(f"{row['value']:>10}  {row['validation']:.3f}       {row['test']:.3f}")
        return
    from avdb.evaluate.run import evaluate_run

    res = evaluate_run(store, run)
    if as_json:
        res.pop("config", None)
        _echo_json(res)
    else:
        typer.echo(cc_table(res))


@app.command("train-aligner")
def train_aligner_(db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Train the phone aligner/recognizer (3-state HMMs, GMM emissions) on the training split.

    Example: avdb train-aligner
    """
    from avdb.align.service import train_aligner
    from avdb.store import open_store

    res = train_aligner(open_store(db))
    if as_json:
        _echo_json(res)
    else:
        typer.echo(f"trained aligner {res['name']!r}: {res['phones']} phones from {res['utterances']} "
                   f"utterances ({res['frames']} frames)")


@app.command()
def align(audio: Path = typer.Argument(..., help="A recording (any rate)."),
          out: Path = typer.Option(..., "-o", "--out", help="OUT.TextGrid"),
          text: Optional[str] = typer.Option(None, "--text", help="What is said (forced alignment)."),
          text_file: Optional[Path] = typer.Option(None, "--text-file", help="File holding the text."),
          db: Optional[Path] = DbOpt):
    """Label speech: forced alignment with text, free phone recognition without.

    Example: avdb align hello.wav --text "hello world" -o hello.TextGrid
    """
    from avdb.align.service import align_audio
    from avdb.corpus.audio import read_wav
    from avdb.corpus.labels import write_textgrid
    from avdb.store import open_store

    if text is not None and text_file is not None:
        raise AvdbError("give --text or --text-file, not both")
    if text_file is not None:
        try:
            text = text_file.read_text(encoding="utf-8")
        except OSError as exc:
            raise AvdbError(f"{text_file}: cannot read ({exc})") from None
    labelled = align_audio(open_store(db), audio, text=text)
    phones, words, mode = labelled
    for w in labelled.warnings:
        typer.echo(f"warning: {w}", err=True)
    tiers = {"phones": phones, **({"words": words} if words else {})}
    write_textgrid(out, tiers, xmax=read_wav(audio).duration_s)
    typer.echo(f"wrote {out}: {len(phones)} phones ({mode})")


@app.command("export-labels")
def export_labels_(out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
                   session: Optional[str] = typer.Option(None, "--session", help="Only this session (files go "
                                                         "straight into OUT; otherwise OUT/<session>/)."),
                   db: Optional[Path] = DbOpt, as_json: bool = JsonOpt):
    """Write the stored phone and word labels as TextGrids (inspect in Praat, re-import with --replace).

    Example: avdb export-labels --session bob_01 -o bob_01/
    """
    from avdb.align.export import export_labels
    from avdb.store import open_store

    res = export_labels(open_store(db), out, session=session)
    if as_json:
        _echo_json(res)
    else:
        for name, n in res["sessions"].items():
            typer.echo(f"wrote {n} TextGrids of session {name!r} to {out if session else Path(out) / name}")


@app.command()
def report(out: Path = typer.Option(..., "-o", "--out", help="Output folder."),
           run: Optional[str] = typer.Option(None, "--run", help="Run name (default: newest)."),
           db: Optional[Path] = DbOpt):
    """Write static HTML pages: corpus, CC tables, per-take plots and a lip player.

    Example: avdb report -o report/
    """
    from avdb.reports.render import render_report
    from avdb.store import open_store

    index = render_report(open_store(db), out, run=run)
    typer.echo(f"report written: {index}")


@app.command()
def demo(out: Path = typer.Option(Path("avdb-demo"), "--out", help="Folder for corpus, store and report."),
         sentences: int = typer.Option(40, "--sentences", help="Training sentences."),
         reps: int = typer.Option(5, "--reps", help="Repetitions per sentence."),
         test_sentences: int = typer.Option(9, "--test-sentences", help="Novel test sentences."),
         seed: int = typer.Option(0, "--seed", help="Random seed (same seed, same corpus)."),
         as_json: bool = JsonOpt):
    """The whole pipeline on the embedded demo talker: generate, import, split, synth, evaluate, report.

    Example: avdb demo --out avdb-demo --sentences 10 --reps 3
    """
    from avdb.pipeline import run_demo

    if sentences < 1 or reps < 2:
        raise AvdbError("--sentences must be >= 1 and --reps >= 2 (one repetition is kept for validation)")
    res = run_demo(out, sentences=sentences, reps=reps, test_sentences=test_sentences, seed=seed,
                   say=None if as_json else typer.echo)
    if as_json:
        _echo_json(res)


@app.command()
def bench(sizes: Optional[str] = typer.Option(None, "--sizes", help="Hours, e.g. 0.25,1,4"),
          full: bool = typer.Option(False, "--full", help="Add the 8-hour corpus."),
          out: Path = typer.Option(Path("avdb-bench"), "--out", help="Work folder."),
          as_json: bool = JsonOpt):
    """Speed and scale: import and synth x real time, brute-force ratio, peak RSS, CLI start.

    Example: avdb bench --sizes 0.25,1 --json
    """
    from avdb.bench import format_table, run_bench

    hours = [float(x) for x in sizes.split(",")] if sizes else [0.25, 1.0, 4.0] + ([8.0] if full else [])
    res = run_bench(hours, out, say=None if as_json else lambda m: typer.echo(m, err=True))
    if as_json:
        _echo_json(res)
    else:
        typer.echo(format_table(res))


def _click_errors():
    """(usage-error base, Exit, Abort) for typer, whether it vendors click or not."""
    base = getattr(getattr(typer, "exceptions", None), "TyperException", None)
    if base is None:  # older typer on plain click
        import click

        return click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort
    return base, typer.Exit, typer.Abort


def main() -> None:
    """Console entry point: one clear line and exit 1 for user errors."""
    usage, exit_, abort = _click_errors()
    try:
        app(standalone_mode=False)
    except AvdbError as exc:
        if STATE["debug"] or os.environ.get("AVDB_DEBUG"):
            raise
        typer.echo(f"error: {exc}", err=True)
        sys.exit(1)
    except abort:
        typer.echo("aborted", err=True)
        sys.exit(1)
    except exit_ as exc:
        sys.exit(getattr(exc, "exit_code", 0))
    except usage as exc:
        message = exc.format_message() if hasattr(exc, "format_message") else str(exc)
        if type(exc).__name__ == "NoArgsIsHelpError":
            typer.echo(message)
            sys.exit(0)
        ctx = getattr(exc, "ctx", None)
        hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
        typer.echo(f"error: {message}{hint}", err=True)
        sys.exit(1)


if __name__ == "__main__":
    main()
