"""Stream targets as their receivers read them: a VMC (OSC) server and a Live Link Face UDP socket
get every frame in order with the right names and values; JSON lines; ``--to`` parsing."""

from __future__ import annotations

import json
import socket
import threading

import numpy as np
import pytest

from avdb.errors import AvdbError
from avdb.live.sources import WavSource
from avdb.live.stream import run_stream
from avdb.live.targets import (
    JsonlTarget,
    LiveLinkTarget,
    VmcTarget,
    livelink_packet,
    parse_target,
    read_livelink_packet,
)
from avdb.retarget.arkit import ARKIT_NAMES, DRIVEN


class Recorded:
    """Wraps a target and keeps what it was asked to send."""

    def __init__(self, inner):
        self.inner, self.frames = inner, []
        self.notice = getattr(inner, "notice", None)

    def send(self, k, t, phone, latency_ms, weights):
        self.frames.append((k, t, phone, np.array(weights)))
        self.inner.send(k, t, phone, latency_ms, weights)

    def complete(self):
        self.inner.complete()

    def close(self):
        self.inner.close()


def free_udp_socket() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    return s


@pytest.mark.parametrize("text, kind, host, port", [
    ("osc://127.0.0.1:9000", "osc", "127.0.0.1", 9000), ("osc://localhost", "osc", "localhost", 39539),
    ("livelink://10.0.0.2", "livelink", "10.0.0.2", 11111), ("livelink://[::1]:7000", "livelink", "::1", 7000)])
def test_targets_parse_with_their_default_ports(text, kind, host, port):
    spec = parse_target(text)
    assert (spec.kind, spec.host, spec.port) == (kind, host, port)


@pytest.mark.parametrize("text, says", [("udp://x", "not a target"), ("osc://:9", "give a host"),
                                        ("osc://h:port", "not a number"), ("livelink://h:70000", "1…65535"),
                                        ("jsonl:", "give a file")])
def test_a_wrong_target_is_one_clear_error(text, says):
    with pytest.raises(AvdbError, match=says):
        parse_target(text)


def test_a_live_link_packet_has_the_documented_layout():
    w = np.linspace(0, 1, 52)
    p = livelink_packet("0f8fad5b-d9cb-469f-a165-70867728950e", "avdb", 42, w, fps=60)
    assert p[0] == 6 and p[1:5] == (36).to_bytes(4, "big")             # version 6, then the id's length
    got = read_livelink_packet(p)
    assert (got["device_id"], got["subject"], got["frame"], got["fps"]) == \
        ("0f8fad5b-d9cb-469f-a165-70867728950e", "avdb", 42, (60, 1))
    assert len(got["values"]) == 61 and np.allclose(got["values"][:52], w, atol=1e-6) and not got["values"][52:].any()
    assert len(p) == 1 + 4 + 36 + 4 + 4 + 4 + 4 + 8 + 1 + 61 * 4


def test_a_vmc_receiver_gets_every_frame_in_order(live_model, test_take):
    from pythonosc.dispatcher import Dispatcher
    from pythonosc.osc_server import BlockingOSCUDPServer

    got: list = []
    lock = threading.Lock()
    d = Dispatcher()
    d.map("/VMC/Ext/Blend/Val", lambda addr, name, value: got.append((name, value)))
    d.map("/VMC/Ext/Blend/Apply", lambda addr: got.append(("<apply>", None)))
    # one thread handles the datagrams in arrival order (a threading server's handlers could
    # interleave two bundles' messages in ``got``: the receiver's race, not the stream's)
    server = BlockingOSCUDPServer(("127.0.0.1", 0), d)
    server.socket.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    try:
        wav, _ = test_take
        target = Recorded(VmcTarget("127.0.0.1", server.server_address[1]))
        assert "cannot be detected" in target.notice
        said = []
        r = run_stream(live_model, WavSource(wav, pace=False), target, aligner="corpus", say=said.append)
        assert said == [target.notice]                                     # said once, not per frame
        for _ in range(100):
            with lock:
                if len(got) >= 53 * r.sent:
                    break
            threading.Event().wait(0.05)
    finally:
        server.shutdown()
        server.server_close()
    assert r.sent == len(target.frames) > 100
    assert len(got) == 53 * r.sent
    for i, (_, _, _, w) in enumerate(target.frames):
        frame = got[53 * i: 53 * (i + 1)]
        assert [n for n, _ in frame] == [*ARKIT_NAMES, "<apply>"]          # all 52 names, then Apply
        np.testing.assert_allclose([v for _, v in frame[:52]], w, atol=1e-6)
    values = np.array([[v for _, v in got[53 * i: 53 * i + 52]] for i in range(r.sent)])
    undriven = [j for j, n in enumerate(ARKIT_NAMES) if n not in DRIVEN]
    assert not values[:, undriven].any() and values[:, ARKIT_NAMES.index("JawOpen")].std() > 0.05


