"""The §7.1 workflow through the operators: pick a body line, make a shot, draw, use the stroke,
refine, bake, clear — on strokes created exactly as the Draw tool leaves them."""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from rigs import BoneSpec, build_rig, straight_chain
from space_time_sketch.addon.bridge import compat, keys
from space_time_sketch.addon.errors import SketchError
from space_time_sketch.addon.sketch import body_lines, handlers, pickup, shots, solving
from test_ui_support import (
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    key_stroke_2d,
    pose_key_values,
    scene_with_rig,
    stc_action,
    unseen_count,
)

TOL = 1e-5


def _shot_for(scene: bpy.types.Scene, arm: Any, view: str = "CAMERA") -> Any:
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view=view) == {"FINISHED"}
    return shots.active_shot(scene)


def _stc_shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, _cam = scene_with_rig(scene)
    shot = _shot_for(scene, arm)
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, pts, t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    return arm, shot


def _rotations(arm: Any) -> np.ndarray:
    """All rotation_quaternion key values of the armature's action, (curves, frames)."""
    k = pose_key_values(arm)
    return np.array([v[:, 1] for p, v in sorted(k.items()) if "rotation_quaternion" in p])


# -- picking the body line -----------------------------------------------------------
@pytest.mark.parametrize(
    ("selected", "expected"),
    [
        ((2, 3, 4, 5), (2, 5)),
        ((5, 1), (1, 5)),
        ((3,), (3, 3)),
    ],
)
def test_body_line_from_selected_pose_bones(
    empty_scene: bpy.types.Scene,
    registered: None,
    selected: tuple[int, ...],
    expected: tuple[int, int],
) -> None:
    arm = straight_chain(empty_scene, n=8)
    names = [b.name for b in arm.data.bones]
    for i in selected:
        compat.bone_select_set(arm, names[i], True)
    got = body_lines.body_line_from_selection(arm)
    assert set(got) == {names[expected[0]], names[expected[1]]}


