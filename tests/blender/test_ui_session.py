"""A sketching session an animator can trust: repeated edits keep the data the same size,
buttons do not inherit each other's choices, a reversed or broken stroke affects only itself,
and an edit solves the shot once."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import shots, solving
from test_ui_support import (
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    key_stroke_2d,
    pose_key_values,
    scene_with_rig,
)

#: Relative size change allowed between a file after one solve and after many.
SIZE_RTOL = 0.01


def _shot(scene: bpy.types.Scene, n_bones: int = 8, frames: int = 48) -> tuple[Any, Any]:
    arm, _cam = scene_with_rig(scene, n_bones=n_bones)
    scene.frame_end = frames
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view="CAMERA") == {"FINISHED"}
    shot = shots.active_shot(scene)
    draw_into_shot(scene, shot, *arc_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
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
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="key", timing="CURVE") == {"FINISHED"}
    from_curve = shot.strokes[-1].frame
    draw_into_shot(scene, shot, *key_stroke_2d(bend=-0.1))
    scene.stc.next_role = "key"
    with ctx(scene):
        # As the panel's "Use Last Stroke" calls it: only the role is set.
        assert bpy.ops.stc.use_last_stroke("INVOKE_DEFAULT", role="NEXT") == {"FINISHED"}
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
    assert "skipped the key line at frame 20" in shot.status
    assert "sample times decrease" in shot.status
    # Without the broken key line the shot is the path it was.
    for p, v in before.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-5)
    # A fresh curve still works while the broken stroke is there.
    draw_into_shot(scene, shot, *arc_stroke_2d(seed=3))
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    assert "skipped the key line at frame 20" in shot.status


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
