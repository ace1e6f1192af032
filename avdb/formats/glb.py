"""``.glb``: the built-in face mesh (:func:`avdb.render.face.face_mesh`) with two morph targets per
FAP, one per direction, and one ``weights`` animation in 0…1, in glTF 2.0's binary container
(pygltflib).

Morph targets, in this order (names in ``mesh.extras.targetNames``, the convention Blender and
three.js read): for each FAP of ``FAP_IDS``, ``fap<id>_<name>+`` then ``fap<id>_<name>-``::

    fap3_open_jaw+ fap3_open_jaw- fap14_thrust_jaw+ fap14_thrust_jaw- fap15_shift_jaw+
    fap15_shift_jaw- fap16_push_b_lip+ fap16_push_b_lip- fap17_push_t_lip+ fap17_push_t_lip-
    fap51_lower_t_midlip_o+ fap51_lower_t_midlip_o- fap52_raise_b_midlip_o+
    fap52_raise_b_midlip_o- fap53_stretch_l_cornerlip_o+ fap53_stretch_l_cornerlip_o-
    fap54_stretch_r_cornerlip_o+ fap54_stretch_r_cornerlip_o- fap55_lower_t_lip_lm_o+
    fap55_lower_t_lip_lm_o- fap56_lower_t_lip_rm_o+ fap56_lower_t_lip_rm_o-
    fap57_raise_b_lip_lm_o+ fap57_raise_b_lip_lm_o- fap58_raise_b_lip_rm_o+
    fap58_raise_b_lip_rm_o- fap59_raise_l_cornerlip_o+ fap59_raise_l_cornerlip_o-
    fap60_raise_r_cornerlip_o+ fap60_raise_r_cornerlip_o-

Target ``fapK_…+`` is the vertex displacement of FAP K at the top of its positive range, ``…-``
at the bottom of its negative range: weight 1 is that direction's full range in the store (the
training frames' maximum, resp. minimum, from the calibration; the stream's own extent when it
goes further or when there is no store). A frame's FAP value f gives the weights
``w+ = f / range+`` (f > 0) and ``w- = −f / range-`` (f < 0), so every weight lies in 0…1, as
Blender's shape-key sliders and Godot's compressed tracks need, and ``w+ · target+ + w- · target-``
is exactly FAP K's displacement. An uncaptured FAP keeps both weights at 0. The ranges (FAPU) are
in ``asset.extras.target_range_fapu``.

The sampler's input holds one key per frame of the export grid (``k / fps``), interpolation
LINEAR. Positions are in metres (the node scales the template's millimetres by 0.001).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avdb.config import FAP_IDS
from avdb.featurize.fap import FAP_NAMES
from avdb.outputs import atomic_output

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_SHORT = 5126, 5123


def target_names() -> list[str]:
    """The 30 morph-target names: ``fap<id>_<name>+`` and ``…-`` per FAP, in ``FAP_IDS`` order."""
    return [f"fap{f}_{FAP_NAMES[f]}{d}" for f in FAP_IDS for d in "+-"]


def direction_ranges(faps: np.ndarray, ranges: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(range+, range-) [15] FAPU, both > 0: per FAP the larger of the store's extent in that
    direction (``ranges``: ``{"fap3": [min, max], …}``, the calibration's) and the stream's own.
    A direction that neither reaches gets 1 FAPU (its weight stays 0)."""
    F = np.asarray(faps, float).reshape(-1, len(FAP_IDS))
    G = np.where(np.isfinite(F), F, 0.0)
    hi, lo = G.max(axis=0, initial=0.0), G.min(axis=0, initial=0.0)
    for j, f in enumerate(FAP_IDS):
        r = (ranges or {}).get(f"fap{f}")
        if r is not None and r[0] is not None and r[1] is not None:
            lo[j], hi[j] = min(lo[j], float(r[0])), max(hi[j], float(r[1]))
    return np.maximum(hi, 1.0), np.maximum(-lo, 1.0)


def direction_weights(faps: np.ndarray, pos: np.ndarray, neg: np.ndarray) -> np.ndarray:
    """[n, 30] weights in 0…1 (``target_names`` order) of a FAP stream [n, 15] FAPU."""
    F = np.nan_to_num(np.asarray(faps, float).reshape(-1, len(FAP_IDS)))
    W = np.empty((len(F), 2 * len(FAP_IDS)))
    W[:, 0::2] = np.clip(F / pos, 0.0, 1.0)
    W[:, 1::2] = np.clip(-F / neg, 0.0, 1.0)
    return W


