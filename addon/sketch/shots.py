"""Shots in the scene: the active one, and creating shots and secondary lines with their sketches.

A new shot or secondary line gets its own Grease Pencil v3 object whose local
X/Z axes are the drawing plane's right/up, with its origin on the body line's
root. Everything is checked before any data is created.
"""

from __future__ import annotations

from collections.abc import Iterable

import bpy
import mathutils
import numpy as np

from ...stc_core._typing import FloatArray
from ...stc_core.matching.body_line import body_line_path
from ..bridge import compat, view_io
from ..errors import SketchError
from .body_lines import check_body_line
from .properties import STC_SecondaryLine, STC_Shot
from .solving import suspended

__all__ = ["AXIS_VIEWS", "active_shot", "add_secondary", "is_drawing", "new_shot"]

#: Right and up of Blender's standard views, for secondary planes made without a viewport.
AXIS_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "RIGHT": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "LEFT": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "FRONT": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "TOP": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
}


def active_shot(scene: bpy.types.Scene | None) -> STC_Shot | None:
    """The active :class:`STC_Shot` of *scene*, or None."""
    if scene is None or not hasattr(scene, "stc"):
        return None
    st = scene.stc
    if 0 <= st.shot_index < len(st.shots):
        shot: STC_Shot = st.shots[st.shot_index]
        return shot
    return None


def is_drawing(context: bpy.types.Context, shot: STC_Shot) -> bool:
    """True while the shot's sketch is being drawn on (it is active, in Draw mode)."""
    ob = context.view_layer.objects.active if context.view_layer is not None else None
    return ob is not None and ob == shot.sketch and ob.mode == "PAINT_GREASE_PENCIL"


def _view_axes(
    view_rotation: mathutils.Quaternion | None, camera: bpy.types.Object | None
) -> tuple[FloatArray, FloatArray]:
    """Right and up unit vectors of the view (viewport, else camera, else front view)."""
    if view_rotation is not None:
        m = np.array(view_rotation.to_matrix(), dtype=np.float64)
    elif camera is not None:
        m = np.array(camera.matrix_world.to_3x3().normalized(), dtype=np.float64)
    else:
        # Blender's front view: looking along +Y, X right, Z up.
        m = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
    return m[:, 0] / np.linalg.norm(m[:, 0]), m[:, 1] / np.linalg.norm(m[:, 1])


def _new_sketch_object(
    scene: bpy.types.Scene,
    name: str,
    origin: FloatArray,
    right: FloatArray,
    up: FloatArray,
    frame: int,
) -> bpy.types.Object:
    """An empty GP v3 object whose local X/Z axes are *right*/*up*, origin on the body line."""
    gpd = compat.gp_data_collection().new(name)
    ob = bpy.data.objects.new(name, gpd)
    scene.collection.objects.link(ob)
    mat = bpy.data.materials.get("STC Ink")
    if mat is None or mat.grease_pencil is None or mat.library is not None:
        mat = bpy.data.materials.new("STC Ink")
        bpy.data.materials.create_gpencil_data(mat)
    gpd.materials.append(mat)
    layer = gpd.layers.new("STC", set_active=True)
    layer.frames.new(int(frame))
    # Local X = right, local Z = up, local -Y = towards the viewer: the "Front (X-Z)"
    # drawing plane of the object is the shot's plane.
    back = np.cross(up, right)
    rot = mathutils.Matrix(np.column_stack([right, back, up]).tolist())
    ob.matrix_world = mathutils.Matrix.Translation(origin.tolist()) @ rot.to_4x4()
    return ob


def _next_shot_name(existing: Iterable[STC_Shot]) -> str:
    """The name "Shot N" of a new shot: shots are counted by shot, not by the shared id."""
    taken = {shot.name for shot in existing}
    n = len(taken) + 1
    while f"Shot {n}" in taken:
        n += 1
    return f"Shot {n}"


