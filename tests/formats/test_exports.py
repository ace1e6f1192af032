"""The export files as the tools that read them see them: the .glb through Khronos' glTF-Validator,
the .mp4 decoded by FFmpeg (PyAV), the suffix router, --fps, and `avdb export` / `avdb synth -o`."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from avdb.config import FAP_IDS
from avdb.errors import AvdbError, StoreError
from avdb.formats.animation import frame_times

ROOT = Path(__file__).resolve().parents[2]
VALIDATOR = ROOT / "tools" / "gltf-validator"
NODE = shutil.which("node")


def validator_ready() -> bool:
    return NODE is not None and (VALIDATOR / "node_modules" / "gltf-validator").is_dir()


@pytest.fixture(scope="module")
def take(built_store):
    from avdb.exports import run_animations

    store, _ = built_store
    (a,) = run_animations(store, "paper", take="t001_r1")
    return a


def test_glb_has_one_morph_target_per_fap_and_one_key_per_frame(take, tmp_path):
    import pygltflib

    from avdb.formats.animation import write_animation

    res = write_animation(tmp_path / "t.glb", take, fps=30)
    doc = pygltflib.GLTF2().load(str(tmp_path / "t.glb"))
    (mesh,) = doc.meshes
    (prim,) = mesh.primitives
    assert len(prim.targets) == len(FAP_IDS) == len(mesh.extras["targetNames"]) == len(mesh.weights)
    assert mesh.extras["targetNames"][0] == "fap3_open_jaw" and mesh.extras["targetNames"][-1] == "fap60_raise_r_cornerlip_o"
    (anim,) = doc.animations
    (ch,) = anim.channels
    assert ch.target.path == "weights" and ch.target.node == 0 and doc.nodes[0].mesh == 0
    sampler = anim.samplers[ch.sampler]
    inp, outp = doc.accessors[sampler.input], doc.accessors[sampler.output]
    t = frame_times(take.duration_s, 30)
    assert inp.count == len(t) == res["frames"]                 # one key per frame
    assert outp.count == inp.count * len(FAP_IDS) and sampler.interpolation == "LINEAR"
    assert inp.min == [0.0] and inp.max[0] == pytest.approx(take.duration_s, abs=1e-5)   # audio length
    blob = doc.binary_blob()
    view = doc.bufferViews[outp.bufferView]
    w = np.frombuffer(blob[view.byteOffset:view.byteOffset + view.byteLength], np.float32).reshape(-1, 15)
    assert np.allclose(w[:, 0], np.interp(t, take.times, take.faps[:, 0]), atol=1e-3)   # weights = FAP 3 (FAPU)
    assert doc.asset.extras["duration_s"] == pytest.approx(take.duration_s)


@pytest.mark.skipif(not validator_ready(), reason="node or the glTF-Validator is missing "
                    "(npm install --prefix tools/gltf-validator)")
def test_glb_passes_khronos_gltf_validator(take, tmp_path):
    from avdb.formats.animation import write_animation

    write_animation(tmp_path / "t.glb", take)
    r = subprocess.run([NODE, str(VALIDATOR / "validate.js"), str(tmp_path / "t.glb")], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["issues"]["numErrors"] == 0, report["issues"]["messages"]
    assert report["issues"]["numWarnings"] == 0, report["issues"]["messages"]
    assert report["info"]["animationCount"] == 1 and report["info"]["hasMorphTargets"]


def test_glb_validator_catches_a_broken_file(tmp_path):
    """The validator check can fail: a truncated .glb is reported with errors."""
    if not validator_ready():
        pytest.skip("node or the glTF-Validator is missing")
    from avdb.formats.glb import glb_document

    t = frame_times(0.5, 10)
    glb_document(t, np.zeros((len(t), 15))).save_binary(str(tmp_path / "ok.glb"))
    data = (tmp_path / "ok.glb").read_bytes()
    (tmp_path / "bad.glb").write_bytes(data[: len(data) // 2])
    r = subprocess.run([NODE, str(VALIDATOR / "validate.js"), str(tmp_path / "bad.glb")], capture_output=True,
                       text=True, timeout=120)
    assert json.loads(r.stdout)["issues"]["numErrors"] > 0


def test_mp4_decodes_with_audio_and_video_of_the_take(take, tmp_path):
    import av

    from avdb.formats.animation import write_animation

    fps = 25
    res = write_animation(tmp_path / "t.mp4", take, fps=fps)
    n = int(round(take.duration_s * fps))
    assert res["frames"] == n
    with av.open(str(tmp_path / "t.mp4")) as c:
        v, a = c.streams.video[0], c.streams.audio[0]
        assert v.codec_context.name == "h264" and a.codec_context.name == "aac"
        assert float(v.average_rate) == pytest.approx(fps)
        frames = [f.to_ndarray(format="rgb24") for f in c.decode(video=0)]
    assert len(frames) == n
    with av.open(str(tmp_path / "t.mp4")) as c:
        samples = sum(f.samples for f in c.decode(audio=0))
        rate = c.streams.audio[0].rate
        v_dur = float(c.streams.video[0].duration * c.streams.video[0].time_base)
    assert v_dur == pytest.approx(n / fps, abs=1.5 / fps)
    assert samples / rate == pytest.approx(take.duration_s, abs=0.05)
    # the face moves: frames differ from the first, most in the mouth region
    diff = np.array([np.abs(f.astype(int) - frames[0].astype(int)).mean() for f in frames])
    assert (diff > 0.05).mean() > 0.5 and diff.max() > 0.3
    jaw = take.faps[:, FAP_IDS.index(3)]
    k_open = int(round(take.times[np.nanargmax(jaw)] * fps))
    assert diff[min(k_open, n - 1)] > np.median(diff)


def test_unknown_suffix_is_one_clear_error(take, tmp_path):
    from avdb.formats.animation import write_animation

    with pytest.raises(AvdbError, match=r"must end in one of .*\.arkit\.csv.*\.mp4"):
        write_animation(tmp_path / "t.txt", take)
    with pytest.raises(AvdbError, match="must be positive"):
        write_animation(tmp_path / "t.csv", take, fps=0)
    assert not list(tmp_path.iterdir())


def test_fps_resamples_every_stream_output(take, tmp_path):
    from avdb.formats.animation import write_animation
    from avdb.formats.fap import read_fap

    for fps in (25, 100):
        write_animation(tmp_path / f"t{fps}.csv", take, fps=fps)
        rows = (tmp_path / f"t{fps}.csv").read_text().splitlines()[1:]
        assert len(rows) == len(frame_times(take.duration_s, fps))
        t = np.array([float(r.split(",")[0]) for r in rows])
        assert t[0] == 0 and t[-1] == pytest.approx(take.duration_s, abs=1e-4)
    write_animation(tmp_path / "t.fap", take, fps=30)
    fap = read_fap(tmp_path / "t.fap")
    assert fap.fps == 30 and len(fap.frames) == len(frame_times(take.duration_s, 30))
    # without --fps a FAP stream is written frame for frame as synthesized
    write_animation(tmp_path / "same.csv", take)
    assert len((tmp_path / "same.csv").read_text().splitlines()) - 1 == len(take.times)


def test_export_every_take_and_clear_errors(built_store, tmp_path):
    from avdb.exports import export_run

    store, _ = built_store
    res = export_run(store, "paper", tmp_path / "all.rhubarb.tsv")
    assert len(res) == 6 and {Path(r["out"]).name for r in res} >= {"all_t001_r1.rhubarb.tsv", "all_s001_r3.rhubarb.tsv"}
    with pytest.raises(StoreError, match="no take 'nope'"):
        export_run(store, "paper", tmp_path / "x.csv", take="nope")
    with pytest.raises(StoreError, match="no run 'nope'"):
        export_run(store, "nope", tmp_path / "x.csv")
    assert not (tmp_path / "x.csv").exists()


def avdb(*args):
    return subprocess.run([sys.executable, "-m", "avdb", *map(str, args)], capture_output=True, text=True,
                          timeout=300)


def test_cli_synth_suffix_picks_the_format_and_export(built_store, demo_corpus, tmp_path):
    store, _ = built_store
    store.close()           # release the file for the child processes (the engine reopens on next use)
    wav, tg = demo_corpus / "t001_r1.wav", demo_corpus / "t001_r1.TextGrid"
    r = avdb("synth", wav, "--labels", tg, "-o", tmp_path / "n.arkit.csv", "--fps", 30, "--db", store.path, "--json")
    assert r.returncode == 0, r.stderr
    msg = json.loads(r.stdout)
    assert msg["format"] == ".arkit.csv" and msg["fps"] == 30
    lines = (tmp_path / "n.arkit.csv").read_text().splitlines()
    assert lines[0].startswith("Timecode,BlendShapeCount,EyeBlinkLeft") and len(lines) - 1 == msg["frames"]
    r = avdb("synth", wav, "--labels", tg, "-o", tmp_path / "n.rhubarb.json", "--db", store.path)
    assert r.returncode == 0 and "cues" in r.stdout, r.stderr
    doc = json.loads((tmp_path / "n.rhubarb.json").read_text())
    assert doc["metadata"]["soundFile"] == str(wav.resolve()) and doc["mouthCues"][0]["start"] == 0
    r = avdb("export", "--run", "paper", "--take", "t002_r1", "-o", tmp_path / "e.visemes.json", "--fps", 40,
             "--db", store.path)
    assert r.returncode == 0 and "40 fps" in r.stdout, r.stderr
    assert json.loads((tmp_path / "e.visemes.json").read_text())["fps"] == 40
    r = avdb("export", "--run", "paper", "--take", "t002_r1", "-o", tmp_path / "e.gif", "--db", store.path)
    assert r.returncode == 1 and r.stderr.startswith("error: ") and "Traceback" not in r.stderr
    r = avdb("export", "--run", "paper", "--take", "zzz", "-o", tmp_path / "e.csv", "--db", store.path)
    assert r.returncode == 1 and "no take 'zzz'" in r.stderr


def test_mp4_of_a_take_whose_audio_is_gone_says_so(take, tmp_path):
    from dataclasses import replace

    from avdb.errors import InputError
    from avdb.formats.animation import write_animation

    gone = replace(take, audio_path=str(tmp_path / "moved.wav"))
    with pytest.raises(InputError, match=r"moved\.wav: the take's audio file is missing"):
        write_animation(tmp_path / "t.mp4", gone)
    assert not (tmp_path / "t.mp4").exists()
