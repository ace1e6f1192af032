"""Exports read by the tools people import them into (issue 24), each checked from the client's
documented behaviour, not from our own readers:

- Blender's own glTF importer (the ``bpy`` module from PyPI, run in its own environment: it pins
  numpy < 2, avdb needs numpy ≥ 2.4): the shape keys, the action's length, every key and every
  evaluated value unclamped, and the evaluated mesh's largest vertex movement against the one the
  weights (and the FAP stream) imply;
- three.js (npm, ``tools/threejs``) GLTFLoader + AnimationMixer in headless Chromium: the clip's
  duration, the morph-target names, and influences that move as the file's weights;
- pandas reading a Live Link Face CSV: column for column against the real capture.

Marked ``client``; each test skips cleanly where its client is not installed (``.ci/run`` installs
them: ``tools/blender/.venv``, ``npm install --prefix tools/threejs``, ``pip install -e '.[client]'``).
"""

from __future__ import annotations

import functools
import http.server
import json
import os
import shutil
import subprocess
import threading
from pathlib import Path

import numpy as np
import pytest

from avdb.formats.animation import frame_times

pytestmark = pytest.mark.client

ROOT = Path(__file__).resolve().parents[2]
CLIENTS = Path(__file__).resolve().parent / "clients"
BLENDER_PY = Path(os.environ.get("AVDB_BLENDER_PYTHON") or ROOT / "tools" / "blender" / ".venv" / "bin" / "python")
THREE = ROOT / "tools" / "threejs" / "node_modules" / "three"
CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync"]
SHARED = next((p / "shared" for p in Path(__file__).resolve().parents if (p / "shared" / "data").is_dir()),
              Path("shared"))
LIVELINK = SHARED / "data" / "formats" / "livelinkface" / "alex_rom_3_first60.csv"
FPS = 30


@functools.cache
def blender_ready() -> bool:
    if not BLENDER_PY.is_file():
        return False
    r = subprocess.run([str(BLENDER_PY), "-c", "import bpy"], capture_output=True, timeout=300)
    return r.returncode == 0


@pytest.fixture(scope="module")
def take(built_store):
    from avdb.exports import run_animations

    store, _ = built_store
    (a,) = run_animations(store, "paper", take="t001_r1")
    return a


@pytest.fixture(scope="module")
def glb(take, tmp_path_factory):
    """(path, weights [n, 30], morph targets [30, v, 3] mm) of the take written at 30 fps."""
    from avdb.formats.animation import write_animation
    from tests.formats.test_exports import glb_arrays

    path = tmp_path_factory.mktemp("glb") / "take.glb"
    write_animation(path, take, fps=FPS)
    _, _, W, T = glb_arrays(path)
    return path, W.astype(float), T.astype(float)


