"""Pictures of the real 3D viewport, headless: the scene as the 3D view draws it, plus our overlay.

:func:`viewport_picture` draws a 3D view of the open window with
``gpu.types.GPUOffScreen.draw_view3d`` (bones, Grease Pencil strokes, grid, as
the viewport's own draw engine shows them) through a camera, then, on the
same offscreen buffer and with the same matrices, the sketch overlay
(:func:`..sketch.overlay.draw_overlay`: dynamic line of action, ghosts, the
space-time curve and its marks). ``draw_view3d`` runs no Python draw
handlers, so the overlay is drawn the way its ``POST_VIEW`` handler draws it
in a live viewport. Pixels come back as float RGBA, row 0 at the **bottom**
(OpenGL order), display-referred.

In background mode the ``gpu`` module works only after one Workbench render
has run: :func:`ensure_gpu` does an 8×8 one when needed.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from ..sketch import overlay

__all__ = ["ensure_gpu", "viewport_picture", "write_png"]


def ensure_gpu(scene: bpy.types.Scene) -> None:
    """Make the ``gpu`` module usable headless (one tiny Workbench render); settings put back."""
    import gpu  # lazy: bpy-only, refuses in background mode before a render

    try:
        gpu.types.GPUOffScreen(1, 1).free()
        return
    except (SystemError, RuntimeError):
        pass
    r = scene.render
    saved = (r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage, r.filepath)
    cam_saved = scene.camera
    tmp_cam = None
    if scene.camera is None:
        tmp_cam = bpy.data.objects.new("STC GPU warm-up", bpy.data.cameras.new("STC GPU warm-up"))
        scene.collection.objects.link(tmp_cam)
        scene.camera = tmp_cam
    with tempfile.TemporaryDirectory(prefix="stc-gpu-") as tmp:
        try:
            r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage = (
                "BLENDER_WORKBENCH",
                8,
                8,
                100,
            )
            r.filepath = str(Path(tmp) / "warmup.png")
            bpy.ops.render.render(write_still=True)
        finally:
            r.engine, r.resolution_x, r.resolution_y, r.resolution_percentage, r.filepath = saved
            scene.camera = cam_saved
            if tmp_cam is not None:
                cam_data = tmp_cam.data
                bpy.data.objects.remove(tmp_cam)
                bpy.data.cameras.remove(cam_data)


def _view3d() -> tuple[Any, Any, Any, Any]:
    """(window, area, space, region) of a 3D view in the open window."""
    wm = bpy.context.window_manager
    for window in wm.windows:
        for area in window.screen.areas:
            if area.type == "VIEW_3D":
                region = next(r for r in area.regions if r.type == "WINDOW")
                return window, area, area.spaces.active, region
    raise RuntimeError("no 3D view in the open window to draw")


def viewport_picture(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    size: tuple[int, int],
    *,
    frame: int | None = None,
    with_overlay: bool = True,
) -> NDArray[np.float32]:
    """The 3D view through *camera* at *frame*, *size* = (width, height) pixels.

    Returns
    -------
    ndarray, shape (height, width, 4)
        Float RGBA, row 0 at the bottom.
    """
    import gpu  # lazy: bpy-only, needs the GPU context ensure_gpu makes

    w, h = int(size[0]), int(size[1])
    if frame is not None:
        scene.frame_set(int(frame))
    ensure_gpu(scene)
    window, area, space, region = _view3d()
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = camera.matrix_world.normalized().inverted()
    proj = camera.calc_matrix_camera(depsgraph, x=w, y=h)
    off = gpu.types.GPUOffScreen(w, h)
    try:
        with bpy.context.temp_override(window=window, area=area, region=region):
            off.draw_view3d(
                scene, bpy.context.view_layer, space, region, view, proj, do_color_management=True
            )
        with off.bind():
            if with_overlay:
                overlay.draw_overlay(scene, view, proj, (w, h), frame=scene.frame_current)
            buf = gpu.state.active_framebuffer_get().read_color(0, 0, w, h, 4, 0, "FLOAT")
    finally:
        off.free()
    buf.dimensions = w * h * 4
    return np.array(buf, dtype=np.float32).reshape(h, w, 4)


def write_png(pixels: NDArray[np.float32], path: str | Path) -> Path:
    """Write a (height, width, 4) bottom-row-first RGBA picture as a PNG with Blender."""
    p = Path(path)
    h, w = pixels.shape[:2]
    img = bpy.data.images.new("STC Viewport Picture", w, h, alpha=True)
    try:
        img.pixels.foreach_set(np.clip(pixels, 0.0, 1.0).astype(np.float32).ravel())
        img.filepath_raw = str(p)
        img.file_format = "PNG"
        img.save()
    finally:
        bpy.data.images.remove(img)
    return p