def test_selection_off_one_chain_is_an_error(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    from rigs import midroot_rig

    arm = midroot_rig(empty_scene)
    for name in ("side.L", "side.R", "fwd.005"):
        compat.bone_select_set(arm, name, True)
    with pytest.raises(SketchError, match="not on one chain"):
        body_lines.body_line_from_selection(arm)


# -- making a shot -------------------------------------------------------------------
def test_new_shot_plane_faces_view_through_root(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    arm, cam = scene_with_rig(empty_scene)
    shot = _shot_for(empty_scene, arm, view="PLANE")
    u, v = np.array(shot.plane_u), np.array(shot.plane_v)
    forward = -np.array(cam.matrix_world.to_3x3())[:, 2]
    # Without a viewport the plane faces the camera: u × v points back at the viewer.
    np.testing.assert_allclose(np.cross(u, v), -forward, atol=1e-6)
    root = np.array(arm.matrix_world @ arm.data.bones[0].head_local)
    np.testing.assert_allclose(shot.plane_origin, root, atol=1e-6)
    # The sketch's local X/Z axes are the plane axes, its origin on the root.
    m = np.array(shot.sketch.matrix_world)
    np.testing.assert_allclose(m[:3, 0], u, atol=1e-6)
    np.testing.assert_allclose(m[:3, 2], v, atol=1e-6)
    np.testing.assert_allclose(m[:3, 3], root, atol=1e-6)


@pytest.mark.parametrize("problem", ["no_armature", "no_camera", "broken_chain", "no_bones"])
def test_new_shot_errors_change_nothing(
    empty_scene: bpy.types.Scene, registered: None, problem: str
) -> None:
    scene = empty_scene
    st = scene.stc
    if problem == "broken_chain":
        arm = build_rig(
            scene,
            "TwoTrees",
            [BoneSpec("a", (0, 0, 0), (0, 0, 1)), BoneSpec("b", (1, 0, 0), (1, 0, 1))],
        )
        scene_with_rig(scene)
        st.armature, st.from_bone, st.to_bone = arm, "a", "b"
    elif problem == "no_camera":
        arm = straight_chain(scene, n=4)
        st.armature = arm
        st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    elif problem == "no_bones":
        arm = straight_chain(scene, n=4)
        st.armature = arm
    n_objects = len(bpy.data.objects)
    with ctx(scene), pytest.raises(RuntimeError):
        bpy.ops.stc.new_shot(view="CAMERA")
    assert len(st.shots) == 0
    assert len(bpy.data.objects) == n_objects


# -- strokes -> keys -----------------------------------------------------------------
def test_use_last_stroke_solves_and_writes_keys(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    arm, shot = _stc_shot(empty_scene)
    assert [r.role for r in shot.strokes] == ["stc"]
    assert shot.kind in {"path", "bounce", "roll"}
    assert unseen_count(shot.sketch) == 0
    act = stc_action(arm)
    assert keys.is_stc_action(act, solving.binding_id(shot))
    k = pose_key_values(arm)
    n_bones = len(arm.data.bones)
    assert sum("rotation_quaternion" in p for p in k) >= 4 * n_bones
    frames = next(iter(k.values()))[:, 0]
    np.testing.assert_allclose(frames, np.arange(shot.frame_start, shot.frame_end + 1))
    # The body moves: rotations differ between the first and the last frame.
    rot = _rotations(arm)
    assert np.max(np.abs(rot[:, 0] - rot[:, -1])) > 1e-3


@pytest.mark.parametrize("points", [1, 2])
def test_stroke_too_short_is_refused(
    empty_scene: bpy.types.Scene, registered: None, points: int
) -> None:
    arm, _cam = scene_with_rig(empty_scene)
    shot = _shot_for(empty_scene, arm)
    pts = np.array([[0.5, 0.5], [0.52, 0.5]])[:points]
    draw_into_shot(empty_scene, shot, pts, np.arange(points) / 120.0)
    with ctx(empty_scene), pytest.raises(RuntimeError):
        bpy.ops.stc.use_last_stroke(role="stc")
    assert len(shot.strokes) == 0
    assert arm.animation_data is None or arm.animation_data.action is None
    assert stc_action(arm) is None


def test_no_new_stroke_is_refused(empty_scene: bpy.types.Scene, registered: None) -> None:
    arm, shot = _stc_shot(empty_scene)
    before = _rotations(arm)
    with ctx(empty_scene), pytest.raises(RuntimeError, match="no new stroke"):
        bpy.ops.stc.use_last_stroke(role="stc")
    assert len(shot.strokes) == 1
    np.testing.assert_array_equal(_rotations(arm), before)


def test_redraw_stc_replaces_curve_and_keys(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, shot = _stc_shot(scene)
    act = stc_action(arm)
    before = _rotations(arm)
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, pts[::-1] * [1.0, 0.8] + [0.0, 0.1], t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    assert [r.role for r in shot.strokes] == ["stc"]
    drawing = shot.sketch.data.layers["STC"].current_frame().drawing
    assert drawing.attributes.domain_size("CURVE") == 1  # the old curve is gone
    assert stc_action(arm) == act  # our action rewritten in place
    assert np.max(np.abs(_rotations(arm) - before)) > 1e-3


def test_keyframed_shot_and_editable_key_timing(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """Without an STC, key lines at frames give a keyframed DLOA; editing a frame re-solves."""
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    shot = _shot_for(scene, arm)
    scene.frame_set(1)
    draw_into_shot(scene, shot, *key_stroke_2d(bend=-0.15))
    # One key alone does not solve (a keyframed DLOA needs two): adopt it unchecked.
    pickup.pick_up_stroke(scene, shot, "key", check=False)
    scene.frame_set(48)
    draw_into_shot(scene, shot, *key_stroke_2d(bend=0.15))
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key") == {"FINISHED"}
    assert [(r.role, r.frame) for r in shot.strokes] == [("key", 1), ("key", 48)]
    assert shot.kind == "keys"
    before = pose_key_values(arm)
    shot.strokes[1].frame = 24  # the UIList edit: the update callback re-solves
    after = pose_key_values(arm)
    rot_paths = [p for p in before if "rotation_quaternion" in p]
    path = max(rot_paths, key=lambda p: float(np.ptp(before[p][:, 1])))
    # Key 2 now sits at frame 24: the pose from there on is the last key's, held.
    np.testing.assert_allclose(after[path][23:, 1], after[path][-1, 1], atol=1e-5)
    assert not np.allclose(before[path][:, 1], after[path][:, 1], atol=1e-4)


def test_stretch_off_gives_unit_scales(empty_scene: bpy.types.Scene, registered: None) -> None:
    arm, shot = _stc_shot(empty_scene)
    shot.stretch = False
    shot.volume = False
    k = pose_key_values(arm)
    scales = np.array([v[:, 1] for p, v in k.items() if ".scale[" in p])
    assert scales.size
    np.testing.assert_allclose(scales, 1.0, atol=TOL)


@pytest.mark.parametrize(
    ("stroke_file", "mode", "kind"),
    [
        ("roll", "auto", "roll"),
        ("roll", "path", "path"),
        ("bounce", "auto", "bounce"),
        ("bounce", "path", "path"),
        ("path", "auto", "path"),
    ],
)
def test_mode_override(
    empty_scene: bpy.types.Scene, registered: None, stroke_file: str, mode: str, kind: str
) -> None:
    """The panel's mode wins over the classification; auto gives the classifier's kind."""
    from space_time_sketch.stc_core.io._common import package_data_path
    from space_time_sketch.stc_core.io.readers import read_stroke_file

    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    shot = _shot_for(scene, arm, view="PLANE")  # faces the camera: the front (X-Z) plane
    sf = read_stroke_file(package_data_path("strokes", f"{stroke_file}.json"))
    stroke = next(r.stroke for r in sf.strokes if r.role == "stc")
    draw_into_shot(scene, shot, stroke.points, stroke.times)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    shot.mode = mode
    assert shot.kind == kind, shot.status


def test_forcing_an_impossible_mode_keeps_keys(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """Rolling needs a loop: forcing it on a plain arc is refused; the keys stay as they were."""
    arm, shot = _stc_shot(empty_scene)
    before = _rotations(arm)
    shot.mode = "roll"
    assert "loop" in shot.status
    np.testing.assert_array_equal(_rotations(arm), before)


# -- the user's animation is safe; bake, clear, bindings ----------------------------
def _user_action(arm: Any) -> bpy.types.Action:
    arm.animation_data_create()
    act = bpy.data.actions.new("UserWalk")
    slot = act.slots.new(id_type="OBJECT", name=arm.name)
    arm.animation_data.action = act
    arm.animation_data.action_slot = slot
    cb = compat.ensure_channelbag(act, slot)
    fc = compat.new_fcurve(cb, "location", 0)
    fc.keyframe_points.add(2)
    fc.keyframe_points.foreach_set("co", [1.0, 0.0, 10.0, 2.5])
    fc.update()
    return act


def test_bake_keeps_user_action_playing_and_clear_removes_only_the_shot(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    user = _user_action(arm)
    shot = _shot_for(scene, arm)
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, pts, t)
    with ctx(scene):
        bpy.ops.stc.use_last_stroke(role="stc")
        ours = stc_action(arm)
        ours_name = ours.name
        # The animator's action keeps playing: still active, not parked on a muted track.
        assert ours != user and arm.animation_data.action == user and not user.use_fake_user
        assert not [tr for tr in arm.animation_data.nla_tracks if tr.mute]
        n_actions = len(bpy.data.actions)
        assert bpy.ops.stc.bake() == {"FINISHED"}
        assert stc_action(arm) == ours and len(bpy.data.actions) == n_actions
        assert bpy.ops.stc.clear() == {"FINISHED"}
    assert arm.animation_data.action == user
    assert ours_name not in bpy.data.actions
    assert len(arm.animation_data.nla_tracks) == 0
    co = np.empty(4, np.float32)
    next(iter(compat.action_fcurves(user))).keyframe_points.foreach_get("co", co)
    np.testing.assert_allclose(co, [1.0, 0.0, 10.0, 2.5])


def test_same_shot_on_a_second_armature(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    _arm, shot = _stc_shot(scene)
    other = straight_chain(scene, n=5, name="Other")
    other.location = (1.5, 0.0, 0.0)
    st = scene.stc
    st.armature = other
    st.from_bone, st.to_bone = other.data.bones[0].name, other.data.bones[-1].name
    with ctx(scene, other):
        assert bpy.ops.stc.add_binding() == {"FINISHED"}
    assert len(shot.bindings) == 2
    assert keys.is_stc_action(stc_action(other), solving.binding_id(shot))
    before = _rotations(other)
    shot.frame_end = 30  # an edit re-solves every binding
    assert pose_key_values(other)[next(iter(pose_key_values(other)))].shape[0] == 30
    assert _rotations(other).shape != before.shape
    with ctx(scene, other), pytest.raises(RuntimeError, match="already drives"):
        bpy.ops.stc.add_binding()


def test_polls_grey_out_without_a_shot(empty_scene: bpy.types.Scene, registered: None) -> None:
    with ctx(empty_scene):
        for op in (
            bpy.ops.stc.use_last_stroke,
            bpy.ops.stc.bake,
            bpy.ops.stc.clear,
            bpy.ops.stc.remove_stroke,
            bpy.ops.stc.add_binding,
            bpy.ops.stc.draw,
        ):
            assert not op.poll()


# -- auto mode -------------------------------------------------------------------------
def test_auto_mode_picks_up_new_stroke_when_the_stroke_ends(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    shot = _shot_for(scene, arm)
    scene.stc.auto_mode = True
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, pts, t)
    # The Draw tool's operator is registered when the pen is lifted (not runnable headless).
    monkeypatch.setattr(handlers, "last_draw_stroke", lambda: 1)
    bpy.context.view_layer.update()  # depsgraph_update_post after the stroke's end
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)
    assert handlers._timer() is None  # fire it by hand: no event loop runs timers here
    assert [r.role for r in shot.strokes] == ["stc"]
    assert unseen_count(shot.sketch) == 0
    assert keys.is_stc_action(stc_action(arm), solving.binding_id(shot))
    assert handlers.process_new_strokes(scene) == 0  # nothing new
    # A stroke too short for a key line is reported in the status and not retried.
    scene.stc.next_role = "key"
    draw_into_shot(scene, shot, np.array([[0.5, 0.5], [0.5001, 0.5]]), np.array([0.0, 0.01]))
    keys_before = pose_key_values(arm)
    assert handlers.process_new_strokes(scene) == 0
    assert "too short" in shot.status
    assert unseen_count(shot.sketch) == 0
    assert len(shot.strokes) == 1
    for p, v in keys_before.items():
        np.testing.assert_array_equal(pose_key_values(arm)[p], v)


def test_auto_mode_off_ignores_strokes(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    shot = _shot_for(scene, arm)
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, pts, t)
    bpy.context.view_layer.update()
    assert not bpy.app.timers.is_registered(handlers._timer)
    assert handlers.process_new_strokes(scene) == 0
    assert unseen_count(shot.sketch) == 1


@pytest.mark.parametrize(("view", "lock_axis"), [("CAMERA", "VIEW"), ("PLANE", "AXIS_Y")])
def test_draw_makes_the_sketch_active_with_its_drawing_plane(
    empty_scene: bpy.types.Scene, registered: None, view: str, lock_axis: str
) -> None:
    arm, _cam = scene_with_rig(empty_scene)
    shot = _shot_for(empty_scene, arm, view=view)
    with ctx(empty_scene, arm):
        assert bpy.ops.stc.draw() == {"FINISHED"}
    assert bpy.context.view_layer.objects.active == shot.sketch
    ts = empty_scene.tool_settings
    assert ts.gpencil_stroke_placement_view3d == "ORIGIN"
    assert ts.gpencil_sculpt.lock_axis == lock_axis
