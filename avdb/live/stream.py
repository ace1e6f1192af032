"""``avdb stream INPUT --to TARGET``: a source, the online synthesizer and a target, measured.

Every decided frame is stamped when it goes out: its latency is that time − (the stream's start
+ the frame's audio time). A frame later than look-ahead + ``drop_margin_ms`` is *dropped* (not
sent: a receiver has moved on). The result says how many frames went out and were dropped, the
latency percentiles (paced input only: an unpaced WAV, or standard input redirected from a file or
written faster than it plays, has no clock to be late against) and the
real-time factor (seconds of computing per second of audio).
"""

from __future__ import annotations

import contextlib
import time
from dataclasses import dataclass, field

import numpy as np

from avdb.config import LiveConfig
from avdb.wording import plural


@dataclass(frozen=True)
class StreamResult:
    source: str
    target: str
    front_end: str
    lookahead_ms: float
    fps: float
    audio_s: float
    wall_s: float
    compute_s: float                  # time spent synthesizing and sending (waiting for audio excluded)
    frames: int                       # decided
    sent: int
    dropped: int
    paced: bool
    latencies_ms: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    update_ms: np.ndarray = field(repr=False, default_factory=lambda: np.zeros(0))
    notices: tuple[str, ...] = ()
    drop_ms: float = 50.0             # look-ahead + this: the deadline of a frame
    front_end_reason: str | None = None   # --aligner auto: why this front end

    @property
    def x_realtime(self) -> float:
        return self.audio_s / max(self.compute_s, 1e-9)

    @property
    def outran_real_time(self) -> bool:
        """The audio arrived ahead of its time (``cat x.pcm |``, or a producer that wrote before the
        stream started): frames went out before their audio's time (latency < −50 ms, beyond a
        chunk's jitter), and a latency against the stream's start means nothing."""
        return bool(len(self.latencies_ms)) and float(self.latencies_ms.min()) < -50.0

    def latency(self) -> dict | None:
        if not self.paced or not len(self.latencies_ms) or self.outran_real_time:
            return None
        q = np.percentile(self.latencies_ms, [50, 95, 99])
        return {"p50": round(float(q[0]), 1), "p95": round(float(q[1]), 1), "p99": round(float(q[2]), 1),
                "max": round(float(self.latencies_ms.max()), 1)}

    def to_json(self) -> dict:
        upd = self.update_ms
        return {"source": self.source, "target": self.target, "front_end": self.front_end,
                "front_end_reason": self.front_end_reason,
                "lookahead_ms": self.lookahead_ms, "fps": self.fps, "audio_s": round(self.audio_s, 3),
                "wall_s": round(self.wall_s, 3), "frames": self.frames, "sent": self.sent, "dropped": self.dropped,
                "latency_ms": self.latency(), "real_time_factor": round(self.compute_s / max(self.audio_s, 1e-9), 4),
                "x_realtime": round(self.x_realtime, 1),
                "update_ms": None if not len(upd) else {"p50": round(float(np.median(upd)), 2),
                                                        "p95": round(float(np.percentile(upd, 95)), 2)}}

    def to_text(self) -> str:
        why = f" ({self.front_end_reason})" if self.front_end_reason else ""
        lines = [f"streamed {self.audio_s:.2f} s of audio from {self.source} to {self.target} with the "
                 f"{self.front_end} front end{why} at {self.lookahead_ms:g} ms look-ahead: "
                 f"{plural(self.frames, 'frame')} at {self.fps:g} fps, {self.sent} sent, {self.dropped} dropped "
                 f"(later than look-ahead + {self.drop_ms:g} ms)"]
        lat = self.latency()
        if lat:
            lines.append(f"latency (send time − (stream start + frame time)): p50 {lat['p50']} ms, p95 {lat['p95']} ms, "
                         f"p99 {lat['p99']} ms, max {lat['max']} ms")
        else:
            why = ("the audio arrived faster than real time" if self.paced and self.outran_real_time else
                   "the audio was read as fast as it could be: a file with --no-pace, or standard input redirected "
                   "from a file")
            lines.append(f"latency: not measured ({why}; there is no clock to be late against)")
        lines.append(f"real-time factor {self.compute_s / max(self.audio_s, 1e-9):.3f} "
                     f"({self.x_realtime:.1f}× real time: {self.compute_s:.2f} s of computing for "
                     f"{self.audio_s:.2f} s of audio)")
        return "\n".join(lines)


