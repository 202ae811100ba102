"""Canvases: where a shot's strokes are drawn (a GP layer seen through a view), and reading them.

A stroke of a shot is a curve of its Grease Pencil drawing tagged with the
per-curve ``INT`` attribute :data:`ID_ATTRIBUTE` (0, the default, on curves
that are not part of the shot). The main strokes are on the shot's own sketch,
seen through its camera or plane; a secondary line's keys are on its own
sketch, seen orthographically on its plane.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from ...stc_core.errors import StcError
from ...stc_core.matching.view import View
from ...stc_core.strokes.stroke import ERR_TIMES_DECREASE, Stroke
from ..bridge import compat, gpencil_io, view_io
from ..errors import SketchError
from .properties import STC_SecondaryLine, STC_Shot, STC_StrokeRef

__all__ = [
    "ID_ATTRIBUTE",
    "Canvas",
    "canvas_of",
    "primary_canvas",
    "secondary_canvas",
    "shot_strokes",
    "shot_view",
]

#: Per-curve INT attribute: the shot-wide id of a stroke (0 = not in a shot).
ID_ATTRIBUTE = "_stc_id"

# GP v3 layers and drawings have no Python types of their own to name here.
GPLayer = Any
GPDrawing = Any


@dataclass(frozen=True, eq=False)
class Canvas:
    """Where strokes of a shot are drawn: a GP object's layer seen through a view."""

    sketch: bpy.types.Object | None
    layer: str
    view: View
    label: str


#: Camera views by everything their projection depends on (one edit reads the view often).
_camera_views: dict[tuple[Any, ...], View] = {}
_CAMERA_VIEWS_KEPT = 8


def _camera_key(scene: bpy.types.Scene, cam: bpy.types.Object, depsgraph: Any) -> tuple[Any, ...]:
    ev = cam.evaluated_get(depsgraph)
    d, r = ev.data, scene.render
    lens = (d.type, d.lens, d.ortho_scale, d.sensor_width, d.sensor_height, d.sensor_fit)
    frame = (r.resolution_x, r.resolution_y, r.resolution_percentage)
    return (
        cam.name,
        tuple(tuple(row) for row in ev.matrix_world),
        lens,
        (d.shift_x, d.shift_y, d.clip_start, d.clip_end),
        frame,
        (r.pixel_aspect_x, r.pixel_aspect_y),
    )


def shot_view(scene: bpy.types.Scene, shot: STC_Shot) -> View:
    """The :mod:`stc_core.matching.view` view the shot's main strokes are drawn in."""
    if shot.view == "CAMERA":
        if shot.camera is None:
            raise SketchError(f"{shot.name}: its camera is missing")
        depsgraph = bpy.context.evaluated_depsgraph_get()
        if shot.camera.type != "CAMERA":
            return view_io.camera_view(scene, shot.camera, depsgraph)  # refused by name there
        key = _camera_key(scene, shot.camera, depsgraph)
        view = _camera_views.get(key)
        if view is None:
            view = view_io.camera_view(scene, shot.camera, depsgraph)
            if len(_camera_views) >= _CAMERA_VIEWS_KEPT:
                _camera_views.pop(next(iter(_camera_views)))
            _camera_views[key] = view
        return view
    return view_io.plane_view(shot.plane_origin, shot.plane_u, shot.plane_v)


def primary_canvas(scene: bpy.types.Scene, shot: STC_Shot) -> Canvas:
    """The shot's own sketch, seen through its camera or plane."""
    return Canvas(shot.sketch, shot.layer, shot_view(scene, shot), shot.name)


def secondary_canvas(shot: STC_Shot, sec: STC_SecondaryLine) -> Canvas:
    """A secondary line's sketch, seen orthographically on its plane."""
    view = view_io.plane_view(sec.plane_origin, sec.plane_u, sec.plane_v)
    return Canvas(sec.sketch, sec.layer, view, sec.name)


def secondary_of(shot: STC_Shot, name: str) -> STC_SecondaryLine:
    """The shot's secondary line called *name*."""
    sec = shot.secondaries.get(name)
    if sec is None:
        raise SketchError(f"{shot.name}: no secondary line {name!r}")
    return sec


def canvas_of(scene: bpy.types.Scene, shot: STC_Shot, ref: STC_StrokeRef) -> Canvas:
    """The canvas a stroke of the shot is drawn on (its role says which)."""
    if ref.role == "secondary":
        return secondary_canvas(shot, secondary_of(shot, ref.line))
    return primary_canvas(scene, shot)


