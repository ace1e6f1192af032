"""Measurements of streaming (DESIGN §14, issue 28): what ``avdb bench`` reports and the look-ahead
sweep of the README.

- :func:`paced_stream` — one take streamed at real time into a target that discards: latency
  percentiles, dropped frames, real-time factor;
- :func:`sustained_streams` — how many paced streams of the take run at once (one process each, as
  that many users of ``avdb stream`` would) without dropping a frame;
- :func:`split_quality` — the FAP CC (paper Eq. 5) and bilabial closure of a split streamed at each
  look-ahead, beside ``avdb synth`` of the same audio with the same front end (recognized labels)
  and with the true labels.

``python -m avdb.live.measure sweep --db STORE`` prints the sweep and keeps it in the store
(:func:`avdb.store.live_io.save_sweep`), where ``avdb report`` shows it; ``child`` is the worker of
:func:`sustained_streams`, ``serve`` the server of :func:`server_sessions`.
"""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from avdb.config import LiveConfig


class NullTarget:
    """A target that sends nowhere (what is measured is the synthesis)."""

    notice = None

    def send(self, k, t, phone, latency_ms, weights) -> None:
        return None

    def complete(self) -> None:
        return None

    def close(self) -> None:
        return None


def paced_stream(model, wav: str | Path, *, cfg: LiveConfig = LiveConfig(), aligner: str = "auto") -> dict:
    """Stream ``wav`` at real time; the :class:`avdb.live.stream.StreamResult` as JSON."""
    from avdb.live.sources import WavSource
    from avdb.live.stream import run_stream

    r = run_stream(model, WavSource(wav, chunk_s=cfg.chunk_ms / 1000.0, pace=True), NullTarget(), cfg=cfg,
                   aligner=aligner, target_name="nowhere")
    return r.to_json()


def sustained_streams(db: str | Path, wav: str | Path, *, most: int = 12, aligner: str = "auto",
                      cfg: LiveConfig = LiveConfig(), say=None) -> dict:
    """The most paced streams of ``wav`` that run at once, one process each, with no frame dropped.

    Workers load the store one after another (the store is then closed), and start together;
    n = 1, 2, 3, 4, 6, 8, … ``most`` at once until one drops a frame."""
    say = say or (lambda _m: None)
    steps = [n for n in (1, 2, 3, 4, 6, 8, 10, 12, 16, 20) if n <= most]
    spec = json.dumps({"db": str(db), "wav": str(wav), "aligner": aligner, "lookahead_ms": cfg.lookahead_ms,
                       "fps": cfg.fps})
    workers: list[subprocess.Popen] = []
    runs = []
    best = 0
    try:
        for n in steps:
            while len(workers) < n:                 # each loads (and closes) the store in turn
                workers.append(_worker(spec))
            start = time.time() + 0.5
            for p in workers[:n]:
                _tell(p, f"go {start}")
            results = [json.loads(_hear(p)) for p in workers[:n]]
            dropped = sum(r["dropped"] for r in results)
            p95 = max(r["latency_ms"]["p95"] for r in results)
            runs.append({"streams": n, "dropped": dropped, "worst_p95_ms": p95})
            say(f"{n} paced streams at once: {dropped} frames dropped, worst latency p95 {p95} ms")
            if dropped:
                break
            best = n
    finally:
        for p in workers:
            try:
                _tell(p, "quit")
            except (BrokenPipeError, ValueError, OSError):
                pass
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()
    return {"streams_sustained": best, "runs": runs}


