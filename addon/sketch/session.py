"""The glue of the sketching UI: strokes in the viewport -> StrokeFile -> solve -> keys.

A shot (:class:`~.properties.STC_Shot`) references its strokes on its Grease
Pencil object through the per-curve ``INT`` attribute :data:`ID_ATTRIBUTE`
(0, the default, on curves that are not part of the shot). Every edit goes
through :func:`resolve_shot`, which reads the strokes, solves every binding with
:func:`stc_core.pipeline.solve_stroke_file` and rewrites only our own action on
each bound armature (:func:`keys.write_pose_action`, replace semantics; the
user's action is kept by ``keys``). The solutions are cached for the viewport
overlay (:func:`cached`); the cache is dropped on undo, redo and file load.

Operators call these functions and turn :class:`SketchError` (and any other
:class:`~stc_core.errors.StcError`) into ``self.report({'ERROR'}, ...)``.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import bpy
import numpy as np
from numpy.typing import NDArray

from ...stc_core import solve as pipeline
from ...stc_core._typing import FloatArray
from ...stc_core.errors import StcError
from ...stc_core.matching.body_line import body_line_path
from ...stc_core.matching.rig import RestPose
from ...stc_core.shot.twist import TwistCan, TwistLayer
from ...stc_core.strokes.record import Plane, StrokeFile, StrokeRecord
from ...stc_core.strokes.stroke import Stroke
from ..bridge import compat, gpencil_io, keys, rig_io, view_io
from ..errors import SketchError

if TYPE_CHECKING:
    from ...stc_core.solve import Solution

__all__ = [
    "ID_ATTRIBUTE",
    "SketchError",
    "active_shot",
    "add_secondary",
    "binding_id",
    "body_line_from_selection",
    "cached",
    "check_body_line",
    "clear_cache",
    "clear_keys",
    "new_shot",
    "pick_up_stroke",
    "remove_stroke",
    "resolve_shot",
    "shot_stroke_file",
    "suspended",
]

#: Per-curve INT attribute: the shot-wide id of a stroke (0 = not in a shot).
ID_ATTRIBUTE = "_stc_id"
#: Fewest distinct 2D samples a picked-up stroke must have.
MIN_STROKE_POINTS = 3
#: Roles a stroke picked up in the viewport can take.
PICKABLE_ROLES = ("stc", "key", "wave", "twist", "secondary")
#: Roles whose strokes sit at a frame of the shot.
TIMED_ROLES = frozenset({"key", "secondary", "twist"})
#: Twist of a new can (radians); edited in the panel afterwards.
DEFAULT_CAN_ANGLE = 0.785398
#: Custom property of a shot: its cans along the curve (§5.3, Fig. 10), [u, angle] pairs.
CANS_U_PROP = "stc_cans_u"


# -- suspending update callbacks --------------------------------------------------
_suspend_depth = 0


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Within this block, property update callbacks do not re-solve (batch edits)."""
    global _suspend_depth
    _suspend_depth += 1
    try:
        yield
    finally:
        _suspend_depth -= 1


def is_suspended() -> bool:
    return _suspend_depth > 0


# -- small lookups -----------------------------------------------------------------
def active_shot(scene: bpy.types.Scene | None) -> Any:
    """The active :class:`STC_Shot` of *scene*, or None."""
    if scene is None or not hasattr(scene, "stc"):
        return None
    st = scene.stc
    if 0 <= st.shot_index < len(st.shots):
        return st.shots[st.shot_index]
    return None


def binding_id(shot: Any) -> str:
    """The ``keys`` binding id of the actions a shot writes (one action per armature)."""
    return f"stc-shot-{shot.uid}"


def _selected_bones(ob: bpy.types.Object) -> list[str]:
    return [pb.name for pb in ob.pose.bones if compat.bone_select_get(ob, pb.name)]


def body_line_from_selection(ob: bpy.types.Object) -> tuple[str, str]:
    """The two end bones of the selected pose bones of armature *ob*.

    The selection must lie on one path of the bone tree; the ends are the pair of
    selected bones whose path contains every selected bone (the longest such
    path). One selected bone is a body line of one bone.

    Raises
    ------
    SketchError
        Not an armature, nothing selected, or the selection is not one chain.
    """
    if ob is None or ob.type != "ARMATURE":
        raise SketchError("select an armature first")
    names = _selected_bones(ob)
    if not names:
        raise SketchError(f"{ob.name}: select the bones of the body line in pose mode")
    if len(names) == 1:
        return names[0], names[0]
    rest = rig_io.rest_pose_from_armature(ob)
    chosen = set(names)
    best: tuple[int, str, str] | None = None
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            try:
                path = body_line_path(rest, a, b).names
            except StcError:
                continue
            if chosen <= set(path) and (best is None or len(path) > best[0]):
                best = (len(path), path[0], path[-1])
    if best is None:
        raise SketchError(
            f"{ob.name}: the selected bones ({', '.join(sorted(names))}) are not on one chain"
        )
    return best[1], best[2]


