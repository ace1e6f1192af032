"""``avdb stream`` and ``avdb live`` as a user runs them: files, standard input, errors in one line."""

from __future__ import annotations

import json
import socket
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.cli_runner import run_avdb as avdb


def test_stream_a_wav_to_json_lines(live_store, test_take, tmp_path):
    wav, _ = test_take
    out = tmp_path / "a.jsonl"
    r = avdb("stream", wav, "--to", f"jsonl:{out}", "--no-pace", "--aligner", "corpus", "--db", live_store.path)
    assert r.returncode == 0, r.stderr
    import soundfile as sf

    n = int(np.floor(sf.info(str(wav)).duration * 60)) + 1
    lines = out.read_text().splitlines()
    assert len(lines) == n and f"{n} frames at 60 fps, {n} sent, 0 dropped" in r.stdout
    assert "not measured" in r.stdout and "real-time factor" in r.stdout
    assert json.loads(lines[0])["latency_ms"] is None          # unpaced: no clock to be late against


def test_stream_to_standard_output_keeps_the_summary_on_stderr(live_store, test_take):
    wav, _ = test_take
    r = avdb("stream", wav, "--to", "jsonl:-", "--no-pace", "--fps", "30", "--json", "--db", live_store.path)
    assert r.returncode == 0, r.stderr
    frames = [json.loads(ln) for ln in r.stdout.splitlines()]
    summary = json.loads(r.stderr[r.stderr.index("{"):])
    assert len(frames) == summary["sent"] == summary["frames"] and summary["fps"] == 30
    assert summary["front_end"] == "corpus"                       # auto: the store has an aligner
    assert abs(frames[1]["t"] - frames[0]["t"] - 1 / 30) < 1e-3


def test_stream_errors_are_one_line(live_store, test_take, tmp_path):
    wav, _ = test_take
    for args, says in [((wav, "--to", "udp://x"), "not a target"),
                       ((tmp_path / "none.wav", "--to", "jsonl:-"), "no such file"),
                       ((wav, "--to", "jsonl:-", "--aligner", "psychic"), "--aligner 'psychic'"),
                       ((wav, "--to", "jsonl:-", "--lookahead-ms", "-5"), "--lookahead-ms"),
                       ((wav, "--to", f"jsonl:{tmp_path}/no/such/dir/x.jsonl"), "does not exist")]:
        r = avdb("stream", *args, "--db", live_store.path)
        assert r.returncode == 1 and r.stderr.count("\n") == 1 and says in r.stderr, (args, r.stderr)