def server_sessions(db: str | Path, wav: str | Path, *, aligner: str = "auto", most: int | None = None,
                    step_gap_s: float | None = None, workers: int = 0, counts=None, say=None) -> dict:
    """How many paced sessions one ``avdb live`` server (its own process and ``workers`` engine
    processes as ``avdb live --workers`` starts them, sessions in lock-step within each) serves at once without dropping a frame: n = 1 … ``most`` (default ``LiveConfig.max_sessions``,
    the server's limit) clients (this process) sending ``wav`` at real time in 20 ms messages, all
    at once, on 127.0.0.1. Each run also gives the server's CPU time per second of audio of one
    session (``cpu_per_stream``, the server's and its workers': the comparable figure on a shared machine, where wall-clock
    deadlines depend on what else runs) and the load average when it ended."""
    import asyncio
    import re

    from avdb.corpus.audio import read_wav

    say = say or (lambda _m: None)
    pcm = (np.clip(read_wav(wav).samples, -1, 1) * 32767).astype("<i2").tobytes()
    step = 640
    import os

    most = most or LiveConfig().max_sessions
    audio_s = len(pcm) / 2 / 16000
    cmd = [sys.executable, "-m", "avdb.live.measure", "serve", json.dumps({"db": str(db), "aligner": aligner,
                                                                            "max_sessions": most, "workers": workers,
                                                                            "step_gap_s": step_gap_s})]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stderr is not None
        line = proc.stderr.readline()
        m = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        if not m:
            raise RuntimeError(f"avdb live did not start: {line}{proc.stderr.read()[-2000:]}")
        port = int(m.group(1))

        async def client() -> dict:
            from websockets.asyncio.client import connect

            async with connect(f"ws://127.0.0.1:{port}/ws", open_timeout=30) as ws:
                async def send():
                    t0 = time.perf_counter()
                    for i, a in enumerate(range(0, len(pcm), step)):
                        await asyncio.sleep(max(0.0, t0 + (i + 1) * step / 2 / 16000 - time.perf_counter()))
                        await ws.send(pcm[a:a + step])
                    await ws.send(json.dumps({"end": True}))

                task = asyncio.create_task(send())
                while True:
                    msg = json.loads(await ws.recv())
                    if msg.get("end"):
                        await task
                        return msg["summary"]

        runs, best = [], 0
        for n in counts or range(1, most + 1):
            async def all_at_once(n=n):
                return await asyncio.wait_for(asyncio.gather(*[client() for _ in range(n)]), timeout=120)

            time.sleep(1.0)                    # the server has closed the sessions before
            cpu0 = _cpu_seconds(proc.pid)
            res = asyncio.run(all_at_once())
            cpu1 = _cpu_seconds(proc.pid)
            dropped = sum(r["dropped"] for r in res)
            p95 = max(r["latency_ms"]["p95"] for r in res if r["latency_ms"])
            per = None if cpu0 is None or cpu1 is None else round((cpu1 - cpu0) / (n * audio_s), 3)
            load = round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None
            runs.append({"sessions": n, "dropped": dropped, "worst_p95_ms": p95, "cpu_per_stream": per, "load": load})
            say(f"{n} live sessions at once: {dropped} frames dropped, worst latency p95 {p95} ms, server CPU "
                f"{per} s per second of audio of one session, load {load}")
            if dropped and counts is None:
                break
            best = n if not dropped and best == n - 1 else best
    finally:
        proc.terminate()
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
    return {"sessions_sustained": best, "runs": runs}