def check_body_line(ob: Any, from_bone: str, to_bone: str) -> RestPose:
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        raise SketchError("no armature: pick one in the Space-Time panel")
    for name in (from_bone, to_bone):
        if not name:
            raise SketchError(f"{ob.name}: choose both bones of the body line")
        if ob.data.bones.get(name) is None:
            raise SketchError(f"{ob.name}: no bone named {name!r}")
    rest = rig_io.rest_pose_from_armature(ob)
    try:
        body_line_path(rest, from_bone, to_bone)
    except StcError as exc:
        raise SketchError(f"{ob.name}: broken bone chain {from_bone} -> {to_bone}: {exc}") from None
    return rest


# -- creating a shot ---------------------------------------------------------------
def _view_axes(
    view_rotation: Any, camera: bpy.types.Object | None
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
    import mathutils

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


def new_shot(
    scene: bpy.types.Scene,
    armature: bpy.types.Object,
    body_line: tuple[str, str],
    *,
    view: str = "CAMERA",
    camera: bpy.types.Object | None = None,
    view_rotation: Any = None,
    name: str | None = None,
) -> Any:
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
    label = name or f"Shot {uid}"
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


#: Right and up of Blender's standard views, for secondary planes made without a viewport.
AXIS_VIEWS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "RIGHT": ((0.0, 1.0, 0.0), (0.0, 0.0, 1.0)),
    "LEFT": ((0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "FRONT": ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    "TOP": ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)),
}


def add_secondary(
    scene: bpy.types.Scene,
    shot: Any,
    armature: bpy.types.Object,
    body_line: tuple[str, str],
    *,
    view_rotation: Any = None,
    axis: str = "RIGHT",
) -> Any:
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


# -- strokes -----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Canvas:
    """Where strokes of a shot are drawn: a GP object's layer seen through a view."""

    sketch: Any
    layer: str
    view: Any
    label: str


@dataclass(frozen=True, eq=False)
class NewStroke:
    """A stroke not adopted yet, to try before changing anything (see :func:`solve_shot`)."""

    role: str
    stroke: Stroke
    frame: int
    line: str = ""


def primary_canvas(scene: bpy.types.Scene, shot: Any) -> Canvas:
    """The shot's own sketch, seen through its camera or plane."""
    return Canvas(shot.sketch, shot.layer, shot_view(scene, shot), shot.name)


def secondary_canvas(shot: Any, sec: Any) -> Canvas:
    """A secondary line's sketch, seen orthographically on its plane."""
    view = view_io.plane_view(sec.plane_origin, sec.plane_u, sec.plane_v)
    return Canvas(sec.sketch, sec.layer, view, f"{shot.name}/{sec.name}")


def _secondary(shot: Any, name: str) -> Any:
    sec = shot.secondaries.get(name)
    if sec is None:
        raise SketchError(f"{shot.name}: no secondary line {name!r}")
    return sec


def _canvas_of(scene: bpy.types.Scene, shot: Any, ref: Any) -> Canvas:
    if ref.role == "secondary":
        return secondary_canvas(shot, _secondary(shot, ref.line))
    return primary_canvas(scene, shot)


def _layer(canvas: Canvas) -> Any:
    ob = canvas.sketch
    if ob is None or ob.type != compat.GP_OBJECT_TYPE:
        raise SketchError(f"{canvas.label}: its sketch object is missing")
    layer = ob.data.layers.get(canvas.layer)
    if layer is None:
        raise SketchError(f"{canvas.label}: sketch {ob.name!r} has no layer {canvas.layer!r}")
    return layer


def _drawing_at(layer: Any, frame: int | None) -> tuple[Any, int] | None:
    fr = layer.current_frame() if frame is None else layer.get_frame_at(int(frame))
    if fr is None:
        return None
    return fr.drawing, int(fr.frame_number)


