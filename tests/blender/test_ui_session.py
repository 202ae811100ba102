"""A sketching session an animator can trust: repeated edits keep the data the same size,
buttons do not inherit each other's choices, a reversed or broken stroke affects only itself,
and an edit solves the shot once."""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from rigs import make_rig
from space_time_sketch.addon.bridge import compat, shot_strips, view_io
from space_time_sketch.addon.sketch import (
    cache,
    canvas,
    handlers,
    markers,
    preferences,
    shots,
    solving,
)
from test_ui_support import (
    add_camera,
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    key_stroke_2d,
    pose_key_values,
    scene_with_rig,
    stc_shot,
)

#: Relative size change allowed between a file after one solve and after many.
SIZE_RTOL = 0.01


def _shot(scene: bpy.types.Scene, n_bones: int = 8, frames: int = 48) -> tuple[Any, Any]:
    arm, _cam, shot = stc_shot(scene, n_bones=n_bones, frames=frames)
    return arm, shot


def _saved_size(path: Path) -> int:
    bpy.ops.wm.save_as_mainfile(filepath=str(path), compress=False, copy=True)
    return os.path.getsize(path)


def _key_count(arm: Any) -> int:
    return sum(v.shape[0] for v in pose_key_values(arm).values())


# -- 1. edits do not leave copies of the keys behind ---------------------------------
def test_many_edits_keep_the_action_and_file_the_size_of_one(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Path
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene, n_bones=12, frames=250)
    one = _saved_size(tmp_path / "one.blend")
    keys_one = _key_count(arm)
    with ctx(scene):
        for i in range(60):
            # Alternate the shot's options so each edit writes different keys.
            shot.stretch = i % 2 == 0
            assert bpy.ops.stc.bake() == {"FINISHED"}
    shot.stretch = True
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    assert len(bpy.data.actions) == 1
    assert _key_count(arm) == keys_one
    many = tmp_path / "many.blend"
    size_many = _saved_size(many)
    assert abs(size_many - one) <= SIZE_RTOL * one, (one, size_many)
    # Reloading and saving again does not bring the removed keys back either.
    bpy.ops.wm.open_mainfile(filepath=str(many))
    assert abs(_saved_size(tmp_path / "again.blend") - one) <= SIZE_RTOL * one


# -- 2. no button remembers another button's choice ----------------------------------
def test_every_operator_property_is_skip_save(registered: None) -> None:
    ops = [getattr(bpy.ops.stc, name) for name in dir(bpy.ops.stc)]
    assert len(ops) >= 10
    props = [
        (op.idname_py(), p)
        for op in ops
        for p in op.get_rna_type().properties
        if p.identifier != "rna_type"
    ]
    assert {"stc.use_last_stroke.timing", "stc.new_shot.view"} <= {
        f"{i}.{p.identifier}" for i, p in props
    }
    # ImportHelper's filepath is always set by the file browser before it runs; keeping it
    # only opens the browser where the last import was.
    opened_by_browser = {"stc.import_strokes.filepath"}
    remembered = {f"{i}.{p.identifier}" for i, p in props if not p.is_skip_save}
    assert remembered - opened_by_browser == set()


