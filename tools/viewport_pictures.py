"""Regenerate the real-viewport pictures in docs/images/ (the overlay with ghosts, bounce and roll).

Run::

    .venv/bin/python tools/viewport_pictures.py [--out docs/images]

Builds a chain rig and a camera, draws a bouncing and a rolling space-time
curve the way the Draw tool leaves them (120 Hz samples, ``delta_time`` per
point), uses them through the operators, and pictures the 3D view with
:func:`addon.preview.viewport.viewport_picture`: bones, the Grease Pencil
stroke, and the overlay (the line of action now, ghosts of it at other frames,
the curve's marks).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="stc-pictures-user-"))

import bpy
import numpy as np
from mathutils import Euler, Vector
from space_time_sketch import register
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.bridge.gpencil_io import layer_to_world
from space_time_sketch.addon.preview.viewport import viewport_picture, write_png
from space_time_sketch.addon.sketch import shots

SIZE = (480, 320)
SAMPLE_DT = 1.0 / 120.0


def bounce_stroke() -> tuple[np.ndarray, np.ndarray]:
    """Three hops left to right; the pen slows down at each contact (a cusp)."""
    u = np.linspace(0.0, 1.0, 360)
    hops = 3
    x = 0.12 + 0.76 * u
    y = 0.3 + 0.35 * np.abs(np.sin(np.pi * hops * u)) * (1.0 - 0.35 * u)
    # Slow near contacts: time per sample grows where |sin| is small.
    speed = 0.25 + np.abs(np.sin(np.pi * hops * u))
    t = np.concatenate([[0.0], np.cumsum(SAMPLE_DT / speed[1:])])
    return np.c_[x, y], t


def roll_stroke() -> tuple[np.ndarray, np.ndarray]:
    """Two loops travelling right (a prolate cycloid)."""
    u = np.linspace(0.0, 1.0, 400)
    loops = 2
    a = 2.0 * np.pi * loops * u
    x = 0.15 + 0.7 * u - 0.09 * np.sin(a)
    y = 0.5 - 0.16 * np.cos(a)
    return np.c_[x, y], SAMPLE_DT * np.arange(len(u))


def _chain(scene: bpy.types.Scene, n: int = 10) -> bpy.types.Object:
    arm = bpy.data.armatures.new("Chain")
    ob = bpy.data.objects.new("Chain", arm)
    scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    prev = None
    for i in range(n):
        eb = arm.edit_bones.new(f"bone.{i:03d}")
        eb.head, eb.tail = (0.0, 0.0, 0.2 * i), (0.0, 0.0, 0.2 * (i + 1))
        if prev is not None:
            eb.parent, eb.use_connect = prev, True
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return ob


def _draw(scene: bpy.types.Scene, shot: object, pts2d: np.ndarray, times: np.ndarray) -> None:
    sketch = shot.sketch  # type: ignore[attr-defined]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = view_io.camera_view(scene, shot.camera, depsgraph)  # type: ignore[attr-defined]
    world = view.unproject_to_plane(pts2d, np.asarray(shot.plane_origin))  # type: ignore[attr-defined]
    ly = sketch.data.layers["STC"]
    m = np.linalg.inv(layer_to_world(sketch, ly))
    local = world @ m[:3, :3].T + m[:3, 3]
    drawing = ly.current_frame().drawing
    drawing.add_strokes([len(pts2d)])
    A = drawing.attributes
    A["position"].data.foreach_set("vector", local.astype(np.float32).ravel())
    for name, values in (("delta_time", times), ("radius", np.full(len(pts2d), 0.02))):
        attr = A.get(name) or A.new(name, "FLOAT", "POINT")
        attr.data.foreach_set("value", np.asarray(values, np.float32))
    drawing.tag_positions_changed()
    sketch.data.update_tag()


def picture(kind: str, out: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = Vector((0.0, -14.0, 1.5)), Euler((np.pi / 2, 0.0, 0.0))
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    rig = _chain(scene)
    scene.frame_start, scene.frame_end = 1, 72
    scene.frame_set(1)
    st = scene.stc
    st.armature, st.from_bone, st.to_bone = rig, rig.data.bones[0].name, rig.data.bones[-1].name
    window = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=window, active_object=rig, object=rig):
        bpy.ops.stc.new_shot(view="CAMERA")
    shot = shots.active_shot(scene)
    assert shot is not None
    _draw(scene, shot, *(bounce_stroke() if kind == "bounce" else roll_stroke()))
    with bpy.context.temp_override(window=window):
        if bpy.ops.stc.use_last_stroke(role="stc") != {"FINISHED"}:
            raise SystemExit(f"{kind}: {shot.status}")
    if shot.kind != kind:
        raise SystemExit(f"{kind}: the curve was read as {shot.kind}, not {kind}")
    # The rig selected, as while animating: its bones are drawn in the selection colour.
    for ob in scene.objects:
        ob.select_set(ob == rig)
    bpy.context.view_layer.objects.active = rig
    pixels = viewport_picture(scene, cam, SIZE, frame=30)
    return write_png(pixels, out / f"viewport_{kind}.png")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs/images")
    args = ap.parse_args()
    register()
    for kind in ("bounce", "roll"):
        print(picture(kind, args.out), file=sys.stderr)


if __name__ == "__main__":
    main()