def _curve_ints(drawing: Any, name: str) -> NDArray[np.int32]:
    n = drawing.attributes.domain_size("CURVE")
    out = np.zeros(n, dtype=np.int32)
    attr = drawing.attributes.get(name)
    if attr is not None and n:
        attr.data.foreach_get("value", out)
    return out


def _set_curve_id(drawing: Any, index: int, uid: int) -> None:
    attr = drawing.attributes.get(ID_ATTRIBUTE)
    if attr is None:
        attr = drawing.attributes.new(ID_ATTRIBUTE, "INT", "CURVE")
    ids = _curve_ints(drawing, ID_ATTRIBUTE)
    ids[index] = uid
    attr.data.foreach_set("value", ids)


def _curve_index(label: str) -> int:
    # gpencil_io.read_strokes labels strokes "<object>/<layer>/frame <f>/stroke <i>".
    return int(label.rsplit("stroke ", 1)[1])


def shot_view(scene: bpy.types.Scene, shot: Any) -> Any:
    """The :mod:`stc_core.view` view the shot's main strokes are drawn in."""
    if shot.view == "CAMERA":
        if shot.camera is None:
            raise SketchError(f"{shot.name}: its camera is missing")
        return view_io.camera_view(scene, shot.camera, bpy.context.evaluated_depsgraph_get())
    return view_io.plane_view(shot.plane_origin, shot.plane_u, shot.plane_v)


def _read_canvas(
    canvas: Canvas, frame: int | None, only_unseen: bool
) -> tuple[list[tuple[int, Stroke]], Any, int] | None:
    """(curve index, stroke) pairs of the drawing at *frame*, with the drawing and its frame."""
    layer = _layer(canvas)
    found = _drawing_at(layer, frame)
    if found is None:
        return None
    drawing, fnum = found
    strokes = gpencil_io.read_strokes(
        canvas.sketch,
        layer=layer.name,
        frame=fnum,
        only_unseen=only_unseen,
        to_2d=canvas.view.project,
    )
    return [(_curve_index(s.label), s) for s in strokes], drawing, fnum


def _canvas_strokes(canvas: Canvas, gp_frames: set[int]) -> dict[int, Stroke]:
    out: dict[int, Stroke] = {}
    for gp_frame in sorted(gp_frames):
        got = _read_canvas(canvas, gp_frame, only_unseen=False)
        if got is None:
            continue
        pairs, drawing, _ = got
        ids = _curve_ints(drawing, ID_ATTRIBUTE)
        for i, stroke in pairs:
            if ids[i] > 0:
                out[int(ids[i])] = stroke
    return out


def shot_strokes(scene: bpy.types.Scene, shot: Any) -> dict[int, Stroke]:
    """Every stroke of the shot by uid, in its canvas's 2D coordinates (deleted ones left out)."""
    out: dict[int, Stroke] = {}
    main = [r for r in shot.strokes if r.role != "secondary"]
    if main:
        out.update(_canvas_strokes(primary_canvas(scene, shot), {r.gp_frame for r in main}))
    for sec in shot.secondaries:
        refs = [r for r in shot.strokes if r.role == "secondary" and r.line == sec.name]
        if refs:
            out.update(_canvas_strokes(secondary_canvas(shot, sec), {r.gp_frame for r in refs}))
    return out


def _key_time(shot: Any, frame: int) -> float:
    start, end = shot.frame_start, shot.frame_end
    if not start < end:
        raise SketchError(f"{shot.name}: start frame {start} must be before end frame {end}")
    if not start <= frame <= end:
        raise SketchError(
            f"{shot.name}: a stroke at frame {frame} is outside the shot ({start}-{end})"
        )
    return (frame - start) / (end - start)


def _stroke_of(strokes: dict[int, Stroke], shot: Any, ref: Any) -> Stroke:
    stroke = strokes.get(ref.uid)
    if stroke is None:
        raise SketchError(f"{shot.name}: stroke {ref.uid} ({ref.role}) was deleted from the sketch")
    return stroke


