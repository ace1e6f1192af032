"""Engine worker processes of ``avdb live`` (``--workers N``): the sessions' synthesis spread over
N processes, so that N cores share it instead of one Python thread.

The server's own process keeps the page, the WebSocket connections, the clocks and the deadlines;
each worker loads the store's live model itself (:func:`avdb.live.model.load_live_model`, about a
second and 200 MB) and synthesizes the sessions given to it in lock-step, as one process does
(:func:`avdb.live.engine.synthesize_step`). A new session goes to the worker with the fewest.

The wire, one :func:`multiprocessing.Pipe` per worker, in order:

- to a worker: ``("load",)`` once (its turn to read the store), then ``("open", sid, aligner)``, ``("hear", sid, samples)``, ``("end", sid)``,
  ``("close", sid)``, ``("quit",)``;
- from it: ``("loaded", None)`` (the store is closed again: the next worker may open it) and
  ``("ready", front end kind)``, or ``("error", message)``; then
  ``("frames", sid, Frames | None, ended)`` per session and step (None: its synthesis failed).

A worker that dies ends its sessions (each with its one log line); the others go on.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from avdb.config import LiveConfig
from avdb.errors import AvdbError

START_TIMEOUT_S = 180.0     # a worker loads the model in this long, or the server does not start


def auto_workers(cfg: LiveConfig) -> int:
    """``--workers 0``: one engine process per core this process may run on, at most one per session
    the server admits."""
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return max(1, min(cores, cfg.max_sessions))


@dataclass
class _Worker:
    index: int
    process: Any                 # multiprocessing's SpawnProcess
    conn: Any                    # multiprocessing.connection.Connection
    sessions: set[int] = field(default_factory=set)
    served: int = 0              # sessions given to it so far
    alive: bool = True


class EnginePool:
    """``workers`` engine processes on the store at ``db`` (``method``'s configuration, front end
    ``aligner``). Started by the constructor, which waits until each has loaded the model; raises
    :class:`AvdbError` with the worker's own message when one cannot (a missing store, no aligner)."""

    def __init__(self, db: str, *, workers: int, cfg: LiveConfig = LiveConfig(), aligner: str = "auto",
                 method: str = "avdb", say=None):
        import dataclasses
        import multiprocessing as mp

        self.say = say or (lambda _m: None)
        ctx = mp.get_context("spawn")          # a fresh interpreter: safe beside the server's threads
        spec = {"db": str(db), "method": method, "aligner": aligner, "cfg": dataclasses.asdict(cfg),
                "sessions": -(-cfg.max_sessions // workers)}
        self.workers: list[_Worker] = []
        self._delivers: dict[int, dict[bool, Callable]] = {}   # sid → {ended?: deliver}
        self._where: dict[int, _Worker] = {}
        self._failed: set[int] = set()        # sessions whose synthesis failed (their messages get None)
        self._loop = None
        self._next = 1
        try:
            for i in range(workers):          # all start (and import) at once …
                mine, theirs = ctx.Pipe(duplex=True)
                p = ctx.Process(target=worker_main, args=(theirs, spec), name=f"avdb-live-engine-{i + 1}", daemon=True)
                p.start()
                theirs.close()
                self.workers.append(_Worker(i + 1, p, mine))
            for w in self.workers:            # … and read the store one at a time (a reader keeps the others out)
                w.conn.send(("load",))
                self._hear_from(w, "loaded")
            kinds = {self._hear_from(w, "ready") for w in self.workers}
        except BaseException:
            self.close()
            raise
        self.kind = kinds.pop()

    def _hear_from(self, w: _Worker, what: str) -> str:
        """Wait for worker ``w``'s ``what`` ("loaded": the store is closed again; "ready")."""
        if not w.conn.poll(START_TIMEOUT_S):
            raise AvdbError(f"live engine worker {w.index} did not load the store in {START_TIMEOUT_S:g} s")
        try:
            msg = w.conn.recv()
        except EOFError:
            raise AvdbError(f"live engine worker {w.index} ended while loading the store (exit code "
                            f"{w.process.exitcode})") from None
        if msg[0] == "error":
            raise AvdbError(msg[1])
        assert msg[0] == what, msg
        return msg[1]

    # -- the server's side (its event loop thread) -----------------------------------------------
    def attach(self, loop) -> None:
        """Hear the workers on ``loop`` (once, from the loop's thread)."""
        if self._loop is None:
            self._loop = loop
            for w in self.workers:
                loop.add_reader(w.conn.fileno(), self._drain, w)

    async def open(self, aligner: str) -> int | None:
        """A new session on the least busy live worker: its id, or None when no worker is alive."""
        alive = [w for w in self.workers if w.alive]
        if not alive:
            return None
        w = min(alive, key=lambda w: (len(w.sessions), w.index))
        sid, self._next = self._next, self._next + 1
        w.sessions.add(sid)
        w.served += 1
        self._where[sid] = w
        self._delivers[sid] = {}
        self._send(w, ("open", sid, aligner))
        return sid

    def hear(self, sid: int, x, deliver) -> None:
        self._delivers[sid][False] = deliver
        if sid in self._failed:
            deliver(None)
            return
        self._send(self._where[sid], ("hear", sid, x))

    def end(self, sid: int, deliver) -> None:
        self._delivers[sid][True] = deliver
        if sid in self._failed:
            deliver(None)
            return
        self._send(self._where[sid], ("end", sid))

    async def forget(self, sid: int) -> None:
        w = self._where.pop(sid, None)
        self._delivers.pop(sid, None)
        self._failed.discard(sid)
        if w is not None:
            w.sessions.discard(sid)
            self._send(w, ("close", sid))

    def _send(self, w: _Worker, msg) -> None:
        if not w.alive:                       # its sessions have failed already (_lost)
            return
        try:
            w.conn.send(msg)
        except (OSError, ValueError):
            self._lost(w)

    def _drain(self, w: _Worker) -> None:
        try:
            while w.alive and w.conn.poll():
                _, sid, frames, ended = w.conn.recv()
                if frames is None:
                    self._fail(sid)
                    continue
                deliver = self._delivers.get(sid, {}).get(ended)
                if deliver is not None:
                    deliver(frames)
        except (EOFError, OSError):
            self._lost(w)

    def _lost(self, w: _Worker) -> None:
        if not w.alive:
            return
        w.alive = False
        if self._loop is not None:
            self._loop.remove_reader(w.conn.fileno())
        self.say(f"live engine worker {w.index} (pid {w.process.pid}) ended unexpectedly (exit code "
                 f"{w.process.exitcode}); its {len(w.sessions)} session(s) end, the other workers go on")
        for sid in list(w.sessions):
            self._fail(sid)

    def _fail(self, sid: int) -> None:
        """Session ``sid``'s synthesis failed: it ends now (None to its deliverer), or at its next
        message when it has none yet."""
        if sid not in self._delivers:         # forgotten already
            return
        self._failed.add(sid)
        for deliver in self._delivers[sid].values():
            deliver(None)
            break

    def close(self) -> None:
        for w in self.workers:
            if self._loop is not None and w.alive:
                try:
                    self._loop.remove_reader(w.conn.fileno())
                except (ValueError, OSError):
                    pass
            try:
                w.conn.send(("quit",))
            except (OSError, ValueError):
                pass
        for w in self.workers:
            w.process.join(5)
            if w.process.is_alive():
                w.process.terminate()
                w.process.join(5)
            w.conn.close()
        self.workers = []


def worker_main(conn, spec: dict) -> None:
    """One engine worker: load the live model, say ``ready``, then synthesize the sessions it is
    given, a step per batch of messages (everything already in the pipe joins the step)."""
    import signal

    from avdb.live.model import load_live_model
    from avdb.select.lockstep import one_blas_thread
    from avdb.store import open_store

    signal.signal(signal.SIGINT, signal.SIG_IGN)   # Ctrl-C is the server's: it tells its workers to quit
    import avdb.live.engine  # noqa: F401  (what loading needs, imported while another worker reads the store)
    import avdb.live.frontend  # noqa: F401
    import avdb.synthesis.synthesizer  # noqa: F401

    cfg = LiveConfig(**spec["cfg"])
    try:
        if conn.recv() != ("load",):          # the server's turn-taking: now this worker may open the store
            return
        with open_store(spec["db"]) as store:
            model = load_live_model(store, method=spec["method"], warm=False)
        conn.send(("loaded", None))          # the next worker may open the store
        model.warm_up()
        kind = model.ready_for(spec["aligner"], spec["sessions"])
    except AvdbError as exc:
        conn.send(("error", str(exc)))
        return
    except Exception as exc:                  # noqa: BLE001 — said by the server, which then stops
        conn.send(("error", f"live engine worker: {type(exc).__name__}: {exc}"))
        return
    conn.send(("ready", kind))
    with one_blas_thread():                   # the sessions' small solves: BLAS threads would only compete
        _serve(conn, model, cfg)


def _serve(conn, model, cfg: LiveConfig) -> None:
    """The worker's loop: a step per batch of messages, until ``quit`` or the server is gone."""
    import numpy as np

    from avdb.live.engine import synthesize_step

    engines: dict[int, Any] = {}      # sid → avdb.live.engine.OnlineSynthesizer
    while True:
        try:
            msgs = [conn.recv()]
            while conn.poll():
                msgs.append(conn.recv())
        except (EOFError, OSError):
            return
        pending: dict[int, list] = {}        # sid → [chunks, ended?]
        for msg in msgs:
            op = msg[0]
            if op == "quit":
                return
            sid = msg[1]
            if op == "open":
                try:
                    engines[sid] = model.stream(aligner=msg[2], cfg=cfg)
                except Exception:             # noqa: BLE001 — this session only
                    conn.send(("frames", sid, None, False))
            elif op == "close":
                pending.pop(sid, None)
                engine = engines.pop(sid, None)
                if engine is not None:
                    engine.close()
                if not engines:               # written while no session waits on this process
                    model.remember()
            elif sid in engines:
                item = pending.setdefault(sid, [[], False])
                if op == "hear":
                    item[0].append(np.asarray(msg[2]))
                else:
                    item[1] = True
        if not pending:
            continue
        sids = list(pending)
        results = synthesize_step([(engines[s], pending[s][0], pending[s][1]) for s in sids])
        for s, frames in zip(sids, results):
            conn.send(("frames", s, frames, pending[s][1]))
