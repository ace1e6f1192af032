"""Where ``avdb stream`` sends its frames (``--to``), each in its ecosystem's own protocol
(``FORMATS.md``):

- ``jsonl:PATH`` / ``jsonl:-`` — one JSON object per frame: ``{"t", "phone", "latency_ms",
  "weights": {ARKit name: value}}`` (all 52 ARKit names);
- ``osc://HOST[:PORT]`` — the VMC protocol over OSC (VSeeFace, Warudo, VNyan; port 39539): per
  frame one OSC bundle of ``/VMC/Ext/Blend/Val`` (name, value) for each of the 52 ARKit
  "perfect sync" names, the channels avdb does not drive at 0, then ``/VMC/Ext/Blend/Apply``;
- ``livelink://HOST[:PORT]`` — Unreal's Live Link Face UDP packets (port 11111): one datagram per
  frame, :func:`livelink_packet`'s layout, subject ``avdb`` (``--subject``), one device id per run.

VMC and Live Link are UDP: whether a receiver listens cannot be known, so :meth:`Target.notice`
says so once and frames keep going out (an app started later still gets the stream).
"""

from __future__ import annotations

import json
import socket
import struct
import sys
import uuid
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from avdb.errors import AvdbError
from avdb.retarget.arkit import ARKIT_NAMES

VMC_PORT = 39539
LIVELINK_PORT = 11111
LIVELINK_VERSION = 6
LIVELINK_VALUES = 61            # 52 ARKit weights, then head yaw/pitch/roll and both eyes' yaw/pitch/roll
TARGET_HELP = "jsonl:PATH | jsonl:- | osc://HOST:PORT (VMC, default port 39539) | livelink://HOST:PORT (default 11111)"


@dataclass(frozen=True)
class TargetSpec:
    kind: str                   # jsonl | osc | livelink
    path: str | None = None     # jsonl: a file, or "-" for standard output
    host: str | None = None
    port: int | None = None

    def describe(self) -> str:
        if self.kind == "jsonl":
            return "standard output (JSON lines)" if self.path == "-" else f"{self.path} (JSON lines)"
        what = "VMC (OSC)" if self.kind == "osc" else "Live Link Face"
        return f"{what} at {self.host}:{self.port} (UDP)"


def parse_target(text: str) -> TargetSpec:
    """``--to`` → a :class:`TargetSpec`; anything else is one clear error."""
    t = str(text).strip()
    if t.startswith("jsonl:"):
        path = t[len("jsonl:"):]
        if not path:
            raise AvdbError(f"--to {text!r}: give a file after jsonl: (or jsonl:- for standard output)")
        return TargetSpec("jsonl", path=path)
    for kind, default in (("osc", VMC_PORT), ("livelink", LIVELINK_PORT)):
        if t.startswith(f"{kind}://"):
            host, port = _host_port(t[len(kind) + 3:], default, text)
            return TargetSpec(kind, host=host, port=port)
    raise AvdbError(f"--to {text!r}: not a target; use {TARGET_HELP}")


def _host_port(rest: str, default: int, text: str) -> tuple[str, int]:
    rest = rest.rstrip("/")
    if rest.startswith("["):                              # [::1]:port
        host, _, tail = rest[1:].partition("]")
        port_s = tail[1:] if tail.startswith(":") else ""
    else:
        host, _, port_s = rest.partition(":")
    if not host:
        raise AvdbError(f"--to {text!r}: give a host, e.g. 127.0.0.1")
    if not port_s:
        return host, default
    try:
        port = int(port_s)
    except ValueError:
        raise AvdbError(f"--to {text!r}: port {port_s!r} is not a number") from None
    if not 0 < port < 65536:
        raise AvdbError(f"--to {text!r}: port {port} must be 1…65535")
    return host, port


# ---- frames as each protocol writes them -----------------------------------------------------------

def frame_object(t: float, phone: str, latency_ms: float | None, weights: np.ndarray) -> dict:
    """The JSON object of one frame (the JSONL line and the live page's message)."""
    return {"t": round(float(t), 4), "phone": phone,
            "latency_ms": None if latency_ms is None else round(float(latency_ms), 1),
            "weights": {n: round(float(v), 4) for n, v in zip(ARKIT_NAMES, weights)}}


def livelink_packet(device_id: str, subject: str, frame: int, values: np.ndarray, *, fps: float,
                    sub_frame: float = 0.0) -> bytes:
    """One Live Link Face datagram (``FORMATS.md``): version 6, device id and subject (int32
    big-endian length + UTF-8), frame number (int32) and sub-frame (float32), the frame rate as
    numerator / denominator (int32 × 2), the count 61 (uint8), then 61 float32 values, all big-endian.
    values : [52] ARKit weights (head and eye rotations are sent as 0) or [61]."""
    v = np.zeros(LIVELINK_VALUES, dtype=">f4")
    v[: len(values)] = np.asarray(values, dtype=np.float64)[:LIVELINK_VALUES]
    num, den = (int(round(fps)), 1) if abs(fps - round(fps)) < 1e-9 else (int(round(fps * 1000)), 1000)
    dev, sub = device_id.encode("utf-8"), subject.encode("utf-8")
    return (struct.pack(">B", LIVELINK_VERSION) + struct.pack(">i", len(dev)) + dev + struct.pack(">i", len(sub)) + sub
            + struct.pack(">if", int(frame), float(sub_frame)) + struct.pack(">ii", num, den)
            + struct.pack(">B", LIVELINK_VALUES) + v.tobytes())


