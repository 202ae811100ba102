"""Viewport overlay: the dynamic line of action at the current frame, ghosts, the STC and its marks.

:func:`overlay_shapes` gathers what to draw as plain arrays (world-space
polylines and points) from the cached solves of :mod:`.cache`; it
never solves. :func:`draw_overlay` draws them with the ``gpu`` module, either
inside a viewport's ``POST_VIEW`` draw handler (Blender has set the matrices) or
with explicit view/projection matrices, e.g. into a ``gpu.types.GPUOffScreen``
in a test. Nothing is drawn, and nothing fails, when no shot exists.
"""

from __future__ import annotations

import contextlib
from collections.abc import Sequence
from dataclasses import dataclass

import bpy
import mathutils
import numpy as np
from numpy.typing import NDArray

from ...stc_core._typing import FloatArray
from ...stc_core.dloa.intersections import stroke_self_intersections
from ...stc_core.dloa.singular_points import detect_singular_points
from ...stc_core.errors import StcError
from ...stc_core.matching.view import View
from . import cache, preferences

__all__ = ["OverlayShape", "draw_overlay", "draw_shapes", "overlay_shapes"]


@dataclass(frozen=True, eq=False)
class OverlayShape:
    """One thing to draw: a world-space polyline or point set with a colour."""

    kind: str  # "line" or "points"
    coords: NDArray[np.float32]  # (N, 3)
    color: tuple[float, float, float, float]
    width: float
    what: str  # "dloa", "ghost", "stc", "singular", "loop"


# Stroke marks are pure functions of the STC: computed once per cached solve.
_marks: dict[tuple[str, int], tuple[cache.CacheEntry, FloatArray, FloatArray]] = {}


def _stroke_marks(key: tuple[str, int], entry: cache.CacheEntry) -> tuple[FloatArray, FloatArray]:
    """2D singular points and loop crossings of the entry's STC (the classifier's, if any)."""
    memo = _marks.get(key)
    if memo is not None and memo[0] is entry:
        return memo[1], memo[2]
    singular = np.zeros((0, 2))
    loops = np.zeros((0, 2))
    cls = entry.solutions[0].classification if entry.solutions else None
    if cls is not None:
        # What the classifier saw: its singular points and significant loops.
        if cls.singular_points:
            singular = np.array([p.position for p in cls.singular_points], dtype=np.float64)
        if cls.loops:
            loops = np.array([lp.point for lp in cls.loops], dtype=np.float64)
    elif entry.stc is not None:
        try:
            sp = detect_singular_points(entry.stc)
            if sp:
                singular = np.array([p.position for p in sp], dtype=np.float64)
            xs = stroke_self_intersections(entry.stc)
            if xs:
                loops = np.array([x.point for x in xs], dtype=np.float64)
        except StcError:
            pass
    _marks[key] = (entry, singular, loops)
    return singular, loops


def _lift(view: View, points2d: FloatArray, plane_point: FloatArray) -> NDArray[np.float32]:
    pts = view.unproject_to_plane(np.asarray(points2d, dtype=np.float64), plane_point)
    return np.ascontiguousarray(pts, dtype=np.float32)


def _fade(color: tuple[float, ...], k: int, n: int) -> tuple[float, float, float, float]:
    a = color[3] * (1.0 - (k - 1) / max(n, 1))
    return (color[0], color[1], color[2], float(max(a, 0.05)))


def overlay_shapes(scene: bpy.types.Scene, frame: int | None = None) -> list[OverlayShape]:
    """What the overlay draws for *scene* at *frame* (default the current frame).

    For every shot with a current cached solve: per binding the DLOA at the
    frame (``"dloa"``) and ghosts at ``scene.stc.ghosts`` neighbouring frames each
    side, ``ghost_step`` apart (``"ghost"``); the space-time curve (``"stc"``)
    with its singular points (``"singular"``) and loop crossings (``"loop"``),
    all cast onto the plane through the first body line's root.
    """
    if scene is None or not hasattr(scene, "stc") or not scene.stc.show_overlay:
        return []
    st = scene.stc
    f = scene.frame_current if frame is None else int(frame)
    width = float(preferences.get("line_width"))
    line_c = preferences.get("line_color")
    ghost_c = preferences.get("ghost_color")
    curve_c = preferences.get("curve_color")
    mark_c = preferences.get("mark_color")
    shapes: list[OverlayShape] = []
    for shot in st.shots:
        entry = cache.cached(scene, shot)
        if entry is None or not entry.solutions:
            continue
        try:
            for item in entry.solved:
                sol, view = item.solution, item.view
                root = np.asarray(sol.line_root_world, dtype=np.float64)
                n_f = sol.dloa_points.shape[0]
                i = int(np.clip(round(f - sol.frames[0]), 0, n_f - 1))
                for k in range(st.ghosts, 0, -1):
                    for j in (i - k * st.ghost_step, i + k * st.ghost_step):
                        if 0 <= j < n_f:
                            shapes.append(
                                OverlayShape(
                                    "line",
                                    _lift(view, sol.dloa_points[j], root),
                                    _fade(ghost_c, k, st.ghosts),
                                    max(1.0, width * 0.5),
                                    "ghost",
                                )
                            )
                shapes.append(
                    OverlayShape(
                        "line", _lift(view, sol.dloa_points[i], root), line_c, width, "dloa"
                    )
                )
            if entry.stc is not None:
                root = np.asarray(entry.solutions[0].line_root_world, dtype=np.float64)
                shapes.append(
                    OverlayShape(
                        "line",
                        _lift(entry.view, entry.stc.points, root),
                        curve_c,
                        max(1.0, width * 0.5),
                        "stc",
                    )
                )
                singular, loops = _stroke_marks((scene.name, shot.uid), entry)
                if len(singular):
                    shapes.append(
                        OverlayShape(
                            "points", _lift(entry.view, singular, root), mark_c, 10.0, "singular"
                        )
                    )
                if len(loops):
                    shapes.append(
                        OverlayShape("points", _lift(entry.view, loops, root), mark_c, 7.0, "loop")
                    )
        except StcError:
            continue
    return shapes


