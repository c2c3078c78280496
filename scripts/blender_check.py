"""Imports a BVH file with Blender's own importer and compares the imported armature with the
joint positions unigesture computes for the same file.

Run through scripts/blender_check.sh, which produces the reference JSON with
`unigesture bvh positions`. Usage:

    blender -b --factory-startup --python scripts/blender_check.py -- FILE.bvh REFERENCE.json

Prints one line of JSON: bone count, frame count and the largest position difference (cm).
"""
import builtins
import json
import sys

import bpy

# Blender 3.4's importer opens files with mode 'rU', which Python 3.11 rejects.
_open = builtins.open


def _open_without_u(file, mode="r", *args, **kwargs):
    return _open(file, mode.replace("U", ""), *args, **kwargs)


builtins.open = _open_without_u

bvh_path, reference_path = sys.argv[sys.argv.index("--") + 1:][:2]
with _open(reference_path) as f:
    reference = json.load(f)

bpy.ops.wm.read_factory_settings(use_empty=True)
bpy.ops.import_anim.bvh(filepath=bvh_path, global_scale=1.0, rotate_mode="NATIVE", use_fps_scale=False)
armature = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
action = armature.animation_data.action
first, last = action.frame_range
worst = 0.0
for row in reference["frames"]:
    # Blender numbers imported frames from 1.
    bpy.context.scene.frame_set(int(row["frame"]) + 1)
    for name, expected in zip(reference["joints"], row["positions_cm"]):
        head = armature.matrix_world @ armature.pose.bones[name.replace(" ", "_")].head
        # The importer turns Y-up into Blender's Z-up: (x, y, z) -> (x, -z, y).
        got = (head.x, head.z, -head.y)
        worst = max(worst, max(abs(a - b) for a, b in zip(got, expected)))
print("BLENDER_CHECK " + json.dumps({
    "file": bvh_path,
    "bones": len(armature.data.bones),
    "joints": len(reference["joints"]),
    "frames": int(last - first + 1),
    "max_position_error_cm": worst,
}))
