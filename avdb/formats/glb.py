"""``.glb``: the built-in face mesh (:func:`avdb.render.face.face_mesh`) with one morph target
per FAP and one ``weights`` animation, in glTF 2.0's binary container (pygltflib).

Morph target k is the vertex displacement for 1 FAPU of FAP ``FAP_IDS[k]`` (template FAPU), so
the animation's weights are the FAP values themselves (FAPU; an uncaptured FAP stays 0). Target
names go in ``mesh.extras.targetNames``. The sampler's input holds one key per frame, from 0 to
the audio's duration (the last key), interpolation LINEAR. Positions are in metres (the node
scales the template's millimetres by 0.001).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from avdb.config import FAP_IDS
from avdb.featurize.fap import FAP_NAMES
from avdb.formats.outpath import atomic_output

ARRAY_BUFFER, ELEMENT_ARRAY_BUFFER = 34962, 34963
FLOAT, UNSIGNED_SHORT = 5126, 5123


def target_names() -> list[str]:
    return [f"fap{f}_{FAP_NAMES[f]}" for f in FAP_IDS]


def glb_document(times: np.ndarray, faps: np.ndarray, *, name: str = "avdb", extras: dict | None = None):
    """A :class:`pygltflib.GLTF2` holding the face, its morph targets and the animation."""
    import pygltflib as g

    from avdb.render.face import face_mesh

    mesh = face_mesh()
    targets = mesh.morph_targets().astype(np.float32)
    weights = np.nan_to_num(np.asarray(faps, np.float32))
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
    pos = add(mesh.v0, kind="VEC3", ctype=FLOAT, target=ARRAY_BUFFER, minmax=True)
    tgt = [add(t, kind="VEC3", ctype=FLOAT, target=ARRAY_BUFFER, minmax=True) for t in targets]
    t_in = add(np.asarray(times, np.float32), kind="SCALAR", ctype=FLOAT, target=None, minmax=True)
    t_out = add(weights.reshape(-1), kind="SCALAR", ctype=FLOAT, target=None, minmax=False)
    prim = g.Primitive(attributes=g.Attributes(POSITION=pos), indices=idx, material=0, mode=4,
                       targets=[{"POSITION": a} for a in tgt])
    doc = g.GLTF2(
        asset=g.Asset(version="2.0", generator="avdb", extras=extras or {}),
        scene=0, scenes=[g.Scene(nodes=[0])],
        nodes=[g.Node(name=name, mesh=0, scale=[0.001, 0.001, 0.001])],
        meshes=[g.Mesh(name="avdb_face", primitives=[prim], weights=[0.0] * len(FAP_IDS),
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
    extras = {"duration_s": round(float(anim.duration_s), 6), "fps": anim.fps,
              "sound_file": Path(anim.audio_path).name if anim.audio_path else None,
              "weights_unit": "FAPU (morph target k = 1 FAPU of FAP k, template face)"}
    with atomic_output(path) as tmp:
        glb_document(anim.times, anim.faps, name=anim.name, extras=extras).save_binary(str(tmp))