def _cpu_seconds(pid: int) -> float | None:
    """User + system CPU time (s) of process ``pid`` and its child processes so far (Linux /proc;
    None elsewhere)."""
    import os

    try:
        with open(f"/proc/{pid}/stat") as f:
            fields = f.read().rsplit(")", 1)[1].split()
        total = (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        with open(f"/proc/{pid}/task/{pid}/children") as f:
            children = [int(c) for c in f.read().split()]
    except (OSError, ValueError, IndexError):
        return None
    return total + sum(_cpu_seconds(c) or 0.0 for c in children)


def _fields(cfg) -> dict:
    import dataclasses

    return {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}


def _worker(spec: str) -> subprocess.Popen:
    p = subprocess.Popen([sys.executable, "-m", "avdb.live.measure", "child", spec], stdin=subprocess.PIPE,
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, bufsize=1)
    line = _hear(p).strip()
    if line != "ready":
        err = p.stderr.read()[-2000:] if p.stderr is not None else ""
        raise RuntimeError(f"a stream worker did not start: {line} {err}")
    return p


def _tell(p: subprocess.Popen, line: str) -> None:
    assert p.stdin is not None
    p.stdin.write(line + "\n")
    p.stdin.flush()


def _hear(p: subprocess.Popen) -> str:
    assert p.stdout is not None
    return p.stdout.readline()


def _child(spec: dict) -> None:
    """Worker of :func:`sustained_streams`: load, say ``ready``; on ``go T`` stream at wall time T."""
    from avdb.live.model import load_live_model
    from avdb.store import open_store

    store = open_store(spec["db"])
    model = load_live_model(store)
    store.close()
    cfg = LiveConfig(lookahead_ms=spec["lookahead_ms"], fps=spec["fps"])
    print("ready", flush=True)
    for line in sys.stdin:
        cmd = line.split()
        if not cmd or cmd[0] == "quit":
            return
        wait = float(cmd[1]) - time.time()
        if wait > 0:
            time.sleep(wait)
        print(json.dumps(paced_stream(model, spec["wav"], cfg=cfg, aligner=spec["aligner"])), flush=True)


# ---- quality: a split streamed against offline synthesis ------------------------------------------------

def split_quality(store, model, *, split: str = "test", lookaheads=(40, 70, 100, 150, 200, 300),
                  aligner: str = "corpus", fps: float | None = None, paced: bool = True, say=None) -> dict:
    """FAP CC (pooled over the split's frames, Eq. 5) and bilabial closure of ``split`` streamed at
    each look-ahead (ms, unpaced), with ``avdb synth`` of the same audio beside it: recognized by the
    same front end (offline), and from the true labels. Streams run at ``fps`` (default the
    selection's, the recorded rate) and are read at the recorded frame times. ``paced``: also the
    latency of the split's take nearest 4 s streamed at real time (60 fps) at each look-ahead."""
    from avdb.store.frames_io import phones_by_take
    from avdb.store.live_io import recorded_faps, split_takes

    say = say or (lambda _m: None)
    with store.connect() as conn:
        takes = split_takes(conn, split)
        rec = recorded_faps(conn, split)
        true = phones_by_take(conn, "t.split = ?", (split,))
    import datetime
    import os

    from avdb.levers import LEVER_NAMES

    fps = fps or model.select_cfg.fps
    out = {"split": split, "takes": len(takes), "front_end": model.front_end_kind(aligner), "fps": fps,
           "measured_at": datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC"),
           "levers": {k: v for k, v in _fields(model.select_cfg).items() if k in LEVER_NAMES and v},
           "offline": {}, "streamed": []}
    for kind in ("recognized", "true"):
        frames = _offline(model, takes, rec, true, kind=kind, aligner=aligner)
        out["offline"][kind] = _score(frames, takes, rec, true)
        say(f"offline ({kind} labels): {out['offline'][kind]}")
    for L in lookaheads:
        cfg = LiveConfig(lookahead_ms=float(L), fps=fps)
        frames = {}
        for k in takes:
            t, x = _stream_take(model, k["audio_path"], cfg, aligner)
            frames[k["id"]] = _interp(t, x, rec[k["id"]][0])
        row = {"lookahead_ms": L, **_score(frames, takes, rec, true)}
        if paced:
            one = min(takes, key=lambda k: abs(k["duration_s"] - 4.0))
            r = paced_stream(model, one["audio_path"], cfg=LiveConfig(lookahead_ms=float(L)), aligner=aligner)
            row.update(latency_ms=r["latency_ms"], dropped=r["dropped"], frames=r["frames"], x_realtime=r["x_realtime"],
                       load=round(os.getloadavg()[0], 2) if hasattr(os, "getloadavg") else None,
                       paced_take=one["name"])
        out["streamed"].append(row)
        say(f"streamed at {L} ms: {row}")
    return out


def _stream_take(model, path, cfg: LiveConfig, aligner: str):
    from avdb.corpus.audio import read_wav

    x = read_wav(path).samples
    engine = model.stream(aligner=aligner, cfg=cfg)
    step = int(cfg.chunk_ms * 16)
    parts = [engine.feed(x[a:a + step]) for a in range(0, len(x), step)] + [engine.finish()]
    engine.close()
    return np.concatenate([p.t for p in parts]), np.vstack([p.faps for p in parts])


def _offline(model, takes, rec, true, *, kind: str, aligner: str) -> dict:
    """``avdb synth`` of each take's audio on its recorded frame times: labels recognized by the
    front end (offline recognition of the whole take), or its true labels."""
    from avdb.corpus.audio import read_wav
    from avdb.featurize.mfcc import take_mfcc
    from avdb.select.lockstep import select_batch
    from avdb.synthesis.targets import make_targets

    targets, times = [], []
    for k in takes:
        wav = read_wav(k["audio_path"])
        mt, mc = take_mfcc(wav.samples, basis=model.basis)
        ph = true[k["id"]] if kind == "true" else recognized_phones(model, wav, mc, aligner)
        targets.append(make_targets([p for p, _, _ in ph], [a for _, a, _ in ph], [b for _, _, b in ph], mt, mc))
        times.append(rec[k["id"]][0])
    return {k["id"]: r.frames for k, r in zip(takes, select_batch(model.selector, targets, times))}


def recognized_phones(model, wav, cms_mfcc, aligner: str) -> list[tuple[str, float, float]]:
    """Offline recognition of a whole recording by the front end ``aligner`` stands for."""
    kind = model.front_end_kind(aligner)
    if kind == "corpus":
        from avdb.align.model import features
        from avdb.align.service import align_features

        lab = align_features(model.hmm, features(cms_mfcc), wav.duration_s, text=None, corpus_prons={})
        return [(iv.label, iv.start_s, iv.end_s) for iv in lab.phones]
    if kind != "generic":
        raise ValueError(f"offline recognition by the {kind!r} front end: use corpus or generic")
    from avdb.align.generic import recognize

    return recognize(wav.samples).phones


def _interp(t_src: np.ndarray, x: np.ndarray, t: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(t, t_src, x[:, j]) if np.isfinite(x[:, j]).all() else np.full(len(t), np.nan)
                            for j in range(x.shape[1])])


