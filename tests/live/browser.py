"""Headless Chromium driven over its DevTools protocol (tests only): open a page with a WAV as the
fake microphone and read a JavaScript value once it is ready."""

from __future__ import annotations

import json
import shutil
import subprocess
import time
import urllib.request
from pathlib import Path

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--use-fake-ui-for-media-stream", "--use-fake-device-for-media-stream",
         "--autoplay-policy=no-user-gesture-required"]


def page_value(url: str, expression: str, *, wav: Path, profile: Path, timeout_s: float = 90.0) -> dict:
    """Open ``url`` in headless Chromium with ``wav`` as the microphone (played once), then poll
    ``expression`` (JSON-stringified in the page) until it has ``"done": true`` or ``timeout_s``."""
    from websockets.sync.client import connect

    proc = subprocess.Popen([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", "--remote-debugging-port=0",
                             f"--use-file-for-fake-audio-capture={wav}%noloop", url],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        port_file = profile / "DevToolsActivePort"
        end = time.monotonic() + timeout_s
        while not port_file.exists() and time.monotonic() < end:
            time.sleep(0.1)
        port = int(port_file.read_text().split()[0])
        target = None
        while target is None and time.monotonic() < end:
            with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=5) as r:
                target = next((t for t in json.load(r) if t.get("type") == "page" and t["url"].startswith(url[:20])),
                              None)
            if target is None:
                time.sleep(0.2)
        value: dict = {}
        with connect(target["webSocketDebuggerUrl"], max_size=2 ** 26, open_timeout=10) as ws:
            n = 0
            while time.monotonic() < end:
                n += 1
                ws.send(json.dumps({"id": n, "method": "Runtime.evaluate",
                                    "params": {"expression": f"JSON.stringify({expression})", "returnByValue": True}}))
                while True:
                    reply = json.loads(ws.recv(timeout=10))
                    if reply.get("id") == n:
                        break
                raw = reply.get("result", {}).get("result", {}).get("value")
                value = json.loads(raw) if raw and raw != "undefined" else {}
                if value.get("done"):
                    return value
                time.sleep(0.5)
        return value
    finally:
        proc.kill()
        proc.wait(10)
