"""``avdb bench``: speed and scale on demo corpora of growing size (DESIGN.md §9).

Stages:
  generate — demo sessions of about 0.25 h each (cached in the work folder, 2 processes)
  per size, in a fresh child process (so that peak RSS is that size's own):
    warm-up  — import a small session and synthesize once (librosa/numba compiled, caches warm)
    import   — import + featurize every session of the size into a new store, timed
    synth    — the test takes, warm, in process (pre-filter, selection, store writes), timed (wall and CPU)
    brute    — the same with pre-filter and candidate limit off, on a few test takes
    cold     — ``avdb synth one.wav --labels one.TextGrid -o one.fap`` in fresh processes (median of 3)
    batch    — one ``avdb synth MANIFEST -o OUT`` over ≤ 1 h of the size's recordings, with their
               TextGrids, then with their transcripts (forced alignment by an aligner trained once)
  cli      — cold start of ``avdb --help``; cold ``avdb info`` and ``avdb split`` on the largest store
  labels   — on the default demo talker: ``avdb import --align`` without its TextGrids, ``train-aligner``
Targets (DESIGN §9): import ≥ 300× real time; synth ≥ 1000× real time at 1 h, growing ≤ 2× from
1 h to 8 h; peak RSS ≤ 1.5 GB at 8 h; ``avdb --help`` ≤ 0.5 s; cold one-file synth ≤ 1.0 s at 1 h;
cold info / split ≤ 0.5 s; batch of 1 h ≤ 15 s with labels, ≤ 60 s with transcripts.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

from avdb.errors import AvdbError

SESSION_HOURS = 0.25
SESSION_SENTENCES, SESSION_REPS, SESSION_TESTS = 40, 5, 6
BRUTE_TAKES = 1


def session_config(k: int):
    from avdb.corpus.demo import DemoConfig

    return DemoConfig(sentences=SESSION_SENTENCES, reps=SESSION_REPS, test_sentences=SESSION_TESTS,
                      seed=1000 + k, speaker="bench", session=f"bench{k:02d}", sentence_prefix=f"b{k:02d}")


def _generate(args) -> str:
    from avdb.corpus.demo import generate_corpus
    from avdb.corpus.demo.generate import GENERATOR_VERSION

    k, root = args
    folder = Path(root) / f"bench{k:02d}"
    done = folder / ".complete"
    stamp = f"{GENERATOR_VERSION} {session_config(k)}"
    if not done.exists() or done.read_text() != stamp:
        generate_corpus(root, session_config(k), workers=1)     # the sessions are the parallel work
        done.write_text(stamp)
    return str(folder)


def generate_sessions(n: int, root: Path) -> list[str]:
    from concurrent.futures import ProcessPoolExecutor

    root.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(max_workers=2) as pool:
        return list(pool.map(_generate, [(k, str(root)) for k in range(n)]))


def peak_rss_mb() -> float:
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def measure_size(hours: float, sessions: list[str], work: Path) -> dict:
    """One size, in this process: import, synth warm, brute force, peak RSS; then, with the store
    closed, cold one-file synth and batch synthesis as the user runs them (fresh processes)."""
    from avdb.config import replace
    from avdb.importer import import_path
    from avdb.select.lockstep import select_batch
    from avdb.select.methods import method_config
    from avdb.store import corpus_io, init_store
    from avdb.store.corpus_ops import paper_split
    from avdb.synthesis.synthesizer import Synthesizer, split_items

    warm = init_store(work / "warmup.duckdb")
    import_path(warm, sessions[0], replace=True)
    warm.close()
    db = work / f"bench-{hours:g}h.duckdb"
    for p in (db, Path(str(db) + ".wal")):
        p.unlink(missing_ok=True)
    shutil.rmtree(Path(str(db) + ".cache"), ignore_errors=True)
    store = init_store(db)
    t0 = time.perf_counter()
    for s in sessions:
        import_path(store, s)
    import_s = time.perf_counter() - t0
    with store.begin() as conn:
        paper_split(conn)
        speech_total, n_takes = corpus_io.speech_totals(conn)
    cfg = method_config("avdb")
    synth = Synthesizer(store, cfg)
    t0 = time.perf_counter()
    synth.split("test", run="bench")             # warm-up: selector built (and cached beside the store)
    build_s = time.perf_counter() - t0
    t0, c0 = time.perf_counter(), time.process_time()
    r = synth.split("test", run="bench")
    synth_s, synth_cpu_s = time.perf_counter() - t0, time.process_time() - c0
    rss = peak_rss_mb()            # import + warm synth; brute force (a bench-only mode) comes after
    brute = Synthesizer(store, replace(cfg, brute_force=True), persist=False)
    with store.connect() as conn:
        items = split_items(conn, "test")[:BRUTE_TAKES]
    sel = brute.selector()
    t0 = time.perf_counter()
    select_batch(sel, [it.targets for it in items], [it.times for it in items])
    brute_s = time.perf_counter() - t0
    brute_speech = float(sum(it.targets.end_s[-1] - it.targets.start_s[0] for it in items))
    rss_brute = peak_rss_mb()
    one = _one_test_take(store)
    _copy_aligner(work, store, sessions[0])
    store.close()
    del synth, brute, sel
    batch_in = sessions[:max(1, round(1.0 / SESSION_HOURS))]              # at most 1 h of input audio
    batch = _batch_run(db, batch_in, work / "batch-out", text=False)
    aligned = _batch_run(db, batch_in, work / "batch-out-aligned", text=True)
    return {"hours": round(speech_total / 3600.0, 3), "takes": n_takes, "import_s": round(import_s, 2),
            "import_x_realtime": round(speech_total / import_s, 1),
            "selector_build_s": round(build_s - synth_s, 2),
            "synth_speech_s": round(r.speech_s, 1), "synth_s": round(synth_s, 4), "synth_cpu_s": round(synth_cpu_s, 4),
            "synth_s_per_speech_s": round(synth_s / r.speech_s, 6),
            "synth_x_realtime": round(r.speech_s / synth_s, 1),
            "brute_force_x_realtime": round(brute_speech / brute_s, 1),
            "prefilter_speedup": round((r.speech_s / synth_s) / (brute_speech / brute_s), 1),
            "peak_rss_mb": round(rss, 1), "peak_rss_with_brute_force_mb": round(rss_brute, 1),
            "cold_synth_s": cold_synth_seconds(db, *one, work),
            "cold_voice_synth_s": cold_voice_synth_seconds(db, work),
            "batch_speech_s": batch["speech_s"], "batch_s": batch["seconds"], "batch_cpu_s": batch["cpu_s"],
            "batch_x_realtime": batch["x_realtime"],
            "batch_aligned_s": aligned["seconds"], "batch_aligned_x_realtime": aligned["x_realtime"]}


def _one_test_take(store) -> tuple[str, str]:
    """(WAV, TextGrid) of the test take closest to 4 s (the new user's 3.8 s recording)."""
    from avdb.store import corpus_io

    with store.connect() as conn:
        path = corpus_io.take_nearest(conn, "test", 4.0)
    if path is None:
        raise AvdbError("bench: the store has no test takes — run `avdb split` first")
    return str(path), str(Path(path).with_suffix(".TextGrid"))


def _copy_aligner(work: Path, store, session: str) -> None:
    """An aligner for the transcript batch: trained once on the first session, copied in."""
    from avdb.align.service import train_aligner
    from avdb.importer import import_path
    from avdb.store import aligner_io, init_store
    from avdb.store.corpus_ops import paper_split

    path = work / "aligner.duckdb"
    al = init_store(path)
    with al.connect() as conn:
        row = aligner_io.first_aligner(conn)
    if row is None:
        import_path(al, session, replace=True)
        with al.begin() as conn:
            paper_split(conn)
        train_aligner(al)
        with al.connect() as conn:
            row = aligner_io.first_aligner(conn)
    al.close()
    assert row is not None                  # train_aligner stored one
    with store.begin() as conn:
        aligner_io.replace_aligners(conn, row)


def cold_synth_seconds(db: Path, wav: str, textgrid: str, work: Path, repeat: int = 3) -> float:
    """Wall time of ``avdb synth one.wav --labels one.TextGrid -o one.fap`` in a fresh process, from
    start to exit (median of ``repeat``; the selector cache exists, as after any earlier command)."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "avdb", "synth", wav, "--labels", textgrid, "-o",
                        str(work / "one.fap"), "--db", str(db)], capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    return round(sorted(times)[len(times) // 2], 3)


def _batch_run(db: Path, sessions: list[str], out: Path, *, text: bool) -> dict:
    """One ``avdb synth MANIFEST -o OUT`` process over the sessions' recordings: with their
    TextGrids, or (``text``) with their takes.tsv transcripts (forced alignment first)."""
    import csv

    out.mkdir(parents=True, exist_ok=True)
    manifest = out / "manifest.tsv"
    rows = [("audio", "text", "out") if text else ("audio", "labels", "out")]
    for sess in sessions:
        with open(Path(sess) / "takes.tsv", encoding="utf-8", newline="") as f:
            said = {r["take"]: r["text"] for r in csv.DictReader(f, delimiter="\t")}
        for wav in sorted(Path(sess).resolve().glob("*.wav")):
            if text and not said.get(wav.stem):
                continue
            name = f"{wav.parent.name}/{wav.stem}"           # sessions share take names (neutral)
            rows.append((str(wav), said[wav.stem], name) if text else (str(wav), str(wav.with_suffix(".TextGrid")), name))
    manifest.write_text("\n".join("\t".join(r) for r in rows) + "\n", encoding="utf-8")
    import resource

    t0, c0 = time.perf_counter(), resource.getrusage(resource.RUSAGE_CHILDREN)
    r = subprocess.run([sys.executable, "-m", "avdb", "synth", str(manifest), "-o", str(out), "--db", str(db),
                        "--json"], capture_output=True, text=True)
    seconds, c1 = time.perf_counter() - t0, resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (c1.ru_utime + c1.ru_stime) - (c0.ru_utime + c0.ru_stime)
    if r.returncode != 0:
        raise RuntimeError(f"batch synthesis failed:\n{r.stderr[-2000:]}")
    res = json.loads(r.stdout)
    return {"speech_s": res["speech_s"], "seconds": round(seconds, 2), "cpu_s": round(cpu, 2),
            "x_realtime": round(res["speech_s"] / seconds, 1)}


def cli_help_seconds(repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "avdb", "--help"], capture_output=True, check=True)
        best = min(best, time.perf_counter() - t0)
    return round(best, 3)


def cold_command_seconds(args: list[str], repeat: int = 3) -> float:
    """Median wall time of ``avdb ARGS`` in a fresh process."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "avdb", *args], capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    return round(sorted(times)[len(times) // 2], 3)


def self_labelling(work: Path, *, say: Callable[[str], None] = lambda _m: None) -> dict:
    """``avdb import DIR --align`` on the default demo talker without its TextGrids, and
    ``avdb train-aligner`` on the demo imported with them and split, each timed as a user runs it
    (a fresh process, start-up included); the self-labels are scored against the generator's
    TextGrids (the one boundary rule). Targets: ≥ 20× real time, ≤ 20 s."""
    from avdb.corpus.demo import DemoConfig, generate_corpus
    from avdb.corpus.demo.generate import GENERATOR_VERSION
    from avdb.evaluate.labels import evaluate_reference
    from avdb.store import init_store

    folder, done = work / "demo" / DemoConfig().session, work / "demo" / ".complete"
    if not done.exists() or done.read_text() != f"{GENERATOR_VERSION} {DemoConfig()}":
        generate_corpus(work / "demo", DemoConfig())
        done.write_text(f"{GENERATOR_VERSION} {DemoConfig()}")
    text_only = work / "demo-text" / folder.name
    shutil.rmtree(text_only.parent, ignore_errors=True)
    text_only.mkdir(parents=True)
    for p in folder.iterdir():
        if p.suffix != ".TextGrid" and not p.name.endswith(".faps.csv"):
            shutil.copy(p, text_only / p.name)
    avdb = [sys.executable, "-m", "avdb"]

    def timed(args: list[str]) -> float:
        t0 = time.perf_counter()
        r = subprocess.run(avdb + args, capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"avdb {' '.join(args)} failed:\n{r.stderr[-3000:]}")
        return time.perf_counter() - t0

    out = {}
    for name, args in (("aligned", ["import", str(text_only), "--align"]), ("labelled", ["import", str(folder)])):
        db = work / f"demo-{name}.duckdb"
        for q in (db, db.with_name(db.name + ".wal")):
            q.unlink(missing_ok=True)
        out[name] = (db, timed(args + ["--db", str(db)]))
    db, align_s = out["aligned"]
    store = init_store(db)
    from avdb.store.corpus_io import speech_totals

    with store.connect() as conn:
        speech = speech_totals(conn)[0]
    within = evaluate_reference(store, folder)["within_20ms"]
    labelled = str(out["labelled"][0])
    timed(["split", "--db", labelled])
    train_s = timed(["train-aligner", "--db", labelled])
    say(f"demo self-labelling: import --align {speech:.0f} s of speech in {align_s:.1f} s "
        f"({speech / align_s:.1f}x real time, {100 * within:.1f}% of boundaries within 20 ms); "
        f"train-aligner {train_s:.1f} s")
    return {"align_import_s": round(align_s, 2), "align_import_x_realtime": round(speech / align_s, 1),
            "align_within_20ms": within, "train_aligner_s": round(train_s, 2)}


def parse_sizes(sizes: str | None, *, full: bool = False) -> list[float]:
    """``--sizes 0.25,1`` → hours; default 0.25, 1, 4 (+ 8 with ``--full``)."""
    if not sizes:
        return [0.25, 1.0, 4.0] + ([8.0] if full else [])
    try:
        hours = [float(x) for x in sizes.split(",")]
    except ValueError:
        raise AvdbError(f"--sizes {sizes!r}: give hours separated by commas, e.g. 0.25,1") from None
    if not all(0 < h <= 100 for h in hours):
        raise AvdbError(f"--sizes {sizes!r}: each size must be more than 0 and at most 100 hours")
    return hours


# A voice no store holds (issue 23): LibriSpeech 61-70968-0000, 4.9 s, with its text (shared data).
VOICE = Path(__file__).resolve().parents[2] / "shared" / "data" / "voices"
VOICE_TEXT = ("HE BEGAN A CONFUSED COMPLAINT AGAINST THE WIZARD WHO HAD VANISHED BEHIND THE CURTAIN ON "
              "THE LEFT")


def _voice_wav() -> Path | None:
    p = VOICE / "61-70968-0000.wav"
    return p if p.is_file() else None


def cold_voice_synth_seconds(db: Path, work: Path, repeat: int = 3) -> float | None:
    """Wall time of a cold ``avdb synth VOICE.wav --text … -o voice.fap`` of 4.9 s of a voice the
    store does not hold (``--aligner auto``: the speaker model sends it to the generic front end),
    median of ``repeat`` after one warm-up (which keeps the speaker model in the cache folder);
    None without the shared voices."""
    wav = _voice_wav()
    if wav is None:
        return None
    cmd = [sys.executable, "-m", "avdb", "synth", str(wav), "--text", VOICE_TEXT, "-o", str(work / "voice.fap"),
           "--db", str(db)]
    subprocess.run(cmd, capture_output=True, check=True)
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run(cmd, capture_output=True, check=True)
        times.append(time.perf_counter() - t0)
    return round(sorted(times)[len(times) // 2], 3)


def generic_alignment_cost() -> dict | None:
    """The generic front end's forced alignment of every shared real voice (with its text), warm,
    in a process pinned to one core: CPU seconds and wall seconds per second of audio."""
    if _voice_wav() is None:
        return None
    code = r"""
import csv, json, os, sys, time
from pathlib import Path
os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
from avdb.align.generic import aligner, align_text
from avdb.corpus.audio import read_wav
aligner()
d = Path(sys.argv[1]); rows = list(csv.DictReader(open(d / "voices.tsv"), delimiter="	"))
lex = {"yknow": [["Y", "AH", "N", "OW"]], "aligner": [["AH", "L", "AY", "N", "ER"]]}
dur = cpu = wall = 0.0
for r in rows:
    if r["file"] == "espeak_en.wav":
        continue
    x = read_wav(d / r["file"]).samples
    c0, w0 = time.process_time(), time.perf_counter()
    align_text(x, r["text"], lexicon=lex)
    cpu += time.process_time() - c0; wall += time.perf_counter() - w0; dur += len(x) / 16000
print(json.dumps({"audio_s": round(dur, 2), "cpu_per_audio_s": round(cpu / dur, 4),
                  "wall_per_audio_s": round(wall / dur, 4)}))
"""
    r = subprocess.run([sys.executable, "-c", code, str(VOICE)], capture_output=True, text=True)
    if r.returncode != 0:
        return {"error": r.stderr.strip().splitlines()[-1] if r.stderr.strip() else "failed"}
    return json.loads(r.stdout.strip().splitlines()[-1])


def run_bench(hours: list[float], out: str | Path, *, say: Callable[[str], None] | None = None) -> dict:
    from avdb.formats.outpath import check_output_folder

    say = say or (lambda _m: None)
    out = check_output_folder(out, subfolders=("corpus",))
    n_max = max(1, round(max(hours) / SESSION_HOURS))
    t0 = time.perf_counter()
    sessions = generate_sessions(n_max, out / "corpus")
    say(f"demo sessions ready: {n_max} × ~{SESSION_HOURS} h ({time.perf_counter() - t0:.0f} s)")
    sizes = []
    for h in hours:
        n = max(1, round(h / SESSION_HOURS))
        args = json.dumps({"hours": h, "sessions": sessions[:n], "work": str(out)})
        r = subprocess.run([sys.executable, "-m", "avdb.bench", args], capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"bench size {h} h failed:\n{r.stderr[-3000:]}")
        size = json.loads(r.stdout.strip().splitlines()[-1])
        say(f"{size['hours']:.2f} h: import {size['import_x_realtime']}x, synth {size['synth_x_realtime']}x, "
            f"brute force {size['brute_force_x_realtime']}x, peak RSS {size['peak_rss_mb']} MB, cold synth "
            f"{size['cold_synth_s']} s, batch {size['batch_x_realtime']}x, aligned batch "
            f"{size['batch_aligned_x_realtime']}x")
        sizes.append(size)
    last = out / f"bench-{hours[-1]:g}h.duckdb"
    demo = demo_fields(say=say)
    live = out / f"bench-{min(hours, key=lambda h: abs(h - 1.0)):g}h.duckdb"     # the size nearest 1 h
    return {**demo, "cli_help_s": cli_help_seconds(), "cold_info_s": cold_command_seconds(["info", "--db", str(last)]),
            "cold_split_s": cold_command_seconds(["split", "--db", str(last)]), "sizes": sizes, "machine": machine(),
            "generic_alignment": generic_alignment_cost(), **stream_metrics(live, say=say),
            **self_labelling(out, say=say),
            "date": time.strftime("%Y-%m-%d"), "targets": TARGETS}


_DEMO_CHILD = """
import json, resource, sys, time
t0 = time.perf_counter()
from avdb.pipeline import run_demo
res = run_demo(sys.argv[1], say=None)
wall = time.perf_counter() - t0
cpu = resource.getrusage(resource.RUSAGE_SELF)
print(json.dumps({"wall": wall, "cpu": cpu.ru_utime + cpu.ru_stime, "stages": res["stages"],
                  "stages_cpu": res["stages_cpu"]}))
"""


def demo_fields(*, say: Callable[[str], None] | None = None) -> dict:
    """``demo_s``: a fresh ``avdb demo`` (default size) in a temporary folder and a new process, as a new
    user runs it, start-up included; ``demo_stages`` its stage times; ``demo_cpu_s`` its CPU time (on a
    shared machine wall time ≫ CPU time says the machine was busy); ``tune_s`` its tune stage, over the
    full lever table's grid."""
    import tempfile

    with tempfile.TemporaryDirectory(prefix="avdb-bench-demo-") as tmp:
        r = subprocess.run([sys.executable, "-c", _DEMO_CHILD, str(Path(tmp) / "demo")], capture_output=True,
                           text=True)
    if r.returncode != 0:
        raise RuntimeError(f"avdb demo failed:\n{r.stderr[-3000:]}")
    d = json.loads(r.stdout.strip().splitlines()[-1])
    stages = {k: round(v, 2) for k, v in d["stages"].items()}
    out = {"demo_s": round(d["wall"], 1), "demo_cpu_s": round(d["cpu"], 1), "demo_stages": stages,
           "demo_stages_cpu": {k: round(v, 2) for k, v in d["stages_cpu"].items()}, "tune_s": stages.get("tune")}
    if say is not None:
        say(f"demo: {out['demo_s']} s ({out['demo_cpu_s']} s CPU), tune {out['tune_s']} s; stages "
            + ", ".join(f"{k} {v}" for k, v in stages.items()))
    return out


def stream_metrics(db: Path, *, say: Callable[[str], None] | None = None) -> dict:
    """Live streaming (DESIGN §14) on one store: the test take nearest 4 s streamed at real time at
    the default 100 ms look-ahead (latency p95, dropped frames, × real time of the computing); how
    many such paced streams one ``avdb live`` server keeps at once without dropping a frame
    (``streams_sustained``: as ``avdb live`` runs by default, its sessions split between one engine
    process per core, in lock-step within each; ``stream_server_workers`` of them); and how many as
    separate ``avdb stream`` processes (``stream_processes_sustained``)."""
    from avdb.live.measure import paced_stream, server_sessions, sustained_streams
    from avdb.live.model import load_live_model
    from avdb.store import open_store

    with open_store(db) as store:
        wav, _ = _one_test_take(store)
        model = load_live_model(store)
    one = paced_stream(model, wav)
    del model
    served = server_sessions(db, wav, say=say)
    many = sustained_streams(db, wav, say=say)
    if say:
        say(f"stream: latency p95 {one['latency_ms']['p95']} ms, {one['dropped']} dropped, {one['x_realtime']}x "
            f"real time; {served['sessions_sustained']} paced sessions at once on one avdb live server, "
            f"{many['streams_sustained']} as separate processes, without a dropped frame")
    from avdb.config import LiveConfig
    from avdb.live.workers import auto_workers

    return {"stream_latency_p95_ms": one["latency_ms"]["p95"], "stream_dropped": one["dropped"],
            "stream_server_workers": auto_workers(LiveConfig()),
            "stream_x_realtime": one["x_realtime"], "streams_sustained": served["sessions_sustained"],
            "stream_processes_sustained": many["streams_sustained"],
            "stream_runs": {"server": served["runs"], "processes": many["runs"]}}


TARGETS = {"demo_s": "<= 60", "tune_s": "<= 15", "import_x_realtime": ">= 300", "synth_x_realtime_1h": ">= 1000", "synth_growth_1h_to_8h": "<= 2",
           "peak_rss_mb_8h": "<= 1536", "cli_help_s": "<= 0.5", "cold_synth_s_1h": "<= 1.0",
           "batch_x_realtime_1h": ">= 240 (1 h in 15 s)", "batch_aligned_x_realtime_1h": ">= 60 (1 h in 60 s)",
           "cold_info_s": "<= 0.5", "cold_split_s": "<= 0.5", "generic_alignment.wall_per_audio_s": "<= 0.15",
           "cold_voice_synth_s_1h": "<= 1.5", "stream_latency_p95_ms": "<= 150 (100 ms look-ahead)",
           "streams_sustained": ">= 4", "align_import_x_realtime": ">= 20 (demo)", "train_aligner_s": "<= 20 (demo)"}


def machine() -> str:
    """The machine, and its load average when asked (a shared machine's wall times need it)."""
    import os
    import platform

    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    return f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}, load {load}"


def format_table(res: dict) -> str:
    cols = ["hours", "takes", "import_s", "import_x_realtime", "synth_s_per_speech_s", "synth_x_realtime",
            "brute_force_x_realtime", "prefilter_speedup", "peak_rss_mb", "cold_synth_s", "batch_x_realtime",
            "batch_aligned_x_realtime"]
    lines = [f"avdb bench — {res['machine']}, {res['date']}", "  ".join(f"{c:>12}" for c in cols)]
    for s in res["sizes"]:
        lines.append("  ".join(f"{s[c]:>12}" for c in cols))
    if "demo_s" in res:
        lines.append(f"avdb demo: {res['demo_s']} s ({res.get('demo_cpu_s')} s CPU), tune {res.get('tune_s')} s")
    lines.append(f"avdb --help: {res['cli_help_s']} s; cold avdb info {res.get('cold_info_s')} s, "
                 f"split {res.get('cold_split_s')} s (on the largest store)")
    if "stream_latency_p95_ms" in res:
        lines.append(f"avdb stream: latency p95 {res['stream_latency_p95_ms']} ms at 100 ms look-ahead, "
                     f"{res['stream_x_realtime']}x real time, {res['streams_sustained']} paced streams at once")
    if "align_import_x_realtime" in res:
        lines.append(f"demo: import --align {res['align_import_x_realtime']}x real time "
                     f"({res['align_within_20ms']:.1%} of boundaries within 20 ms), "
                     f"train-aligner {res['train_aligner_s']} s")
    return "\n".join(lines)


if __name__ == "__main__":
    spec = json.loads(sys.argv[1])
    print(json.dumps(measure_size(spec["hours"], spec["sessions"], Path(spec["work"]))))