def gp_layer(canvas: Canvas) -> GPLayer:
    """The canvas's GP layer; a missing sketch object or layer is refused by name."""
    ob = canvas.sketch
    if ob is None or ob.type != compat.GP_OBJECT_TYPE:
        raise SketchError(f"{canvas.label}: its drawing object is missing")
    layer = ob.data.layers.get(canvas.layer)
    if layer is None:
        raise SketchError(
            f"{canvas.label}: its drawing has no Grease Pencil layer {canvas.layer!r} any more"
        )
    return layer


def curve_ints(drawing: GPDrawing, name: str) -> NDArray[np.int32]:
    """Per-curve INT attribute *name* of a drawing (zeros where it is absent)."""
    n = drawing.attributes.domain_size("CURVE")
    out = np.zeros(n, dtype=np.int32)
    attr = drawing.attributes.get(name)
    if attr is not None and n:
        attr.data.foreach_get("value", out)
    return out


def set_curve_id(drawing: GPDrawing, index: int, uid: int) -> None:
    """Tag curve *index* of a drawing as the shot's stroke *uid*."""
    attr = drawing.attributes.get(ID_ATTRIBUTE)
    if attr is None:
        attr = drawing.attributes.new(ID_ATTRIBUTE, "INT", "CURVE")
    ids = curve_ints(drawing, ID_ATTRIBUTE)
    ids[index] = uid
    attr.data.foreach_set("value", ids)


#: Why a drawn stroke cannot be read, in the animator's words, by the core's reason.
_READABLE_REASONS = {ERR_TIMES_DECREASE: "its timing goes back and forth"}


def unreadable_reason(exc: Exception) -> str:
    """Why a stroke cannot be read, without its label or the raw sample values."""
    reason = str(exc).rsplit(": ", 1)[-1]
    # "sample times decrease (0.075 -> 0.016)": the numbers say nothing to an animator.
    reason = re.sub(r"\s*\([^()]*\)$", "", reason)
    return _READABLE_REASONS.get(reason, reason)


def _curve_index(label: str) -> int:
    # gpencil_io.read_strokes labels strokes "<object>/<layer>/frame <f>/stroke <i>".
    return int(label.rsplit("stroke ", 1)[1])


def read_canvas(
    canvas: Canvas,
    frame: int | None,
    only_unseen: bool,
    errors: list[tuple[int, StcError]] | None = None,
) -> tuple[list[tuple[int, Stroke]], GPDrawing, int] | None:
    """(curve index, stroke) pairs of the drawing at *frame*, with the drawing and its frame.

    With *errors*, unreadable strokes are left out and listed there (see
    :func:`gpencil_io.read_strokes`).
    """
    layer = gp_layer(canvas)
    found = gpencil_io.drawing_at(layer, frame)
    if found is None:
        return None
    drawing, fnum = found
    strokes = gpencil_io.read_strokes(
        canvas.sketch,
        layer=layer.name,
        frame=fnum,
        only_unseen=only_unseen,
        to_2d=canvas.view.project,
        errors=errors,
    )
    return [(_curve_index(s.label), s) for s in strokes], drawing, fnum


def _canvas_strokes(
    canvas: Canvas, gp_frames: set[int], skipped: dict[int, str]
) -> dict[int, Stroke]:
    out: dict[int, Stroke] = {}
    for gp_frame in sorted(gp_frames):
        errors: list[tuple[int, StcError]] = []
        got = read_canvas(canvas, gp_frame, only_unseen=False, errors=errors)
        if got is None:
            continue
        pairs, drawing, _ = got
        ids = curve_ints(drawing, ID_ATTRIBUTE)
        for i, stroke in pairs:
            if ids[i] > 0:
                out[int(ids[i])] = stroke
        for i, exc in errors:
            if ids[i] > 0:
                skipped[int(ids[i])] = unreadable_reason(exc)
    return out


def shot_strokes(
    scene: bpy.types.Scene, shot: STC_Shot, skipped: dict[int, str] | None = None
) -> dict[int, Stroke]:
    """Every stroke of the shot by uid, in its canvas's 2D coordinates (deleted ones left out).

    A stroke that cannot be read (e.g. its times go back and forth) is left out
    too, with the reason in *skipped* by uid, so it affects only itself.
    """
    skipped = {} if skipped is None else skipped
    out: dict[int, Stroke] = {}
    main = [r for r in shot.strokes if r.role != "secondary"]
    if main:
        canvas = primary_canvas(scene, shot)
        out.update(_canvas_strokes(canvas, {r.gp_frame for r in main}, skipped))
    for sec in shot.secondaries:
        refs = [r for r in shot.strokes if r.role == "secondary" and r.line == sec.name]
        if refs:
            canvas = secondary_canvas(shot, sec)
            out.update(_canvas_strokes(canvas, {r.gp_frame for r in refs}, skipped))
    return out