def shot_stroke_file(
    scene: bpy.types.Scene,
    shot: Any,
    extra: NewStroke | None = None,
    strokes: dict[int, Stroke] | None = None,
) -> StrokeFile:
    """The shot's main strokes as a :class:`StrokeFile` (what ``stc_core`` solves).

    *extra* is a stroke not adopted yet, added as if it were (a new space-time
    curve replaces the old one). Secondary keys are not in it: see
    :func:`secondary_lines`.
    """
    strokes = shot_strokes(scene, shot) if strokes is None else strokes
    records: list[StrokeRecord] = []
    for ref in shot.strokes:
        if ref.role == "secondary" or (
            extra is not None and extra.role == "stc" and ref.role == "stc"
        ):
            continue
        time = _key_time(shot, ref.frame) if ref.role in TIMED_ROLES else None
        records.append(
            StrokeRecord(
                _stroke_of(strokes, shot, ref), role=ref.role, time=time, name=f"stroke {ref.uid}"
            )
        )
    if extra is not None and extra.role != "secondary":
        time = _key_time(shot, extra.frame) if extra.role in TIMED_ROLES else None
        records.append(StrokeRecord(extra.stroke, role=extra.role, time=time, name="new stroke"))
    if not records:
        raise SketchError(f"{shot.name}: no strokes yet: draw the space-time curve first")
    placement: dict[str, Any]
    if shot.view == "CAMERA":
        if shot.camera is None:
            raise SketchError(f"{shot.name}: its camera is missing")
        placement = {"camera": shot.camera.name}
    else:
        placement = {
            "plane": Plane(tuple(shot.plane_origin), tuple(shot.plane_u), tuple(shot.plane_v))
        }
    return StrokeFile(
        strokes=tuple(records),
        fps=scene.render.fps / scene.render.fps_base,
        frame_range=(shot.frame_start, shot.frame_end),
        name=shot.name,
        source=f"shot {shot.name!r}",
        **placement,
    )


@dataclass(frozen=True, eq=False)
class SecondaryTarget:
    """A secondary line ready to solve: the stc_core line and the bones it drives."""

    line: Any  # stc_core.layers.SecondaryLine
    armature: Any
    bones: tuple[str, str]
    view: Any


def secondary_lines(
    scene: bpy.types.Scene,
    shot: Any,
    extra: NewStroke | None = None,
    strokes: dict[int, Stroke] | None = None,
) -> list[SecondaryTarget]:
    """The shot's secondary lines that have keys (``stc_core.layers.SecondaryLine``)."""
    from ...stc_core.shot.keys import Keyframe
    from ...stc_core.shot.secondary import SecondaryLine

    strokes = shot_strokes(scene, shot) if strokes is None else strokes
    out: list[SecondaryTarget] = []
    for sec in shot.secondaries:
        keyed = [
            (_key_time(shot, r.frame), _stroke_of(strokes, shot, r), f"stroke {r.uid}")
            for r in shot.strokes
            if r.role == "secondary" and r.line == sec.name
        ]
        if extra is not None and extra.role == "secondary" and extra.line == sec.name:
            keyed.append((_key_time(shot, extra.frame), extra.stroke, "new stroke"))
        if not keyed:
            continue
        keyed.sort(key=lambda k: k[0])
        plane = Plane(tuple(sec.plane_origin), tuple(sec.plane_u), tuple(sec.plane_v))
        line = SecondaryLine(
            sec.name,
            tuple(Keyframe(s, t, n) for t, s, n in keyed),
            plane,
            # Snapping needs the main line's 3D plane; camera shots float free.
            snap=bool(sec.snap and shot.view == "PLANE"),
        )
        out.append(
            SecondaryTarget(
                line,
                sec.armature,
                (sec.from_bone, sec.to_bone),
                view_io.plane_view(sec.plane_origin, sec.plane_u, sec.plane_v),
            )
        )
    return out


