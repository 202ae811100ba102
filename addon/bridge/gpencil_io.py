"""The one Grease Pencil v3 stroke reader and the one writer.

Strokes are read and written through the drawing's generic attributes in bulk
(``foreach_get``/``foreach_set``), never through the slow per-point wrappers.
What the Draw tool leaves per point and what we read/write:

* ``position`` (layer space; :func:`read_strokes` maps it to world space),
* ``delta_time`` — seconds since the stroke started (first point 0),
* ``radius`` and ``opacity`` (pen pressure is not stored separately).

To find strokes the user drew since the last look, a per-curve ``INT8``
attribute :data:`SEEN_ATTRIBUTE` is set to 1 on known strokes
(:func:`mark_seen`); strokes drawn later get the attribute default 0.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...stc_core._typing import FloatArray
from ...stc_core.errors import StcError
from ...stc_core.strokes.record import StrokeFile
from ...stc_core.strokes.stroke import Stroke, times_in_drawing_order
from ..errors import GreasePencilError
from . import compat, view_io

__all__ = [
    "SEEN_ATTRIBUTE",
    "GreasePencilError",
    "layer_to_world",
    "mark_seen",
    "read_strokes",
    "write_stroke_file_object",
    "write_strokes",
]

#: Per-curve INT8 attribute: 1 on strokes already read, 0 (default) on new ones.
SEEN_ATTRIBUTE = "_stc_seen"

To2D = Callable[[FloatArray], ArrayLike]
To3D = Callable[[FloatArray], ArrayLike]


# -- lookup ----------------------------------------------------------------------
def _check_gp_object(gp_ob: Any) -> None:
    if gp_ob is None:
        raise GreasePencilError("no Grease Pencil object given")
    name = getattr(gp_ob, "name", repr(gp_ob))
    if getattr(gp_ob, "type", None) != compat.GP_OBJECT_TYPE or not compat.is_gp_data(gp_ob.data):
        kind = getattr(gp_ob, "type", type(gp_ob).__name__)
        raise GreasePencilError(f"object {name!r} is not a Grease Pencil object (type {kind})")


def _find_layer(gp_ob: Any, layer: str | None) -> Any:
    layers = gp_ob.data.layers
    if layer is None:
        found = layers.active
        if found is None:
            raise GreasePencilError(f"{gp_ob.name}: has no active layer")
        return found
    found = layers.get(layer)
    if found is None:
        have = ", ".join(repr(ly.name) for ly in layers) or "none"
        raise GreasePencilError(f"{gp_ob.name}: no layer named {layer!r} (layers: {have})")
    return found


def drawing_at(layer: Any, frame: int | None) -> tuple[Any, int] | None:
    """The drawing shown at *frame* (None: the scene's current frame), or None."""
    fr = layer.current_frame() if frame is None else layer.get_frame_at(int(frame))
    if fr is None:
        return None
    return fr.drawing, int(fr.frame_number)


def layer_to_world(gp_ob: Any, layer: Any) -> FloatArray:
    """4×4 matrix from *layer*'s space (where ``position`` lives) to world space.

    Follows Blender's ``Layer::to_world_space``: object (or layer parent, and
    parent bone) matrix, the parent inverse, then the layer's own transform.
    """
    local = np.array(layer.matrix_local, dtype=np.float64)
    parent = layer.parent
    if parent is None:
        return np.asarray(np.array(gp_ob.matrix_world, dtype=np.float64) @ local)
    base = np.array(parent.matrix_world, dtype=np.float64)
    if parent.type == "ARMATURE" and layer.parent_bone:
        pb = parent.pose.bones.get(layer.parent_bone)
        if pb is not None:
            base = base @ np.array(pb.matrix, dtype=np.float64)
    inv = np.array(layer.matrix_parent_inverse, dtype=np.float64)
    return np.asarray(base @ inv @ local)


def _attr_values(attributes: Any, name: str, n: int, width: int, dtype: Any) -> Any:
    attr = attributes.get(name)
    if attr is None:
        return None
    buf = np.empty(n * width, dtype=dtype)
    attr.data.foreach_get("vector" if width == 3 else "value", buf)
    return buf.reshape(n, width) if width > 1 else buf


def _offsets(drawing: Any, n_curves: int) -> NDArray[np.int32]:
    offsets = np.empty(n_curves + 1, dtype=np.int32)
    drawing.curve_offsets.foreach_get("value", offsets)
    return offsets


# -- reading ---------------------------------------------------------------------
def read_strokes(
    gp_ob: Any,
    *,
    layer: str | None = None,
    frame: int | None = None,
    only_unseen: bool = False,
    to_2d: To2D,
    skip_degenerate: bool = True,
    errors: list[tuple[int, StcError]] | None = None,
) -> list[Stroke]:
    """The strokes of one layer and frame, mapped to 2D drawing coordinates.

    Parameters
    ----------
    gp_ob : bpy.types.Object
        A Grease Pencil v3 object.
    layer : str, optional
        Layer name; default the active layer.
    frame : int, optional
        Scene frame; default the current frame (the drawing shown there).
    only_unseen : bool
        Only strokes not yet marked by :func:`mark_seen`.
    to_2d : callable
        Maps world points (N, 3) to drawing coordinates (N, 2), e.g. a
        ``stc_core.view`` view's ``project``. Called once for all points.
    skip_degenerate : bool
        Skip strokes with fewer than 2 distinct 2D points (a click) instead of
        raising :class:`StrokeError`.
    errors : list, optional
        When given, a stroke that cannot be read is left out and
        ``(curve index, error)`` appended here instead of raising, so one bad
        stroke does not hide the others.

    Returns
    -------
    list of Stroke
        In drawing order; ``times`` from ``delta_time`` (None if the drawing has
        no such attribute; mirrored for a reversed stroke, see
        :func:`~stc_core.strokes.stroke.times_in_drawing_order`); labels
        ``"<object>/<layer>/frame <f>/stroke <i>"``.

    Raises
    ------
    GreasePencilError
        Not a GP v3 object, unknown layer, or *to_2d* returns the wrong shape.
    StrokeError
        A stroke with non-finite positions or decreasing times.
    """
    _check_gp_object(gp_ob)
    ly = _find_layer(gp_ob, layer)
    found = drawing_at(ly, frame)
    if found is None:
        return []
    drawing, frame_number = found
    A = drawing.attributes
    n_points, n_curves = A.domain_size("POINT"), A.domain_size("CURVE")
    if n_curves == 0:
        return []
    offsets = _offsets(drawing, n_curves)
    wanted = np.ones(n_curves, dtype=bool)
    if only_unseen:
        seen = _attr_values(A, SEEN_ATTRIBUTE, n_curves, 1, np.int32)
        if seen is not None:
            wanted = seen == 0
    if not wanted.any():
        return []

    local = _attr_values(A, "position", n_points, 3, np.float32).astype(np.float64)
    m = layer_to_world(gp_ob, ly)
    world = local @ m[:3, :3].T + m[:3, 3]
    times = _attr_values(A, "delta_time", n_points, 1, np.float32)
    flat2d = np.asarray(to_2d(world), dtype=np.float64)
    if flat2d.shape != (n_points, 2):
        raise GreasePencilError(
            f"{gp_ob.name}: to_2d must map ({n_points}, 3) points to ({n_points}, 2), "
            f"got {flat2d.shape}"
        )

    strokes: list[Stroke] = []
    for i in np.flatnonzero(wanted).tolist():
        a, b = int(offsets[i]), int(offsets[i + 1])
        pts = flat2d[a:b]
        label = f"{gp_ob.name}/{ly.name}/frame {frame_number}/stroke {i}"
        distinct = b - a >= 2 and bool(np.any(pts[1:] != pts[:-1]))
        if skip_degenerate and not distinct and np.all(np.isfinite(pts)):
            continue
        t = None if times is None else times_in_drawing_order(times[a:b])[0]
        try:
            strokes.append(Stroke(pts, times=t, label=label))
        except StcError as exc:
            if errors is None:
                raise
            errors.append((i, exc))
    return strokes


def mark_seen(
    gp_ob: Any,
    *,
    layer: str | None = None,
    frame: int | None = None,
    indices: Sequence[int] | None = None,
) -> int:
    """Mark strokes of one layer/frame as seen (all, or the curve *indices*).

    Returns
    -------
    int
        How many strokes were unseen before and are marked now.
    """
    _check_gp_object(gp_ob)
    ly = _find_layer(gp_ob, layer)
    found = drawing_at(ly, frame)
    if found is None:
        return 0
    drawing = found[0]
    A = drawing.attributes
    n_curves = A.domain_size("CURVE")
    if n_curves == 0:
        return 0
    attr = A.get(SEEN_ATTRIBUTE)
    if attr is None:
        attr = A.new(SEEN_ATTRIBUTE, "INT8", "CURVE")
    seen = np.empty(n_curves, dtype=np.int32)
    attr.data.foreach_get("value", seen)
    mask = np.ones(n_curves, dtype=bool)
    if indices is not None:
        idx = np.asarray(list(indices), dtype=np.int64)
        if idx.size and (idx.min() < 0 or idx.max() >= n_curves):
            raise GreasePencilError(
                f"{gp_ob.name}/{ly.name}: stroke index out of range (has {n_curves} strokes)"
            )
        mask[:] = False
        mask[idx] = True
    newly = int(np.count_nonzero(mask & (seen == 0)))
    seen[mask] = 1
    attr.data.foreach_set("value", seen)
    return newly


# -- writing ---------------------------------------------------------------------
def _ink_material(name: str) -> bpy.types.Material:
    mat = bpy.data.materials.get(name)
    if mat is not None and mat.grease_pencil is not None and mat.library is None:
        return mat
    mat = bpy.data.materials.new(name)
    bpy.data.materials.create_gpencil_data(mat)
    return mat


def _new_attr(attributes: Any, name: str, kind: str, domain: str) -> Any:
    attr = attributes.get(name)
    return attr if attr is not None else attributes.new(name, kind, domain)


def write_strokes(
    name: str,
    strokes_2d: Sequence[Stroke],
    to_world: To3D,
    collection: bpy.types.Collection,
    *,
    frame: int | None = None,
    layer_name: str = "STC",
    material_name: str = "STC Ink",
    radius: float = 0.01,
    opacity: float = 1.0,
    mark_as_seen: bool = True,
) -> bpy.types.Object:
    """A new Grease Pencil v3 object holding *strokes_2d*, as the Draw tool leaves strokes.

    Parameters
    ----------
    name : str
        Name of the object and its data (Blender may add a suffix).
    strokes_2d : sequence of Stroke
        Strokes in drawing coordinates.
    to_world : callable
        Maps (N, 2) drawing points to (N, 3) world points, e.g.
        ``lambda p: view.unproject_to_plane(p, plane_point)``.
    collection : bpy.types.Collection
        Where the object is linked.
    frame : int, optional
        The GP frame to draw in; default the scene's current frame.
    layer_name, material_name : str
        The layer created, and the GP material used (reused if it exists).
    radius, opacity : float
        Per-point ``radius`` (world units) and ``opacity``.
    mark_as_seen : bool
        Mark the written strokes seen, so :func:`read_strokes` with
        ``only_unseen`` only reports what the user draws afterwards.

    Returns
    -------
    bpy.types.Object
        The new object (identity transform; positions are world positions).
        ``delta_time`` is seconds since each stroke's first sample (0 when a
        stroke has no times).

    Raises
    ------
    GreasePencilError
        No strokes, or *to_world* returns the wrong shape or non-finite values.
        Nothing is created then.
    """
    strokes = list(strokes_2d)
    if not strokes:
        raise GreasePencilError(f"{name}: no strokes to write")
    for s in strokes:
        if not isinstance(s, Stroke):
            raise GreasePencilError(f"{name}: expected Stroke objects, got {type(s).__name__}")
    if not (np.isfinite(radius) and radius > 0 and np.isfinite(opacity) and 0 <= opacity <= 1):
        raise GreasePencilError(f"{name}: radius must be > 0 and opacity in [0, 1]")
    counts = [s.n_points for s in strokes]
    flat2d = np.concatenate([s.points for s in strokes])
    world = np.asarray(to_world(flat2d), dtype=np.float64)
    if world.shape != (flat2d.shape[0], 3):
        raise GreasePencilError(
            f"{name}: to_world must map ({flat2d.shape[0]}, 2) points to "
            f"({flat2d.shape[0]}, 3), got {world.shape}"
        )
    if not np.all(np.isfinite(world)):
        raise GreasePencilError(f"{name}: to_world returned non-finite points")
    dt = np.concatenate(
        [np.zeros(s.n_points) if s.times is None else s.times - s.times[0] for s in strokes]
    )

    # Everything is validated: create the data.
    gpd = compat.gp_data_collection().new(name)
    ob = bpy.data.objects.new(name, gpd)
    collection.objects.link(ob)
    gpd.materials.append(_ink_material(material_name))
    layer = gpd.layers.new(layer_name, set_active=True)
    fnum = bpy.context.scene.frame_current if frame is None else int(frame)
    drawing = layer.frames.new(fnum).drawing
    drawing.add_strokes(counts)
    A = drawing.attributes
    n = flat2d.shape[0]
    A["position"].data.foreach_set("vector", world.astype(np.float32).ravel())
    _new_attr(A, "delta_time", "FLOAT", "POINT").data.foreach_set("value", dt.astype(np.float32))
    _new_attr(A, "radius", "FLOAT", "POINT").data.foreach_set(
        "value", np.full(n, radius, dtype=np.float32)
    )
    _new_attr(A, "opacity", "FLOAT", "POINT").data.foreach_set(
        "value", np.full(n, opacity, dtype=np.float32)
    )
    drawing.tag_positions_changed()
    if mark_as_seen:
        mark_seen(ob, layer=layer.name, frame=fnum)
    return ob


def write_stroke_file_object(
    scene: bpy.types.Scene,
    sf: StrokeFile,
    *,
    collection: bpy.types.Collection | None = None,
    camera: bpy.types.Object | None = None,
    depth: float | None = None,
) -> bpy.types.Object:
    """A Grease Pencil object showing the strokes of stroke file *sf* where they were drawn.

    Plane files are placed on their plane. Camera files are cast through the
    camera (``camera``, default the file's camera by name) onto the plane facing
    it at *depth* (default: the depth of the world origin, or 5 if that is
    behind the camera).
    """
    view: Any
    if sf.plane is not None:
        view = view_io.plane_view(sf.plane.origin, sf.plane.u, sf.plane.v)
        plane_point = np.asarray(sf.plane.origin, dtype=np.float64)
    else:
        cam = camera if camera is not None else bpy.data.objects.get(sf.camera or "")
        if cam is None:
            raise GreasePencilError(f"{sf.source}: camera {sf.camera!r} is not in this file")
        view = view_io.camera_view(scene, cam, bpy.context.evaluated_depsgraph_get())
        eye = np.array(cam.matrix_world.translation, dtype=np.float64)
        if depth is None:
            depth = float(-eye @ view.forward)
            if depth <= 1e-3:
                depth = 5.0
        plane_point = eye + depth * view.forward
    name = sf.name or Path(sf.source).stem or "Sketch"
    return write_strokes(
        name,
        [r.stroke for r in sf.strokes],
        lambda p: view.unproject_to_plane(p, plane_point),
        collection if collection is not None else scene.collection,
        mark_as_seen=False,
    )
