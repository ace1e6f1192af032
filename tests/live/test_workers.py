"""``avdb live --workers N``: sessions synthesized in engine worker processes. Two sessions at once
run on two processes and get the frames the in-process server gives; a worker that dies ends only
its session, with one line, and the server goes on serving on the other; a worker that cannot load
the store stops the server from starting with the worker's own message. Bounded in time."""

from __future__ import annotations

import contextlib
import json
import multiprocessing
import os
import shutil
import signal
import threading
import time

import numpy as np
import pytest

from avdb.config import LiveConfig
from avdb.corpus.audio import read_wav
from avdb.errors import AvdbError
from avdb.live.server import LiveServer, ServerThread
from avdb.live.workers import EnginePool
from tests.live.clients import burst

CFG = LiveConfig(drop_margin_ms=60_000, max_sessions=4, send_queue_s=2.0, idle_timeout_s=10)


def _pcm(wav) -> bytes:
    return (np.clip(read_wav(wav).samples, -1, 1) * 32767).astype("<i2").tobytes()


def _copy(store, dest):
    store.close()                        # nothing of it is held open while it is copied
    return shutil.copy(store.path, dest)


def _sessions(port: int, pcms: list[bytes], *, stop_after: int | None = None, between=None) -> list:
    """Run one client per PCM at once (all connected before any sends): each returns (frames, end
    message or the close code that ended it). ``between`` runs once every client has sent
    ``stop_after`` chunks, before they send the rest."""
    from websockets.sync.client import connect

    with contextlib.ExitStack() as stack:
        conns = [stack.enter_context(connect(f"ws://127.0.0.1:{port}/ws", open_timeout=20, close_timeout=5))
                 for _ in pcms]
        return _run_clients(conns, pcms, stop_after, between)


def _run_clients(conns, pcms, stop_after, between) -> list:
    from websockets.exceptions import ConnectionClosed

    halfway = threading.Barrier(len(pcms) + 1)
    results: list = [None] * len(pcms)

    def client(i: int) -> None:
        ws, pcm = conns[i], pcms[i]
        step = 640 * 2                                      # 40 ms messages
        parts = [pcm[a:a + step] for a in range(0, len(pcm), step)]
        frames: list[dict] = []
        try:
            for j, c in enumerate(parts):
                if j == stop_after:
                    halfway.wait(30)
                    halfway.wait(30)
                ws.send(c)
            ws.send(json.dumps({"end": True}))
            while True:
                m = json.loads(ws.recv(timeout=60))
                if m.get("end"):
                    results[i] = (frames, m)
                    return
                frames.append(m)
        except ConnectionClosed as exc:
            results[i] = (frames, exc.rcvd.code if exc.rcvd is not None else None)

    threads = [threading.Thread(target=client, args=(i,)) for i in range(len(pcms))]
    for t in threads:
        t.start()
    if stop_after is not None:
        halfway.wait(30)
        between()
        halfway.wait(30)
    for t in threads:
        t.join(120)
    return results


def _settle(srv, timeout: float = 20.0) -> None:
    """Wait until no session of ``srv`` is running (each has ended and said its line)."""
    end = time.monotonic() + timeout
    while srv.active and time.monotonic() < end:
        time.sleep(0.05)


def _weights(frames: list[dict]) -> np.ndarray:
    return np.array([[f["weights"][k] for k in ("JawOpen", "MouthClose", "MouthFunnel", "MouthPucker")]
                     for f in frames])


def test_sessions_run_in_two_worker_processes_and_a_dead_worker_ends_only_its_own(live_store, live_model,
                                                                                   test_take, tmp_path):
    pcm = _pcm(test_take[0])
    n_frames = int(np.floor(len(pcm) / 2 / 16000 * 60)) + 1
    local = LiveServer(live_model, cfg=CFG, aligner="corpus")          # the same store, in this process
    thread = ServerThread(local)
    try:
        [(alone, _)] = _sessions(thread.port, [pcm])
    finally:
        thread.stop()

    pool = EnginePool(_copy(live_store, tmp_path / "live.duckdb"), workers=2, cfg=CFG, aligner="corpus")
    srv = LiveServer(cfg=CFG, aligner="corpus", engines=pool)
    thread = ServerThread(srv)
    processes = [w.process for w in pool.workers]
    try:
        assert srv.kind == "corpus"
        both = _sessions(thread.port, [pcm, pcm])
        assert [w.served for w in pool.workers] == [1, 1]          # one session on each process
        for frames, end in both:                 # every frame, in order, as the in-process server's
            assert isinstance(end, dict) and end["summary"]["sent"] == len(frames) == n_frames
            assert [f["t"] for f in frames] == [f["t"] for f in alone]
            a, b = _weights(frames), _weights(alone)           # (the same audio decided at other moments: close)
            assert np.corrcoef(a[:, 0], b[:, 0])[0, 1] > 0.9 and np.abs(a - b).mean() < 0.03

        outcome = burst(thread.port, pcm[: 32 * 400], 50)           # 50 connections at once, 0.4 s each
        assert set(outcome) <= {"served", "refused"} and outcome.count("refused") >= 1, outcome
        _settle(srv)
        assert sum(w.served for w in pool.workers) == 2 + outcome.count("served")
        assert all(not w.sessions for w in pool.workers)             # every session let go of

        victim = pool.workers[0].process
        cut = _sessions(thread.port, [pcm, pcm], stop_after=20, between=lambda: os.kill(victim.pid, signal.SIGKILL))
        codes = sorted(str(end if not isinstance(end, dict) else "done") for _, end in cut)
        assert codes == ["1011", "done"], (codes, srv.log)
        done = next(frames for frames, end in cut if isinstance(end, dict))
        assert len(done) == n_frames
        _settle(srv)                                                 # every session has said its line
        log = srv.log[:]
        assert sum("ended unexpectedly" in ln for ln in log) == 1
        assert sum("synthesis failed" in ln for ln in log) == 1
        [(again, end)] = _sessions(thread.port, [pcm])                   # the other worker serves on
        assert isinstance(end, dict) and len(again) == n_frames
    finally:
        thread.stop()
        pool.close()
    assert not any(p.is_alive() for p in processes)


def test_a_worker_that_cannot_load_stops_the_server_with_its_message(built_store, tmp_path):
    store, _ = built_store                      # imported and split, no aligner trained
    with pytest.raises(AvdbError, match="train-aligner"):
        EnginePool(_copy(store, tmp_path / "plain.duckdb"), workers=2, cfg=CFG, aligner="corpus")
    assert not [p for p in multiprocessing.active_children() if p.name.startswith("avdb-live-engine")]