def glb_document(times: np.ndarray, faps: np.ndarray, *, name: str = "avdb", extras: dict | None = None,
                 ranges: dict | None = None):
    """A :class:`pygltflib.GLTF2` holding the face, its 30 morph targets and the animation.
    ``ranges``: the store's ``{"fap3": [min, max], …}`` FAPU (None: the stream's own)."""
    import pygltflib as g

    from avdb.render.face import face_mesh

    mesh = face_mesh()
    unit = mesh.morph_targets()                                    # [15, n, 3] mm per FAPU
    pos, neg = direction_ranges(faps, ranges)
    targets = np.empty((2 * len(FAP_IDS),) + unit.shape[1:])
    targets[0::2] = unit * pos[:, None, None]
    targets[1::2] = -unit * neg[:, None, None]
    targets = targets.astype(np.float32)
    weights = direction_weights(faps, pos, neg).astype(np.float32)
    extras = {**(extras or {}), "target_range_fapu": {
        n: round(float(v), 4) for n, v in zip(target_names(), np.column_stack([pos, neg]).reshape(-1))}}
    blobs: list[bytes] = []
    views: list = []
    accessors: list = []
    offset = 0

    def add(arr: np.ndarray, *, kind: str, ctype: int, target: int | None, minmax: bool) -> int:
        nonlocal offset
        data = np.ascontiguousarray(arr).tobytes()
        pad = (-len(data)) % 4
        views.append(g.BufferView(buffer=0, byteOffset=offset, byteLength=len(data), target=target))
        blobs.append(data + b"\x00" * pad)
        offset += len(data) + pad
        count = arr.shape[0] if kind != "SCALAR" or arr.ndim == 1 else arr.size
        acc = g.Accessor(bufferView=len(views) - 1, componentType=ctype, count=int(count), type=kind)
        if minmax:
            a2 = arr.reshape(int(count), -1)
            acc.min = [float(v) for v in a2.min(axis=0)]
            acc.max = [float(v) for v in a2.max(axis=0)]
        accessors.append(acc)
        return len(accessors) - 1

    idx = add(mesh.faces.reshape(-1), kind="SCALAR", ctype=UNSIGNED_SHORT, target=ELEMENT_ARRAY_BUFFER, minmax=False)
    v0 = add(mesh.v0, kind="VEC3", ctype=FLOAT, target=ARRAY_BUFFER, minmax=True)
    tgt = [add(t, kind="VEC3", ctype=FLOAT, target=ARRAY_BUFFER, minmax=True) for t in targets]
    t_in = add(np.asarray(times, np.float32), kind="SCALAR", ctype=FLOAT, target=None, minmax=True)
    t_out = add(weights.reshape(-1), kind="SCALAR", ctype=FLOAT, target=None, minmax=False)
    prim = g.Primitive(attributes=g.Attributes(POSITION=v0), indices=idx, material=0, mode=4,
                       targets=[{"POSITION": a} for a in tgt])
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="avdb", extras=extras),
        scene=0, scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(name=name, mesh=0, scale=[0.001, 0.001, 0.001])],
        meshes=[g.Mesh(name="avdb_face", primitives=[prim], weights=[0.0] * len(targets),
                       extras={"targetNames": target_names()})],
        materials=[g.Material(name="skin", doubleSided=True, pbrMetallicRoughness=g.PbrMetallicRoughness(
            baseColorFactor=[0.87, 0.68, 0.58, 1.0], metallicFactor=0.0, roughnessFactor=0.8))],
        animations=[g.Animation(name="speech", channels=[g.AnimationChannel(
            sampler=0, target=g.AnimationChannelTarget(node=0, path="weights"))],
            samplers=[g.AnimationSampler(input=t_in, output=t_out, interpolation="LINEAR")])],
        accessors=accessors, bufferViews=views, buffers=[g.Buffer(byteLength=offset)])
    doc.set_binary_blob(b"".join(blobs))
    return doc


def write_glb(path: str | Path, anim) -> None:
    ranges = (anim.calibration or {}).get("range")
    extras = {"duration_s": round(float(anim.duration_s), 6), "fps": anim.fps,
              "sound_file": Path(anim.audio_path).name if anim.audio_path else None,
              "weights_unit": "0…1: weight 1 = the store's full range of that FAP direction (target_range_fapu)",
              "range_source": "store" if ranges else "stream"}
    with atomic_output(path) as tmp:
        glb_document(anim.times, anim.faps, name=anim.name, extras=extras, ranges=ranges).save_binary(str(tmp))
