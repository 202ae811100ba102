"""Preview pictures of a solve: the posed rig with the stroke and the DLOA drawn over it."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

from ...stc_core.matching.view import CameraView, PlaneView
from ...stc_core.solve import Solution
from ...stc_core.strokes.record import StrokeFile
from . import render as preview

#: Frames shown on a contact sheet.
SHEET_FRAMES = 12
#: Most frames in a GIF: longer shots are shown every n-th frame, at the same speed.
GIF_MAX_FRAMES = 48
SHEET_COLUMNS = 4
STROKE_RGBA = (0.1, 0.35, 1.0, 1.0)
DLOA_RGBA = (1.0, 0.2, 0.05, 1.0)


def _framing_camera(
    scene: bpy.types.Scene, view: PlaneView, points_world: np.ndarray
) -> bpy.types.Object:
    """A temporary orthographic camera looking along the plane's view direction."""
    fwd = np.asarray(view.forward, dtype=np.float64)
    u = np.asarray(view.u, dtype=np.float64)
    u = u / np.linalg.norm(u)
    up = np.cross(-fwd, u)
    lo, hi = points_world.min(axis=0), points_world.max(axis=0)
    centre = (lo + hi) / 2
    extent_u = float(np.ptp(points_world @ u))
    extent_v = float(np.ptp(points_world @ up))
    cam_data = bpy.data.cameras.new("STC Preview Camera")
    cam_data.type = "ORTHO"
    aspect = scene.render.resolution_x / max(scene.render.resolution_y, 1)
    cam_data.ortho_scale = 1.15 * max(extent_u, extent_v * aspect, 1e-3)
    cam = bpy.data.objects.new("STC Preview Camera", cam_data)
    scene.collection.objects.link(cam)
    depth = float(np.ptp(points_world @ fwd)) + 10.0
    rot = Matrix([list(u), list(up), list(-fwd)]).transposed()
    cam.matrix_world = Matrix.Translation(Vector(centre - fwd * depth)) @ rot.to_4x4()
    cam_data.clip_end = 2 * depth + 10.0
    return cam


def _stroke_world(sf: StrokeFile, view: PlaneView | CameraView, plane_point: np.ndarray) -> list:
    out = []
    for rec in sf.strokes:
        out.append(view.unproject_to_plane(rec.stroke.points, plane_point))
    return out


def write_solution_preview(
    scene: bpy.types.Scene,
    arm: bpy.types.Object,
    sol: Solution,
    view: PlaneView | CameraView,
    path: Path,
    sf: StrokeFile,
    *,
    size: tuple[int, int] = (320, 240),
) -> Path:
    """Render a contact sheet (``.png``) or an animated GIF (``.gif``) of a solved shot."""
    plane_point = sol.line_root_world
    strokes = _stroke_world(sf, view, plane_point)
    dloa_world = view.unproject_to_plane(sol.dloa_points, plane_point)
    step = 1
    if path.suffix.lower() == ".png":
        pick = np.unique(np.linspace(0, len(sol.frames) - 1, SHEET_FRAMES).round().astype(int))
    else:
        step = max(1, -(-len(sol.frames) // GIF_MAX_FRAMES))
        pick = np.arange(0, len(sol.frames), step)
    frames = [int(sol.frames[i]) for i in pick]
    overlays = [
        [(s, STROKE_RGBA, 2.0) for s in strokes] + [(dloa_world[i], DLOA_RGBA, 3.0)] for i in pick
    ]
    # Plane strokes: frame the whole motion (stroke and every DLOA) with a camera of
    # our own, looking along the plane; camera strokes: that camera.
    camera = scene.camera
    temp_cam = None
    if isinstance(view, PlaneView) or camera is None:
        if not isinstance(view, PlaneView):
            raise ValueError("a camera view needs the scene camera")
        pts = np.concatenate([*strokes, dloa_world.reshape(-1, 3)])
        temp_cam = camera = _framing_camera(scene, view, pts)
    try:
        images = preview.render_frames(scene, camera, frames, size=size, overlays=overlays)
        if path.suffix.lower() == ".png":
            preview.write_contact_sheet(images, path, columns=SHEET_COLUMNS)
        else:
            fps = scene.render.fps / scene.render.fps_base
            preview.write_gif(images, path, fps / step)
    finally:
        if temp_cam is not None:
            data = temp_cam.data
            bpy.data.objects.remove(temp_cam)
            bpy.data.cameras.remove(data)
    return path
