"""Shared set-up for the UI tests: a camera, a chain rig, and strokes as the Draw tool leaves them.

No tests here (the name only keeps the file inside the UI test set).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from mathutils import Euler, Vector
from rigs import straight_chain
from space_time_sketch.addon.bridge import gpencil_io, keys, view_io
from space_time_sketch.addon.bridge.gpencil_io import layer_to_world

#: Draw-tool sampling: ~120 Hz mouse events.
SAMPLE_DT = 1.0 / 120.0


def add_camera(scene: bpy.types.Scene) -> bpy.types.Object:
    """A perspective camera at (0, -12, 1.5) looking along +Y (front view of the rig)."""
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.location = Vector((0.0, -12.0, 1.5))
    cam.rotation_euler = Euler((np.pi / 2, 0.0, 0.0))
    scene.camera = cam
    scene.render.resolution_x, scene.render.resolution_y = 320, 240
    bpy.context.view_layer.update()
    return cam


def scene_with_rig(scene: bpy.types.Scene, n_bones: int = 8) -> tuple[Any, Any]:
    """(armature, camera) on *scene*: a straight chain along +Z, frames 1..48."""
    cam = add_camera(scene)
    arm = straight_chain(scene, n=n_bones)
    scene.frame_start, scene.frame_end = 1, 48
    scene.frame_set(1)
    return arm, cam


def arc_stroke_2d(n: int = 160, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A smooth S-shaped path in camera coordinates ([0, 1]²) with jittered timing."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    pts = np.c_[0.15 + 0.7 * u, 0.45 + 0.12 * np.sin(2.0 * np.pi * u)]
    dt = SAMPLE_DT * (1.0 + 0.2 * rng.random(n - 1))
    return pts, np.concatenate([[0.0], np.cumsum(dt)])


def key_stroke_2d(n: int = 40, bend: float = 0.1) -> tuple[np.ndarray, np.ndarray]:
    """A bent upright line of action near the middle of the frame."""
    v = np.linspace(0.0, 1.0, n)
    pts = np.c_[0.5 + bend * np.sin(np.pi * v), 0.3 + 0.4 * v]
    return pts, SAMPLE_DT * np.arange(n)


def draw_stroke(
    scene: bpy.types.Scene,
    sketch: bpy.types.Object,
    pts2d: np.ndarray,
    times: np.ndarray,
    view: Any,
    plane_point: Any,
    layer: str = "STC",
) -> int:
    """Append one stroke to the drawing shown now, exactly as the Draw tool leaves it.

    Points are cast onto the plane through *plane_point* facing the view (the
    tool's "Origin" placement), stored in layer space with ``delta_time``,
    ``radius`` and ``opacity``; no ``_stc_seen`` mark. Returns the curve index.
    """
    ly = sketch.data.layers[layer]
    fr = ly.current_frame()
    drawing = fr.drawing
    world = view.unproject_to_plane(np.asarray(pts2d, float), np.asarray(plane_point, float))
    m = np.linalg.inv(layer_to_world(sketch, ly))
    local = world @ m[:3, :3].T + m[:3, 3]
    A = drawing.attributes
    n_old = A.domain_size("POINT")
    drawing.add_strokes([len(pts2d)])
    A = drawing.attributes
    n = A.domain_size("POINT")
    pos = np.empty(n * 3, np.float32)
    A["position"].data.foreach_get("vector", pos)
    pos = pos.reshape(n, 3)
    pos[n_old:] = local
    A["position"].data.foreach_set("vector", pos.ravel())
    for name, values in (
        ("delta_time", np.asarray(times, np.float32)),
        ("radius", np.full(len(pts2d), 0.01, np.float32)),
        ("opacity", np.ones(len(pts2d), np.float32)),
    ):
        attr = A.get(name) or A.new(name, "FLOAT", "POINT")
        buf = np.zeros(n, np.float32)
        attr.data.foreach_get("value", buf)
        buf[n_old:] = values
        attr.data.foreach_set("value", buf)
    drawing.tag_positions_changed()
    sketch.data.update_tag()  # as the tool does: the change reaches depsgraph and undo
    return A.domain_size("CURVE") - 1


def draw_into_shot(scene: bpy.types.Scene, shot: Any, pts2d: np.ndarray, times: np.ndarray) -> int:
    """Draw a stroke on a shot's sketch, on the plane through the first body line's root."""
    if shot.view == "CAMERA":
        view = view_io.camera_view(scene, shot.camera, bpy.context.evaluated_depsgraph_get())
    else:
        view = view_io.plane_view(shot.plane_origin, shot.plane_u, shot.plane_v)
    return draw_stroke(scene, shot.sketch, pts2d, times, view, shot.plane_origin, shot.layer)


def unseen_count(sketch: bpy.types.Object, layer: str = "STC") -> int:
    fr = sketch.data.layers[layer].current_frame()
    A = fr.drawing.attributes
    n = A.domain_size("CURVE")
    attr = A.get(gpencil_io.SEEN_ATTRIBUTE)
    if attr is None:
        return n
    seen = np.empty(n, np.int32)
    attr.data.foreach_get("value", seen)
    return int(np.count_nonzero(seen == 0))


def stc_action(arm: bpy.types.Object) -> Any:
    """The action a shot keys *arm* with: the one its shot strips play (else None)."""
    ad = arm.animation_data
    if ad is None:
        return None
    acts = [st.action for tr in ad.nla_tracks for st in tr.strips if keys.is_stc_action(st.action)]
    assert len(set(acts)) <= 1, "more than one shot on this rig: name the binding"
    return acts[0] if acts else None


def pose_key_values(arm: bpy.types.Object) -> dict[str, np.ndarray]:
    """Every F-Curve of the shot's action on *arm*: data path[index] -> (N, 2) keys."""
    from space_time_sketch.addon.bridge import compat

    act = stc_action(arm)
    out: dict[str, np.ndarray] = {}
    if act is None:
        return out
    for fc in compat.action_fcurves(act):
        co = np.empty(len(fc.keyframe_points) * 2, np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[f"{fc.data_path}[{fc.array_index}]"] = co.reshape(-1, 2)
    return out


def ctx(scene: bpy.types.Scene, active: Any = None) -> Any:
    """A temp_override for running our operators headless in the startup window."""
    wm = bpy.context.window_manager
    kw: dict[str, Any] = {"scene": scene}
    if wm.windows:
        kw["window"] = wm.windows[0]
    if active is not None:
        kw.update(active_object=active, object=active)
    return bpy.context.temp_override(**kw)


def new_shot_on_rig(
    scene: bpy.types.Scene, view: str = "CAMERA", n_bones: int = 8, frames: int = 48
) -> tuple[Any, Any, Any]:
    """A new, empty shot (*view* ``CAMERA`` or ``PLANE``) driving the whole test chain of
    :func:`scene_with_rig` over frames 1..*frames*: (rig, camera, shot)."""
    from space_time_sketch.addon.sketch import shots

    arm, cam = scene_with_rig(scene, n_bones=n_bones)
    scene.frame_end = frames
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view=view) == {"FINISHED"}
    return arm, cam, shots.active_shot(scene)


def stc_shot(
    scene: bpy.types.Scene, n_bones: int = 8, frames: int = 48, mode: str | None = None
) -> tuple[Any, Any, Any]:
    """A camera shot on a test rig with an arc drawn as its STC and solved: (rig, camera, shot).

    *mode* (``path``, ...) is set on the shot before the curve is drawn; None: automatic.
    """
    arm, cam, shot = new_shot_on_rig(scene, n_bones=n_bones, frames=frames)
    if mode is not None:
        shot.mode = mode
    draw_into_shot(scene, shot, *arc_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    return arm, cam, shot


def add_wing(scene: bpy.types.Scene, axis: str = "RIGHT") -> tuple[Any, Any]:
    """A four-bone chain "Wing" at x = 0.3 added to the active shot as a secondary line
    keyed from *axis*: (wing armature, secondary line)."""
    from space_time_sketch.addon.sketch import shots

    wing = straight_chain(scene, n=4, name="Wing")
    wing.location = (0.3, 0.0, 0.5)
    bones = {"from_bone": wing.data.bones[0].name, "to_bone": wing.data.bones[-1].name}
    with ctx(scene, wing):
        assert bpy.ops.stc.add_secondary(axis=axis, armature=wing.name, **bones) == {"FINISHED"}
    return wing, shots.active_shot(scene).secondaries[-1]


def draw_wing_key(scene: bpy.types.Scene, shot: Any, sec: Any, frame: int, bend: float) -> None:
    """Draw on *sec*'s canvas at *frame* a key line of the wing bent by *bend* (plane (y, z))."""
    from space_time_sketch.addon.sketch.canvas import secondary_canvas

    canvas = secondary_canvas(shot, sec)
    scene.frame_set(frame)
    v = np.linspace(0.0, 1.0, 30)
    pts = np.c_[bend * np.sin(np.pi * v), 0.5 + 0.8 * v]
    draw_stroke(scene, canvas.sketch, pts, np.arange(30) / 120.0, canvas.view, sec.plane_origin)