def test_blender_plays_the_glb_unclamped_and_moves_as_the_faps(glb, take):
    if not blender_ready():
        pytest.skip(f"Blender's bpy is not installed at {BLENDER_PY} (.ci/run makes tools/blender/.venv)")
    from avdb.formats.animation import resample
    from avdb.formats.glb import target_names
    from avdb.render.face import face_mesh

    path, W, T = glb
    r = subprocess.run([str(BLENDER_PY), str(CLIENTS / "blender_probe.py"), str(path), str(FPS)],
                       capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    got = json.loads(r.stdout.split("BLENDER-PROBE ", 1)[1])
    names = target_names()
    n = len(frame_times(take.duration_s, FPS))
    # the shape keys, their sliders, and the action's length
    assert [k["name"] for k in got["shape_keys"]] == names and got["objects"] == 1
    assert all(k["slider_min"] <= 0 and k["slider_max"] >= 1 for k in got["shape_keys"])
    assert got["action"]["frame_range"] == [0.0, float(n - 1)]          # (n − 1) / 30 s: the last frame's time
    # every key as written, and every value Blender evaluates: nothing clamped
    for j, name in enumerate(names):
        keys = np.array(got["keys"][name])
        assert np.allclose(keys[:, 0], np.arange(n)) and np.allclose(keys[:, 1], W[:, j], atol=1e-6), name
    ev = np.array([[vals[name] for name in names] for _, vals in got["evaluated"]])
    assert ev.shape == W.shape and np.abs(ev - W).max() < 1e-5
    # the largest movement of the evaluated mesh: what the weights imply, and what the FAP stream does
    scale = 0.001                                                         # the node: mm → m
    implied = np.linalg.norm(np.einsum("nk,kva->nva", W, T), axis=2).max() * scale
    F = np.nan_to_num(resample(take, FPS).faps)
    stream = np.linalg.norm(np.einsum("nj,jva->nva", F, face_mesh().morph_targets()), axis=2).max() * scale
    assert implied > 1e-3                                                 # the jaw moves millimetres, not 0.3 mm
    assert got["largest_move_m"] == pytest.approx(implied, rel=0.05)
    assert got["largest_move_m"] == pytest.approx(stream, rel=0.05)


class _Files(http.server.SimpleHTTPRequestHandler):
    """/three/… from the npm package, /probe.html and /model.glb from the test."""

    routes: dict[str, Path] = {}

    def translate_path(self, path):
        path = path.split("?", 1)[0]
        for prefix, base in self.routes.items():
            if path == prefix or path.startswith(prefix.rstrip("/") + "/"):
                rest = path[len(prefix):].lstrip("/")
                return str(base / rest) if rest else str(base)
        return str(Path("/nonexistent") / path.lstrip("/"))

    def log_message(self, *args):
        pass


def test_three_js_loads_the_glb_and_its_influences_move(glb, take, tmp_path):
    if CHROMIUM is None:
        pytest.skip("headless Chromium is not installed (apt-get install chromium)")
    if not (THREE / "build" / "three.module.js").is_file():
        pytest.skip("three.js is not installed (npm install --prefix tools/threejs)")
    from avdb.formats.glb import target_names

    path, W, _ = glb
    handler = type("Files", (_Files,), {"routes": {"/three/": THREE, "/probe.html": CLIENTS / "three_probe.html",
                                                   "/model.glb": path}})
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), handler)
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        url = f"http://127.0.0.1:{server.server_address[1]}/probe.html?fps={FPS}"
        r = subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={tmp_path / 'chromium'}", "--virtual-time-budget=20000",
                            "--dump-dom", url], capture_output=True, text=True, timeout=180)
    finally:
        server.shutdown()
        server.server_close()
    text = r.stdout.split('<pre id="probe">', 1)[1].split("</pre>", 1)[0]
    got = json.loads(text.replace("&quot;", '"').replace("&amp;", "&").replace("&lt;", "<").replace("&gt;", ">"))
    assert got["errors"] == "", got["errors"]
    n = len(frame_times(take.duration_s, FPS))
    assert got["clips"] == 1 and got["duration"] == pytest.approx((n - 1) / FPS, abs=1e-4)
    assert got["names"] == target_names() and len(got["tracks"]) == 1 and got["tracks"][0].endswith(".morphTargetInfluences")
    inf = np.array(got["influences"])
    assert inf.shape == W.shape and inf.min() >= 0 and inf.max() <= 1
    assert np.abs(inf - W).max() < 1e-4                     # frame for frame the file's weights
    assert inf.std(axis=0).max() > 0.05 and (np.abs(np.diff(inf, axis=0)).sum(1) > 0).mean() > 0.8   # they move


@pytest.mark.skipif(not LIVELINK.exists(), reason="the Live Link Face reference capture is not here")
def test_pandas_reads_a_live_link_csv_like_the_real_capture(take, tmp_path):
    pd = pytest.importorskip("pandas", reason="pandas is not installed (pip install -e '.[client]')")
    from avdb.formats.animation import write_animation

    res = write_animation(tmp_path / "take.arkit.csv", take)
    ours, ref = pd.read_csv(tmp_path / "take.arkit.csv"), pd.read_csv(LIVELINK)
    assert list(ours.columns) == list(ref.columns) and len(ours.columns) == 63
    assert [str(t) for t in ours.dtypes] == [str(t) for t in ref.dtypes]   # column for column, the same types
    assert len(ours) == res["frames"] == len(frame_times(take.duration_s, 60))
    assert ours["Timecode"].is_unique and ours["Timecode"].str.fullmatch(r"\d\d:\d\d:\d\d:\d\d\.\d{3}").all()
    assert (ours["BlendShapeCount"] == 61).all() and (ref["BlendShapeCount"] == 61).all()
    weights = ours.iloc[:, 2:2 + 52]
    assert not weights.isna().any().any() and weights.min().min() >= 0 and weights.max().max() <= 1
    assert ours["JawOpen"].max() > 0.3 and (ours.iloc[:, -9:] == 0).all().all()   # no head or eye motion