def pick_up_stroke(
    scene: bpy.types.Scene,
    shot: Any,
    role: str,
    frame: int | None = None,
    *,
    check: bool = True,
    timing: str = "FRAME",
) -> Any:
    """Adopt the last stroke drawn on the shot's sketch (not seen yet) with *role*.

    The stroke is taken from the drawing shown at the current frame, on the
    shot's sketch, or for ``role='secondary'`` on the active secondary line's
    sketch. All unseen strokes there are marked seen. A new space-time curve
    replaces the old one (whose curve is deleted from the sketch). Key lines,
    secondary keys and twist cans get *frame* (default the current frame); with
    ``timing='CURVE'`` a key line drawn over the STC gets the frame of the
    nearest curve point instead (§5.1).

    Returns
    -------
    STC_StrokeRef
        The new stroke reference.

    Raises
    ------
    StcError
        No new stroke, it is too short, or (with *check*) the shot does not
        solve with it; nothing is changed then.
    """
    if role not in PICKABLE_ROLES:
        raise SketchError(
            f"stroke role {role!r} cannot be sketched here (use {', '.join(PICKABLE_ROLES)})"
        )
    line = ""
    if role == "secondary":
        if not 0 <= shot.secondary_index < len(shot.secondaries):
            raise SketchError(f"{shot.name}: add a secondary line first")
        sec = shot.secondaries[shot.secondary_index]
        canvas, line = secondary_canvas(shot, sec), sec.name
    else:
        canvas = primary_canvas(scene, shot)
    got = _read_canvas(canvas, None, only_unseen=True)
    if got is None or not got[0]:
        raise SketchError(
            f"{canvas.label}: no new stroke on {canvas.sketch.name!r} at this frame: draw one first"
        )
    pairs, drawing, fnum = got
    index, stroke = pairs[-1]
    if stroke.n_points < MIN_STROKE_POINTS or not stroke.curve("arc_length").length > 0:
        raise SketchError(
            f"{canvas.label}: the last stroke is too short ({stroke.n_points} distinct points)"
        )
    at = scene.frame_current if frame is None else int(frame)
    if role == "key" and timing == "CURVE":
        at = key_frame_from_curve(scene, shot, stroke)
    if role in TIMED_ROLES:
        _key_time(shot, at)
    if check:
        solve_shot(scene, shot, extra=NewStroke(role, stroke, at, line))

    st = scene.stc
    uid = st.next_uid
    with suspended():
        # Tag the new curve first: removing an old curve shifts indices, not ids.
        _set_curve_id(drawing, index, uid)
        gpencil_io.mark_seen(canvas.sketch, layer=canvas.layer, frame=fnum)
        if role == "stc":
            for i in reversed(range(len(shot.strokes))):
                if shot.strokes[i].role == "stc":
                    _remove_ref(scene, shot, i)
        # Attribute writes from Python do not tag the data-block: without this, undo
        # steps would not record the changed drawing.
        canvas.sketch.data.update_tag()
        st.next_uid = uid + 1
        ref = shot.strokes.add()
        ref.uid = uid
        ref.role = role
        ref.frame = at
        ref.gp_frame = fnum
        ref.line = line
        ref.angle = DEFAULT_CAN_ANGLE
        shot.stroke_index = len(shot.strokes) - 1
    return ref


def _remove_ref(scene: bpy.types.Scene, shot: Any, index: int) -> None:
    """Drop stroke reference *index* and delete its curve from its sketch."""
    ref = shot.strokes[index]
    try:
        canvas = _canvas_of(scene, shot, ref)
        found = _drawing_at(_layer(canvas), ref.gp_frame)
    except StcError:
        found = None
    if found is not None:
        drawing = found[0]
        ids = _curve_ints(drawing, ID_ATTRIBUTE)
        hit = np.flatnonzero(ids == ref.uid)
        if hit.size:
            drawing.remove_strokes(indices=[int(i) for i in hit])
            drawing.tag_positions_changed()
            canvas.sketch.data.update_tag()
    shot.strokes.remove(index)
    shot.stroke_index = min(shot.stroke_index, len(shot.strokes) - 1)


def remove_stroke(scene: bpy.types.Scene, shot: Any, index: int) -> None:
    """Remove stroke *index* from the shot and its curve from the sketch."""
    if not 0 <= index < len(shot.strokes):
        raise SketchError(f"{shot.name}: no stroke {index}")
    with suspended():
        _remove_ref(scene, shot, index)


# -- solving -----------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class Solved:
    """One solved body line: the armature it keys, the solution, the view it was drawn in."""

    armature: Any
    solution: Solution
    view: Any


@dataclass(frozen=True, eq=False)
class CacheEntry:
    """What the overlay draws for one shot: every solved body line, and the STC."""

    signature: tuple[Any, ...]
    solved: tuple[Solved, ...]
    stc: Stroke | None

    @property
    def solutions(self) -> tuple[Solution, ...]:
        return tuple(s.solution for s in self.solved)

    @property
    def view(self) -> Any:
        """The view of the main line (the first solved)."""
        return self.solved[0].view


_cache: dict[tuple[str, int], CacheEntry] = {}


def clear_cache() -> None:
    """Forget every cached solution (after undo, redo or loading a file)."""
    _cache.clear()