def test_stream_reads_pcm_from_standard_input_in_a_real_process(live_store, test_take, tmp_path):
    from avdb.corpus.audio import read_wav

    wav, _ = test_take
    pcm = (np.clip(read_wav(wav).samples, -1, 1) * 32767).astype("<i2").tobytes()
    live_store.close()                               # another process opens it (reopened on next use here)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx:      # a VMC receiver on this machine
        rx.bind(("127.0.0.1", 0))
        proc = subprocess.Popen([sys.executable, "-m", "avdb", "stream", "-", "--to",
                                 f"osc://127.0.0.1:{rx.getsockname()[1]}", "--json", "--db", str(live_store.path)],
                                stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        stdout, stderr = _paced_into(proc, pcm)
    assert proc.returncode == 0, stderr.decode()
    summary = json.loads(stdout)
    assert summary["source"] == "standard input" and summary["audio_s"] == round(len(pcm) / 2 / 16000, 3)
    # every frame accounted for: on a loaded machine a frame later than look-ahead + margin is dropped
    assert summary["sent"] + summary["dropped"] == summary["frames"] > 0 and summary["sent"] > summary["dropped"]
    assert summary["front_end_reason"].startswith("auto: ")          # (null where no choice was made while listening)
    # audio that arrives as it plays has a latency, and no frame goes out before its audio arrived
    lat = summary["latency_ms"]
    assert lat is not None and 0 <= lat["p50"] <= lat["max"], lat


def _paced_into(proc, pcm: bytes) -> tuple[bytes, bytes]:
    """Write ``pcm`` into ``proc``'s standard input at the pace it plays, from the moment the stream
    is ready (its target's notice on stderr), as a capture program does; its stdout and stderr."""
    import select

    assert proc.stdin is not None and proc.stderr is not None
    if not select.select([proc.stderr], [], [], 120)[0]:        # bounded: a stream that never gets ready fails
        proc.kill()
        proc.communicate()
        pytest.fail("avdb stream said nothing in 120 s")
    first = proc.stderr.readline()                   # "sending VMC to … over UDP …": the model is loaded
    start, step = time.perf_counter(), 640           # 20 ms of samples, written at the pace they play
    for k in range(0, len(pcm), step):
        time.sleep(max(0.0, start + k / 2 / 16000 - time.perf_counter()))
        proc.stdin.write(pcm[k:k + step])
        proc.stdin.flush()
    stdout, stderr = proc.communicate(timeout=300)       # (closes standard input: the end of the audio)
    return stdout, first + stderr


def test_standard_input_faster_than_real_time_has_no_latency(live_store, test_take, tmp_path, monkeypatch, capsys):
    """`cat x.pcm | avdb stream -` (all at once) reported latencies like p50 -1384 ms: the frames went
    out before their audio's time. Such a stream now says latency is not measured, and why."""
    import io

    from avdb.cli import main
    from avdb.corpus.audio import read_wav

    wav, _ = test_take
    pcm = (np.clip(read_wav(wav).samples, -1, 1) * 32767).astype("<i2").tobytes()
    monkeypatch.setattr(sys, "stdin", type("Stdin", (), {"buffer": io.BytesIO(pcm)})())
    try:
        main(["stream", "-", "--to", f"jsonl:{tmp_path / 'x.jsonl'}", "--aligner", "corpus",
              "--db", str(live_store.path)])
    except SystemExit as exc:
        assert not exc.code, exc.code
    out = capsys.readouterr().out
    assert "latency: not measured (the audio arrived faster than real time" in out, out


def test_a_piped_audio_file_of_any_kind_is_named_and_raw_samples_are_not(tmp_path):
    """`cat x.m4a | avdb stream -` streamed its bytes as samples (only a WAV was recognised)."""
    import io

    import soundfile as sf

    from avdb.live.sources import container_of
    from tests.media import encode

    y = np.sin(np.arange(16000) / 10).astype(np.float32) * 0.3
    heads = {}
    for fmt, kind in (("wav", "a WAV"), ("flac", "a FLAC"), ("ogg", "an OGG"), ("aiff", "an AIFF")):
        buf = io.BytesIO()
        sf.write(buf, y, 16000, format=fmt.upper())
        heads[kind] = buf.getvalue()[:12]
    encode(tmp_path / "x.m4a", y, 16000)
    heads["an MP4/M4A"] = (tmp_path / "x.m4a").read_bytes()[:12]
    for kind, head in heads.items():
        assert container_of(head) == kind
    # raw samples are not a file: full-scale noise (every byte value occurs), from any even offset
    raw = np.random.default_rng(0).integers(-32768, 32768, 50_000).astype("<i2").tobytes()
    assert all(container_of(raw[k:k + 12]) is None for k in range(0, len(raw) - 12, 2))


@pytest.mark.parametrize("piped", ["a WAV file", "nothing"])
def test_standard_input_that_is_a_wav_or_empty_is_one_line(piped, live_store, test_take, tmp_path, monkeypatch,
                                                           capsys):
    """``cat take.wav | avdb stream -`` read the header as samples and streamed noise (a 48 kHz
    stereo file as 30 s of "audio", exit 0); an empty pipe was a stream of 0 frames, exit 0."""
    import io

    from avdb.cli import main

    wav, _ = test_take
    data = wav.read_bytes() if piped == "a WAV file" else b""
    monkeypatch.setattr(sys, "stdin", type("Stdin", (), {"buffer": io.BytesIO(data)})())
    out = tmp_path / "x.jsonl"
    out.write_text("an earlier stream's frames\n")
    with pytest.raises(SystemExit) as ended:
        main(["stream", "-", "--to", f"jsonl:{out}", "--aligner", "corpus", "--db", str(live_store.path)])
    err = capsys.readouterr().err
    says = "it carries a WAV file" if piped == "a WAV file" else "no audio arrived"
    assert ended.value.code == 1 and err.count("\n") == 1 and f"standard input: {says}" in err, err
    assert out.read_text() == "an earlier stream's frames\n"        # (it was emptied before the refusal)


def test_sigterm_stops_a_stream_as_ctrl_c_does(live_store, test_take, tmp_path, monkeypatch, capsys):
    """A service manager's stop (SIGTERM) while standard input is still streaming: "stopped by
    SIGTERM", the shell's status for it (143), every line written whole, SIGTERM's own handler back
    afterwards. (The process was killed with nothing said.)"""
    import io
    import os
    import signal

    from avdb.cli import main
    from avdb.corpus.audio import read_wav

    wav, _ = test_take
    pcm = (np.clip(read_wav(wav).samples, -1, 1) * 32767).astype("<i2").tobytes()

    class Producer(io.RawIOBase):                 # a microphone pipe that is still talking when stopped
        reads = 0

        def readable(self):
            return True

        def read(self, n=-1):
            Producer.reads += 1
            if Producer.reads == 60:               # 1.2 s of audio in
                os.kill(os.getpid(), signal.SIGTERM)
            a = (Producer.reads * 640) % (len(pcm) - 640)
            return pcm[a:a + min(n, 640)]

    monkeypatch.setattr(sys, "stdin", type("Stdin", (), {"buffer": Producer()})())
    before = signal.getsignal(signal.SIGTERM)
    out = tmp_path / "stopped.jsonl"
    with pytest.raises(SystemExit) as stopped:
        main(["stream", "-", "--to", f"jsonl:{out}", "--aligner", "corpus", "--db", str(live_store.path)])
    err = capsys.readouterr().err
    assert stopped.value.code == 143 and err.endswith("avdb: stopped by SIGTERM\n") and "Traceback" not in err, err
    lines = out.read_text().splitlines()
    assert lines and all(json.loads(ln)["t"] >= 0 for ln in lines)
    assert signal.getsignal(signal.SIGTERM) is before


def test_live_refuses_a_port_it_cannot_use(live_store):
    r = avdb("live", "--port", "70000", "--db", live_store.path)
    assert r.returncode == 1 and "--port 70000" in r.stderr


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_live_with_two_engine_workers_serves_a_session_and_stops_on_ctrl_c_or_sigterm(live_store, test_take,
                                                                                      tmp_path, stop):
    """Ctrl-C once a session is done; SIGTERM (what a service manager sends) while one is open, which
    the server closes as going away (1001). Either way: exit 0, one line, no process left."""
    import re
    import shutil
    import signal

    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect

    from avdb.corpus.audio import read_wav

    live_store.close()
    db = shutil.copy(live_store.path, tmp_path / "live.duckdb")
    # As from a terminal: Ctrl-C reaches the server even where this run's own SIGINT is ignored (a
    # shell's background job).
    proc = subprocess.Popen([sys.executable, "-m", "avdb", "live", "--port", "0", "--workers", "2", "--aligner",
                             "corpus", "--db", str(db)], stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    try:
        line = proc.stderr.readline()
        port = re.search(r"http://127\.0\.0\.1:(\d+)/", line)
        assert port and "synthesized by 2 engine processes" in line, line
        workers = [int(c) for c in open(f"/proc/{proc.pid}/task/{proc.pid}/children").read().split()]
        pcm = (np.clip(read_wav(test_take[0]).samples, -1, 1) * 32767).astype("<i2").tobytes()
        frames = 0
        with connect(f"ws://127.0.0.1:{port.group(1)}/ws", open_timeout=20) as ws:
            for a in range(0, len(pcm), 1280):
                ws.send(pcm[a:a + 1280])
            if stop == "SIGTERM":
                json.loads(ws.recv(timeout=60))              # the session is under way
                proc.send_signal(signal.SIGTERM)
                with pytest.raises(ConnectionClosed) as closed:
                    while True:
                        ws.recv(timeout=30)
                assert closed.value.rcvd is not None and closed.value.rcvd.code == 1001
            else:
                ws.send(json.dumps({"end": True}))
                while not (msg := json.loads(ws.recv(timeout=60))).get("end"):
                    frames += 1
                # every frame of the audio made; a frame later than look-ahead + drop margin is dropped by
                # design (a loaded machine: this test's 3 processes beside the suite's), and counted as such
                summary = msg["summary"]
                assert summary["frames"] == int(np.floor(len(pcm) / 2 / 16000 * 60)) + 1, (summary, len(pcm))
                assert frames == summary["sent"] == summary["frames"] - summary["dropped"], (frames, summary)
                proc.send_signal(signal.SIGINT)
        _, rest = proc.communicate(timeout=30)
        assert proc.returncode == 0 and "avdb live: stopped" in rest and "Traceback" not in rest, rest
    finally:
        if proc.poll() is None:
            proc.kill()

    def running(pid: int) -> bool:
        try:
            return "zombie" not in open(f"/proc/{pid}/status").read()
        except OSError:
            return False

    end = time.monotonic() + 10                  # (multiprocessing's resource tracker follows its parent)
    while any(running(p) for p in workers) and time.monotonic() < end:
        time.sleep(0.1)
    assert not [p for p in workers if running(p)], ("processes of the server left running",
                                                    [open(f"/proc/{p}/cmdline").read() for p in workers if running(p)])


def test_live_refuses_wrong_worker_and_session_counts_in_one_line(live_store):
    for opt, value, says in (("--workers", "-1", "--workers -1: must be 0"), ("--max-sessions", "0",
                                                                            "--max-sessions 0: must be at least 1")):
        r = avdb("live", opt, value, "--db", live_store.path)
        assert r.returncode == 1 and says in r.stderr and "Traceback" not in r.stderr
        assert len(r.stderr.strip().splitlines()) == 1


def test_a_microphone_without_its_library_is_one_line(live_store, monkeypatch):
    import builtins

    real = builtins.__import__

    def no_sounddevice(name, *a, **k):
        if name == "sounddevice":
            raise ImportError("No module named 'sounddevice'")
        return real(name, *a, **k)

    monkeypatch.setattr(builtins, "__import__", no_sounddevice)
    r = avdb("stream", "mic", "--to", "jsonl:-", "--db", live_store.path)
    assert r.returncode == 1 and r.stderr.count("\n") == 1 and "avdb[mic]" in r.stderr


def test_every_front_end_choice_says_why(live_model):
    """`stream --json` gave "front_end_reason": null where auto chose without listening."""
    import dataclasses

    assert live_model.front_end_reason("generic") == "--aligner generic"
    no_aligner = dataclasses.replace(live_model, hmm=None)
    assert no_aligner.front_end_kind("auto") == "generic"
    assert no_aligner.front_end_reason("auto") == "auto: the store has no corpus aligner"
