"""An edit reuses what the last solve found about an unchanged curve, and only that.

A new key line leaves the space-time curve as it was: its classification and
DLOA are taken from the core's cache (:func:`stc_core.dloa.classify.synthesise`).
Whatever the edit, undo, redo or reload, the keys written are exactly those a
solve with nothing cached writes. The strip writer's batched channel check
refuses bad channels with the same message, for the same channel, as before.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from rigs import straight_chain
from space_time_sketch.addon.bridge import shot_strips
from space_time_sketch.addon.errors import KeyWriteError
from space_time_sketch.addon.sketch import cache, shots
from space_time_sketch.stc_core.dloa import classify as classify_mod
from space_time_sketch.stc_core.dloa.classify import clear_synthesis_cache
from space_time_sketch.stc_core.keys.fitting import Channel
from test_ui_support import (
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    key_stroke_2d,
    pose_key_values,
    stc_shot,
)


def _count_classify(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = classify_mod.classify

    def counting(*args: Any, **kwargs: Any) -> Any:
        calls.append(1)
        return real(*args, **kwargs)

    monkeypatch.setattr(classify_mod, "classify", counting)
    return calls


def _use(scene: bpy.types.Scene, role: str, undo: bool = False) -> None:
    with ctx(scene):
        if undo:
            # As a button calls it: the operator pushes its own undo step.
            result = bpy.ops.stc.use_last_stroke("EXEC_DEFAULT", True, role=role)
        else:
            result = bpy.ops.stc.use_last_stroke(role=role)
    assert result == {"FINISHED"}


def _fresh_keys(scene: bpy.types.Scene) -> dict[str, np.ndarray]:
    """The keys a bake writes with nothing cached (no stroke analysis, no solve)."""
    shot = shots.active_shot(scene)
    clear_synthesis_cache()
    cache.forget(scene, shot)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}, shot.status
    return pose_key_values(bpy.data.objects["Chain"])


def _assert_same_keys(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    assert got.keys() == want.keys()
    for path, v in want.items():
        # Exactly: a cached analysis is the same computation, not an approximation.
        np.testing.assert_array_equal(got[path], v, err_msg=path)


def _differ(a: dict[str, np.ndarray], b: dict[str, np.ndarray]) -> bool:
    return any(not np.allclose(a[p], b[p], atol=1e-4) for p in a)


def test_a_new_key_line_does_not_classify_the_curve_again(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _arm, _cam, shot = stc_shot(scene)
    calls = _count_classify(monkeypatch)
    scene.frame_set(24)
    draw_into_shot(scene, shot, *key_stroke_2d())
    _use(scene, "key")
    assert calls == []
    written = pose_key_values(bpy.data.objects["Chain"])
    _assert_same_keys(_fresh_keys(scene), written)
    assert len(calls) == 1  # the fresh solve did classify


def test_redrawing_the_curve_after_a_key_edit_classifies_the_new_curve(
    empty_scene: bpy.types.Scene, registered: None, monkeypatch: pytest.MonkeyPatch
) -> None:
    scene = empty_scene
    _arm, _cam, shot = stc_shot(scene)
    scene.frame_set(24)
    draw_into_shot(scene, shot, *key_stroke_2d())
    _use(scene, "key")
    before = pose_key_values(bpy.data.objects["Chain"])
    calls = _count_classify(monkeypatch)
    pts, t = arc_stroke_2d(seed=3)
    draw_into_shot(scene, shot, pts * [1.0, 0.6] + [0.0, 0.2], t)
    _use(scene, "stc")
    assert len(calls) == 1
    written = pose_key_values(bpy.data.objects["Chain"])
    assert _differ(written, before)
    _assert_same_keys(_fresh_keys(scene), written)


def test_undo_and_redo_over_cached_edits_solve_each_state_as_from_scratch(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, _cam, shot = stc_shot(scene)
    bpy.ops.ed.undo_push(message="baseline")
    scene.frame_set(24)
    draw_into_shot(scene, shot, *key_stroke_2d())
    bpy.ops.ed.undo_push(message="drew a key line")
    _use(scene, "key", undo=True)
    with_key = pose_key_values(bpy.data.objects["Chain"])
    pts, t = arc_stroke_2d(seed=3)
    draw_into_shot(scene, shot, pts * [1.0, 0.6] + [0.0, 0.2], t)
    bpy.ops.ed.undo_push(message="drew a new curve")
    _use(scene, "stc", undo=True)
    redrawn = pose_key_values(bpy.data.objects["Chain"])
    assert _differ(redrawn, with_key)

    bpy.ops.ed.undo()  # back before the new curve was used: the first curve's keys
    scene = bpy.context.scene
    _assert_same_keys(pose_key_values(bpy.data.objects["Chain"]), with_key)
    # A re-solve now (both curves' analyses are cached) must take the first curve's.
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    _assert_same_keys(pose_key_values(bpy.data.objects["Chain"]), with_key)
    _assert_same_keys(_fresh_keys(scene), with_key)

    bpy.ops.ed.redo()
    scene = bpy.context.scene
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    _assert_same_keys(pose_key_values(bpy.data.objects["Chain"]), redrawn)


def test_after_reload_an_edit_writes_what_a_fresh_solve_gives(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Path
) -> None:
    scene = empty_scene
    _arm, _cam, shot = stc_shot(scene)
    scene.frame_set(24)
    draw_into_shot(scene, shot, *key_stroke_2d())
    _use(scene, "key")
    path = tmp_path / "edit.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    scene = bpy.context.scene
    shot = shots.active_shot(scene)
    scene.frame_set(40)
    draw_into_shot(scene, shot, *key_stroke_2d(bend=-0.1))
    _use(scene, "key")
    written = pose_key_values(bpy.data.objects["Chain"])
    _assert_same_keys(_fresh_keys(scene), written)


# -- the strip writer's channel check -------------------------------------------------------
def _channels(n_keys: int = 4) -> list[Channel]:
    frames = np.arange(1.0, n_keys + 1.0)
    co = np.c_[frames, np.linspace(0.0, 1.0, n_keys)]
    quat = "rotation_quaternion"
    return [Channel(f"bone.00{b}", quat, i, co.copy()) for b in range(2) for i in range(4)]


def _bad(kind: str) -> tuple[list[Channel], str]:
    chans = _channels()
    last = chans[-1]
    if kind == "bone":
        chans[-1] = Channel("nope", last.prop, last.index, last.co)
        return chans, r"no pose bone named 'nope'"
    if kind == "prop":
        chans[-1] = Channel(last.bone, "rotation_quaternion", 4, last.co)
        return chans, r"bone 'bone.001' rotation_quaternion\[4\]: not a keyable pose channel"
    if kind == "twice":
        chans[-1] = Channel(last.bone, last.prop, 0, last.co)
        return chans, r"bone 'bone.001' rotation_quaternion\[0\]: keyed twice"
    if kind == "shape":
        chans[-1] = Channel(last.bone, last.prop, last.index, last.co[:, :1])
        return chans, r"rotation_quaternion\[3\]: keys must be a non-empty \(n, 2\) array"
    if kind == "nan":
        co = last.co.copy()
        co[2, 1] = np.nan
        chans[-1] = Channel(last.bone, last.prop, last.index, co)
        return chans, r"bone 'bone.001' rotation_quaternion\[3\]: non-finite key or handle"
    if kind == "handle":
        hl = last.co.copy()
        hl[0, 0] = np.inf
        chans[-1] = Channel(last.bone, last.prop, last.index, last.co, hl, last.co.copy())
        return chans, r"rotation_quaternion\[3\]: non-finite key or handle"
    if kind == "order":
        co = last.co.copy()
        co[2, 0] = co[1, 0]
        chans[-1] = Channel(last.bone, last.prop, last.index, co)
        return chans, r"rotation_quaternion\[3\]: key frames must increase strictly"
    if kind == "first":
        # Two bad channels: the first in order is named, as the channel-by-channel check does.
        co = chans[1].co.copy()
        co[0, 1] = np.nan
        chans[1] = Channel(chans[1].bone, chans[1].prop, chans[1].index, co)
        chans[-1] = Channel("nope", last.prop, last.index, last.co)
        return chans, r"bone 'bone.000' rotation_quaternion\[1\]: non-finite key or handle"
    raise AssertionError(kind)


@pytest.mark.parametrize(
    "kind", ["bone", "prop", "twice", "shape", "nan", "handle", "order", "first"]
)
def test_a_bad_channel_is_named_and_nothing_is_written(
    empty_scene: bpy.types.Scene, kind: str
) -> None:
    ob = straight_chain(empty_scene, n=2)
    chans, message = _bad(kind)
    with pytest.raises(KeyWriteError, match=message):
        shot_strips.write_shot_strip(
            ob, chans, binding="stc-shot-test", action_name="STC t", track_name="STC: t"
        )
    assert len(bpy.data.actions) == 0
    assert ob.animation_data is None


def test_channels_whose_frames_restart_are_each_valid(empty_scene: bpy.types.Scene) -> None:
    """Frames increase within a channel; the next channel starting lower is no error."""
    ob = straight_chain(empty_scene, n=2)
    chans = _channels(5)
    act = shot_strips.write_shot_strip(
        ob, chans, binding="stc-shot-test", action_name="STC t", track_name="STC: t"
    )
    assert act is not None and len(list(act.layers[0].strips[0].channelbags[0].fcurves)) == 8
