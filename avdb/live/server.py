"""``avdb live``: one page and one WebSocket endpoint (``websockets``), on 127.0.0.1 unless asked.

- ``GET /`` — the live page (``page/live.html``, ``live.js``; ``GET /worklet.js`` its AudioWorklet):
  it takes the microphone, resamples it to 16 kHz mono and draws the face from the frames it gets
  back, with the latency shown;
- ``/ws`` — a session: binary messages of s16le PCM at 16 kHz (20–100 ms each, in order), then
  the text message ``{"end": true}``. The server answers one text message per frame, the JSON
  lines shape ``{"t", "phone", "latency_ms", "weights"}`` plus ``"faps"`` (the 15 FAPs the page
  draws), and after the last frame ``{"end": true, "summary": {…}}``.

The sessions' synthesis runs in engine processes (:class:`avdb.live.workers.EnginePool`, ``--workers
N``), or in this process (:class:`LocalEngines`: ``--workers 1``, on the event loop's thread or one
worker thread, ``in_loop=False``); either way in lock-step (:func:`avdb.live.engine.synthesize_step`:
one search, one rendering and one ARKit map for every session of a process with frames due). This
process keeps the page, the connections, the clocks and the deadlines. At most
``LiveConfig.max_sessions`` run at once; more connections are closed at once with code 1013 ("try
again later"). A session ends with one log line, and the server goes on
serving the others, when its client disconnects, sends a malformed message (a text message that
is not ``{"end": true}``, an odd-length binary one) or one over ``max_message_bytes`` (1009), goes
quiet for ``idle_timeout_s``, or reads too slowly (frames waiting and none taken for ``send_queue_s``:
1008). A frame later than look-ahead + ``drop_margin_ms`` is dropped (not sent).
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import signal
import socket
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from avdb.config import FAP_IDS, LiveConfig
from avdb.live.targets import frame_object

PAGE = Path(__file__).with_name("page")
RATE = 16000
MAX_PENDING_S = 20.0          # audio waiting to be synthesized; more ends the session (it outruns real time)
STEP_GAP_S = 0.0              # a synthesis step starts at least this long after the one before, so the sessions
                              # whose audio arrives meanwhile are updated together (Batcher)
SYNTH_IN_LOOP = True          # the synthesis steps run on the event loop's thread (no hand-over to a worker
                              # thread and back for every chunk and every frame, no contention for the GIL)


class SessionEnd(Exception):
    """Ends one session: ``code`` is the WebSocket close code, the message its log line."""

    def __init__(self, message: str, code: int = 1000):
        super().__init__(message)
        self.code = code


@dataclass
class SessionStats:
    sid: int
    peer: str
    audio_s: float = 0.0
    frames: int = 0
    sent: int = 0
    dropped: int = 0
    latencies_ms: list[float] = field(default_factory=list)
    progress: float = field(default_factory=time.perf_counter)   # when a frame last went out (or was dropped)

    def summary(self) -> dict:
        lat = np.asarray(self.latencies_ms)
        latency = None
        if len(lat):
            q = np.percentile(lat, [50, 95])
            latency = {"p50": round(float(q[0]), 1), "p95": round(float(q[1]), 1), "max": round(float(lat.max()), 1)}
        return {"audio_s": round(self.audio_s, 3), "frames": self.frames, "sent": self.sent, "dropped": self.dropped,
                "latency_ms": latency}

    def line(self, how: str) -> str:
        s = self.summary()
        lat = f", latency p95 {s['latency_ms']['p95']} ms" if s["latency_ms"] else ""
        return (f"session {self.sid} ({self.peer}): {how} after {self.audio_s:.2f} s of audio, {self.frames} frames, "
                f"{self.dropped} dropped{lat}")


def page_html(cfg: LiveConfig) -> str:
    """The live page, its data (the player's face geometry, avdb/render/face.py) and its scripts inline:
    the face is drawn by the report player's own ``face.js``."""
    import jinja2

    from avdb.featurize.fap import FAP_TABLE
    from avdb.render.face import player_geometry
    from avdb.reports.render import TEMPLATES

    env = jinja2.Environment(loader=jinja2.FileSystemLoader(str(PAGE)), autoescape=True,
                             undefined=jinja2.StrictUndefined)
    data = {"geometry": player_geometry(), "table": {str(k): list(v) for k, v in FAP_TABLE.items()},
            "fap_ids": list(FAP_IDS), "lookahead_ms": cfg.lookahead_ms, "fps": cfg.fps,
            "chunk_ms": cfg.chunk_ms}
    return env.get_template("live.html").render(
        data=data, style=(TEMPLATES / "style.css").read_text(encoding="utf-8"),
        face=(TEMPLATES / "face.js").read_text(encoding="utf-8"),       # the report player's face drawing
        script=(PAGE / "live.js").read_text(encoding="utf-8"))


class Batcher:
    """The sessions' synthesis in lock-step, on the event loop ``loop`` (set: steps are scheduled on
    it) or on ``executor``'s one worker thread: audio that has come in for any session since the
    last step is heard by its front end, then every session with frames due is updated at once
    (:func:`avdb.live.engine.update_many`: one search, one rendering and one ARKit map for them
    all). A step that fails ends only the sessions it failed for."""

    def __init__(self, executor: ThreadPoolExecutor, *, gap_s: float = 0.0, loop=None):
        self.executor = executor
        self.loop = loop                         # an event loop: the steps run on it (its thread) instead
        self.gap_s = gap_s                       # a step starts at least this long after the one before
        self._lock = threading.Lock()
        self._pending: dict[int, list] = {}      # id(engine) → [engine, [chunks], end?, deliver]
        self._scheduled = False
        self._last = -np.inf
        self.steps = 0
        self.updates = 0

    def hear(self, engine, x: np.ndarray, deliver) -> None:
        self._add(engine, x, False, deliver)

    def end(self, engine, deliver) -> None:
        self._add(engine, None, True, deliver)

    def _add(self, engine, x, end: bool, deliver) -> None:
        with self._lock:
            item = self._pending.setdefault(id(engine), [engine, [], False, deliver])
            if x is not None:
                item[1].append(x)
            item[2] = item[2] or end
            item[3] = deliver
            if not self._scheduled:
                self._scheduled = True
                if self.loop is None:
                    self.executor.submit(self._step)
                else:
                    wait = self._last + self.gap_s - time.perf_counter()
                    if wait > 0:
                        self.loop.call_later(wait, self._step)
                    else:
                        self.loop.call_soon(self._step)

    def forget(self, engine) -> None:
        """The session is over: drop what it still had waiting, close its stream (worker thread)."""
        with self._lock:
            self._pending.pop(id(engine), None)
        engine.close()

    def _step(self) -> None:
        from avdb.live.engine import synthesize_step

        wait = self._last + self.gap_s - time.perf_counter()
        if wait > 0 and self.loop is None:    # chunks of other sessions arriving meanwhile join this step
            time.sleep(wait)
        self._last = time.perf_counter()
        with self._lock:
            work, self._pending, self._scheduled = list(self._pending.values()), {}, False
        if not work:
            return
        self.steps += 1
        results = synthesize_step([(engine, chunks, end) for engine, chunks, end, _ in work])
        self.updates += sum(r is not None for r in results)
        for (_, _, _, deliver), frames in zip(work, results):
            deliver(frames)


class LocalEngines:
    """The sessions' synthesis in the server's own process (``--workers 1``): one :class:`Batcher`
    on the event loop's thread (``in_loop``) or one worker thread. Sessions are named by ids, as
    :class:`avdb.live.workers.EnginePool`'s are."""

    def __init__(self, model, *, cfg: LiveConfig, step_gap_s: float = STEP_GAP_S, in_loop: bool = SYNTH_IN_LOOP):
        self.model, self.cfg, self.in_loop = model, cfg, in_loop
        self.executor = ThreadPoolExecutor(max_workers=1, thread_name_prefix="avdb-live")
        self.batcher = Batcher(self.executor, gap_s=step_gap_s)
        self._engines: dict[int, object] = {}
        self._next = 1

    def start(self, aligner: str) -> str:
        """The front end kind ``aligner`` gives (a pocketsphinx decoder ready per session it needs one)."""
        return self.model.ready_for(aligner, self.cfg.max_sessions)

    def attach(self, loop) -> None:
        if self.in_loop:
            self.batcher.loop = loop

    async def open(self, aligner: str) -> int | None:
        engine = await self._synth(lambda: self.model.stream(aligner=aligner, cfg=self.cfg))
        sid, self._next = self._next, self._next + 1
        self._engines[sid] = engine
        return sid

    def hear(self, sid: int, x: np.ndarray, deliver) -> None:
        self.batcher.hear(self._engines[sid], x, deliver)

    def end(self, sid: int, deliver) -> None:
        self.batcher.end(self._engines[sid], deliver)

    async def forget(self, sid: int) -> None:
        engine = self._engines.pop(sid, None)
        if engine is not None:
            await self._synth(lambda: self.batcher.forget(engine))
        if not self._engines:                  # the candidate memo is written while no session waits on it
            await self._synth(self.model.remember)

    async def _synth(self, f):
        """``f()`` where the synthesis runs: on this thread (``in_loop``) or the worker thread."""
        if self.in_loop:
            return f()
        return await asyncio.get_running_loop().run_in_executor(self.executor, f)

    def close(self) -> None:
        self.executor.shutdown(wait=False)


class LiveServer:
    """The page and the sessions of one store: synthesized by ``engines`` (an
    :class:`avdb.live.workers.EnginePool`), or in this process from ``model`` (a
    :class:`avdb.live.model.LiveModel`: :class:`LocalEngines`)."""

    def __init__(self, model=None, *, cfg: LiveConfig = LiveConfig(), aligner: str = "auto", say=None,
                 step_gap_s: float = STEP_GAP_S, in_loop: bool = SYNTH_IN_LOOP, engines=None):
        self.cfg, self.aligner = cfg, aligner
        self.say = say or (lambda _m: None)
        self.active = 0
        self.served = 0
        self.refused = 0
        self._next = 1
        if engines is None:
            engines = LocalEngines(model, cfg=cfg, step_gap_s=step_gap_s, in_loop=in_loop)
            self.kind = engines.start(aligner)
        else:
            self.kind = engines.kind
            engines.say = self._say              # a worker's end is a line of this server's log
        self.engines = engines
        self.page = page_html(cfg).encode("utf-8")
        self.worklet = (PAGE / "worklet.js").read_bytes()
        self.log: list[str] = []

    def _say(self, line: str) -> None:
        self.log.append(line)
        self.say(line)

    # -- HTTP: the page ------------------------------------------------------------------------------
    def process_request(self, connection, request):
        from websockets.datastructures import Headers
        from websockets.http11 import Response

        path = request.path.split("?", 1)[0]
        if path == "/ws":
            return None
        body = {"/": (self.page, "text/html; charset=utf-8"), "/index.html": (self.page, "text/html; charset=utf-8"),
                "/worklet.js": (self.worklet, "text/javascript; charset=utf-8")}.get(path)
        if body is None:
            return connection.respond(404, "not found: the live page is at /, its WebSocket at /ws\n")
        headers = Headers([("Content-Type", body[1]), ("Content-Length", str(len(body[0]))),
                           ("Cache-Control", "no-store")])
        return Response(200, "OK", headers, body[0])

    # -- WebSocket: one session ---------------------------------------------------------------------
    async def handler(self, ws) -> None:
        from websockets.exceptions import ConnectionClosed

        sid, self._next = self._next, self._next + 1
        peer = "{}:{}".format(*ws.remote_address[:2]) if ws.remote_address else "?"
        if self.active >= self.cfg.max_sessions:
            self.refused += 1
            self._say(f"session {sid} ({peer}): refused, {self.active} sessions already running "
                      f"(at most {self.cfg.max_sessions})")
            await ws.close(1013, f"busy: {self.active} live sessions already (try again later)")
            return
        self.active += 1
        self.served += 1
        stats = SessionStats(sid, peer)
        _small_send_buffer(ws)
        loop = asyncio.get_running_loop()
        inbox = Inbox()                       # reading (and the clock of the first audio) starts now
        reader = asyncio.create_task(inbox.read(ws))
        self.engines.attach(loop)
        try:
            sid_engine = await self.engines.open(self.aligner)
        except Exception:                     # noqa: BLE001 — this session only
            sid_engine = None
        if sid_engine is None:                # its synthesis cannot start (no engine process is left)
            reader.cancel()
            self.active -= 1
            self.served -= 1
            self.refused += 1
            self._say(f"session {sid} ({peer}): refused, its synthesis could not start (is an engine process left?)")
            await ws.close(1011, "the live engine could not start this session (see the server's log)")
            return
        out: asyncio.Queue = asyncio.Queue()
        origin: list[float] = []
        sender = asyncio.create_task(self._send_frames(ws, out, stats))
        how = "ended by the client"
        code: int | None = 1000
        try:
            while True:
                try:
                    item = await inbox.get(self.cfg.idle_timeout_s)
                except TimeoutError:
                    raise SessionEnd(f"closed: nothing received for {self.cfg.idle_timeout_s:g} s", 1000) from None
                audio, item = inbox.take_audio(item)          # every audio message already in, at once
                if audio:
                    x = np.concatenate([_pcm(m) for m in audio])
                    if not origin:                   # the stream's start: its first audio's arrival
                        origin.append(inbox.first_audio if inbox.first_audio is not None else time.perf_counter())
                    stats.audio_s += len(x) / RATE
                    if out.empty():                  # a sender with nothing to send is not stalled
                        stats.progress = time.perf_counter()
                    self.engines.hear(sid_engine, x, self._deliver(loop, out, inbox, origin[0]))
                    stalled = time.perf_counter() - stats.progress
                    if out.qsize() and stalled > self.cfg.send_queue_s:
                        raise SessionEnd(f"ended: the client reads too slowly ({out.qsize()} frames waiting, none "
                                         f"taken for {stalled:.1f} s)", 1008)
                    if inbox.pending_s > MAX_PENDING_S:
                        raise SessionEnd(f"ended: the client sends audio faster than real time (over {MAX_PENDING_S:g} s "
                                         "waiting)", 1008)
                if item is None:
                    continue
                if isinstance(item, BaseException):
                    raise item
                if not isinstance(item, str) or not _is_end(item):
                    raise SessionEnd("ended: malformed message (text messages must be {\"end\": true}; audio goes "
                                     "in binary messages of s16le PCM)", 1003)
                self.engines.end(sid_engine, self._deliver(loop, out, inbox, origin[0] if origin else time.perf_counter(),
                                                       last=True))
                await asyncio.wait_for(sender, timeout=max(30.0, self.cfg.send_queue_s * 2))
                how = "finished"
                await ws.close(1000, "done")
                break
        except SessionEnd as exc:
            how, code = str(exc), exc.code
        except ConnectionClosed as exc:
            rcvd = exc.rcvd
            if exc.sent is not None and exc.sent.code == 1009:
                how = f"ended: a message over {self.cfg.max_message_bytes} bytes (1 MiB)"
            elif rcvd is not None and rcvd.code in (1000, 1001):
                how = "ended: the client closed the connection"
            else:
                how = "ended: the client disconnected"
            code = None
        except TimeoutError:
            how, code = "ended: the client stopped reading its frames", 1008
        finally:
            await self.engines.forget(sid_engine)
            for task in (sender, reader):
                task.cancel()
                with contextlib.suppress(asyncio.CancelledError, Exception):
                    await task
            if code is not None and code != 1000 or how.startswith("closed"):
                with contextlib.suppress(Exception):
                    await asyncio.wait_for(ws.close(code or 1000, how[:120]), timeout=2.0)
            self._say(stats.line(how))
            self.active -= 1

    def _queue(self, frames, out: asyncio.Queue, origin: float) -> None:
        for i in range(len(frames)):
            out.put_nowait((float(frames.t[i]), frames.phone[i], frames.weights[i], frames.faps[i], origin))

    def _deliver(self, loop, out: asyncio.Queue, inbox: Inbox, origin: float, *, last: bool = False):
        """A callback for the synthesis thread: a session's frames (then, if ``last``, its end) onto
        its queue, in the event loop's thread; None (its synthesis failed) ends the session."""
        def deliver(frames) -> None:
            def put() -> None:
                if frames is None:            # the session's reader and its sender (it may be finishing) both end
                    failed = SessionEnd("ended: its synthesis failed (an internal error)", 1011)
                    inbox.queue.put_nowait(failed)
                    out.put_nowait(failed)
                    return
                self._queue(frames, out, origin)
                if last:
                    out.put_nowait({"end": True})
            loop.call_soon_threadsafe(put)
        return deliver

    async def _send_frames(self, ws, out: asyncio.Queue, stats: SessionStats) -> None:
        deadline = (self.cfg.lookahead_ms + self.cfg.drop_margin_ms) / 1000.0
        while True:
            item = await out.get()
            if isinstance(item, SessionEnd):
                raise item
            if isinstance(item, dict):
                await ws.send(json.dumps({**item, "summary": stats.summary()}))
                return
            t, phone, weights, faps, origin = item
            stats.frames += 1
            late = time.perf_counter() - (origin + t)
            stats.latencies_ms.append(1000.0 * late)
            if late > deadline:
                stats.dropped += 1
                stats.progress = time.perf_counter()
                continue
            msg = frame_object(t, phone, 1000.0 * late, weights)
            msg["faps"] = [None if not np.isfinite(v) else round(float(v), 2) for v in faps]
            await ws.send(json.dumps(msg, separators=(",", ":")))
            stats.sent += 1
            stats.progress = time.perf_counter()

    # -- running -----------------------------------------------------------------------------------
    async def run(self, host: str, port: int, *, ready=None, stop: asyncio.Event | None = None) -> None:
        from websockets.asyncio.server import serve

        async with serve(self.handler, host, port, process_request=self.process_request,
                         max_size=self.cfg.max_message_bytes, max_queue=8, ping_interval=20, ping_timeout=20,
                         compression=None, close_timeout=2) as server:
            bound = server.sockets[0].getsockname()[1]
            if ready is not None:
                ready(bound)
            if stop is None:                   # the command: SIGTERM (a service manager's stop) ends it as Ctrl-C does
                stop = asyncio.Event()
                with contextlib.suppress(ValueError, RuntimeError, NotImplementedError):   # (not the main thread)
                    asyncio.get_running_loop().add_signal_handler(signal.SIGTERM, stop.set)
            await stop.wait()


class Inbox:
    """A session's received messages, in order, with the bytes of audio still waiting."""

    def __init__(self):
        self.queue: asyncio.Queue = asyncio.Queue()
        self.audio_bytes = 0
        self.first_audio: float | None = None      # when the first audio arrived, less its duration

    async def read(self, ws) -> None:
        """Every message of the session, then the exception that ended the connection."""
        try:
            while True:
                msg = await ws.recv()
                if isinstance(msg, (bytes, bytearray)):
                    self.audio_bytes += len(msg)
                    if self.first_audio is None:
                        self.first_audio = time.perf_counter() - len(msg) / 2 / RATE
                self.queue.put_nowait(msg)
        except Exception as exc:     # noqa: BLE001 — ConnectionClosed above all: the session handles it
            self.queue.put_nowait(exc)

    async def get(self, timeout: float):
        return self._took(await asyncio.wait_for(self.queue.get(), timeout=timeout))

    def _took(self, item):
        if isinstance(item, (bytes, bytearray)):
            self.audio_bytes -= len(item)
        return item

    def take_audio(self, item) -> tuple[list[bytes | bytearray], object]:
        """(the audio messages from ``item`` on that are already in, the next other item or None):
        the synthesizer catches up on audio that waited in one update, as a microphone's buffer is read."""
        audio: list[bytes | bytearray] = []
        while isinstance(item, (bytes, bytearray)):
            audio.append(item)
            if self.queue.empty():
                return audio, None
            item = self._took(self.queue.get_nowait())
        return audio, item

    @property
    def pending_s(self) -> float:
        return self.audio_bytes / 2 / RATE


def _pcm(msg: bytes | bytearray) -> np.ndarray:
    if len(msg) % 2:
        raise SessionEnd(f"ended: malformed message (a binary message of {len(msg)} bytes is not s16le PCM)", 1007)
    return np.frombuffer(bytes(msg), dtype="<i2").astype(np.float32) / 32768.0


def _is_end(msg: str) -> bool:
    try:
        obj = json.loads(msg)
    except (json.JSONDecodeError, TypeError):
        return False
    return isinstance(obj, dict) and obj.get("end") is True


def _small_send_buffer(ws, size: int = 1 << 16) -> None:
    """A small kernel send buffer, so a client that stops reading shows up within seconds."""
    sock = ws.transport.get_extra_info("socket") if ws.transport is not None else None
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, size)