def _signature(shot: Any) -> tuple[Any, ...]:
    refs = tuple(
        (r.uid, r.role, r.frame, r.line, round(r.angle, 9), round(r.cycles, 9), round(r.width, 9))
        for r in shot.strokes
    )
    binds = tuple(
        (b.armature.name if b.armature else "", b.from_bone, b.to_bone) for b in shot.bindings
    )
    secs = tuple(
        (
            s.name,
            s.armature.name if s.armature else "",
            s.from_bone,
            s.to_bone,
            s.snap,
            tuple(s.plane_origin),
            tuple(s.plane_u),
            tuple(s.plane_v),
        )
        for s in shot.secondaries
    )
    return (
        shot.mode,
        shot.stretch,
        shot.volume,
        shot.frame_start,
        shot.frame_end,
        shot.view,
        shot.camera.name if shot.camera else "",
        tuple(shot.plane_origin),
        tuple(shot.plane_u),
        tuple(shot.plane_v),
        refs,
        binds,
        secs,
    )


def cached(scene: bpy.types.Scene, shot: Any) -> CacheEntry | None:
    """The cached solve of *shot* if it is current, else None (never solves)."""
    entry = _cache.get((scene.name, shot.uid))
    if entry is None or entry.signature != _signature(shot):
        return None
    return entry


def _settings(shot: Any) -> Any:
    from ...stc_core.solve import BakeSettings

    return BakeSettings(
        frames=(shot.frame_start, shot.frame_end),
        mode=shot.mode,
        stretch=shot.stretch,
        volume=shot.volume,
    )


@dataclass(frozen=True)
class LayerParams:
    """Per-stroke refinement parameters kept on the stroke reference."""

    angle: float = DEFAULT_CAN_ANGLE
    cycles: float = 1.0
    width: float = 0.5


def _layer_params(shot: Any) -> dict[str, LayerParams]:
    out = {f"stroke {r.uid}": LayerParams(r.angle, r.cycles, r.width) for r in shot.strokes}
    out["new stroke"] = LayerParams()
    return out


def needs_layers(sf: StrokeFile, mode: str, n_secondary: int = 0) -> bool:
    """True if the strokes refine a base (§5): waves, cans, keys over an STC, secondary lines."""
    roles = {r.role for r in sf.strokes}
    return (
        n_secondary > 0
        or bool(roles & {"wave", "twist"})
        or (mode != "keys" and {"stc", "key"} <= roles)
    )


def build_shot_model(
    sf: StrokeFile,
    body_length: float,
    settings: Any,
    params: dict[str, LayerParams] | None = None,
    secondaries: Sequence[Any] = (),
    s_grid: FloatArray | None = None,
) -> Any:
    """The :class:`stc_core.shot.Shot` of strokes with refinements (no bpy).

    The STC (or, without one, the key lines) is the base; key lines over an
    STC become over-sketched keys (§5.1), wave strokes wave layers (§5.2),
    twist strokes cans (§5.3) placed at the DLOA parameter nearest to where the
    can was drawn, at its time; *secondaries* are ``SecondaryLine`` objects.
    """
    from ...stc_core.dloa.polar import resample_line
    from ...stc_core.shot.keys import Keyframe, KeyLayer, SketchedKey
    from ...stc_core.shot.model import KeyframedBase, Shot, StcBase
    from ...stc_core.shot.twist import TwistCan, TwistLayer
    from ...stc_core.shot.wave import WaveLayer

    params = params or {}
    grid = np.linspace(0.0, 1.0, 65) if s_grid is None else s_grid
    stcs = [r for r in sf.strokes if r.role == "stc"]
    keys = sorted((r for r in sf.strokes if r.role == "key"), key=lambda r: float(r.time or 0))
    layers: list[Any] = []
    base: Any
    if stcs and settings.mode != "keys":
        mode = settings.mode if settings.mode in ("auto", "path", "bounce", "roll") else "auto"
        base = StcBase(
            stcs[0].stroke, mode, body_length=body_length, parameterisation=stcs[0].parameterisation
        )
        if keys:
            # Over-sketched keys live strictly inside (0, 1).
            layers.append(
                KeyLayer(
                    tuple(
                        SketchedKey(
                            k.stroke, float(np.clip(k.time or 0.0, 1e-3, 1 - 1e-3)), None, k.name
                        )
                        for k in keys
                    )
                )
            )
    else:
        if not keys:
            raise SketchError(f"{sf.source}: needs a space-time curve or key lines")
        base = KeyframedBase(tuple(Keyframe(k.stroke, float(k.time or 0.0), k.name) for k in keys))
    for r in sf.strokes:
        if r.role == "wave":
            p = params.get(r.name or "", LayerParams())
            layers.append(WaveLayer(r.stroke, cycles=p.cycles, width=p.width, name=r.name))
    placement = {"plane": sf.plane} if sf.plane is not None else {"camera": sf.camera}
    common: dict[str, Any] = {
        "frame_range": sf.frame_range,
        "name": sf.name,
        "secondaries": tuple(secondaries),
        **placement,
    }
    model = Shot(base, tuple(layers), **common)
    twists = [r for r in sf.strokes if r.role == "twist"]
    if twists:
        shaped = model.evaluate().dloas["primary"]
        cans = []
        for r in twists:
            tc = float(r.time or 0.0)
            on_line = shaped.evaluate(grid, np.array([tc]))[0]
            mid = resample_line(r.stroke.points, 3)[1]
            s_can = float(grid[np.argmin(np.linalg.norm(on_line - mid, axis=-1))])
            p = params.get(r.name or "", LayerParams())
            cans.append(TwistCan(s_can, p.angle, t=tc, stroke=r.stroke))
        model = Shot(base, (*layers, TwistLayer(tuple(cans))), **common)
    return model


