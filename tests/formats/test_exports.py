"""The export files as the tools that read them see them: the .glb through Khronos' glTF-Validator
(0…1 weights on one morph target per FAP direction), the .mp4 decoded by FFmpeg (PyAV), the suffix
router, --fps, one frame grid for every format, and `avdb export` / `avdb synth -o`."""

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


def glb_arrays(path):
    """(document, sampler times [n], weights [n, n_targets], morph targets [n_targets, n_vertices, 3])."""
    import pygltflib

    doc = pygltflib.GLTF2().load(str(path))
    blob = doc.binary_blob()

    def array(i, width):
        acc = doc.accessors[i]
        view = doc.bufferViews[acc.bufferView]
        a = np.frombuffer(blob[view.byteOffset:view.byteOffset + view.byteLength], np.float32)
        return a.reshape(acc.count, width) if width > 1 else a

    (prim,) = doc.meshes[0].primitives
    sampler = doc.animations[0].samplers[doc.animations[0].channels[0].sampler]
    n_t = len(prim.targets)
    times = array(sampler.input, 1)
    weights = array(sampler.output, 1).reshape(len(times), n_t)
    targets = np.stack([array(t["POSITION"] if isinstance(t, dict) else t.POSITION, 3) for t in prim.targets])
    return doc, times, weights, targets


def test_glb_has_a_morph_target_per_fap_direction_and_weights_in_0_1(take, tmp_path):
    from avdb.formats.animation import resample, write_animation
    from avdb.formats.glb import target_names
    from avdb.render.face import face_mesh

    res = write_animation(tmp_path / "t.glb", take, fps=30)
    doc, times, W, T = glb_arrays(tmp_path / "t.glb")
    (mesh,) = doc.meshes
    names = mesh.extras["targetNames"]
    assert len(T) == 2 * len(FAP_IDS) == len(names) == len(mesh.weights) == len(set(names))
    assert names[:2] == ["fap3_open_jaw+", "fap3_open_jaw-"] and names[-1] == "fap60_raise_r_cornerlip_o-"
    assert names == target_names()
    (anim,) = doc.animations
    (ch,) = anim.channels
    assert ch.target.path == "weights" and ch.target.node == 0 and doc.nodes[0].mesh == 0
    assert anim.samplers[ch.sampler].interpolation == "LINEAR"
    t = frame_times(take.duration_s, 30)
    assert len(times) == len(t) == res["frames"] and np.allclose(times, t, atol=1e-6)    # one key per frame
    assert W.min() >= 0 and W.max() <= 1                       # what Blender's sliders and Godot hold
    assert not ((W[:, 0::2] > 0) & (W[:, 1::2] > 0)).any()     # a FAP is either up or down
    # each direction is scaled to the store's range: the largest key of a direction is its share of it
    rng = take.calibration["range"]
    top = [W[:, 2 * j].max() for j in range(len(FAP_IDS))]
    f3 = resample(take, 30).faps[:, 0]
    assert top[0] == pytest.approx(np.nanmax(f3) / rng["fap3"][1], rel=1e-4)
    # the weights and targets move every vertex exactly as the FAP stream does (template face)
    unit = face_mesh().morph_targets()
    F = np.nan_to_num(resample(take, 30).faps)
    want = np.einsum("nj,jva->nva", F, unit)
    got = np.einsum("nk,kva->nva", W.astype(float), T.astype(float))
    assert np.abs(got - want).max() < 1e-3 * np.abs(want).max()
    ranges = doc.asset.extras["target_range_fapu"]
    assert ranges["fap3_open_jaw+"] == pytest.approx(rng["fap3"][1], abs=1e-3)
    assert doc.asset.extras["duration_s"] == pytest.approx(take.duration_s)


