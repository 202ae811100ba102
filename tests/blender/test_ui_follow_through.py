"""The panel's Follow-through box (issue #18): a dynamics layer per body line, re-solved live.

Each box (the main line's on the shot, a secondary line's on that line) puts a
:class:`~space_time_sketch.stc_core.shot.dynamics.DynamicsLayer` on top of its
body line's layers; every edit re-solves the shot as the wave and twist
parameters do. The line the keys follow must be the one the core gives for the
same shot, simulated over the scene's seconds.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.bridge import rig_io
from space_time_sketch.addon.sketch import cache, pickup, shots, solving
from space_time_sketch.addon.sketch.canvas import shot_view
from space_time_sketch.addon.sketch.properties import STC_FollowThrough
from space_time_sketch.stc_core import solve
from space_time_sketch.stc_core.shot.common import PRIMARY
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer
from space_time_sketch.stc_core.shot.layer import LAYER_KINDS
from test_ui_support import (
    add_wing,
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    draw_wing_key,
    new_shot_on_rig,
    pose_key_values,
    stc_shot,
)

#: Keys that differ by less than this (radians of a quaternion component) did not change.
CHANGED = 1e-3
#: The keys of an unchanged solve, as the other UI solve tests compare them.
SAME = 1e-6
#: A posed joint this far from its DLOA point (part of the body length) is off the line.
JOINT_TOL = 1e-3


def _keys(arm: Any) -> dict[str, np.ndarray]:
    out = pose_key_values(arm)
    assert out, "no keys written"
    return out


def _largest_change(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> float:
    assert a.keys() == b.keys()
    return max(float(np.max(np.abs(a[p][:, 1] - b[p][:, 1]))) for p in a)


def _assert_same(a: dict[str, np.ndarray], b: dict[str, np.ndarray], atol: float = SAME) -> None:
    assert a.keys() == b.keys()
    for p, v in a.items():
        np.testing.assert_allclose(b[p], v, atol=atol, err_msg=p)


def _record_builds(monkeypatch: pytest.MonkeyPatch) -> list[Any]:
    """Every Shot the panel's solve builds (before its Follow-through layers go on top)."""
    built: list[Any] = []
    real = solving.build_shot

    def recording(*args: Any, **kwargs: Any) -> Any:
        shot = real(*args, **kwargs)
        built.append(shot)
        return shot

    monkeypatch.setattr(solving, "build_shot", recording)
    return built


def _rest_and_line(arm: Any) -> tuple[Any, tuple[str, str]]:
    return rig_io.rest_pose_from_armature(arm), (arm.data.bones[0].name, arm.data.bones[-1].name)


def _body_length(line: np.ndarray) -> float:
    """Arc length of each frame's line (F, S, 2), the largest."""
    return float(np.linalg.norm(np.diff(line, axis=1), axis=-1).sum(axis=1).max())


def _joints_on_screen(scene: bpy.types.Scene, shot: Any, arm: Any, sol: Any) -> np.ndarray:
    """The body line's joints as Blender poses them, in the solve's screen space: (F, J, 2)."""
    view = shot_view(scene, shot)
    _screen, scale = solve.screen_space(view)
    line = sol.body_line
    rest = rig_io.rest_pose_from_armature(arm)
    names = [rest.names[b] for b in line.bones]
    mw = np.array(arm.matrix_world)
    out = []
    for frame in sol.frames.astype(int):
        scene.frame_set(int(frame))
        pts = [np.array(arm.pose.bones[names[0]].head)]
        pts += [np.array(arm.pose.bones[n].tail) for n in names]
        world = np.c_[np.array(pts), np.ones(len(pts))] @ mw.T
        out.append(view.project(world[:, :3]) * scale)
    return np.array(out)


def _at_joints(sol: Any, points: np.ndarray) -> np.ndarray:
    """A line (F, S, 2) on the solve's s grid, read at the body line's joints: (F, J, 2)."""
    line = sol.body_line
    idx = [line.head_s_index(0)] + [line.tail_s_index(k) for k in range(line.n_bones)]
    s = sol.match.s_values[idx]
    return np.stack(
        [[np.interp(s, sol.s_grid, points[f, :, i]) for i in range(2)] for f in range(len(points))]
    ).transpose(0, 2, 1)


