"""``avdb bench``: speed and scale on demo corpora of growing size (DESIGN.md §9).

Stages:
  generate — demo sessions of about 0.25 h each (cached in the work folder, 2 processes)
  per size, in a fresh child process (so that peak RSS is that size's own):
    warm-up  — import a small session and synthesize once (librosa/numba compiled, caches warm)
    import   — import + featurize every session of the size into a new store, timed
    synth    — the test takes, warm, in process (pre-filter SQL, selection, store writes), timed
    brute    — the same with pre-filter and candidate limit off, on a few test takes
  cli      — cold start of ``avdb --help``
Targets: import ≥ 300× real time; synth ≥ 1000× real time at 1 h, growing ≤ 2× from 1 h to 8 h;
peak RSS ≤ 1.5 GB at 8 h; ``avdb --help`` ≤ 0.5 s.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Callable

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
        generate_corpus(root, session_config(k))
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
    """One size, in this process: import, synth warm, brute force, peak RSS."""
    from avdb.config import replace
    from avdb.importer import import_path
    from avdb.select.methods import method_config
    from avdb.select.synth import select_batch, selector_for, split_targets, synth_split
    from avdb.store import init_store
    from avdb.store.corpus_ops import paper_split

    warm = init_store(work / "warmup.duckdb")
    import_path(warm, sessions[0], replace=True)
    db = work / f"bench-{hours:g}h.duckdb"
    for p in (db, Path(str(db) + ".wal")):
        p.unlink(missing_ok=True)
    store = init_store(db)
    t0 = time.perf_counter()
    for s in sessions:
        import_path(store, s)
    import_s = time.perf_counter() - t0
    with store.begin() as conn:
        paper_split(conn)
        speech_total = float(conn.exec_driver_sql("SELECT sum(duration_s) FROM takes").scalar())
        n_takes = int(conn.exec_driver_sql("SELECT count(*) FROM takes").scalar())
    cfg = method_config("avdb")
    synth_split(store, "test", run="bench", cfg=cfg)             # warm-up: selector built, cached
    t0 = time.perf_counter()
    r = synth_split(store, "test", run="bench", cfg=cfg)
    synth_s = time.perf_counter() - t0
    rss = peak_rss_mb()            # import + warm synth; brute force (a bench-only mode) comes after
    brute = replace(cfg, brute_force=True)
    with store.connect() as conn:
        items = split_targets(conn, "test")[:BRUTE_TAKES]
        sel = selector_for(conn, store, brute)
        t0 = time.perf_counter()
        select_batch(conn, sel, [t for _, _, t, _ in items], [tm for _, _, _, tm in items])
        brute_s = time.perf_counter() - t0
    brute_speech = float(sum(t.end_s[-1] - t.start_s[0] for _, _, t, _ in items))
    return {"hours": round(speech_total / 3600.0, 3), "takes": n_takes, "import_s": round(import_s, 2),
            "import_x_realtime": round(speech_total / import_s, 1),
            "synth_speech_s": round(r.speech_s, 1), "synth_s": round(synth_s, 4),
            "synth_s_per_speech_s": round(synth_s / r.speech_s, 6),
            "synth_x_realtime": round(r.speech_s / synth_s, 1),
            "brute_force_x_realtime": round(brute_speech / brute_s, 1),
            "prefilter_speedup": round((r.speech_s / synth_s) / (brute_speech / brute_s), 1),
            "peak_rss_mb": round(rss, 1), "peak_rss_with_brute_force_mb": round(peak_rss_mb(), 1)}


def cli_help_seconds(repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "avdb", "--help"], capture_output=True, check=True)
        best = min(best, time.perf_counter() - t0)
    return round(best, 3)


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


def run_bench(hours: list[float], out: str | Path, *, say: Callable[[str], None] | None = None) -> dict:
    say = say or (lambda _m: None)
    out = Path(out)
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
            f"brute force {size['brute_force_x_realtime']}x, peak RSS {size['peak_rss_mb']} MB")
        sizes.append(size)
    return {"cli_help_s": cli_help_seconds(), "sizes": sizes, "machine": machine(),
            "date": time.strftime("%Y-%m-%d"), "targets": TARGETS}


TARGETS = {"import_x_realtime": ">= 300", "synth_x_realtime_1h": ">= 1000", "synth_growth_1h_to_8h": "<= 2",
           "peak_rss_mb_8h": "<= 1536", "cli_help_s": "<= 0.5"}


def machine() -> str:
    import os
    import platform

    return f"{platform.machine()} {os.cpu_count()} cores, Python {platform.python_version()}"


def format_table(res: dict) -> str:
    cols = ["hours", "takes", "import_s", "import_x_realtime", "synth_s_per_speech_s", "synth_x_realtime",
            "brute_force_x_realtime", "prefilter_speedup", "peak_rss_mb"]
    lines = [f"avdb bench — {res['machine']}, {res['date']}", "  ".join(f"{c:>12}" for c in cols)]
    for s in res["sizes"]:
        lines.append("  ".join(f"{s[c]:>12}" for c in cols))
    lines.append(f"avdb --help: {res['cli_help_s']} s")
    return "\n".join(lines)


if __name__ == "__main__":
    spec = json.loads(sys.argv[1])
    print(json.dumps(measure_size(spec["hours"], spec["sessions"], Path(spec["work"]))))