def test_key_button_after_key_from_curve_keys_at_the_current_frame(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _shot(scene)
    scene.frame_set(30)
    draw_into_shot(scene, shot, *key_stroke_2d())
    # Called as a button or key press calls them (the undo argument: registered, undo push),
    # which is when Blender stores an operator's last properties.
    with ctx(scene):
        op = bpy.ops.stc.use_last_stroke
        assert op("INVOKE_DEFAULT", True, role="key", timing="CURVE") == {"FINISHED"}
    from_curve = shot.strokes[-1].frame
    draw_into_shot(scene, shot, *key_stroke_2d(bend=-0.1))
    scene.stc.next_role = "key"
    with ctx(scene):
        # As the panel's "Use Last Stroke" calls it: only the role is set.
        assert bpy.ops.stc.use_last_stroke("INVOKE_DEFAULT", True, role="NEXT") == {"FINISHED"}
    assert from_curve != 30
    assert [r.frame for r in shot.strokes if r.role == "key"] == [from_curve, 30]


# -- 3. a stroke never locks the shot ------------------------------------------------
def _reverse_curve(sketch: Any, curve: int) -> None:
    """What Grease Pencil's Switch Direction does: point order (with delta_time) reversed."""
    drawing = sketch.data.layers["STC"].current_frame().drawing
    A = drawing.attributes
    offsets = np.empty(A.domain_size("CURVE") + 1, np.int32)
    drawing.curve_offsets.foreach_get("value", offsets)
    a, b = int(offsets[curve]), int(offsets[curve + 1])
    for name, width in (("position", 3), ("delta_time", 1), ("radius", 1), ("opacity", 1)):
        n = A.domain_size("POINT")
        buf = np.empty(n * width, np.float32)
        key = "vector" if width == 3 else "value"
        A[name].data.foreach_get(key, buf)
        buf = buf.reshape(n, width)
        buf[a:b] = buf[a:b][::-1].copy()
        A[name].data.foreach_set(key, buf.ravel())
    drawing.tag_positions_changed()
    sketch.data.update_tag()


def _set_times(sketch: Any, curve: int, times: np.ndarray) -> None:
    drawing = sketch.data.layers["STC"].current_frame().drawing
    A = drawing.attributes
    offsets = np.empty(A.domain_size("CURVE") + 1, np.int32)
    drawing.curve_offsets.foreach_get("value", offsets)
    n = A.domain_size("POINT")
    buf = np.empty(n, np.float32)
    A["delta_time"].data.foreach_get("value", buf)
    buf[offsets[curve] : offsets[curve + 1]] = times
    A["delta_time"].data.foreach_set("value", buf)
    sketch.data.update_tag()


def test_switch_direction_plays_the_drawing_backwards(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    forward = pose_key_values(arm)
    _reverse_curve(shot.sketch, 0)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    backward = pose_key_values(arm)
    assert "skipped" not in shot.status
    # The path is walked the other way: the first frame's pose is no longer the same.
    moved = max(
        float(np.max(np.abs(backward[p][0, 1] - forward[p][0, 1])))
        for p in forward
        if "rotation" in p
    )
    assert moved > 1e-3
    # Reversing again gives the original drawing and keys back.
    _reverse_curve(shot.sketch, 0)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    for p, v in forward.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-5)


def test_a_broken_stroke_is_skipped_and_named_and_the_shot_keeps_working(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    before = pose_key_values(arm)
    scene.frame_set(20)
    pts, t = key_stroke_2d()
    curve = draw_into_shot(scene, shot, pts, t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key") == {"FINISHED"}
    # The key line's times go back and forth: it cannot be read any more.
    bad = t.copy()
    bad[10] = bad[2]
    _set_times(shot.sketch, curve, bad.astype(np.float32))
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    assert "skipped key line 1 at frame 20" in shot.status
    assert "its timing goes back and forth" in shot.status
    # Without the broken key line the shot is the path it was.
    for p, v in before.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-5)
    # A fresh curve still works while the broken stroke is there.
    draw_into_shot(scene, shot, *arc_stroke_2d(seed=3))
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    assert "skipped key line 1 at frame 20" in shot.status


def test_an_unreadable_last_stroke_is_refused_by_name(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    before = pose_key_values(arm)
    pts, t = key_stroke_2d()
    t = t.copy()
    t[5] = t[1]
    draw_into_shot(scene, shot, pts, t)
    with ctx(scene), pytest.raises(RuntimeError, match="last stroke cannot be used"):
        bpy.ops.stc.use_last_stroke(role="key")
    assert len(shot.strokes) == 1
    for p, v in before.items():
        np.testing.assert_array_equal(pose_key_values(arm)[p], v)


# -- 8. an edit solves once ---------------------------------------------------------
def test_use_last_stroke_solves_once_and_writes_what_a_fresh_solve_gives(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    calls: list[int] = []
    real = solving.build_shot

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(solving, "build_shot", counting)
    scene.frame_set(24)
    draw_into_shot(scene, shot, *key_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key") == {"FINISHED"}
    assert len(calls) == len(shot.bindings)
    written = pose_key_values(arm)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    assert len(calls) == 2 * len(shot.bindings)
    for p, v in pose_key_values(arm).items():
        np.testing.assert_allclose(written[p], v, atol=1e-6)


# -- 5. shots on one rig compose, beside the animator's own keys --------------------
#: Per rig: the body line two shots drive, and a bone the animator keys by hand.
COMPOSE_RIGS = {
    "straight_chain": (("bone.000", "bone.007"), None),
    "cat": (("spine", "spine.006"), "tail.002"),
    "basic_quadruped": (("spine.004", "spine.011"), "thigh.L"),
    "human": (("spine", "spine.006"), "thigh.L"),
}


def _animator_keys(arm: Any, bone: str) -> bpy.types.Action:
    """The animator's own action: bone *bone* turns about X between frames 1 and 120."""
    arm.animation_data_create()
    act = bpy.data.actions.new("AnimatorLegs")
    slot = act.slots.new(id_type="OBJECT", name=arm.name)
    arm.animation_data.action = act
    arm.animation_data.action_slot = slot
    cb = compat.ensure_channelbag(act, slot)
    path = f'pose.bones["{bone}"].rotation_quaternion'
    for i, (a, b) in enumerate(((1.0, 0.8), (0.0, 0.6))):
        fc = compat.new_fcurve(cb, path, i, bone)
        fc.keyframe_points.add(2)
        fc.keyframe_points.foreach_set("co", [1.0, a, 120.0, b])
        fc.update()
    arm.pose.bones[bone].rotation_mode = "QUATERNION"
    return act


def _fcurve_value(act: Any, path: str, index: int, frame: float) -> float:
    fc = next(
        f for f in compat.action_fcurves(act) if (f.data_path, f.array_index) == (path, index)
    )
    return float(fc.evaluate(frame))


def _keys_of(act: Any) -> dict[str, np.ndarray]:
    out = {}
    for fc in compat.action_fcurves(act):
        co = np.empty(len(fc.keyframe_points) * 2, np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[f"{fc.data_path}[{fc.array_index}]"] = co.reshape(-1, 2)
    return out


@pytest.mark.parametrize("rig", list(COMPOSE_RIGS))
def test_two_shots_on_one_rig_compose_beside_the_animators_keys(
    empty_scene: bpy.types.Scene, registered: None, rig: str
) -> None:
    scene = empty_scene
    add_camera(scene)
    arm = make_rig(scene, rig)
    line, own_bone = COMPOSE_RIGS[rig]
    user = _animator_keys(arm, own_bone) if own_bone else None
    scene.frame_start, scene.frame_end = 1, 120
    scene.frame_set(1)
    st = scene.stc
    st.armature, (st.from_bone, st.to_bone) = arm, line
    made = []
    for (start, end), seed in (((1, 60), 0), ((61, 120), 5)):
        with ctx(scene, arm):
            assert bpy.ops.stc.new_shot(view="CAMERA") == {"FINISHED"}
        shot = shots.active_shot(scene)
        shot.frame_start, shot.frame_end = start, end
        draw_into_shot(scene, shot, *arc_stroke_2d(seed=seed))
        with ctx(scene):
            assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}, shot.status
        made.append(shot.name)
    a, b = (scene.stc.shots[n] for n in made)
    bid_a, bid_b = solving.binding_id(a), solving.binding_id(b)
    for i in range(20):
        shot = (a, b)[i % 2]
        other = (b, a)[i % 2]
        other_keys = _keys_of(shot_strips.shot_action(arm, solving.binding_id(other)))
        user_keys = _keys_of(user) if user else {}
        shot.stretch = not shot.stretch  # an edit re-solves and rewrites this shot
        assert "keyed" in shot.status, shot.status
        # Editing one shot changes neither the other shot nor the animator's keys.
        after = _keys_of(shot_strips.shot_action(arm, solving.binding_id(other)))
        assert after.keys() == other_keys.keys()
        for p, v in other_keys.items():
            np.testing.assert_array_equal(after[p], v)
        if user:
            for p, v in _keys_of(user).items():
                np.testing.assert_array_equal(user_keys[p], v)

    # Exactly what two shots need: two actions, two strips, nothing muted or orphaned.
    ad = arm.animation_data
    act_a, act_b = shot_strips.shot_action(arm, bid_a), shot_strips.shot_action(arm, bid_b)
    assert {x.name for x in bpy.data.actions} == {act_a.name, act_b.name} | (
        {user.name} if user else set()
    )
    assert len(ad.nla_tracks) == 2 and not [t for t in ad.nla_tracks if t.mute]
    assert [len(t.strips) for t in ad.nla_tracks] == [1, 1]
    assert ad.action == user and (user is None or not user.use_fake_user)

    # Each shot plays over its own frames; the animator's bone keeps its own motion.
    root = f'pose.bones["{line[0]}"].rotation_quaternion'
    tip = f'pose.bones["{line[1]}"].rotation_quaternion'
    for frame, act in ((30, act_a), (90, act_b)):
        scene.frame_set(frame)
        for path, bone in ((root, line[0]), (tip, line[1])):
            got = np.array(arm.pose.bones[bone].rotation_quaternion)
            want = [_fcurve_value(act, path, k, frame) for k in range(4)]
            np.testing.assert_allclose(got, want, atol=1e-5, err_msg=f"{bone} @ {frame}")
        if user:
            got = arm.pose.bones[own_bone].rotation_quaternion
            user_path = f'pose.bones["{own_bone}"].rotation_quaternion'
            for k in range(2):
                want = _fcurve_value(user, user_path, k, frame)
                assert abs(got[k] - want) < 1e-5, (own_bone, frame, k)


def test_a_strip_moved_to_another_track_keeps_following_its_shot(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    bid = solving.binding_id(shot)
    act = shot_strips.shot_action(arm, bid)
    ad = arm.animation_data
    # The animator moves the shot's strip onto a track of their own.
    old_track = ad.nla_tracks[0]
    mine = ad.nla_tracks.new()
    mine.name = "Animator's track"
    mine.strips.new("moved", 1, act)
    old_track.strips.remove(old_track.strips[0])
    ad.nla_tracks.remove(old_track)
    shot.frame_end = 30  # an edit: the shot now spans frames 1-30
    assert "keyed" in shot.status
    assert list(ad.nla_tracks) == [mine] and len(mine.strips) == 1
    strip = mine.strips[0]
    assert strip.action == act == shot_strips.shot_action(arm, bid)
    assert (strip.frame_start, strip.frame_end) == (1.0, 30.0)
    assert len(bpy.data.actions) == 1
    scene.frame_set(30)
    tip = arm.data.bones[-1].name
    got = np.array(arm.pose.bones[tip].rotation_quaternion)
    want = [_fcurve_value(act, f'pose.bones["{tip}"].rotation_quaternion', k, 30) for k in range(4)]
    np.testing.assert_allclose(got, want, atol=1e-5)


def test_the_shot_view_follows_a_moved_or_zoomed_camera(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _shot(scene)
    probe = np.array([[0.3, 0.1, 1.2], [-0.4, 0.5, 2.0]])
    for change in (
        lambda: setattr(shot.camera, "location", (0.5, -11.0, 1.6)),
        lambda: setattr(shot.camera.data, "lens", 70.0),
        lambda: setattr(scene.render, "resolution_x", 500),
    ):
        before = canvas.shot_view(scene, shot).project(probe)
        change()
        bpy.context.view_layer.update()
        fresh = view_io.camera_view(scene, shot.camera, bpy.context.evaluated_depsgraph_get())
        got = canvas.shot_view(scene, shot).project(probe)
        np.testing.assert_allclose(got, fresh.project(probe), atol=1e-12)
        assert np.max(np.abs(got - before)) > 1e-3


# -- 4. auto mode: a stroke is picked up once, when it is finished -------------------
def _auto_shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, _cam = scene_with_rig(scene)
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view="CAMERA") == {"FINISHED"}
    scene.stc.auto_mode = True
    return arm, shots.active_shot(scene)


def _last_curve_points(sketch: Any) -> int:
    drawing = sketch.data.layers["STC"].current_frame().drawing
    offsets = np.empty(drawing.attributes.domain_size("CURVE") + 1, np.int32)
    drawing.curve_offsets.foreach_get("value", offsets)
    return int(offsets[-1] - offsets[-2])


def test_auto_mode_waits_for_the_stroke_end_however_long_the_pen_rests(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _arm, shot = _auto_shot(scene)
    stroke_end: list[int | None] = [None]  # the Draw tool's operator is not registered yet
    monkeypatch.setattr(handlers, "last_draw_stroke", lambda: stroke_end[0])
    pts, t = arc_stroke_2d()
    # Pen down: the first half is in the drawing, then the pen rests at a bounce contact.
    draw_into_shot(scene, shot, pts[:80], t[:80])
    bpy.context.view_layer.update()
    time.sleep(handlers_rest_seconds())
    bpy.context.view_layer.update()
    assert not bpy.app.timers.is_registered(handlers._timer)
    assert len(shot.strokes) == 0
    # The rest of the stroke, then the pen is lifted: the whole stroke is picked up.
    drawing = shot.sketch.data.layers["STC"].current_frame().drawing
    drawing.remove_strokes(indices=[0])
    draw_into_shot(scene, shot, pts, t)
    stroke_end[0] = 1
    bpy.context.view_layer.update()
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)
    handlers._timer()
    assert [r.role for r in shot.strokes] == ["stc"]
    assert _last_curve_points(shot.sketch) == len(pts)


def handlers_rest_seconds() -> float:
    """Longer than the 0.35 s quiet time that used to count as a stroke's end."""
    return 0.4


def test_auto_mode_does_not_pick_up_a_stroke_again_after_undo(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _arm, shot = _auto_shot(scene)
    bpy.ops.ed.undo_push(message="shot made")
    monkeypatch.setattr(handlers, "last_draw_stroke", lambda: 7)
    draw_into_shot(scene, shot, *arc_stroke_2d())
    bpy.ops.ed.undo_push(message="drew a stroke")
    bpy.context.view_layer.update()
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)
    handlers._timer()  # picks the stroke up and pushes its own undo step
    assert [r.role for r in bpy.context.scene.stc.shots[0].strokes] == ["stc"]
    bpy.ops.ed.undo()  # Ctrl+Z: back to the stroke drawn but not used
    scene = bpy.context.scene
    shot = scene.stc.shots[0]
    assert len(shot.strokes) == 0
    for _ in range(2):
        bpy.context.view_layer.update()
        assert not bpy.app.timers.is_registered(handlers._timer)
    assert len(shot.strokes) == 0
    # A new stroke's end is picked up as usual.
    monkeypatch.setattr(handlers, "last_draw_stroke", lambda: 8)
    draw_into_shot(scene, shot, *arc_stroke_2d(seed=2))
    bpy.context.view_layer.update()
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)


def test_last_draw_stroke_reads_the_operator_history(registered: None) -> None:
    # Nothing but the Draw tool's own operator counts as a stroke's end.
    bpy.ops.wm.read_homefile(use_empty=True)
    assert handlers.last_draw_stroke() is None
    bpy.ops.mesh.primitive_cube_add("EXEC_DEFAULT", True)
    assert bpy.context.window_manager.operators[-1].bl_idname == "MESH_OT_primitive_cube_add"
    assert handlers.last_draw_stroke() is None
    # The name the Draw tool's operator is registered under in this Blender.
    assert bpy.ops.grease_pencil.brush_stroke.idname() == handlers.DRAW_OPERATOR


# -- 6. every preference does something ----------------------------------------------
def test_every_preference_is_read_by_the_add_on(registered: None) -> None:
    root = Path(preferences.__file__).resolve().parents[2]
    sources = "\n".join(
        p.read_text(encoding="utf-8")
        for folder in ("addon", "operators", "panels")
        for p in (root / folder).rglob("*.py")
        if p.name != "preferences.py"
    )
    names = [
        p.identifier
        for p in preferences.STC_AddonPreferences.bl_rna.properties
        if p.identifier not in {"rna_type", "bl_idname"}
    ]
    assert names and set(names) == set(preferences.DEFAULTS)
    unread = [n for n in names if f'preferences.get("{n}")' not in sources]
    assert unread == []


# -- 7. drawing where the shot lives ------------------------------------------------
def test_shots_are_numbered_by_shot(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, first = _shot(scene)  # its space-time curve took an id too
    scene.frame_set(10)
    draw_into_shot(scene, first, *key_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key") == {"FINISHED"}
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view="CAMERA") == {"FINISHED"}
    second = shots.active_shot(scene)
    assert (first.name, second.name) == ("Shot 1", "Shot 2")
    assert second.sketch.name == "Shot 2 Sketch"


def test_draw_on_a_camera_shot_looks_through_its_camera_and_back_after(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    other = bpy.data.objects.new("Other Cam", bpy.data.cameras.new("Other Cam"))
    scene.collection.objects.link(other)
    scene.camera = other
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    rv3d = area.spaces.active.region_3d
    rv3d.view_perspective = "PERSP"
    region = next(r for r in area.regions if r.type == "WINDOW")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        assert bpy.ops.stc.draw() == {"FINISHED"}
        assert shots.is_drawing(bpy.context, shot)
        assert rv3d.view_perspective == "CAMERA" and scene.camera == shot.camera
        assert bpy.ops.stc.draw() == {"FINISHED"}  # again: stop drawing
        assert not shots.is_drawing(bpy.context, shot)
    assert rv3d.view_perspective == "PERSP" and scene.camera == other
    assert arm.name in bpy.data.objects


# -- 6. timing an animator can shape -------------------------------------------------
def _path_shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, shot = _shot(scene)
    shot.mode = "path"
    return arm, shot


def test_ease_in_retiming_plays_the_curve_slowly_at_first(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _path_shot(scene)
    as_drawn = pose_key_values(arm)
    line0 = np.asarray(cache.cached(scene, shot).solutions[0].dloa_points)
    shot.retime = "ease_in"  # an edit: re-solves with the curve's samples retimed
    assert "keyed" in shot.status, shot.status
    assert any(not np.allclose(pose_key_values(arm)[p], v) for p, v in as_drawn.items())
    line1 = np.asarray(cache.cached(scene, shot).solutions[0].dloa_points)
    # (frames, points along the line): the line's tail starts where the pen started, its
    # head ends where the pen ended (eq. 5), whatever the timing.
    tail0, tail1, head0, head1 = line0[:, 0], line1[:, 0], line0[:, -1], line1[:, -1]
    span = float(np.linalg.norm(head0[-1] - tail0[0]))
    assert span > 0.2  # the arc crosses most of the frame
    np.testing.assert_allclose(tail1[0], tail0[0], atol=0.02 * span)
    np.testing.assert_allclose(head1[-1], head0[-1], atol=0.02 * span)
    # Ease in: a quarter into the shot the line is nearer the start than as drawn.
    q = len(tail0) // 4
    assert np.linalg.norm(tail1[q] - tail0[0]) < 0.75 * np.linalg.norm(tail0[q] - tail0[0])
    shot.retime = "linear"
    for p, v in as_drawn.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-5)


@pytest.mark.parametrize("play", [True, False])
def test_bake_plays_the_shot_from_its_start_when_asked(
    empty_scene: bpy.types.Scene, registered: None, play: bool
) -> None:
    scene = empty_scene
    _arm, shot = _shot(scene)
    scene.stc.play_after_bake = play
    scene.frame_set(30)
    win = bpy.context.window_manager.windows[0]
    with bpy.context.temp_override(window=win, scene=scene):
        try:
            assert bpy.ops.stc.bake() == {"FINISHED"}
            assert bpy.context.screen.is_animation_playing == play
            assert scene.frame_current == (shot.frame_start if play else 30)
        finally:
            if bpy.context.screen.is_animation_playing:
                bpy.ops.screen.animation_cancel(restore_frame=False)


def test_key_lines_are_timeline_markers_that_move_the_key_when_dragged(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    scene.frame_set(20)
    draw_into_shot(scene, shot, *key_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key") == {"FINISHED"}
    ref = shot.strokes[-1]
    name = markers.marker_name(shot, ref)
    assert name == "Shot 1 key line 1"  # as the animator counts key lines, not an id
    marker = scene.timeline_markers.get(name)
    assert marker is not None and marker.frame == 20
    before = pose_key_values(arm)
    marker.frame = 26  # the animator drags it in the timeline
    scene.update_tag()  # the next depsgraph update checks the markers
    bpy.context.view_layer.update()
    assert markers.markers_moved(scene)
    # The depsgraph handler asks for the key to follow on the next tick.
    assert bpy.app.timers.is_registered(handlers._follow_timer)
    bpy.app.timers.unregister(handlers._follow_timer)
    assert markers.follow_markers(scene) == 1
    assert ref.frame == 26 and "keyed" in shot.status
    assert any(not np.allclose(pose_key_values(arm)[p], v) for p, v in before.items())
    # Dragged out of the shot: put back, the key stays.
    marker.frame = shot.frame_end + 10
    assert markers.follow_markers(scene) == 0
    assert marker.frame == 26 and ref.frame == 26
    # Editing the key's frame in the list moves the marker; removing the key removes it.
    ref.frame = 30
    assert scene.timeline_markers[name].frame == 30
    with ctx(scene):
        shot.stroke_index = len(shot.strokes) - 1
        assert bpy.ops.stc.remove_stroke() == {"FINISHED"}
    assert scene.timeline_markers.get(name) is None


# -- the shot's keys: every frame or sparse, its strip's blend mode -------------------
def test_sparse_keys_and_combine_blend_from_the_panel(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene, n_bones=8, frames=96)
    every = _key_count(arm)
    strip = shot_strips.shot_strips(arm, solving.binding_id(shot))[0]
    assert strip.blend_type == "REPLACE"
    depsgraph = bpy.context.evaluated_depsgraph_get()

    def joints() -> np.ndarray:
        out = []
        for f in range(scene.frame_start, scene.frame_end + 1):
            scene.frame_set(f)
            depsgraph.update()
            out.append([np.array(pb.tail) for pb in arm.pose.bones])
        return np.array(out)

    before = joints()
    length = float(sum(b.length for b in arm.data.bones))
    shot.key_mode = "sparse"
    shot.blend_type = "COMBINE"
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    sparse = _key_count(arm)
    assert sparse < every, (sparse, every)
    strip = shot_strips.shot_strips(arm, solving.binding_id(shot))[0]
    assert strip.blend_type == "COMBINE"
    shot.blend_type = "REPLACE"
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    # Sparse keys play the every-frame motion within the sparse tolerance (0.5 %).
    assert float(np.abs(joints() - before).max()) <= 0.005 * length + 1e-6
