"""A shot's timing is an ordinary F-curve the animator shapes (§6), read before the solve;
a bake shows its progress and always ends it."""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import cache, handlers, solving, timing
from space_time_sketch.stc_core.shot.retime import PRESET_HANDLES, stroke_time
from test_ui_support import (
    ctx,
    pose_key_values,
    stc_shot,
)

#: F-curves evaluate in single precision.
FCURVE_ATOL = 1e-5


def _shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, _cam, shot = stc_shot(scene, mode="path")
    return arm, shot


def _set_handles(fc: Any, preset: str, start: int, end: int) -> None:
    """Shape the curve by hand, as in the Graph Editor: the two keys' handles only."""
    h1, h2 = PRESET_HANDLES[preset]
    third = (end - start) / 3.0
    a, b = fc.keyframe_points
    a.handle_right = (start + third, h1)
    b.handle_left = (end - third, h2)
    fc.update()


def _values(fc: Any, frames: np.ndarray) -> np.ndarray:
    return np.array([fc.evaluate(float(f)) for f in frames])


@pytest.mark.parametrize("preset", ["ease_in", "ease_out", "ease_in_out", "linear"])
def test_a_timing_preset_writes_an_f_curve_that_draws_it(
    empty_scene: bpy.types.Scene, registered: None, preset: str
) -> None:
    _arm, shot = _shot(empty_scene)
    assert timing.time_fcurve(shot) is None  # played as drawn until a timing is chosen
    shot.retime = preset
    fc = timing.time_fcurve(shot)
    assert fc is not None and fc.data_path == f'["{timing.TIME_PROPERTY}"]'
    assert fc.id_data == shot.sketch.animation_data.action  # an ordinary F-curve of the sketch
    frames = np.arange(shot.frame_start, shot.frame_end + 1)
    s = (frames - frames[0]) / (frames[-1] - frames[0])
    np.testing.assert_allclose(_values(fc, frames), stroke_time(s, preset), atol=FCURVE_ATOL)
    assert [tuple(k.co) for k in fc.keyframe_points] == [
        (shot.frame_start, 0.0),
        (shot.frame_end, 1.0),
    ]
    assert "keyed" in shot.status, shot.status


def test_the_solve_reads_the_edited_curve_not_the_preset(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    shot.retime = "ease_out"
    ease_out = pose_key_values(arm)
    shot.retime = "ease_in"
    ease_in = pose_key_values(arm)
    assert any(not np.allclose(ease_in[p], v, atol=1e-4) for p, v in ease_out.items())
    # The animator drags the handles to the ease-out shape; the preset still says ease in.
    _set_handles(timing.time_fcurve(shot), "ease_out", shot.frame_start, shot.frame_end)
    assert shot.retime == "ease_in"
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    for p, v in ease_out.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-4)


