"""Run inside Blender's Python (the ``bpy`` module): import a .glb with Blender's own glTF
importer and print, as JSON on stdout, what a Blender user gets: the shape keys with their slider
ranges, the action's frame range, every keyframe value, the shape-key values Blender evaluates at
each frame, and the largest vertex movement of the evaluated mesh (world space, metres).

Usage: python blender_probe.py FILE.glb FPS   (the scene's frame rate is set before importing).
Written from Blender's documented Python API (bpy.ops.import_scene.gltf, Depsgraph, Object.to_mesh).
"""

import json
import sys

import bpy


def fcurves_of(action):
    """The F-curves of an action: Blender 4.4+ keeps them in layers/strips/channel bags."""
    curves = list(getattr(action, "fcurves", None) or [])
    for layer in getattr(action, "layers", []):
        for strip in layer.strips:
            for bag in getattr(strip, "channelbags", []):
                curves.extend(bag.fcurves)
    return curves


def main(path: str, fps: int) -> dict:
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, 1.0
    bpy.ops.import_scene.gltf(filepath=path)
    meshes = [o for o in scene.objects if o.type == "MESH"]
    obj = meshes[0]
    key = obj.data.shape_keys
    blocks = list(key.key_blocks)
    action = key.animation_data.action if key.animation_data else None
    keys = {}
    if action is not None:
        for fc in fcurves_of(action):
            name = fc.data_path.split('"')[1] if '"' in fc.data_path else fc.data_path
            keys[name] = [[float(p.co[0]), float(p.co[1])] for p in fc.keyframe_points]
    first = int(round(min(v[0] for k in keys.values() for v in k))) if keys else 0
    last = int(round(max(v[0] for k in keys.values() for v in k))) if keys else 0

    def world_coords():
        deps = bpy.context.evaluated_depsgraph_get()
        ev = obj.evaluated_get(deps)
        m = ev.to_mesh()
        mw = ev.matrix_world
        out = [tuple(mw @ v.co) for v in m.vertices]
        ev.to_mesh_clear()
        return out

    for b in blocks[1:]:
        b.value = 0.0
    saved = key.animation_data.action if key.animation_data else None
    if key.animation_data:
        key.animation_data.action = None
    scene.frame_set(first)
    rest = world_coords()
    if key.animation_data:
        key.animation_data.action = saved
    evaluated, largest, at = [], 0.0, first
    for f in range(first, last + 1):
        scene.frame_set(f)
        evaluated.append([f, {b.name: float(b.value) for b in blocks[1:]}])
        co = world_coords()
        move = max(((a[0] - r[0]) ** 2 + (a[1] - r[1]) ** 2 + (a[2] - r[2]) ** 2) ** 0.5 for a, r in zip(co, rest))
        if move > largest:
            largest, at = move, f
    return {"blender": bpy.app.version_string, "fps": scene.render.fps, "objects": len(meshes),
            "vertices": len(obj.data.vertices), "basis": blocks[0].name,
            "shape_keys": [{"name": b.name, "slider_min": b.slider_min, "slider_max": b.slider_max} for b in blocks[1:]],
            "action": None if action is None else {"name": action.name, "frame_range": list(action.frame_range)},
            "keys": keys, "evaluated": evaluated, "largest_move_m": largest, "largest_at_frame": at,
            "scene_range": [scene.frame_start, scene.frame_end]}


if __name__ == "__main__":
    result = main(sys.argv[1], int(sys.argv[2]))
    sys.stdout.write("\nBLENDER-PROBE " + json.dumps(result) + "\n")