def _score(frames: dict, takes, rec, true) -> dict:
    from avdb.evaluate.metrics import cc, nanmean
    from avdb.evaluate.perceptual import bilabial_closure

    ids = [k["id"] for k in takes]
    S = np.vstack([frames[i] for i in ids])
    R = np.vstack([rec[i][1] for i in ids])
    take = np.concatenate([np.full(len(rec[i][0]), i) for i in ids])
    t_s = np.concatenate([rec[i][0] for i in ids])
    P = [(i, p, a, b) for i in ids for p, a, b in true[i]]
    cl = bilabial_closure(S, R, take, t_s, np.array([p[0] for p in P]), np.array([p[1] for p in P]),
                          np.array([p[2] for p in P]), np.array([p[3] for p in P]))
    return {"cc": round(nanmean(cc(S, R)), 4), "bilabial_closure": None if cl["share"] is None else round(cl["share"], 3)}


def main(argv: list[str]) -> None:
    if argv[:1] == ["child"]:
        _child(json.loads(argv[1]))
        return
    if argv[:1] == ["serve"]:                 # the server of server_sessions (avdb live, any session limit)
        from avdb.live.server import serve
        from avdb.store import open_store

        spec = json.loads(argv[1])
        from avdb.live.server import STEP_GAP_S

        gap = spec.get("step_gap_s")
        serve(open_store(spec["db"]), port=0, aligner=spec["aligner"], max_sessions=spec["max_sessions"],
              workers=spec.get("workers", 0), step_gap_s=STEP_GAP_S if gap is None else gap,
              say=lambda m: print(m, file=sys.stderr, flush=True))
        return
    if argv[:1] == ["sweep"]:
        import argparse

        ap = argparse.ArgumentParser(prog="python -m avdb.live.measure sweep")
        ap.add_argument("--db", required=True)
        ap.add_argument("--aligner", default="corpus")
        ap.add_argument("--split", default="test")
        ap.add_argument("--lookaheads", default="40,70,100,150,200,300")
        ap.add_argument("--no-paced", action="store_true", help="CC and closure only (no paced latency runs)")
        ap.add_argument("--no-store", action="store_true", help="print the sweep only (by default it is also kept "
                                                                "in the store, where `avdb report` shows it)")
        a = ap.parse_args(argv[1:])
        from avdb.live.model import load_live_model
        from avdb.store import open_store
        from avdb.store.live_io import save_sweep

        with open_store(a.db) as store:
            model = load_live_model(store)
            res = split_quality(store, model, split=a.split, aligner=a.aligner,
                                lookaheads=[int(x) for x in a.lookaheads.split(",")], paced=not a.no_paced,
                                say=lambda m: print(m, file=sys.stderr))
            if not a.no_store:
                with store.begin() as conn:
                    save_sweep(conn, res)
                print(f"kept in {a.db}: `avdb report` shows it", file=sys.stderr)
        print(json.dumps(res, indent=2))
        return
    raise SystemExit("usage: python -m avdb.live.measure sweep --db STORE | child SPEC")


if __name__ == "__main__":
    main(sys.argv[1:])