def read_livelink_packet(data: bytes) -> dict:
    """The fields of a :func:`livelink_packet` datagram (what a receiver decodes)."""
    version = data[0]
    at = 1
    fields = {}
    for key in ("device_id", "subject"):
        (n,) = struct.unpack_from(">i", data, at)
        fields[key] = data[at + 4: at + 4 + n].decode("utf-8")
        at += 4 + n
    frame, sub = struct.unpack_from(">if", data, at)
    num, den = struct.unpack_from(">ii", data, at + 8)
    count = data[at + 16]
    values = np.frombuffer(data, dtype=">f4", count=count, offset=at + 17).astype(np.float64)
    if at + 17 + 4 * count != len(data):
        raise ValueError(f"Live Link packet of {len(data)} bytes: expected {at + 17 + 4 * count}")
    return {"version": version, **fields, "frame": frame, "sub_frame": sub, "fps": (num, den), "values": values}


# ---- the targets -----------------------------------------------------------------------------------

class Target:
    """Sends frames; ``send(k, t, phone, latency_ms, weights)`` per frame, ``complete()`` when the
    stream ended well, ``close()`` at the end however it ended."""

    notice: str | None = None           # said once when the stream starts (UDP: no receiver can be seen)

    def send(self, k: int, t: float, phone: str, latency_ms: float | None, weights: np.ndarray) -> None:
        raise NotImplementedError

    def complete(self) -> None:
        return None

    def close(self) -> None:
        return None


class JsonlTarget(Target):
    """One JSON object per frame into a file (or ``-``: standard output). The file is checked at
    once but opened (and truncated) at the first frame: a stream that fails before any frame, such
    as an empty pipe, leaves a file that was there as it was."""

    def __init__(self, path: str):
        import os

        self.path = path
        self.f = sys.stdout if path == "-" else None
        self.own = path != "-"
        if self.own:
            p = Path(path)
            if p.parent and not p.parent.is_dir():
                raise AvdbError(f"--to jsonl:{path}: folder {p.parent} does not exist — create it first")
            if p.is_dir() or not os.access(p if p.exists() else (p.parent or Path(".")), os.W_OK):
                raise AvdbError(f"--to jsonl:{path}: cannot write it "
                                f"({'a folder' if p.is_dir() else 'permission denied'})")

    def send(self, k, t, phone, latency_ms, weights) -> None:
        if self.f is None:
            try:
                self.f = open(self.path, "w", encoding="utf-8")
            except OSError as exc:
                raise AvdbError(f"--to jsonl:{self.path}: cannot write it ({exc.strerror})") from None
        self.f.write(json.dumps(frame_object(t, phone, latency_ms, weights), separators=(",", ":")) + "\n")
        self.f.flush()

    def complete(self) -> None:
        """The stream ended well: its file holds its frames, even none (not an earlier stream's)."""
        if self.own and self.f is None:
            with open(self.path, "w", encoding="utf-8"):
                pass

    def close(self) -> None:
        if self.own and self.f is not None:
            self.f.close()


class UdpTarget(Target):
    """A UDP socket to HOST:PORT that reports a failed send once and keeps going."""

    def __init__(self, host: str, port: int, what: str):
        try:
            info = socket.getaddrinfo(host, port, type=socket.SOCK_DGRAM)[0]
        except socket.gaierror as exc:
            raise AvdbError(f"--to {host}:{port}: cannot resolve {host!r} ({exc.strerror})") from None
        self.sock = socket.socket(info[0], socket.SOCK_DGRAM)
        self.addr = info[4]
        self.errors = 0
        self.notice = (f"sending {what} to {host}:{port} over UDP: a receiver that is not running yet cannot be "
                       "detected — frames keep going out, so an app started later still gets the stream")

    def datagram(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.addr)
        except OSError:              # e.g. ICMP port unreachable reported back: keep sending
            self.errors += 1

    def close(self) -> None:
        self.sock.close()


class VmcTarget(UdpTarget):
    """The VMC protocol: one OSC bundle per frame (52 ``/VMC/Ext/Blend/Val``, then ``Apply``)."""

    def __init__(self, host: str, port: int = VMC_PORT):
        super().__init__(host, port, "VMC blendshapes (OSC)")

    def send(self, k, t, phone, latency_ms, weights) -> None:
        from pythonosc.osc_bundle_builder import IMMEDIATELY, OscBundleBuilder
        from pythonosc.osc_message_builder import OscMessageBuilder

        bundle = OscBundleBuilder(IMMEDIATELY)
        for name, v in zip(ARKIT_NAMES, weights):
            m = OscMessageBuilder("/VMC/Ext/Blend/Val")
            m.add_arg(name, "s")
            m.add_arg(float(v), "f")
            bundle.add_content(m.build())
        bundle.add_content(OscMessageBuilder("/VMC/Ext/Blend/Apply").build())
        self.datagram(bundle.build().dgram)


class LiveLinkTarget(UdpTarget):
    """Live Link Face datagrams, one per frame, under one device id for the run."""

    def __init__(self, host: str, port: int = LIVELINK_PORT, *, subject: str = "avdb", fps: float = 60.0):
        super().__init__(host, port, f"Live Link Face (subject {subject!r})")
        self.device_id = str(uuid.uuid4())
        self.subject, self.fps = subject, fps

    def send(self, k, t, phone, latency_ms, weights) -> None:
        self.datagram(livelink_packet(self.device_id, self.subject, k, weights, fps=self.fps))


def open_target(spec: TargetSpec, *, subject: str = "avdb", fps: float = 60.0) -> Target:
    if spec.kind == "jsonl":
        return JsonlTarget(str(spec.path))
    host, port = str(spec.host), int(spec.port or 0)
    if spec.kind == "osc":
        return VmcTarget(host, port)
    if not subject:
        raise AvdbError("--subject: give a non-empty Live Link subject name")
    return LiveLinkTarget(host, port, subject=subject, fps=fps)
