"""The ``avdb`` command line: each command parses its options, calls one library function and
prints its result through :func:`_emit` (text, or one JSON object with ``--json``).

Errors of the project's own type (:class:`avdb.errors.AvdbError`) become one line on stderr
and exit code 1; ``--debug`` shows the traceback. Heavy modules are imported inside commands so
that ``avdb --help`` starts fast. How results read as text is in :mod:`avdb.show`.
"""

from __future__ import annotations

import contextlib
import json
import os
import sys
from collections.abc import Callable
from pathlib import Path

import typer

from avdb.config import LiveConfig, SelectConfig
from avdb.errors import AvdbError
from avdb.formats.suffixes import FPS_HELP, OUT_HELP, fps_option

app = typer.Typer(add_completion=False, no_args_is_help=True, rich_markup_mode=None,
                  pretty_exceptions_enable=False,
                  help="avdb: speech-driven face animation by audio-visual unit selection.\n\n"
                       "Example: avdb demo --out avdb-demo")

DbOpt = typer.Option(None, "--db", envvar="AVDB_DB", metavar="FILE", show_default=False,
                     help="Store file [default: ./avdb.duckdb, or $AVDB_DB].")
JsonOpt = typer.Option(False, "--json", help="Print one JSON object instead of text.")
RunOpt = typer.Option(None, "--run", metavar="NAME", help="Run name [default: the newest run of your own].")
AlignerOpt = typer.Option("auto", "--aligner", metavar="FRONT_END",
                          help="auto (the corpus aligner for the store's speakers, generic otherwise) | corpus | "
                               "generic (any English voice).")
LexiconOpt = typer.Option(None, "--lexicon", metavar="FILE",
                          help="Pronunciations for words the dictionaries lack: lines 'WORD PH1 PH2 ...' (ARPAbet).")
ForceOpt = typer.Option(False, "--force", help="Write labels the front end cannot vouch for (with a warning).")
FpsOpt = typer.Option(None, "--fps", metavar="N", show_default=False, help=FPS_HELP, callback=fps_option)
DirOpt = typer.Option(..., "-o", "--out", metavar="DIR", help="Output folder.")
_DEFAULT = SelectConfig()


def _version(value: bool) -> None:
    if value:
        from importlib.metadata import version

        typer.echo(f"avdb {version('avdb')}")
        raise typer.Exit()


@app.callback()
def _main(debug: bool = typer.Option(False, "--debug", help="Show tracebacks on errors."),
          version: bool = typer.Option(False, "--version", callback=_version, is_eager=True,
                                       help="Print the version and exit.")):
    """avdb: speech-driven face animation by audio-visual unit selection."""


def _emit(as_json: bool, data, text: str | Callable[[], str], *, warnings=()) -> None:
    """The one output path: ``data`` as JSON with ``--json``, else the text; warnings on stderr."""
    for w in warnings:
        typer.echo(f"warning: {w}", err=True)
    if as_json:
        typer.echo(json.dumps(data, indent=2, default=str))
    else:
        typer.echo(text() if callable(text) else text)


def _store(db: Path | None, *, create: bool = False):
    """The store at ``--db`` (made if ``create``); a context manager that closes it."""
    from avdb.store import init_store, open_store

    return init_store(db) if create else open_store(db)


@contextlib.contextmanager
def _bar(as_json: bool):
    """A progress bar on a terminal (none with --json or a pipe), its line finished at the end."""
    from avdb.progress import terminal_bar

    bar = terminal_bar(quiet=as_json)
    try:
        yield bar
    finally:
        if bar:
            bar.close()


@app.command(short_help="Create an empty store.")
def init(db: Path | None = DbOpt):
    """Create an empty store (idempotent).

    Example: avdb init --db corpus.duckdb
    """
    with _store(db, create=True) as store:
        typer.echo(f"store ready: {store.path}")