def test_a_live_link_receiver_decodes_every_frame_in_order(live_model, test_take):
    sock = free_udp_socket()
    sock.settimeout(2.0)
    wav, _ = test_take
    target = Recorded(LiveLinkTarget("127.0.0.1", sock.getsockname()[1], subject="face01", fps=60))
    r = run_stream(live_model, WavSource(wav, pace=False), target, aligner="corpus")
    packets = []
    try:
        while len(packets) < r.sent:
            packets.append(read_livelink_packet(sock.recv(65536)))
    except TimeoutError:
        pass
    finally:
        sock.close()
    assert len(packets) == r.sent == len(target.frames) > 100
    assert {p["device_id"] for p in packets} == {target.inner.device_id} and {p["subject"] for p in packets} == {"face01"}
    assert [p["frame"] for p in packets] == [k for k, *_ in target.frames] == list(range(r.sent))
    for p, (_, _, _, w) in zip(packets, target.frames):
        assert p["version"] == 6 and p["fps"] == (60, 1)
        np.testing.assert_allclose(p["values"][:52], w, atol=1e-6)
        assert not p["values"][52:].any()                                # head and eyes: not driven


def test_udp_keeps_sending_when_nobody_listens(live_model, test_take):
    sock = free_udp_socket()
    port = sock.getsockname()[1]
    sock.close()                                      # nothing listens on this port any more
    wav, _ = test_take
    r = run_stream(live_model, WavSource(wav, pace=False), VmcTarget("127.0.0.1", port), aligner="corpus")
    assert r.sent == r.frames > 100 and r.dropped == 0


def test_json_lines_carry_time_phone_latency_and_all_weights(live_model, test_take, tmp_path):
    wav, _ = test_take
    out = tmp_path / "s.jsonl"
    r = run_stream(live_model, WavSource(wav, pace=True), JsonlTarget(str(out)), aligner="corpus")
    lines = [json.loads(ln) for ln in out.read_text().splitlines()]
    assert len(lines) == r.sent and r.sent + r.dropped == r.frames
    assert set(lines[0]) == {"t", "phone", "latency_ms", "weights"} and list(lines[0]["weights"]) == list(ARKIT_NAMES)
    t = [ln["t"] for ln in lines]
    assert t == sorted(t) and all(0 <= ln["weights"]["JawOpen"] <= 1 for ln in lines)
    assert all(ln["latency_ms"] >= r.lookahead_ms - 1 for ln in lines[:-8])   # none is sent before its look-ahead (the last ones: at the end)
    lat = r.latency()
    assert lat is not None and lat["p50"] <= lat["p95"] <= lat["max"]



@pytest.mark.parametrize("sig", ["SIGINT", "SIGTERM"])
def test_a_microphone_stream_stopped_by_ctrl_c_or_sigterm_ends_as_a_file_does(live_model, test_take, tmp_path,
                                                                                 monkeypatch, sig):
    """A microphone has no end but a stop: Ctrl-C or a service manager's SIGTERM, wherever it lands
    (here while audio keeps coming), ends the stream between chunks: every frame heard is decided and
    sent, the stream reports, and the handlers are back afterwards. (A SIGTERM killed it mid-frame.)"""
    import os
    import signal
    import sys
    import types

    from avdb.corpus.audio import read_wav
    from avdb.live.sources import MicSource

    samples = read_wav(test_take[0]).samples

    class InputStream:                          # sounddevice's, fed from a recording at real time
        def __init__(self, *, samplerate, channels, dtype, blocksize, device, callback):
            self.block, self.callback, self.done = blocksize, callback, threading.Event()

        def __enter__(self):
            def play():
                for k, a in enumerate(range(0, len(samples) - self.block, self.block)):
                    if self.done.wait(self.block / 16000):
                        return
                    self.callback(samples[a:a + self.block, None], self.block, None, None)
                    if k == 40:                 # 0.8 s heard: stopped, while the voice goes on
                        os.kill(os.getpid(), getattr(signal, sig))
            self.thread = threading.Thread(target=play, daemon=True)
            self.thread.start()
            return self

        def __exit__(self, *exc):
            self.done.set()
            self.thread.join()

    monkeypatch.setitem(sys.modules, "sounddevice", types.SimpleNamespace(InputStream=InputStream,
                                                                            PortAudioError=OSError))
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    out = tmp_path / "mic.jsonl"
    r = run_stream(live_model, MicSource(), JsonlTarget(str(out)), aligner="corpus")
    t = [json.loads(ln)["t"] for ln in out.read_text().splitlines()]
    assert 0.8 <= r.audio_s < len(samples) / 16000 - 0.3                # it stopped soon after the stop
    assert len(t) == r.sent and r.sent + r.dropped == r.frames and t == sorted(t)
    assert t[-1] >= r.audio_s - 1 / 60 and r.frames >= r.audio_s * 60  # every frame heard was decided
    assert {s: signal.getsignal(s) for s in before} == before


def test_a_stream_that_sent_no_frame_leaves_its_own_empty_file(tmp_path):
    """The file opens at the first frame (a refused stream leaves an existing file as it was); a
    stream that ended well with every frame dropped must not leave the previous stream's frames."""
    from avdb.live.targets import JsonlTarget

    out = tmp_path / "x.jsonl"
    out.write_text("the last stream's frames\n")
    failed = JsonlTarget(str(out))
    failed.close()                                   # (refused before any frame)
    assert out.read_text() == "the last stream's frames\n"
    ended = JsonlTarget(str(out))
    ended.complete()
    ended.close()
    assert out.read_text() == ""