def test_a_graph_editor_edit_re_solves_the_shot(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    shot.retime = "ease_in"
    before = pose_key_values(arm)
    assert handlers.retimed_shots(scene) == []
    fc = timing.time_fcurve(shot)
    _set_handles(fc, "ease_out", shot.frame_start, shot.frame_end)
    shot.sketch.update_tag()  # what the Graph Editor does after moving a handle
    bpy.context.view_layer.update()
    assert [s.name for s in handlers.retimed_shots(scene)] == [shot.name]
    assert bpy.app.timers.is_registered(handlers._retime_timer)
    bpy.app.timers.unregister(handlers._retime_timer)
    handlers._retime_timer()
    assert handlers.retimed_shots(scene) == []
    assert any(not np.allclose(pose_key_values(arm)[p], v, atol=1e-4) for p, v in before.items())


def test_a_curve_that_goes_back_is_refused_naming_the_frame(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    shot.retime = "linear"
    before = pose_key_values(arm)
    fc = timing.time_fcurve(shot)
    # Ahead to 0.9 at frame 20, back to 0.2 at frame 30: the body would run backwards.
    for frame, value in ((20.0, 0.9), (30.0, 0.2)):
        fc.keyframe_points.insert(frame, value)
    for kp in fc.keyframe_points:
        kp.interpolation = "LINEAR"
    fc.update()
    with ctx(scene), pytest.raises(RuntimeError, match="the time curve goes back"):
        bpy.ops.stc.bake()
    assert shot.status.startswith(f"{shot.name}: the time curve goes back"), shot.status
    assert "0.9 at frame 20 to" in shot.status and "at frame 21" in shot.status
    assert "never go back" in shot.status and "Graph Editor" in shot.status
    for p, v in before.items():  # nothing was written
        np.testing.assert_allclose(pose_key_values(arm)[p], v)
    # Mended in the Graph Editor (the key going back deleted): the shot re-solves.
    fc.keyframe_points.remove(fc.keyframe_points[2])
    fc.update()
    shot.sketch.update_tag()
    bpy.context.view_layer.update()
    assert bpy.app.timers.is_registered(handlers._retime_timer)
    bpy.app.timers.unregister(handlers._retime_timer)
    handlers._retime_timer()
    assert "keyed" in shot.status, shot.status


def test_the_curve_stretches_with_the_shot(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    _arm, shot = _shot(scene)
    shot.retime = "ease_in"
    shot.frame_end = 96  # an edit: re-solves, and the curve's keys follow
    fc = timing.time_fcurve(shot)
    assert [tuple(k.co) for k in fc.keyframe_points] == [(1.0, 0.0), (96.0, 1.0)]
    frames = np.arange(1, 97)
    np.testing.assert_allclose(
        _values(fc, frames), stroke_time((frames - 1) / 95, "ease_in"), atol=FCURVE_ATOL
    )
    assert cache.cached(scene, shot) is not None  # solved with the stretched curve


# -- progress on a bake ------------------------------------------------------------
class _Progress:
    """Stands in for the window manager's progress cursor (headless, it draws nothing)."""

    def __init__(self) -> None:
        self.calls: list[tuple[str, float]] = []

    def progress_begin(self, lo: float, hi: float) -> None:
        self.calls.append(("begin", hi))

    def progress_update(self, value: float) -> None:
        self.calls.append(("update", value))

    def progress_end(self) -> None:
        self.calls.append(("end", 0.0))


def test_bake_shows_its_progress_and_ends_it(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _shot(scene)
    wm = _Progress()
    monkeypatch.setattr(solving, "_window_manager", lambda: wm)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    names = [c[0] for c in wm.calls]
    assert names[0] == "begin" and names[-1] == "end" and names.count("end") == 1
    updates = [v for n, v in wm.calls if n == "update"]
    # One step per body line solved and one per armature keyed, up to the total.
    assert updates == sorted(updates) and updates[-1] == wm.calls[0][1] == 2


def test_a_failing_bake_ends_its_progress(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _arm, shot = _shot(scene)
    wm = _Progress()
    monkeypatch.setattr(solving, "_window_manager", lambda: wm)
    shot.bindings[0].to_bone = "no such bone"  # an edit: its solve fails
    wm.calls.clear()
    with ctx(scene), pytest.raises(RuntimeError, match="no bone named"):
        bpy.ops.stc.bake()
    assert [c[0] for c in wm.calls] == ["begin", "end"]
    assert "no bone named 'no such bone'" in shot.status


def test_a_shaped_time_curve_is_kept_in_the_file(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Any
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    shot.retime = "ease_in"
    _set_handles(timing.time_fcurve(shot), "ease_out", shot.frame_start, shot.frame_end)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    shaped, rig = pose_key_values(arm), arm.name
    path = tmp_path / "timed.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    scene = bpy.context.scene
    shot, arm = scene.stc.shots[0], bpy.data.objects[rig]
    frames = np.arange(shot.frame_start, shot.frame_end + 1)
    s = (frames - frames[0]) / (frames[-1] - frames[0])
    fc = timing.time_fcurve(shot)
    np.testing.assert_allclose(_values(fc, frames), stroke_time(s, "ease_out"), atol=FCURVE_ATOL)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    for p, v in shaped.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-5)


def test_a_shot_from_before_time_curves_plays_its_preset(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _shot(scene)
    shot.retime = "ease_in"
    with_curve = pose_key_values(arm)
    # A file saved before shots had a time curve: the preset, and no F-curve.
    shot.sketch.animation_data_clear()
    assert timing.time_fcurve(shot) is None
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    for p, v in with_curve.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], v, atol=1e-4)