def draw_shapes(shapes: Sequence[OverlayShape], viewport_size: tuple[int, int]) -> int:
    """Draw *shapes* with the current gpu matrices; returns how many were drawn."""
    if not shapes:
        return 0
    import gpu  # lazy: bpy-only, needs a GPU context to be used
    from gpu_extras.batch import batch_for_shader  # lazy: bpy-only, as gpu

    line_shader = gpu.shader.from_builtin("POLYLINE_UNIFORM_COLOR")
    point_shader = gpu.shader.from_builtin("POINT_UNIFORM_COLOR")
    gpu.state.blend_set("ALPHA")
    gpu.state.depth_test_set("NONE")
    n = 0
    try:
        for shape in shapes:
            if shape.coords.shape[0] == 0:
                continue
            if shape.kind == "line":
                if shape.coords.shape[0] < 2:
                    continue
                batch = batch_for_shader(line_shader, "LINE_STRIP", {"pos": shape.coords})
                line_shader.bind()
                line_shader.uniform_float("viewportSize", tuple(float(v) for v in viewport_size))
                line_shader.uniform_float("lineWidth", shape.width)
                line_shader.uniform_float("color", shape.color)
                batch.draw(line_shader)
            else:
                gpu.state.point_size_set(shape.width)
                batch = batch_for_shader(point_shader, "POINTS", {"pos": shape.coords})
                point_shader.bind()
                point_shader.uniform_float("color", shape.color)
                batch.draw(point_shader)
            n += 1
    finally:
        gpu.state.blend_set("NONE")
        gpu.state.point_size_set(1.0)
    return n


def draw_overlay(
    scene: bpy.types.Scene,
    view_matrix: mathutils.Matrix | None = None,
    projection_matrix: mathutils.Matrix | None = None,
    viewport_size: tuple[int, int] | None = None,
    frame: int | None = None,
) -> int:
    """Draw the overlay of *scene*; with explicit matrices when both are given.

    Parameters
    ----------
    scene : bpy.types.Scene
        Whose shots to draw.
    view_matrix, projection_matrix : mathutils.Matrix, optional
        World-to-view and view-to-clip matrices (e.g. ``camera.matrix_world.inverted()``
        and ``camera.calc_matrix_camera(...)``). Default: the matrices the
        viewport has set (inside a draw handler).
    viewport_size : (int, int), optional
        Pixel size of the target (for line widths); default the current region.
    frame : int, optional
        Frame to show; default the scene's current frame.

    Returns
    -------
    int
        How many shapes were drawn (0 when there is no shot or no solve).
    """
    shapes = overlay_shapes(scene, frame)
    if not shapes:
        return 0
    if viewport_size is None:
        region = bpy.context.region
        viewport_size = (region.width, region.height) if region is not None else (1, 1)
    if view_matrix is None or projection_matrix is None:
        return draw_shapes(shapes, viewport_size)
    import gpu  # lazy: bpy-only, needs a GPU context to be used

    with gpu.matrix.push_pop(), gpu.matrix.push_pop_projection():
        gpu.matrix.load_matrix(view_matrix)
        gpu.matrix.load_projection_matrix(projection_matrix)
        return draw_shapes(shapes, viewport_size)


# -- the viewport draw handler -------------------------------------------------------
_handle: object | None = None


def _draw_callback() -> None:
    # A broken shot must not break viewport drawing; its status says why.
    with contextlib.suppress(StcError, ValueError, RuntimeError):
        draw_overlay(bpy.context.scene)


def is_installed() -> bool:
    """True while the viewport draw handler is installed."""
    return _handle is not None


def register() -> None:
    global _handle
    if _handle is None:
        _handle = bpy.types.SpaceView3D.draw_handler_add(_draw_callback, (), "WINDOW", "POST_VIEW")


def unregister() -> None:
    global _handle
    if _handle is not None:
        bpy.types.SpaceView3D.draw_handler_remove(_handle, "WINDOW")
        _handle = None
    _marks.clear()