def test_glb_without_a_store_scales_each_direction_to_the_stream():
    from avdb.formats.glb import direction_ranges, direction_weights

    F = np.zeros((4, 15))
    F[:, 0] = [0, 50, 200, -20]
    F[:, 3] = np.nan                                          # not captured: both weights 0
    pos, neg = direction_ranges(F)
    W = direction_weights(F, pos, neg)
    assert pos[0] == 200 and neg[0] == 20 and pos[1] == neg[1] == 1
    assert np.allclose(W[:, 0], [0, 0.25, 1, 0]) and np.allclose(W[:, 1], [0, 0, 0, 1])
    assert np.all(W[:, 6:8] == 0) and W.max() <= 1
    pos2, neg2 = direction_ranges(F, {"fap3": [-100.0, 400.0]})
    assert pos2[0] == 400 and neg2[0] == 100                  # the store's range when it is wider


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
    n = len(frame_times(take.duration_s, fps))             # the frame grid every export shares
    assert res["frames"] == n == int(np.floor(take.duration_s * fps)) + 1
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
    assert v_dur == pytest.approx(n / fps, abs=1.5 / fps) and v_dur <= take.duration_s + 1.5 / fps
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
        assert len(rows) == len(frame_times(take.duration_s, fps)) == int(np.floor(take.duration_s * fps)) + 1
        t = np.array([float(r.split(",")[0]) for r in rows])
        assert t[0] == 0 and np.allclose(np.diff(t), 1 / fps, atol=1e-4) and t[-1] <= take.duration_s
    write_animation(tmp_path / "t.fap", take, fps=30)
    fap = read_fap(tmp_path / "t.fap")
    assert fap.fps == 30 and len(fap.frames) == len(frame_times(take.duration_s, 30))
    # without --fps a FAP stream is written at the rate it was synthesized at, on the same grid
    write_animation(tmp_path / "same.csv", take)
    rows = (tmp_path / "same.csv").read_text().splitlines()[1:]
    assert len(rows) == len(frame_times(take.duration_s, take.fps))


SAME_GRID = (".fap", ".csv", ".json", ".arkit.csv", ".visemes.json", ".glb", ".mp4")


def frames_in(path) -> int:
    """The frame count of a written file, read back the way its readers read it."""
    name = path.name
    if name.endswith(".visemes.json"):
        return len(json.loads(path.read_text())["frames"])
    if name.endswith(".json"):
        return len(json.loads(path.read_text())["frames"])
    if name.endswith(".csv"):
        return len(path.read_text().splitlines()) - 1
    if name.endswith(".fap"):
        from avdb.formats.fap import read_fap

        return len(read_fap(path).frames)
    if name.endswith(".glb"):
        return len(glb_arrays(path)[1])
    import av

    with av.open(str(path)) as c:
        return sum(1 for _ in c.decode(video=0))


@pytest.mark.parametrize("fps", [24, 30])
def test_every_format_written_at_one_fps_has_the_same_frames(take, tmp_path, fps):
    """One frame grid for every format: k / fps, k = 0 … floor(duration · fps); the same count in
    every file, unique and increasing times (and Live Link timecodes)."""
    from avdb.formats.animation import write_animation

    n = int(np.floor(take.duration_s * fps)) + 1
    for suffix in SAME_GRID:
        if suffix == ".mp4" and fps != 30:
            continue
        out = tmp_path / f"t{suffix}"
        res = write_animation(out, take, fps=fps)
        assert res["frames"] == frames_in(out) == n, suffix
    codes = [r.split(",")[0] for r in (tmp_path / "t.arkit.csv").read_text().splitlines()[1:]]
    assert len(set(codes)) == len(codes) == n and codes == sorted(codes)
    t = [f["t_s"] for f in json.loads((tmp_path / "t.json").read_text())["frames"]]
    assert np.all(np.diff(t) > 0) and t[-1] <= take.duration_s


def test_a_stream_on_its_own_grid_is_written_frame_for_frame(take):
    from avdb.formats.animation import resample

    once = resample(take, 40)
    twice = resample(once, 40)
    assert twice.faps is once.faps and np.array_equal(twice.times, once.times)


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


def test_the_export_line_counts_cues_as_cues_and_one_as_one():
    """It said "41 cues at 75 fps" (cues are events, not frames at a rate) and "1 frames"."""
    from avdb.exports import export_text

    assert export_text([{"out": "a.rhubarb.tsv", "take": "t", "frames": 41, "fps": 75.0, "format": ".rhubarb.tsv"},
                        {"out": "a.fap", "take": "t", "frames": 1, "fps": 75.0, "format": ".fap"}]).splitlines() == [
        "wrote a.rhubarb.tsv: take t, 41 cues, timed on a 75 fps grid", "wrote a.fap: take t, 1 frame at 75 fps"]
