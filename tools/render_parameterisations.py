"""Render docs/images/parameterisations.png: one stroke, three parameterisations side by side.

The bundled ``path.json`` (drawn at 1 to 3.3 units/s) drives the demo dragon, played
as drawn, once per parameterisation of :data:`PARAMETERISATIONS`: one row each, the
same frames in every row, the stroke in blue and the line of action in red. Uses
the demo's rig and preview code (:mod:`...addon.batch.demo_rig`, :mod:`...addon.preview`).

    PYTHONPATH=<folder holding space_time_sketch> \
        .venv/bin/python tools/render_parameterisations.py [OUT.png]
"""

from __future__ import annotations

import sys
from pathlib import Path

import bpy
import numpy as np
from space_time_sketch.addon.batch import bake, demo_rig
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.preview import render as preview
from space_time_sketch.addon.preview.solution import DLOA_RGBA, STROKE_RGBA
from space_time_sketch.stc_core.dloa.surface import PLAY_AS_DRAWN
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.solve import load_shot
from space_time_sketch.stc_core.strokes.stroke import PARAMETERISATIONS

ROOT = Path(__file__).resolve().parent.parent
FRAMES_PER_ROW = 6
SIZE = (240, 150)


def main(out: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    rig = demo_rig.build_dragon(scene)
    shot = load_shot(package_data_path("strokes", "path.json"))
    p = shot.plane
    assert p is not None  # path.json is drawn on the front plane
    view = view_io.plane_view(p.origin, p.u, p.v)
    line = demo_rig.body_line_ends()["spine"]
    stroke = shot.base.stroke  # type: ignore[union-attr]
    rows = []
    for name in PARAMETERISATIONS:
        (sol,) = bake.solve(shot, rig, line, frames=PLAY_AS_DRAWN, parameterisation=name)
        rows.append((name, sol))
    plane_point = rows[0][1].line_root_world
    stroke_world = view.unproject_to_plane(stroke.points[None], plane_point)[0]
    every = np.concatenate(
        [view.unproject_to_plane(s.dloa_points, plane_point).reshape(-1, 3) for _, s in rows]
    )
    scene.render.resolution_x, scene.render.resolution_y = SIZE
    cam = demo_rig.demo_camera(
        scene, rig, points=np.concatenate([every, stroke_world]), margin=1.05
    )
    images, labels = [], []
    for name, sol in rows:
        bake.write_solutions(rig, [sol], action_name=f"STC {name}")
        pick = np.linspace(0, len(sol.frames) - 1, FRAMES_PER_ROW).round().astype(int)
        dloa = view.unproject_to_plane(sol.dloa_points, plane_point)
        overlays = [[(stroke_world, STROKE_RGBA, 2.0), (dloa[i], DLOA_RGBA, 3.0)] for i in pick]
        frames = [int(sol.frames[i]) for i in pick]
        images += preview.render_frames(scene, cam, frames, size=SIZE, overlays=overlays)
        labels += [f"{name} {f}" for f in frames]
    return preview.write_contact_sheet(images, out, columns=FRAMES_PER_ROW, labels=labels)


if __name__ == "__main__":
    target = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else ROOT / "docs" / "images" / "parameterisations.png"
    )
    print(main(target))
