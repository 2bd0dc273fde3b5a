"""Imports a canter GLB into Blender (PyPI's `bpy` module) and prints what Blender made of it.

Run with the virtualenv's python that tests/blender/setup.sh makes:

    target/py-bpy/bin/python tests/blender/import_glb.py FILE.glb [--fps N]

Blender starts from an empty factory scene, imports FILE with the stock glTF importer and
prints ONE line to stdout, `CANTER_BLENDER_JSON ` followed by a JSON object (Blender's own
messages go to stdout and stderr too, so the prefix is how a caller finds the line):

- `blender`: Blender's version string; `seconds`: how long the import took.
- `objects`: the total object count; `object_types`: the count of each type.
- `meshes`: one entry per mesh object: `name`, `data` (the mesh's name), `vertices`,
  `polygons`, `triangles` (after triangulation), `shape_keys` (key blocks, Basis included).
- `markers`: `count` of objects whose name starts with `marker:` plus bones so named,
  `objects` and `bones` (each count), and the sorted `names`.
- `hierarchy`: `armatures` (objects), `bones` (in all armatures), `empties`, and `size`
  (armatures + bones + empties: the nodes that are not meshes).
- `groups`: for each of the layer nodes `bones`, `muscles`, `tissue` and `markers` that
  Blender made an object of: its `type` and the count of `meshes` among its descendants.
- `actions`: one entry per action: `name`, `start`, `end` (its frame_range), `users`;
  `longest_action_frames`: the largest `end - start`.
- `fps`: the scene's frames per second (fps / fps_base), which the importer uses to turn
  the file's seconds into frames: `--fps N` sets it before the import (default: Blender's
  24); `frame_start`/`frame_end`: the scene's range after the import.
- `largest_mesh`: the mesh object with the most vertices: `name`, `vertices`,
  `has_shape_keys`, `shape_keys` (key blocks, Basis included) and `morph_targets`
  (key blocks other than the Basis, i.e. the glTF morph targets), with their `names`.

Exits 2 on bad arguments and 1 if the import fails (with the reason on stderr).
"""

import json
import sys
import time

PREFIX = "CANTER_BLENDER_JSON "


def parse_args(argv):
    """FILE and the optional --fps N from argv (everything after the script)."""
    path, fps = None, None
    it = iter(argv)
    for a in it:
        if a == "--fps":
            try:
                fps = float(next(it))
            except (StopIteration, ValueError):
                print("usage: import_glb.py FILE.glb [--fps N]: --fps needs a number", file=sys.stderr)
                sys.exit(2)
        elif path is None:
            path = a
        else:
            print("usage: import_glb.py FILE.glb [--fps N]: one file only", file=sys.stderr)
            sys.exit(2)
    if path is None:
        print("usage: import_glb.py FILE.glb [--fps N]", file=sys.stderr)
        sys.exit(2)
    return path, fps


def set_fps(scene, fps):
    """Sets the scene's rate to `fps` frames per second (fractional rates via fps_base)."""
    if float(fps).is_integer():
        scene.render.fps = int(fps)
        scene.render.fps_base = 1.0
    else:
        whole = max(1, round(fps))
        scene.render.fps = whole
        scene.render.fps_base = whole / fps


def summary(bpy, seconds):
    """What the scene holds after the import, as a JSON-able dict."""
    scene = bpy.context.scene
    objects = list(bpy.data.objects)
    types = {}
    for o in objects:
        types[o.type] = types.get(o.type, 0) + 1

    meshes = []
    for o in objects:
        if o.type != "MESH":
            continue
        me = o.data
        me.calc_loop_triangles()
        keys = me.shape_keys.key_blocks if me.shape_keys else []
        meshes.append(
            {
                "name": o.name,
                "data": me.name,
                "vertices": len(me.vertices),
                "polygons": len(me.polygons),
                "triangles": len(me.loop_triangles),
                "shape_keys": len(keys),
            }
        )
    meshes.sort(key=lambda m: m["name"])

    armatures = [o for o in objects if o.type == "ARMATURE"]
    marker_objects = [o.name for o in objects if o.name.startswith("marker:")]
    marker_bones = [
        b.name for a in armatures for b in a.data.bones if b.name.startswith("marker:")
    ]
    bones = sum(len(a.data.bones) for a in armatures)
    empties = types.get("EMPTY", 0)

    groups = {}
    for name in ("bones", "muscles", "tissue", "markers"):
        o = bpy.data.objects.get(name)
        if o is not None:
            groups[name] = {
                "type": o.type,
                "meshes": sum(1 for c in o.children_recursive if c.type == "MESH"),
            }

    actions = []
    for a in bpy.data.actions:
        start, end = a.frame_range
        actions.append(
            {"name": a.name, "start": start, "end": end, "users": a.users}
        )
    actions.sort(key=lambda a: a["name"])

    largest = None
    mesh_objects = [o for o in objects if o.type == "MESH"]
    if mesh_objects:
        o = max(mesh_objects, key=lambda o: len(o.data.vertices))
        keys = list(o.data.shape_keys.key_blocks) if o.data.shape_keys else []
        reference = o.data.shape_keys.reference_key if o.data.shape_keys else None
        targets = [k.name for k in keys if k != reference]
        largest = {
            "name": o.name,
            "vertices": len(o.data.vertices),
            "has_shape_keys": bool(keys),
            "shape_keys": len(keys),
            "morph_targets": len(targets),
            "names": targets[:20],
        }

    return {
        "blender": bpy.app.version_string,
        "seconds": round(seconds, 3),
        "objects": len(objects),
        "object_types": types,
        "meshes": meshes,
        "markers": {
            "count": len(marker_objects) + len(marker_bones),
            "objects": len(marker_objects),
            "bones": len(marker_bones),
            "names": sorted(marker_objects + marker_bones),
        },
        "hierarchy": {
            "armatures": len(armatures),
            "bones": bones,
            "empties": empties,
            "size": len(armatures) + bones + empties,
        },
        "groups": groups,
        "actions": actions,
        "longest_action_frames": max((a["end"] - a["start"] for a in actions), default=0.0),
        "fps": scene.render.fps / scene.render.fps_base,
        "frame_start": scene.frame_start,
        "frame_end": scene.frame_end,
        "largest_mesh": largest,
    }


def main():
    path, fps = parse_args(sys.argv[1:])
    import bpy

    bpy.ops.wm.read_factory_settings(use_empty=True)
    if fps is not None:
        set_fps(bpy.context.scene, fps)
    t0 = time.monotonic()
    try:
        result = bpy.ops.import_scene.gltf(filepath=path)
    except RuntimeError as e:
        print(f"import_glb.py: Blender could not import {path}: {e}", file=sys.stderr)
        sys.exit(1)
    seconds = time.monotonic() - t0
    if "FINISHED" not in result:
        print(f"import_glb.py: the glTF import of {path} returned {result}", file=sys.stderr)
        sys.exit(1)
    line = PREFIX + json.dumps(summary(bpy, seconds), separators=(",", ":"))
    sys.stdout.flush()
    print(line, flush=True)


if __name__ == "__main__":
    main()