@app.command("import", short_help="Validate and import sessions.")
def import_(paths: list[Path] = typer.Argument(..., metavar="PATH...", help="Session folders, or corpus files/folders."),
            fmt: str = typer.Option("auto", "--format", metavar="FORMAT", help="auto | session | hprc | mocha | xrmb"),
            replace: bool = typer.Option(False, "--replace", help="Swap in changed sessions atomically."),
            align: bool = typer.Option(False, "--align", help="Label takes without a TextGrid from their text in "
                                       "takes.tsv (CMUdict + the session's lexicon.txt)."),
            aligner: str = typer.Option("auto", "--aligner", metavar="FRONT_END",
                                        help="With --align: auto / corpus (models trained on the session itself) "
                                             "| generic (the generic English front end)."),
            db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Validate and import sessions, one transaction each (features computed on the way).

    Corpus files (HPRC .mat, MOCHA .ema, XRMB .txy) are grouped by speaker: one session each.

    Example: avdb import sessions/alice_01 sessions/alice_02 ; avdb import sessions/bob_01 --align
    """
    from avdb.importer import import_paths

    results = []
    say = None if as_json else (lambda m: typer.echo(m, err=True))
    with _bar(as_json) as bar, _store(db, create=True) as store:
        try:
            for r in import_paths(store, paths, fmt=fmt, replace=replace, progress=bar, align=align, say=say,
                                  aligner=aligner):
                results.append(r)
                if bar:
                    bar.close()
                if not as_json:
                    typer.echo(r.message)
        finally:
            if as_json:
                _emit(True, [r.__dict__ for r in results], "")


@app.command(short_help="Corpus statistics of the store.")
def info(db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Speakers, sessions, takes per split, phones, hours and frames.

    Example: avdb info --json
    """
    from avdb import show
    from avdb.store.summary import corpus_info

    with _store(db) as store, store.read() as duck:     # plain DuckDB: no SQLAlchemy
        d = corpus_info(duck)
    _emit(as_json, {k: v for k, v in d.items() if k != "session_list"}, lambda: show.info(d, store.path))


@app.command(short_help="Assign takes to train / validation / test.")
def split(scheme: str = typer.Option("paper", "--scheme", metavar="SCHEME",
                                     help="paper: repetitions 1..R-1 train, R validation."),
          test_sentences: int | None = typer.Option(None, "--test-sentences", metavar="N",
                                                    help="Whole sentences held out as test, in all (those already "
                                                         "marked test count) [default: keep as marked]."),
          set_: list[str] = typer.Option([], "--set", metavar="TAKE=SPLIT", help="Set one take's split (repeatable)."),
          db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Assign takes to train / validation / test.

    Example: avdb split --scheme paper --test-sentences 9
    """
    from avdb import show
    from avdb.calibration import refresh_calibration
    from avdb.store.splits import assign_splits

    with _store(db) as store, store.write() as duck:      # plain DuckDB: no SQLAlchemy
        counts = assign_splits(duck, scheme=scheme, test_sentences=test_sentences, assignments=set_)
        refresh_calibration(duck)                          # the ARKit calibration of the new training split
    _emit(as_json, counts, lambda: show.split_counts(counts))


@app.command(short_help="Remove a session and all derived from it.")
def remove(session: str = typer.Argument(..., metavar="SESSION", help="Session name (see avdb info)."),
           yes: bool = typer.Option(False, "--yes", help="Do not ask."), db: Path | None = DbOpt):
    """Remove a session and everything derived from it, atomically.

    Example: avdb remove alice_01 --yes
    """
    from avdb.store.corpus_ops import remove_session
    from avdb.wording import plural

    if not yes:
        if not sys.stdin.isatty():
            raise AvdbError(f"removing session {session!r} needs confirmation: pass --yes")
        typer.confirm(f"Remove session {session!r} and all its takes?", abort=True)
    with _store(db) as store, store.begin() as conn:
        n = remove_session(conn, session)
    typer.echo(f"removed session {session!r} ({plural(n, 'take')})")


@app.command(short_help="Recompute features from the source files.")
def featurize(take: list[str] = typer.Option([], "--take", metavar="TAKE", help="Only these takes' sessions."),
              db: Path | None = DbOpt):
    """Recompute features from the sessions' source files (idempotent).

    Example: avdb featurize
    """
    from avdb.importer import refresh_features

    with _store(db) as store:
        typer.echo("\n".join(refresh_features(store, takes=take or None)) or "no sessions to featurize")


@app.command(short_help="Animate speech: a recording, or a split.")
def synth(audio: Path | None = typer.Argument(None, metavar="AUDIO", help="A recording, a folder of them, or a TSV manifest."),
          labels: Path | None = typer.Option(None, "--labels", metavar="TEXTGRID", help="Its phone TextGrid."),
          out: Path | None = typer.Option(None, "-o", "--out", metavar="FILE", help=OUT_HELP),
          fps: float | None = FpsOpt,
          split_: str | None = typer.Option(None, "--split", metavar="SPLIT", help="validation | test: every take."),
          run: str | None = typer.Option(None, "--run", metavar="NAME", help="Run name [default: the method]."),
          method: str = typer.Option("avdb", "--method", metavar="METHOD", help="avdb (improved) | paper (Eq. 2-4 only)."),
          alpha: float | None = typer.Option(None, "--alpha", metavar="A", show_default=False,
                                             help=f"Eq. 2 weight of the target cost [default: {_DEFAULT.alpha}]."),
          candidates: int | None = typer.Option(None, "--candidates", metavar="K", show_default=False,
                                                help=f"Candidates kept per target [default: {_DEFAULT.candidates}]."),
          tier: str = typer.Option("phones", "--tier", metavar="TIER", help="Phone tier name in --labels."),
          text: str | None = typer.Option(None, "--text", metavar="TEXT", help="Without --labels: align this text."),
          fmt: str | None = typer.Option(None, "--format", metavar="SUFFIXES",
                                         help="Folder/manifest input: output suffixes, e.g. fap,csv [default: fap]."),
          workers: int = typer.Option(1, "--workers", metavar="N", help="Folder/manifest input: local processes."),
          dask: str | None = typer.Option(None, "--dask", metavar="ADDRESS",
                                          help="Folder/manifest input: a Dask scheduler tcp://HOST:PORT, or local."),
          speaker: str | None = typer.Option(None, "--speaker", metavar="NAME",
                                             help="Units of NAME only, or all [default: a take's own speaker "
                                                  "for --split, every speaker for recordings]."),
          aligner: str = AlignerOpt, lexicon: Path | None = LexiconOpt, force: bool = ForceOpt,
          db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Animate speech: one recording, a folder or TSV manifest of them, or every take of a split.

    Without --labels a front end labels the audio (forced alignment with --text, recognition
    without): the corpus aligner for the store's own speakers, the generic English one for any
    other voice (--aligner auto). Labels it cannot vouch for are refused (--force writes them).

    Examples: avdb synth hello.wav --labels hello.TextGrid -o hello.fap
              avdb synth recordings/ -o animations/ --format fap,csv --workers 2
              avdb synth --split test --run paper --method paper
    """
    if "numpy" not in sys.modules:      # before numpy loads: idle OpenBLAS threads spin 0.2 s of a cold
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")   # one-file synth (selection's matrices are small)
    from avdb.select.methods import method_config
    from avdb.synthesis.command import synthesize

    method_config(method)      # an unknown --method fails before the store is opened
    with _bar(as_json) as bar, _store(db) as store:
        r = synthesize(store, audio, out, labels=labels, text=text, tier=tier, split=split_, run=run, method=method,
                       alpha=alpha, candidates=candidates, fps=fps, formats=fmt, workers=workers, dask=dask,
                       speaker=speaker, progress=bar, aligner=aligner, lexicon=lexicon, force=force)
    _emit(as_json, r.to_json(), r.to_text, warnings=r.warnings)
    r.raise_for_failures()


@app.command(short_help="Score a run per FAP beside the baselines.")
def evaluate(run: str | None = RunOpt,
             sweep: str | None = typer.Option(None, "--sweep", metavar="KEY=V1,V2",
                                              help="Sweep one setting, e.g. alpha=0,0.5,1 or candidates=10,30."),
             method: str | None = typer.Option(None, "--method", metavar="METHOD", show_default=False,
                                               help="Method for --sweep and --labels: avdb | paper [default: avdb]."),
             ablation: bool = typer.Option(False, "--ablation", help="Score each lever of the avdb method."),
             labels: bool = typer.Option(False, "--labels", help="Score the aligner (needs avdb train-aligner)."),
             split_: str | None = typer.Option(None, "--split", metavar="SPLIT",
                                               help="Split for --labels [default: test; with --reference: all]."),
             reference: Path | None = typer.Option(None, "--reference", metavar="DIR",
                                                   help="With --labels: score the store's labels against these TextGrids."),
             session: str | None = typer.Option(None, "--session", metavar="NAME", help="With --reference: one session."),
             db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Per-FAP CC (the paper's Eq. 5) and RMSE of a run and the baselines on validation and test.

    --sweep, --ablation and --labels score other things instead (see their help).

    Example: avdb evaluate --json ; avdb evaluate --sweep alpha=0,0.25,0.5,0.75,1
    """
    from avdb.evaluate.modes import evaluate as evaluate_mode

    with _bar(as_json) as bar, _store(db) as store:
        data, text = evaluate_mode(store, run=run, sweep=sweep, method=method, ablation=ablation, labels=labels,
                                   split=split_, reference=reference, session=session, progress=bar)
    _emit(as_json, data, text, warnings=data.get("warnings", ()) if isinstance(data, dict) else ())


@app.command(short_help="Tune the avdb method's levers on the validation split.")
def tune(rounds: int = typer.Option(2, "--rounds", metavar="N", help="Coordinate-search rounds (each tries every lever)."),
         db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Choose the avdb method's levers on the validation split only (the test split is never
    read); store them as this store's default avdb configuration, which `avdb synth` uses and
    `avdb report` shows. `--method paper` is never tuned.

    Example: avdb tune ; avdb synth --split test --run tuned
    """
    from avdb import show
    from avdb.evaluate.tune import tune as tune_store

    if rounds < 1:
        raise AvdbError("--rounds must be at least 1")
    with _store(db) as store:
        res = tune_store(store, rounds=rounds)
    _emit(as_json, res, lambda: show.tune(res))


@app.command("train-aligner", short_help="Train the phone aligner on the training split.")
def train_aligner_(db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Train the phone aligner/recognizer (3-state HMMs, GMM emissions) on the training split.

    Example: avdb train-aligner
    """
    from avdb.align.service import train_aligner

    with _bar(as_json) as bar, _store(db) as store:
        res = train_aligner(store, progress=bar)
    _emit(as_json, res, lambda: f"trained aligner {res['name']!r}: {res['phones']} phones from "
                                f"{res['utterances']} utterances ({res['frames']} frames)")


@app.command(short_help="Label speech with phones (forced alignment).")
def align(audio: Path = typer.Argument(..., metavar="AUDIO", help="A recording (any rate)."),
          out: Path = typer.Option(..., "-o", "--out", metavar="FILE", help="OUT.TextGrid"),
          text: str | None = typer.Option(None, "--text", metavar="TEXT", help="What is said (forced alignment)."),
          text_file: Path | None = typer.Option(None, "--text-file", metavar="FILE", help="File holding the text."),
          aligner: str = AlignerOpt, lexicon: Path | None = LexiconOpt, force: bool = ForceOpt,
          db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Label speech: forced alignment with text, recognition without.

    The corpus aligner labels the store's own speakers, the generic English front end any other
    voice (--aligner auto); labels it cannot vouch for are refused (--force writes them).

    Example: avdb align hello.wav --text "hello world" -o hello.TextGrid
    """
    from avdb.synthesis.labelling import label_to_textgrid

    with _store(db) as store:
        r = label_to_textgrid(store, audio, out, text=text, text_file=text_file, choice=aligner, lexicon=lexicon,
                              force=force)
    _emit(as_json, r, f"wrote {out}: {r['phones']} phones; {r['text']}", warnings=r["warnings"])


@app.command("export-labels", short_help="Write the stored labels as TextGrids.")
def export_labels_(out: Path = DirOpt,
                   session: str | None = typer.Option(None, "--session", metavar="NAME",
                                                      help="Only this session (files straight into DIR)."),
                   db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Write the stored phone and word labels as TextGrids (inspect in Praat, re-import with --replace).

    Example: avdb export-labels --session bob_01 -o bob_01/
    """
    from avdb import show
    from avdb.align.export import export_labels

    with _store(db) as store:
        res = export_labels(store, out, session=session)
    _emit(as_json, res, lambda: show.exported_labels(res, out, session))


@app.command(short_help="Write the HTML report with the lip player.")
def report(out: Path = DirOpt, run: str | None = RunOpt, db: Path | None = DbOpt):
    """Write static HTML pages: corpus, CC tables, per-take plots and a lip player.

    Example: avdb report -o report/
    """
    from avdb.reports.render import render_report

    with _store(db) as store:
        typer.echo(f"report written: {render_report(store, out, run=run)}")


@app.command(short_help="Write a stored run's takes in any export format.")
def export(run: str = typer.Option(..., "--run", metavar="NAME", help="Stored run name."),
           take: str | None = typer.Option(None, "--take", metavar="TAKE", help="Only this take [default: every take]."),
           out: Path = typer.Option(..., "-o", "--out", metavar="FILE", help=OUT_HELP), fps: float | None = FpsOpt,
           db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Write a stored run's takes as FAPs, ARKit weights, mouth cues, visemes, glTF or video.

    Without --take every take goes beside FILE as <stem>_<take><suffix>.

    Example: avdb export --run paper --take s001_r3 -o s001_r3.arkit.csv
    """
    from avdb.exports import export_run, export_text

    with _store(db) as store:
        res = export_run(store, run, out, take=take, fps=fps)
    _emit(as_json, res, lambda: export_text(res))


@app.command(short_help="Read-only SQL query of the store.")
def sql(query: str = typer.Argument(..., metavar="QUERY", help="One SQL statement (DuckDB dialect)."),
        as_csv: bool = typer.Option(False, "--csv", help="Print CSV (header + rows)."),
        db: Path | None = DbOpt, as_json: bool = typer.Option(False, "--json", help="Print a list of row objects.")):
    """Query the store read-only; its tables are public (sessions, takes, phones, fap_frames, ...).

    Example: avdb sql "SELECT phone, count(*) AS n FROM phones GROUP BY 1 ORDER BY 2 DESC" --json
    """
    from avdb import show
    from avdb.store.query import read_only_query

    if as_csv and as_json:
        raise AvdbError("give --csv or --json, not both")
    columns, rows = read_only_query(db, query)
    text = (lambda: show.sql_csv(columns, rows)) if as_csv else (lambda: show.sql_rows(columns, rows))
    _emit(as_json, [dict(zip(columns, r)) for r in rows], text)


@app.command(short_help="The whole pipeline on the demo talker.")
def demo(out: Path = typer.Option(Path("avdb-demo"), "--out", metavar="DIR", help="Folder for corpus, store and report."),
         sentences: int = typer.Option(40, "--sentences", metavar="N", help="Training sentences."),
         reps: int = typer.Option(5, "--reps", metavar="R", help="Repetitions per sentence."),
         test_sentences: int = typer.Option(9, "--test-sentences", metavar="N", help="Novel test sentences."),
         seed: int = typer.Option(0, "--seed", metavar="S", help="Random seed (same seed, same corpus)."),
         as_json: bool = JsonOpt):
    """The whole pipeline on the embedded demo talker: generate, import, split, synth, evaluate, report.

    Example: avdb demo --out avdb-demo --sentences 10 --reps 3
    """
    from avdb.pipeline import run_demo

    with _bar(as_json) as bar:
        res = run_demo(out, sentences=sentences, reps=reps, test_sentences=test_sentences, seed=seed,
                       say=None if as_json else typer.echo, progress=bar)
    if as_json:
        _emit(True, res, "")


@app.command(short_help="Speed and scale benchmark.")
def bench(sizes: str | None = typer.Option(None, "--sizes", metavar="H1,H2", help="Corpus hours [default: 0.25,1,4]."),
          full: bool = typer.Option(False, "--full", help="Add the 8-hour corpus."),
          out: Path = typer.Option(Path("avdb-bench"), "--out", metavar="DIR", help="Work folder."),
          as_json: bool = JsonOpt):
    """Speed and scale: import and synth x real time, brute-force ratio, peak RSS, CLI start.

    Example: avdb bench --sizes 0.25,1 --json
    """
    from avdb.bench import format_table, parse_sizes, run_bench

    res = run_bench(parse_sizes(sizes, full=full), out, say=None if as_json else lambda m: typer.echo(m, err=True))
    _emit(as_json, res, lambda: format_table(res))


# ---- live: online synthesis (DESIGN §14) ---------------------------------------------------------

@app.command(short_help="Lip sync while the audio arrives, into JSON lines, VMC or Live Link.")
def stream(input_: str = typer.Argument(..., metavar="INPUT",
                                        help="A WAV, - for 16 kHz s16le PCM on standard input, or mic[:DEVICE]."),
           to: str = typer.Option(..., "--to", metavar="TARGET",
                                  help="jsonl:PATH | jsonl:- | osc://HOST:PORT (VMC) | livelink://HOST:PORT."),
           lookahead_ms: float = typer.Option(100.0, "--lookahead-ms", metavar="MS",
                                              help="Audio heard after a frame before it is decided."),
           fps: float = typer.Option(60.0, "--fps", metavar="N", help="Frames per second of audio."),
           no_pace: bool = typer.Option(False, "--no-pace", help="Read a WAV as fast as possible, not at real time."),
           subject: str = typer.Option("avdb", "--subject", metavar="NAME", help="Live Link subject name."),
           aligner: str = typer.Option("auto", "--aligner", metavar="KIND",
                                       help="auto | corpus (the store's aligner) | generic (pocketsphinx)."),
           method: str = typer.Option("avdb", "--method", metavar="METHOD", help="avdb (improved) | paper."),
           db: Path | None = DbOpt, as_json: bool = JsonOpt):
    """Synthesize while the audio arrives: each frame is decided once --lookahead-ms of later audio is in,
    and sent at --fps; the stream ends with latency percentiles, dropped frames and the real-time factor.

    Examples: avdb stream hello.wav --to osc://127.0.0.1:39539
              arecord -r 16000 -f S16_LE -c 1 -t raw | avdb stream - --to livelink://127.0.0.1:11111
              avdb stream hello.wav --to jsonl:hello.jsonl --no-pace
    """
    from avdb.live.stream import stream as run
    from avdb.select.methods import method_config

    method_config(method)
    to_stdout = to.strip() == "jsonl:-"
    say = (lambda m: typer.echo(m, err=True))
    with _store(db) as store:
        r = run(store, input_, to, lookahead_ms=lookahead_ms, fps=fps, pace=not no_pace, subject=subject,
                aligner=aligner, method=method, say=say)
    if as_json:
        typer.echo(json.dumps(r.to_json(), indent=2), err=to_stdout)
    else:
        typer.echo(r.to_text(), err=to_stdout)


@app.command(short_help="Serve the live page: the microphone animates a face in the browser.")
def live(port: int = typer.Option(8765, "--port", metavar="PORT", help="Port of the page and its WebSocket."),
         host: str = typer.Option("127.0.0.1", "--host", metavar="HOST",
                                  help="Address to listen on (another than 127.0.0.1 only when you mean it)."),
         lookahead_ms: float = typer.Option(100.0, "--lookahead-ms", metavar="MS",
                                            help="Audio heard after a frame before it is decided."),
         fps: float = typer.Option(60.0, "--fps", metavar="N", help="Frames per second of audio."),
         aligner: str = typer.Option("auto", "--aligner", metavar="KIND", help="auto | corpus | generic."),
         max_sessions: int = typer.Option(LiveConfig.max_sessions, "--max-sessions", metavar="N",
                                          help="Sessions served at once; more connections are refused (1013)."),
         workers: int = typer.Option(0, "--workers", metavar="N",
                                     help="Engine processes the sessions are split between (0: one per core, "
                                          "up to the session limit; 1: the server's own process)."),
         db: Path | None = DbOpt):
    """Serve one page and one WebSocket endpoint: the page sends the microphone as 16 kHz s16le PCM and
    draws the face from the frames the server answers, with the latency shown. Ctrl-C stops it.

    Example: avdb live --db corpus.duckdb   (then open http://127.0.0.1:8765/)
    """
    from avdb.live.server import serve

    with _store(db) as store:
        serve(store, host=host, port=port, lookahead_ms=lookahead_ms, fps=fps, aligner=aligner, workers=workers,
              max_sessions=max_sessions, say=lambda m: typer.echo(m, err=True))


INTERRUPTED = 130                 # the shell's exit status of a command stopped by Ctrl-C (128 + SIGINT)
TERMINATED = 143                  # … and by SIGTERM (128 + SIGTERM): a service manager's or `timeout`'s stop


class _Stop:
    """Which signal ended the command (None: none did)."""

    signum: int | None = None


@contextlib.contextmanager
def _sigterm_as_ctrl_c():
    """SIGTERM (a service manager's, ``timeout``'s or a CI runner's stop) unwinds the command as
    Ctrl-C does: open transactions roll back, half-written outputs are removed, worker processes
    are shut down (killed outright they were left running), a stream closes its target. A second
    SIGTERM while that runs is ignored, so the clean-up finishes. Yields what stopped it."""
    import signal

    stop = _Stop()

    def interrupt(signum, frame):
        if stop.signum is None:
            stop.signum = signum
            raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:                  # not the main thread: leave SIGTERM as it is
        yield stop
        return
    try:
        yield stop
    finally:
        signal.signal(signal.SIGTERM, previous)


def main(argv: list[str] | None = None) -> None:
    """Console entry point: one clear line on stderr and exit 1 for user errors; Ctrl-C and SIGTERM
    stop a command cleanly (exit 130 and 143, as a shell reports them)."""
    import signal

    from typer.exceptions import Abort, Exit, TyperException

    argv = sys.argv[1:] if argv is None else argv
    debug = "--debug" in argv[: next((i for i, a in enumerate(argv) if not a.startswith("-")), len(argv))]
    with _sigterm_as_ctrl_c() as stop:
        try:
            code = app(args=argv, prog_name="avdb", standalone_mode=False)
        except AvdbError as exc:
            if debug or os.environ.get("AVDB_DEBUG"):
                raise
            typer.echo(f"error: {exc}", err=True)
            sys.exit(1)
        except Abort:
            typer.echo("aborted", err=True)
            sys.exit(1)
        except Exit as exc:
            sys.exit(exc.exit_code)
        except TyperException as exc:
            if type(exc).__name__ == "NoArgsIsHelpError":
                typer.echo(exc.format_message())
                sys.exit(0)
            ctx = getattr(exc, "ctx", None)
            hint = f" (see `{ctx.command_path} --help`)" if ctx is not None else ""
            typer.echo(f"error: {exc.format_message()}{hint}", err=True)
            sys.exit(1)
    if stop.signum == signal.SIGTERM:   # typer hands an interrupt back as 130 outside standalone mode
        typer.echo("avdb: stopped by SIGTERM", err=True)
        sys.exit(TERMINATED)
    if code == INTERRUPTED:
        typer.echo("avdb: interrupted", err=True)
        sys.exit(INTERRUPTED)