def test_the_box_starts_off_and_its_limits_are_inside_the_cores_range(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    rna = STC_FollowThrough.bl_rna.properties  # type: ignore[attr-defined]
    assert rna["enabled"].default is False
    # No value the core refuses can be typed in: each accepted limit builds a layer.
    for name in ("frequency", "damping", "falloff"):
        for limit in (rna[name].hard_min, rna[name].hard_max):
            DynamicsLayer(**{name: float(limit)})
    assert rna["frequency"].hard_min > 0.0 and rna["falloff"].hard_min > 0.0
    shot = empty_scene.stc.shots.add()
    sec = shot.secondaries.add()
    assert not shot.follow_through.enabled and not sec.follow_through.enabled


def test_enabling_resolves_and_the_bones_follow_the_cores_dynamic_line(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    without = _keys(arm)
    rigid = cache.cached(scene, shot).solutions[0]
    built = _record_builds(monkeypatch)
    box = shot.follow_through
    box.frequency, box.damping = 1.0, 0.2  # suspended by no one: each edit re-solves, box off
    assert not built, "an edit of a box that is off must not change the motion"
    box.enabled = True
    assert "keyed" in shot.status, shot.status
    assert len(built) == 1
    dynamic = _keys(arm)
    assert _largest_change(without, dynamic) > CHANGED

    # The core's dynamic line for the same shot: the layer on top, over the scene's seconds.
    sol = cache.cached(scene, shot).solutions[0]
    seconds = (shot.frame_end - shot.frame_start) / (scene.render.fps / scene.render.fps_base)
    layer = DynamicsLayer(PRIMARY, 1.0, 0.2, float(LAYER_KINDS["dynamics"].defaults["falloff"]))
    core = dataclasses.replace(built[0], layers=(*built[0].layers, layer))
    rest, bones = _rest_and_line(arm)
    screen, _scale = solve.screen_space(shot_view(scene, shot))
    length = solve.drawn_body_length(rest, bones, screen)
    prepared = solve.prepare_shot(core, length, shot.mode, shot.parameterisation)
    evaluated = solve.evaluate_shot(prepared, None, seconds)
    want = evaluated.dloas[PRIMARY].evaluate(sol.s_grid, sol.t)
    got = sol.dloa.evaluate(sol.s_grid, sol.t)
    np.testing.assert_allclose(got, want, atol=1e-6 * length)
    # ... which is not the line without the layer (the test shot's free swing: ~20 %).
    before = rigid.dloa.evaluate(sol.s_grid, sol.t)
    lag = float(np.linalg.norm(got - before, axis=-1).max())
    assert lag > 0.05 * length, lag / length

    # Blender's pose: every joint on the dynamic line, as without the layer on its line.
    joints = _joints_on_screen(scene, shot, arm, sol)
    off = float(np.linalg.norm(joints - _at_joints(sol, got), axis=-1).max())
    assert off < JOINT_TOL * length, off / length
    old = float(np.linalg.norm(joints - _at_joints(sol, before), axis=-1).max())
    assert old > 0.05 * length, old / length


def test_frequency_resolves_and_disabling_gives_back_the_keys_without_the_layer(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    without = _keys(arm)
    box = shot.follow_through
    box.enabled = True
    at_default = _keys(arm)
    assert _largest_change(without, at_default) > CHANGED
    box.frequency = 1.0  # looser: a different follow-through, solved at once
    assert "keyed" in shot.status, shot.status
    looser = _keys(arm)
    assert _largest_change(at_default, looser) > CHANGED
    box.damping = 1.5
    damped = _keys(arm)
    assert _largest_change(looser, damped) > CHANGED
    box.anchor = "TIP"  # the other end stays on the line: another motion
    assert _largest_change(damped, _keys(arm)) > CHANGED
    box.enabled = False
    _assert_same(without, _keys(arm))
    # Off, its parameters do not move the line (and do not re-solve).
    box.frequency = 4.0
    _assert_same(without, _keys(arm))


def test_the_settings_are_saved_and_reopened(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Path
) -> None:
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    box = shot.follow_through
    box.enabled, box.frequency, box.damping, box.falloff, box.pin_keys = True, 1.5, 0.4, 2.0, False
    box.anchor = "TIP"
    keyed = _keys(arm)
    path = tmp_path / "follow.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    scene = bpy.context.scene
    box = shots.active_shot(scene).follow_through
    assert (box.enabled, box.pin_keys, box.anchor) == (True, False, "TIP")
    np.testing.assert_allclose(
        [box.frequency, box.damping, box.falloff], [1.5, 0.4, 2.0], atol=1e-6
    )
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    _assert_same(keyed, _keys(bpy.data.objects["Chain"]))


def test_a_change_is_one_undo_step(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    without = _keys(arm)
    bpy.ops.ed.undo_push(message="baseline")
    shot.follow_through.enabled = True  # what the panel's toggle does, then its undo push
    bpy.ops.ed.undo_push(message="Follow-through")
    assert _largest_change(without, _keys(arm)) > CHANGED
    bpy.ops.ed.undo()
    scene = bpy.context.scene  # undo replaces data-blocks: look everything up again
    assert not scene.stc.shots[0].follow_through.enabled
    _assert_same(without, _keys(bpy.data.objects["Chain"]))


def test_a_refused_value_is_reported_and_nothing_is_written(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    box = shot.follow_through
    box.enabled = True
    keyed = _keys(arm)
    # The panel's limits keep it out; a script writing the raw ID property does not.
    box["damping"] = -1.0
    with ctx(scene), pytest.raises(RuntimeError, match="damping must be a ratio"):
        bpy.ops.stc.bake()
    assert shot.status.startswith("Shot 1: Follow-through of the main line: "), shot.status
    assert "damping must be a ratio" in shot.status, shot.status
    _assert_same(keyed, _keys(arm), atol=0.0)
    assert cache.cached(scene, shot) is None


def test_a_secondary_lines_box_acts_on_that_line_only(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """A plane shot for the chain, a wing keyed from the Right view at frames 1 and 48."""
    scene = empty_scene
    arm, _cam, shot = new_shot_on_rig(scene, "PLANE")
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, (pts - [0.5, 0.45]) * 6.0 + [0.0, 1.0], t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    wing, sec = add_wing(scene)
    for frame, bend in ((1, -0.3), (48, 0.3)):
        draw_wing_key(scene, shot, sec, frame, bend)
        if frame == 1:
            pickup.pick_up_stroke(scene, shot, "secondary", check=False)
        else:
            with ctx(scene):
                assert bpy.ops.stc.use_last_stroke(role="secondary") == {"FINISHED"}, shot.status
    main_keys, wing_keys = _keys(arm), _keys(wing)
    sec.follow_through.frequency = 1.0
    sec.follow_through.enabled = True
    assert "keyed 2 body lines" in shot.status, shot.status
    _assert_same(main_keys, _keys(arm), atol=0.0)
    assert _largest_change(wing_keys, _keys(wing)) > CHANGED
    main, side = cache.cached(scene, shot).solutions
    assert [layer.body_line for layer in main.dloa.layers if isinstance(layer, DynamicsLayer)] == []
    # Pinned at its two keys: the wing still takes each drawn key at its frame.
    sec.follow_through.enabled = False
    free = cache.cached(scene, shot).solutions[1].dloa_points
    np.testing.assert_allclose(side.dloa_points[[0, -1]], free[[0, -1]], atol=1e-6)
    assert float(np.abs(side.dloa_points - free).max()) > CHANGED
    _assert_same(wing_keys, _keys(wing))


def test_the_spring_runs_in_the_scenes_seconds(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """The same frames at half the frame rate last twice the seconds: the line swings
    differently, and a cached solve made at the old rate is no longer current."""
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    rigid = _keys(arm)
    shot.follow_through.enabled = True
    at_24 = _keys(arm)
    assert cache.cached(scene, shot) is not None
    scene.render.fps = 12
    assert cache.cached(scene, shot) is None
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    assert _largest_change(at_24, _keys(arm)) > CHANGED
    # Without the layer the frame rate changes nothing (the path is in frames).
    shot.follow_through.enabled = False
    _assert_same(rigid, _keys(arm))