def solve_shot(
    scene: bpy.types.Scene, shot: Any, extra: NewStroke | None = None
) -> tuple[list[Solved], StrokeFile]:
    """Solve every body line of *shot* (see :func:`shot_stroke_file` for *extra*).

    Plain shots go through :func:`stc_core.pipeline.solve_stroke_file`; shots
    with refinements through the shot model (:func:`build_shot_model`,
    :func:`match_line`). Secondary lines are solved on their own planes after
    the main bindings. Nothing is written. Raises :class:`StcError` subclasses.
    """

    if not shot.bindings:
        raise SketchError(f"{shot.name}: no body line: add a binding")
    strokes = shot_strokes(scene, shot)
    sf = shot_stroke_file(scene, shot, extra, strokes)
    secondaries = secondary_lines(scene, shot, extra, strokes)
    view = shot_view(scene, shot)
    settings = _settings(shot)
    # Cans placed on the curve by clicking (``stc.place_can``): [u, angle] pairs.
    cans_u = tuple(TwistCan(None, float(a), u=float(u)) for u, a in shot.get(CANS_U_PROP, ()))
    layered = needs_layers(sf, shot.mode, len(secondaries)) or bool(cans_u)
    params = _layer_params(shot)
    solved: list[Solved] = []
    evaluated = None
    for b in shot.bindings:
        rest = check_body_line(b.armature, b.from_bone, b.to_bone)
        bones = (b.from_bone, b.to_bone)
        if not layered:
            sol = pipeline.solve_stroke_file(sf, rest, bones, view, settings)
        else:
            line = body_line_path(rest, *bones)
            # Camera strokes are analysed in the camera's isotropic screen space.
            screen, scale = pipeline.screen_space(view)
            length = pipeline.projected_body_length(rest, line, screen)
            s_grid = pipeline.frame_grid(settings, line.n_bones)[2]
            model = build_shot_model(
                pipeline.scaled_stroke_file(sf, scale),
                length,
                settings,
                params,
                [s.line for s in secondaries],
                s_grid,
            )
            if cans_u:
                model = dataclasses.replace(model, layers=(*model.layers, TwistLayer(cans_u)))
            ev = model.evaluate()
            evaluated = evaluated or ev
            sol = pipeline.match_line(ev, "primary", rest, bones, screen, settings)
            sol = dataclasses.replace(sol, dloa_points=sol.dloa_points / scale)
        solved.append(Solved(b.armature, sol, view))
    for target in secondaries:
        rest = check_body_line(target.armature, *target.bones)
        assert evaluated is not None  # secondaries make the shot layered
        # A line hanging off bones already posed is carried there by the hierarchy.
        moved = {
            rest.index(n)
            for done in solved
            if done.armature == target.armature
            for n in done.solution.bone_names
        }
        top = body_line_path(rest, *target.bones).top_bone
        sol = pipeline.match_line(
            evaluated,
            target.line.name,
            rest,
            target.bones,
            target.view,
            settings,
            not pipeline.carried_by_hierarchy(rest, top, moved),
        )
        solved.append(Solved(target.armature, sol, target.view))
    return solved, sf