def new_shot(
    scene: bpy.types.Scene,
    armature: bpy.types.Object | None,
    body_line: tuple[str, str],
    *,
    view: str = "CAMERA",
    camera: bpy.types.Object | None = None,
    view_rotation: mathutils.Quaternion | None = None,
    name: str | None = None,
) -> STC_Shot:
    """Add a shot for one body line with a new sketch object, and make it active.

    ``view='CAMERA'`` draws through *camera* (default the scene camera);
    ``view='PLANE'`` draws on the plane through the body line's root facing the
    viewport (*view_rotation*, a ``Quaternion``), else the camera, else the
    front view. Everything is checked before any data is created.
    """
    rest = check_body_line(armature, *body_line)
    if view not in {"CAMERA", "PLANE"}:
        raise SketchError(f"unknown view {view!r}")
    cam = camera if camera is not None else scene.camera
    if view == "CAMERA":
        if cam is None:
            raise SketchError("the scene has no camera: add one, or sketch on a plane")
        view_io.camera_view(scene, cam, bpy.context.evaluated_depsgraph_get())
    line = body_line_path(rest, *body_line)
    root = np.asarray(line.plane_point(rest), dtype=np.float64)
    right, up = _view_axes(view_rotation if view == "PLANE" else None, cam)
    if view == "PLANE" and view_rotation is None and cam is None:
        right, up = _view_axes(None, None)

    st = scene.stc
    uid = st.next_uid
    label = name or _next_shot_name(st.shots)
    with suspended():
        sketch = _new_sketch_object(scene, f"{label} Sketch", root, right, up, scene.frame_start)
        st.next_uid = uid + 1
        shot = st.shots.add()
        shot.name = label
        shot.uid = uid
        shot.sketch = sketch
        shot.layer = "STC"
        shot.view = view
        shot.camera = cam
        shot.plane_origin = root.tolist()
        shot.plane_u = right.tolist()
        shot.plane_v = up.tolist()
        shot.frame_start = scene.frame_start
        shot.frame_end = scene.frame_end
        b = shot.bindings.add()
        b.armature = armature
        b.from_bone, b.to_bone = body_line
        st.shot_index = len(st.shots) - 1
    shot.status = "Draw the space-time curve, then Use Last Stroke"
    return shot


def add_secondary(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    armature: bpy.types.Object | None,
    body_line: tuple[str, str],
    *,
    view_rotation: mathutils.Quaternion | None = None,
    axis: str = "RIGHT",
) -> STC_SecondaryLine:
    """Add a secondary body line to *shot*, with its own sketch on a plane through its root.

    The plane faces the viewport (*view_rotation*), else the standard view
    *axis* (``RIGHT``, ``LEFT``, ``FRONT``, ``TOP``). Key lines drawn there
    become the line's keys; its root snaps to the main line of action when the
    shot is drawn on a plane (§7.1).
    """
    rest = check_body_line(armature, *body_line)
    if view_rotation is None and axis not in AXIS_VIEWS:
        raise SketchError(f"unknown view axis {axis!r} (choose from {', '.join(AXIS_VIEWS)})")
    line = body_line_path(rest, *body_line)
    root = np.asarray(line.plane_point(rest), dtype=np.float64)
    if view_rotation is not None:
        right, up = _view_axes(view_rotation, None)
    else:
        right, up = (np.asarray(a, dtype=np.float64) for a in AXIS_VIEWS[axis])
    name = f"{shot.name} Secondary {len(shot.secondaries) + 1}"
    with suspended():
        sketch = _new_sketch_object(scene, f"{name} Sketch", root, right, up, scene.frame_start)
        sec = shot.secondaries.add()
        sec.name = name
        sec.armature = armature
        sec.from_bone, sec.to_bone = body_line
        sec.sketch = sketch
        sec.layer = "STC"
        sec.plane_origin = root.tolist()
        sec.plane_u = right.tolist()
        sec.plane_v = up.tolist()
        sec.snap = True
        shot.secondary_index = len(shot.secondaries) - 1
    return sec