def run_stream(model, source, target, *, cfg: LiveConfig = LiveConfig(), aligner: str = "auto", labels=None,
               say=None, target_name: str | None = None) -> StreamResult:
    """Stream ``source`` (:mod:`avdb.live.sources`) through a new synthesizer of ``model``
    (:class:`avdb.live.model.LiveModel`) into ``target`` (:mod:`avdb.live.targets`)."""
    engine = model.stream(aligner=aligner, cfg=cfg, labels=labels)
    notices = tuple(n for n in (getattr(target, "notice", None),) if n)
    for n in notices:
        if say:
            say(n)
    deadline = (cfg.lookahead_ms + cfg.drop_margin_ms) / 1000.0
    lat: list[float] = []
    counts = {"sent": 0, "dropped": 0, "frames": 0}
    compute = 0.0

    def emit(frames) -> None:
        origin = source.origin
        for i in range(len(frames)):
            t = float(frames.t[i])
            counts["frames"] += 1
            late = time.perf_counter() - (origin + t) if source.paced else None
            if late is not None:
                lat.append(late * 1000.0)
                if late > deadline:
                    counts["dropped"] += 1
                    continue
            target.send(int(frames.k[i]), t, frames.phone[i], None if late is None else late * 1000.0,
                        frames.weights[i])
            counts["sent"] += 1

    t_start = time.perf_counter()
    try:
        with contextlib.closing(source.chunks()) as chunks:   # closed at once, however the loop ends (a
            for chunk in chunks:                              # microphone's signal handlers go with it)
                c0 = time.perf_counter()
                emit(engine.feed(chunk))
                compute += time.perf_counter() - c0
        c0 = time.perf_counter()
        emit(engine.finish())
        compute += time.perf_counter() - c0
        target.complete()
    finally:
        engine.close()
        target.close()
        model.remember()
    wall = time.perf_counter() - t_start
    front = engine.front.name
    return StreamResult(getattr(source, "name", "input"), target_name or "target", front, cfg.lookahead_ms, cfg.fps,
                        engine.now, wall, compute, counts["frames"], counts["sent"], counts["dropped"],
                        bool(source.paced), np.asarray(lat), 1000.0 * np.asarray(engine.update_seconds), notices,
                        cfg.drop_margin_ms, getattr(engine.front, "reason", None) or model.front_end_reason(aligner))


def stream(store, input_spec: str, to: str, *, lookahead_ms: float = 100.0, fps: float = 60.0, pace: bool = True,
           subject: str = "avdb", aligner: str = "auto", method: str = "avdb", say=None) -> StreamResult:
    """``avdb stream``: open the source and the target, load the store's live model, stream."""
    from avdb.live.model import ALIGNERS, load_live_model
    from avdb.live.sources import open_source
    from avdb.live.targets import open_target, parse_target

    cfg = LiveConfig(lookahead_ms=lookahead_ms, fps=fps)
    spec = parse_target(to)
    if spec.kind == "jsonl" and spec.path not in (None, "-"):
        from avdb.outputs import refuse_reads

        refuse_reads(str(spec.path), {"the store": getattr(store, "path", None), "the recording": input_spec})
    if aligner not in ALIGNERS:
        from avdb.errors import AvdbError

        raise AvdbError(f"--aligner {aligner!r}: use one of {', '.join(ALIGNERS)}")
    source = open_source(input_spec, chunk_s=cfg.chunk_ms / 1000.0, pace=pace)
    model = load_live_model(store, method=method)
    store.close()                                      # streaming needs no store: others may open it
    model.front_end_kind(aligner)                      # a missing aligner fails before anything is sent
    target = open_target(spec, subject=subject, fps=fps)
    return run_stream(model, source, target, cfg=cfg, aligner=aligner, say=say, target_name=spec.describe())