class ServerThread:
    """A :class:`LiveServer` on its own event loop thread (tests, ``avdb bench``): ``port`` once
    started, :meth:`stop` to end it."""

    def __init__(self, server: LiveServer, host: str = "127.0.0.1", port: int = 0):
        self.server = server
        self._ready = threading.Event()
        self.port: int | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._stop: asyncio.Event | None = None
        self._thread = threading.Thread(target=self._main, args=(host, port), daemon=True)
        self._error: BaseException | None = None
        self._thread.start()
        if not self._ready.wait(30) or self._error is not None:
            raise RuntimeError(f"the live server did not start: {self._error}")

    def _main(self, host: str, port: int) -> None:
        self._loop = asyncio.new_event_loop()
        self._stop = asyncio.Event()

        def ready(p: int) -> None:
            self.port = p
            self._ready.set()

        try:
            self._loop.run_until_complete(self.server.run(host, port, ready=ready, stop=self._stop))
        except BaseException as exc:          # noqa: BLE001 — reported to the starting thread
            self._error = exc
            self._ready.set()
        finally:
            self._loop.close()

    def stop(self) -> None:
        if self._loop is not None and self._stop is not None and not self._loop.is_closed():
            self._loop.call_soon_threadsafe(self._stop.set)
        self._thread.join(10)