def key_frame_from_curve(scene: bpy.types.Scene, shot: Any, stroke: Stroke) -> int:
    """The frame of a key line drawn over the STC: the time of the nearest curve point (§5.1)."""
    from ...stc_core.shot.model import Shot, StcBase, scaled_stroke

    sf = shot_stroke_file(scene, shot)
    stcs = [r for r in sf.strokes if r.role == "stc"]
    if not stcs:
        raise SketchError(f"{shot.name}: no space-time curve to time the key line from")
    b = shot.bindings[0]
    rest = check_body_line(b.armature, b.from_bone, b.to_bone)
    screen, scale = pipeline.screen_space(shot_view(scene, shot))
    length = pipeline.projected_body_length(
        rest, body_line_path(rest, b.from_bone, b.to_bone), screen
    )
    mode = shot.mode if shot.mode in ("auto", "path", "bounce", "roll") else "auto"
    placement = {"plane": sf.plane} if sf.plane is not None else {"camera": sf.camera}
    model = Shot(StcBase(stcs[0].stroke, mode, body_length=length), **placement)
    t_star = model.scaled_drawing(scale).key_time(scaled_stroke(stroke, scale))
    return round(shot.frame_start + t_star * (shot.frame_end - shot.frame_start))


def _store(scene: bpy.types.Scene, shot: Any, solved: list[Solved], sf: StrokeFile) -> None:
    stc = next((r.stroke for r in sf.strokes if r.role == "stc"), None)
    _cache[(scene.name, shot.uid)] = CacheEntry(_signature(shot), tuple(solved), stc)


def resolve_shot(scene: bpy.types.Scene, shot: Any, report: Any = None) -> bool:
    """Re-solve *shot* and rewrite its keys on every bound armature.

    On failure nothing is written; the reason goes to ``shot.status`` and to
    ``report({'ERROR'}, reason)`` when *report* is given. Returns success.
    """
    try:
        solved, sf = solve_shot(scene, shot)
        by_armature: dict[str, list[Solution]] = {}
        obs: dict[str, bpy.types.Object] = {}
        for item in solved:
            by_armature.setdefault(item.armature.name, []).append(item.solution)
            obs[item.armature.name] = item.armature
        for name, sols in by_armature.items():
            bones, frames, rot, scl, loc = pipeline.merge_solutions(sols)
            keys.write_pose_action(
                obs[name],
                bones,
                frames,
                rot,
                scl,
                locations=loc,
                action_name=f"STC {shot.name}",
                binding=binding_id(shot),
            )
    except StcError as exc:
        _cache.pop((scene.name, shot.uid), None)
        with suspended():
            shot.status = str(exc)
        if report is not None:
            report({"ERROR"}, str(exc))
        return False
    _store(scene, shot, solved, sf)
    with suspended():
        shot.kind = solved[0].solution.kind
        shot.status = f"{shot.kind}: keyed {len(solved)} body line(s)"
        for b in shot.bindings:
            b.status = "ok"
    return True


def _armatures(shot: Any) -> list[Any]:
    obs = [b.armature for b in shot.bindings] + [s.armature for s in shot.secondaries]
    out: list[Any] = []
    for ob in obs:
        if ob is not None and ob not in out:
            out.append(ob)
    return out


def clear_keys(shot: Any) -> int:
    """Remove the shot's actions from its armatures, giving back the action they replaced.

    Returns how many armatures were cleared.
    """
    bid = binding_id(shot)
    done = 0
    for ob in _armatures(shot):
        ad = ob.animation_data
        if ad is None or not keys.is_stc_action(ad.action, bid):
            continue
        act = ad.action
        ad.action = None
        # Give back the action keys.write_pose_action parked on a muted track.
        for track in reversed(list(ad.nla_tracks)):
            if track.name.startswith(keys.PREVIOUS_TRACK_PREFIX) and track.strips:
                strip = track.strips[0]
                prev, slot = strip.action, strip.action_slot
                ad.nla_tracks.remove(track)
                ad.action = prev
                if slot is not None:
                    ad.action_slot = slot
                break
        if act.users == 0:
            bpy.data.actions.remove(act)
        done += 1
    return done


def refresh_cache(scene: bpy.types.Scene) -> int:
    """Solve (without writing keys) every shot of *scene* whose cached solve is stale.

    Run after loading a file, undo and redo, so the overlay has something to
    draw. Failures are left in ``shot.status``. Returns how many shots solved.
    """
    if not hasattr(scene, "stc"):
        return 0
    n = 0
    for shot in scene.stc.shots:
        if not shot.strokes or cached(scene, shot) is not None:
            continue
        try:
            solved, sf = solve_shot(scene, shot)
        except StcError:
            continue
        _store(scene, shot, solved, sf)
        n += 1
    return n
