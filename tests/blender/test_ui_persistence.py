"""Shots live in the .blend: saving and reopening keeps them editable; undo restores keys and shot.

Undo in background mode (bpy module, no event loop): ``bpy.ops.ed.undo_push`` and
``bpy.ops.ed.undo`` work without a window override. An operator with
``{'REGISTER', 'UNDO'}`` called as ``bpy.ops.x.y(**props)`` from Python does *not*
push an undo step; called as ``bpy.ops.x.y("EXEC_DEFAULT", True, **props)`` (the
``undo`` argument, what a button or key press does) it does.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.bridge import keys
from space_time_sketch.addon.sketch import cache, shots, solving
from test_ui_support import (
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    pose_key_values,
    stc_action,
    stc_shot,
    unseen_count,
)


def _make_shot(scene: bpy.types.Scene, refined: bool = False) -> tuple[Any, Any]:
    arm, _cam, shot = stc_shot(scene)
    if refined:  # a key line over the curve, a wave and a twist can
        v = np.linspace(0.0, 1.0, 40)
        for role, frame, stroke in (
            ("key", 30, np.c_[0.5 + 0.15 * np.sin(np.pi * v), 0.3 + 0.4 * v]),
            ("wave", 1, np.c_[0.3 + 0.4 * v, 0.5 + 0.05 * np.sin(6 * np.pi * v)]),
            ("twist", 12, np.c_[0.45 + 0.05 * v, 0.5 + 0.01 * np.sin(9 * v)]),
        ):
            scene.frame_set(frame)
            draw_into_shot(scene, shot, stroke, np.arange(40) / 120.0)
            with ctx(scene):
                assert bpy.ops.stc.use_last_stroke(role=role) == {"FINISHED"}, shot.status
        shot.strokes[-1].angle = 1.2
        shot.strokes[-2].cycles = 2.0
    return arm, shot


def _state(scene: bpy.types.Scene) -> tuple[Any, ...]:
    shot = scene.stc.shots[0]
    return (
        shot.mode,
        shot.frame_end,
        tuple((r.uid, r.role, r.frame, round(r.angle, 6), r.cycles) for r in shot.strokes),
    )


@pytest.mark.parametrize("refined", [False, True])
def test_save_and_reload_keeps_the_shot_editable(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Path, refined: bool
) -> None:
    arm, shot = _make_shot(empty_scene, refined)
    keys_before = pose_key_values(arm)
    state_before = _state(empty_scene)
    path = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert not bpy.context.scene.stc.shots
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)

    scene = bpy.context.scene
    shot = shots.active_shot(scene)
    arm = bpy.data.objects["Chain"]
    assert _state(scene) == state_before
    assert shot.sketch is not None and shot.bindings[0].armature == arm
    # The load handler solved again (no keys written) so the overlay can draw at once.
    assert cache.cached(scene, shot) is not None
    # The strokes are found again through their id attribute: re-baking gives the same keys.
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}
    keys_after = pose_key_values(arm)
    assert keys_after.keys() == keys_before.keys()
    for p, v in keys_before.items():
        np.testing.assert_allclose(keys_after[p], v, atol=1e-6, err_msg=p)
    # ... and it is still editable.
    shot.frame_end = 40  # every stroke (key at 30, can at 12) stays inside the shot
    assert next(iter(pose_key_values(arm).values())).shape[0] == 40, shot.status
    # Shorter: a refined shot's strokes fall outside; an edit that cannot be solved
    # changes no keys and says why.
    shot.frame_end = 10
    assert next(iter(pose_key_values(arm).values())).shape[0] == (40 if refined else 10)
    assert ("outside the shot" in shot.status) == refined


def test_undo_restores_previous_keys_and_shot(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    arm, shot = _make_shot(empty_scene)
    bpy.ops.ed.undo_push(message="baseline")
    keys_before = pose_key_values(arm)
    state_before = _state(empty_scene)

    pts, t = arc_stroke_2d(seed=3)
    draw_into_shot(empty_scene, shot, pts * [1.0, 0.6] + [0.0, 0.2], t)
    bpy.ops.ed.undo_push(message="drew a stroke")
    with ctx(empty_scene):
        # undo=True: push an undo step after the operator, as the UI does.
        assert bpy.ops.stc.use_last_stroke("EXEC_DEFAULT", True, role="stc") == {"FINISHED"}
    changed = pose_key_values(bpy.data.objects["Chain"])
    assert any(not np.allclose(changed[p], v, atol=1e-4) for p, v in keys_before.items())
    assert _state(bpy.context.scene) != state_before

    bpy.ops.ed.undo()  # back to "drew a stroke": shot and keys as before the operator
    scene = bpy.context.scene  # undo replaces data-blocks: look everything up again
    assert _state(scene) == state_before
    restored = pose_key_values(bpy.data.objects["Chain"])
    for p, v in keys_before.items():
        np.testing.assert_allclose(restored[p], v, atol=1e-6, err_msg=p)
    # The undo handler re-solved for the overlay, and the stroke is new again: one undo
    # step went back over the operator only (it pushed its own step), not the drawing.
    shot = scene.stc.shots[0]
    assert unseen_count(shot.sketch) == 1
    assert (
        shot.sketch.data.layers["STC"].current_frame().drawing.attributes.domain_size("CURVE") == 2
    )
    assert cache.cached(scene, shot) is not None
    act = stc_action(bpy.data.objects["Chain"])
    assert keys.is_stc_action(act, solving.binding_id(shot))
