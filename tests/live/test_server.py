"""The live server on 127.0.0.1: a session's frames, and sessions that go wrong (a client that
disconnects, a malformed or oversized message, a slow reader, 50 connections at once) each ending
with one log line while the server keeps serving the others. Every test is bounded in time."""

from __future__ import annotations

import json
import socket
import time
import urllib.error
import urllib.request

import numpy as np
import pytest

from avdb.config import LiveConfig
from avdb.corpus.audio import read_wav
from avdb.live.server import LiveServer, ServerThread
from avdb.retarget.arkit import ARKIT_NAMES
from tests.live.clients import burst

CFG = LiveConfig(drop_margin_ms=60_000, max_sessions=4, send_queue_s=0.5, idle_timeout_s=5)


@pytest.fixture(scope="module")
def server(live_model):
    srv = LiveServer(live_model, cfg=CFG, aligner="corpus")
    thread = ServerThread(srv)
    yield srv, thread.port
    thread.stop()


@pytest.fixture(scope="module")
def pcm(test_take) -> bytes:
    x = read_wav(test_take[0]).samples
    return (np.clip(x, -1, 1) * 32767).astype("<i2").tobytes()


def url(port, path="/ws"):
    return f"ws://127.0.0.1:{port}{path}"


def chunks(pcm: bytes, ms: int = 40):
    step = 32 * ms
    return [pcm[a:a + step] for a in range(0, len(pcm), step)]


def wait_log(srv, n: int, timeout: float = 20.0) -> list[str]:
    end = time.monotonic() + timeout
    while len(srv.log) < n and time.monotonic() < end:
        time.sleep(0.05)
    return srv.log[:]


def settled(srv, timeout: float = 20.0) -> int:
    """The number of log lines once no session is running (earlier sessions have said their line)."""
    end = time.monotonic() + timeout
    while srv.active and time.monotonic() < end:
        time.sleep(0.05)
    return len(srv.log)


def session(port, pcm: bytes) -> tuple[list[dict], dict]:
    from websockets.sync.client import connect

    frames, end = [], None
    with connect(url(port), open_timeout=10, close_timeout=5) as ws:
        for c in chunks(pcm):
            ws.send(c)
        ws.send(json.dumps({"end": True}))
        while end is None:
            m = json.loads(ws.recv(timeout=60))
            if m.get("end"):
                end = m
            else:
                frames.append(m)
    return frames, end


def test_a_session_gets_every_frame_in_the_json_lines_shape(server, pcm):
    srv, port = server
    n = settled(srv)
    frames, end = session(port, pcm)
    duration = len(pcm) / 2 / 16000
    assert len(frames) == int(np.floor(duration * 60)) + 1 == end["summary"]["sent"]
    assert set(frames[0]) == {"t", "phone", "latency_ms", "weights", "faps"}
    assert list(frames[0]["weights"]) == list(ARKIT_NAMES) and len(frames[0]["faps"]) == 15
    assert [f["t"] for f in frames] == sorted(f["t"] for f in frames)
    assert max(f["weights"]["JawOpen"] for f in frames) > 0.3
    log = wait_log(srv, n + 1)
    assert len(log) == n + 1 and "finished" in log[-1] and "0 dropped" in log[-1]


def test_the_page_and_its_worklet_are_served_and_nothing_else(server):
    _, port = server
    page = urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=10).read().decode()
    assert 'id="live-data"' in page and "AudioWorkletNode" in page and "/ws" in page
    assert "registerProcessor" in urllib.request.urlopen(f"http://127.0.0.1:{port}/worklet.js", timeout=10).read().decode()
    with pytest.raises(urllib.error.HTTPError) as err:
        urllib.request.urlopen(f"http://127.0.0.1:{port}/etc/passwd", timeout=10)
    assert err.value.code == 404


@pytest.mark.parametrize("bad, code, says", [
    ("hello", 1003, "malformed message"), (b"\x01\x02\x03", 1007, "malformed message"),
    (b"\x00" * ((1 << 20) + 2), 1009, "over 1048576 bytes")])
def test_a_bad_message_ends_that_session_with_one_line(server, pcm, bad, code, says):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    srv, port = server
    n = settled(srv)
    with connect(url(port), open_timeout=10, close_timeout=5, max_size=None) as ws:
        ws.send(chunks(pcm)[0])
        ws.send(bad)
        with pytest.raises(ConnectionClosed) as closed:
            for _ in range(1000):
                ws.recv(timeout=20)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == code
    log = wait_log(srv, n + 1)
    assert len(log) == n + 1 and says in log[-1]
    frames, _ = session(port, pcm)                    # … and the server goes on serving
    assert len(frames) > 100