def serve(store, *, host: str = "127.0.0.1", port: int = 8765, lookahead_ms: float = 100.0, fps: float = 60.0,
          aligner: str = "auto", max_sessions: int = LiveConfig.max_sessions, workers: int = LiveConfig.workers,
          step_gap_s: float = STEP_GAP_S, say=None) -> None:
    """``avdb live``: load the store's live model (in ``workers`` engine processes, 0: one per core
    up to ``max_sessions``; 1: in this process) and serve until Ctrl-C."""
    from avdb.errors import AvdbError
    from avdb.live.model import ALIGNERS, load_live_model
    from avdb.live.workers import EnginePool, auto_workers
    from avdb.select.lockstep import one_blas_thread

    cfg = LiveConfig(lookahead_ms=lookahead_ms, fps=fps, max_sessions=max_sessions, workers=workers)
    if not 0 <= port < 65536:
        raise AvdbError(f"--port {port}: must be 1…65535 (0: any free port)")
    if aligner not in ALIGNERS:
        raise AvdbError(f"--aligner {aligner!r}: use one of {', '.join(ALIGNERS)}")
    n = auto_workers(cfg) if cfg.workers == 0 else cfg.workers
    say = say or print
    if n > 1:
        path = store.path
        store.close()                                  # each worker opens it to load the model
        server = LiveServer(cfg=cfg, aligner=aligner, say=say, step_gap_s=step_gap_s,
                            engines=EnginePool(path, workers=n, cfg=cfg, aligner=aligner, say=say))
    else:
        model = load_live_model(store)
        store.close()                                  # serving needs no store: others may open it
        server = LiveServer(model, cfg=cfg, aligner=aligner, say=say, step_gap_s=step_gap_s)

    def ready(bound: int) -> None:
        where = f"http://{host if ':' not in host else '[' + host + ']'}:{bound}/"
        engines = "this process" if n == 1 else f"{n} engine processes"
        say(f"avdb live: open {where} (front end {server.kind}, look-ahead {lookahead_ms:g} ms, {fps:g} fps; "
            f"at most {cfg.max_sessions} sessions at once, synthesized by {engines}) — Ctrl-C stops")
        if host not in ("127.0.0.1", "localhost", "::1"):
            say(f"note: listening on {host}, not only this machine; browsers allow the microphone on http:// "
                "pages from 127.0.0.1 / localhost only")

    try:
        with one_blas_thread():                        # the sessions' small solves: BLAS threads would only compete
            asyncio.run(server.run(host, port, ready=ready))
    except OSError as exc:
        raise AvdbError(f"--host {host} --port {port}: cannot listen there ({exc.strerror or exc}) — "
                        f"{_listen_hint(exc, port)}") from None
    except KeyboardInterrupt:
        say("avdb live: stopped")
    else:
        say("avdb live: stopped (SIGTERM)")
    finally:
        server.engines.close()


def _listen_hint(exc: OSError, port: int) -> str:
    """What to do when the server cannot bind: by the cause, not always "the port is busy"."""
    import errno
    import socket

    if isinstance(exc, socket.gaierror) or exc.errno == errno.EADDRNOTAVAIL:
        return "give an address of this machine (127.0.0.1 for this machine only, 0.0.0.0 for every interface)"
    if exc.errno == errno.EACCES and 0 < port < 1024:
        return "ports below 1024 need administrator rights: try --port 8765, or --port 0 for any free one"
    return "is another server using the port? try --port 0 or another"

