"""Render docs/images/follow_through.png: the tail whip, without and with follow-through.

The bundled ``whip.json`` (see ``tools/make_whip_shot.py``) drives the demo
dragon twice: the top row without its dynamics layer (the tail's keyed line
only: it turns with the hips and stops dead), the bottom row with it (the tail
lags through the turn, swings past and settles). The same frames in both rows;
the path in blue, the torso's line of action in red, the tail's in orange.
Uses the demo's rig and preview code (:mod:`...addon.batch.demo_rig`,
:mod:`...addon.preview`).

    PYTHONPATH=<folder holding space_time_sketch> \
        .venv/bin/python tools/render_follow_through.py [OUT.png]
"""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import bpy
import numpy as np
from space_time_sketch.addon.batch import bake, demo_rig
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.preview import render as preview
from space_time_sketch.addon.preview.solution import DLOA_RGBA, STROKE_RGBA
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer
from space_time_sketch.stc_core.solve import load_shot

ROOT = Path(__file__).resolve().parent.parent
FRAMES = (44, 52, 58, 64, 70, 76, 84, 92)
SIZE = (200, 240)
TAIL_RGBA = (1.0, 0.6, 0.0, 1.0)


def _frame_on(cam: bpy.types.Object, points: np.ndarray, margin: float = 1.25) -> None:
    """Centre the (orthographic, -Y) camera on *points* (N, 3) in XZ, tight with a margin."""
    lo, hi = points.min(axis=0), points.max(axis=0)
    loc = cam.location.copy()
    loc.x, loc.z = float(lo[0] + hi[0]) / 2.0, float(lo[2] + hi[2]) / 2.0
    cam.location = loc
    aspect = SIZE[0] / SIZE[1]
    cam.data.ortho_scale = margin * max(hi[0] - lo[0], (hi[2] - lo[2]) * aspect)


def main(out: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 24, 1.0
    rig = demo_rig.build_dragon(scene)
    shot = load_shot(package_data_path("strokes", "whip.json"))
    p = shot.plane
    assert p is not None  # whip.json is drawn on the front plane
    view = view_io.plane_view(p.origin, p.u, p.v)
    line = shot.bindings["primary"]
    plain = dataclasses.replace(
        shot, layers=tuple(x for x in shot.layers if not isinstance(x, DynamicsLayer))
    )
    rows = [
        ("without", bake.solve(plain, rig, line)),
        ("with", bake.solve(shot, rig, line)),
    ]
    stroke = shot.base.stroke  # type: ignore[union-attr]
    plane_point = rows[0][1][0].line_root_world
    stroke_world = view.unproject_to_plane(stroke.points[None], plane_point)[0]
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    cam = demo_rig.demo_camera(scene, rig, points=stroke_world, margin=1.02)
    lines = []
    for _, sols in rows:
        torso = view.unproject_to_plane(sols[0].dloa_points, plane_point)
        tail = view.unproject_to_plane(sols[1].dloa_points, plane_point)
        # The tail's line as the rig carries it: its root on the hips (the torso's s = 0).
        tail = tail - tail[:, :1] + torso[:, :1]
        pick = [int(np.searchsorted(sols[0].frames, f)) for f in FRAMES]
        lines.append((torso[pick], tail[pick]))
    _frame_on(cam, np.concatenate([x.reshape(-1, 3) for pair in lines for x in pair]))
    images, labels = [], []
    for (name, sols), (torso, tail) in zip(rows, lines, strict=True):
        bake.write_solutions(rig, sols, action_name=f"STC whip {name}")
        overlays = [
            [(stroke_world, STROKE_RGBA, 2.0), (a, DLOA_RGBA, 3.0), (b, TAIL_RGBA, 3.0)]
            for a, b in zip(torso, tail, strict=True)
        ]
        images += preview.render_frames(scene, cam, list(FRAMES), size=SIZE, overlays=overlays)
        labels += [f"{name} {f}" if f == FRAMES[0] else str(f) for f in FRAMES]
    return preview.write_contact_sheet(images, out, columns=len(FRAMES), labels=labels)


if __name__ == "__main__":
    target = (
        Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "docs" / "images" / "follow_through.png"
    )
    print(main(target))