def test_a_client_that_disconnects_ends_only_its_session(server, pcm):
    from websockets.sync.client import connect

    srv, port = server
    n = settled(srv)
    with connect(url(port), open_timeout=10, close_timeout=1) as ws:
        for c in chunks(pcm)[:20]:
            ws.send(c)
        ws.socket.shutdown(socket.SHUT_RDWR)        # gone, without a closing handshake
        ws.socket.close()
    log = wait_log(srv, n + 1)
    assert len(log) == n + 1 and "disconnected" in log[-1]
    frames, _ = session(port, pcm)
    assert len(frames) > 100


def test_a_client_that_does_not_read_is_ended_as_too_slow(server, pcm):
    from websockets.sync.client import connect

    srv, port = server
    n = settled(srv)
    sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    sock.connect(("127.0.0.1", port))
    with connect(url(port), sock=sock, open_timeout=10, close_timeout=1) as ws:
        end = time.monotonic() + 60
        while len(srv.log) == n and time.monotonic() < end:
            try:
                for c in chunks(pcm):
                    ws.send(c)
                    time.sleep(0.005)               # 40 ms of audio every 5 ms: faster than real time, not a flood
            except Exception:                       # the server has closed it
                break
        sock.close()
    log = wait_log(srv, n + 1)
    assert len(log) == n + 1 and "reads too slowly" in log[-1]
    frames, _ = session(port, pcm)
    assert len(frames) > 100


def test_fifty_connections_at_once_are_served_or_refused_cleanly(server, pcm):
    srv, port = server
    n = settled(srv)
    outcome = burst(port, pcm[: 32 * 400], 50)         # 50 connections at once, 0.4 s each
    assert set(outcome) <= {"served", "refused"}, outcome
    assert outcome.count("served") >= 1 and outcome.count("refused") >= 1
    log = wait_log(srv, n + 50)
    assert len(log) == n + 50
    assert sum("refused" in ln for ln in log[n:]) == outcome.count("refused")
    assert srv.active == 0
    frames, _ = session(port, pcm)
    assert len(frames) > 100


def test_sessions_whose_audio_arrives_within_the_step_gap_are_updated_together(live_model, test_take):
    """Batcher(gap_s): a step starts no sooner than gap_s after the one before, so the audio of two
    sessions arriving meanwhile goes through one lock-step update (one search, one rendering)."""
    from concurrent.futures import ThreadPoolExecutor

    from avdb.live.server import Batcher

    x = read_wav(test_take[0]).samples[:8000]
    executor = ThreadPoolExecutor(max_workers=1)
    batcher = Batcher(executor, gap_s=0.3)
    batcher._last = time.perf_counter()                   # a step has just run
    engines = [live_model.stream(aligner="corpus") for _ in range(2)]
    got: list = []
    for e in engines:
        batcher.hear(e, x, got.append)
    executor.shutdown(wait=True)
    assert (batcher.steps, batcher.updates) == (1, 2)
    assert len(got) == 2 and all(f is not None and len(f) > 0 for f in got)
    for e in engines:
        e.close()


def test_a_session_whose_synthesis_cannot_start_is_refused_with_one_line(server, pcm, live_model, monkeypatch):
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    srv, port = server
    n = settled(srv)

    def broken(**_):
        raise RuntimeError("no engine")

    with monkeypatch.context() as m:
        m.setattr(live_model, "stream", broken)
        with connect(url(port), open_timeout=10, close_timeout=5) as ws:
            with pytest.raises(ConnectionClosed) as closed:
                ws.send(chunks(pcm)[0])
                ws.recv(timeout=20)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1011
    log = wait_log(srv, n + 1)
    assert len(log) == n + 1 and "could not start" in log[-1] and srv.active == 0
    frames, _ = session(port, pcm)                    # … and the server goes on serving
    assert len(frames) > 100


@pytest.mark.parametrize("where, says", [
    ("busy", "is another server using the port? try --port 0 or another"),
    ("192.0.2.1", "give an address of this machine (127.0.0.1 for this machine only"),   # TEST-NET-1: not ours
])
def test_a_server_that_cannot_listen_says_why(where, says, live_model, monkeypatch):
    """`avdb live --host` with an address that is not this machine's used to ask whether another
    server was using the port. (A host name that does not resolve takes the same branch; it is not
    tried here, since resolving it would leave 127.0.0.1.)"""
    import avdb.live.model
    from avdb.errors import AvdbError
    from avdb.live.server import serve

    class Store:                                   # serve() closes the store it loaded the model from
        path = None

        def close(self):
            pass

    monkeypatch.setattr(avdb.live.model, "load_live_model", lambda store: live_model)
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        host, port = ("127.0.0.1", taken.getsockname()[1]) if where == "busy" else (where, 0)
        with pytest.raises(AvdbError) as err:
            serve(Store(), host=host, port=port, workers=1, say=lambda *_: None)
    assert str(err.value).startswith(f"--host {host} --port {port}: cannot listen there (")
    assert says in str(err.value) and "\n" not in str(err.value)
