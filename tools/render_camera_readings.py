"""Render docs/images/camera_readings.png: one camera shot, the two readings side by side.

A path stroke is drawn in the frame of a camera that then dollies and pans over the
shot. The demo dragon follows it twice: per frame (the default: each frame's camera
projection, so the camera sees the line as drawn on every frame, and the stroke
stays put on screen) and pinned (``--camera-pinned``: the strokes are pinned to the
camera as it is on the shot's first frame, so the line is fixed in the world and
the moving camera films it drifting across the frame). One row per reading, the same
frames through the same animated camera, the stroke in blue and the line of action
in red, each drawn where that reading puts it in the world.

    PYTHONPATH=<folder holding space_time_sketch> \
        .venv/bin/python tools/render_camera_readings.py [OUT.png]
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import bpy
import numpy as np
from space_time_sketch.addon.batch import bake, demo_rig
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.preview import render as preview
from space_time_sketch.addon.preview.solution import DLOA_RGBA, STROKE_RGBA
from space_time_sketch.stc_core.solve import load_shot

ROOT = Path(__file__).resolve().parent.parent
FRAMES = (1, 48)
FRAMES_SHOWN = 5
SIZE = (256, 160)
#: The camera's path: (frame, location, Z rotation), a dolly to the right with a pan.
CAMERA_KEYS = ((1, (-4.0, -14.0, 1.2), -0.25), (48, (6.0, -12.0, 1.6), 0.3))
#: The readings, as (row label, camera_pinned).
READINGS = (("per frame", False), ("pinned", True))


def _camera(scene: bpy.types.Scene) -> bpy.types.Object:
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    for frame, loc, yaw in CAMERA_KEYS:
        cam.location = loc
        cam.rotation_euler = (math.pi / 2, 0.0, yaw)
        cam.keyframe_insert("location", frame=frame)
        cam.keyframe_insert("rotation_euler", frame=frame)
    scene.camera = cam
    return cam


def _shot(folder: Path) -> Path:
    """A wavy path across the camera's frame (normalised frame coordinates)."""
    u = np.linspace(0.0, 1.0, 200)
    pts = np.c_[0.12 + 0.76 * u, 0.45 + 0.12 * np.sin(2 * math.pi * u)]
    data = {
        "format": "stc-stroke",
        "version": 1,
        "camera": "Cam",
        "fps": 24,
        "strokes": [{"points": pts.tolist(), "t": (2.0 * u).tolist(), "role": "stc"}],
    }
    path = folder / "camera_path.json"
    path.write_text(json.dumps(data))
    return path


def main(out: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    scene.frame_start, scene.frame_end = FRAMES
    rig = demo_rig.build_dragon(scene)
    cam = _camera(scene)
    line = demo_rig.body_line_ends()["spine"]
    with tempfile.TemporaryDirectory() as tmp:
        shot = load_shot(_shot(Path(tmp)))
    stroke = shot.base.stroke.points  # type: ignore[union-attr]
    images, labels = [], []
    for label, pinned in READINGS:
        sols = bake.solve(shot, rig, line, camera=cam, frames=FRAMES, camera_pinned=pinned)
        sol = sols[0]
        bake.write_solutions(rig, sols, action_name=f"STC {label}")
        pick = np.linspace(0, len(sol.frames) - 1, FRAMES_SHOWN).round().astype(int)
        frames = [int(sol.frames[i]) for i in pick]
        overlays = []
        for i, f in zip(pick, frames, strict=True):
            # Where this reading puts the drawing in the world on frame f: through
            # frame f's camera, or through the first frame's camera when pinned.
            scene.frame_set(frames[0] if pinned else f)
            view = view_io.camera_view(scene, cam, bpy.context.evaluated_depsgraph_get())
            root = sol.line_root_world
            overlays.append(
                [
                    (view.unproject_to_plane(stroke, root), STROKE_RGBA, 2.0),
                    (view.unproject_to_plane(sol.dloa_points[i], root), DLOA_RGBA, 3.0),
                ]
            )
        images += preview.render_frames(scene, cam, frames, size=SIZE, overlays=overlays)
        labels += [f"{label} {f}" for f in frames]
    return preview.write_contact_sheet(images, out, columns=FRAMES_SHOWN, labels=labels)


if __name__ == "__main__":
    target = (
        Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images" / "camera_readings.png"
    )
    print(main(target))
