"""Refinement tools (paper §5) through the UI: over-sketched keys, waves, twist cans, re-drawing."""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.bridge import keys
from space_time_sketch.addon.errors import SketchError
from space_time_sketch.addon.sketch import cache, pickup, solving
from space_time_sketch.addon.sketch.canvas import secondary_canvas, shot_view
from space_time_sketch.stc_core.dloa.polar import resample_line
from test_ui_support import (
    add_wing,
    arc_stroke_2d,
    ctx,
    draw_into_shot,
    draw_wing_key,
    key_stroke_2d,
    new_shot_on_rig,
    pose_key_values,
    stc_action,
    stc_shot,
)

SPAN = 0.25  # stc_core.layers.DEFAULT_SPAN: half-width of a key's influence, normalised time


def _stc_shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, _cam, shot = stc_shot(scene)
    return arm, shot


def _dloa(scene: bpy.types.Scene, shot: Any) -> np.ndarray:
    entry = cache.cached(scene, shot)
    assert entry is not None, shot.status
    return entry.solutions[0].dloa_points


def _add(
    scene: bpy.types.Scene,
    shot: Any,
    role: str,
    pts: np.ndarray,
    t: np.ndarray,
    frame: int | None = None,
    **props: Any,
) -> Any:
    if frame is not None:
        scene.frame_set(frame)
    draw_into_shot(scene, shot, pts, t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role=role, **props) == {"FINISHED"}, shot.status
    return shot.strokes[-1]


def _rot(arm: Any) -> np.ndarray:
    k = pose_key_values(arm)
    return np.array([v[:, 1] for p, v in sorted(k.items()) if "rotation_quaternion" in p])


def test_over_sketched_key_changes_only_its_interval(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _stc_shot(scene)
    base = _dloa(scene, shot).copy()
    kind = shot.kind
    frame = 30
    pts, t = key_stroke_2d(bend=0.2)
    _add(scene, shot, "key", pts, t, frame=frame)
    assert [r.role for r in shot.strokes] == ["stc", "key"]
    assert shot.kind == kind  # the base is still the curve
    layered = _dloa(scene, shot)
    n = shot.frame_end - shot.frame_start
    tk = (frame - shot.frame_start) / n
    times = np.arange(layered.shape[0]) / n
    outside = np.abs(times - tk) > SPAN + 1e-9
    # Outside the key's influence interval the motion is the base's, exactly.
    np.testing.assert_allclose(layered[outside], base[outside], atol=1e-6)
    # At the key frame the line takes the sketched shape (up to placement of its root).
    # The key is drawn upwards while the line points down at that frame: drawn from the
    # other end, it is reversed so the body does not flip end for end (§5.1).
    at = layered[frame - shot.frame_start]
    assert (
        at[0, 1] > at[-1, 1]
        and base[frame - shot.frame_start][0, 1] > base[frame - shot.frame_start][-1, 1]
    )
    # Resampled by arc length on screen (the frame's x times its aspect), as it is analysed.
    screen = np.array([shot_view(scene, shot).aspect, 1.0])
    key = resample_line(pts[::-1] * screen, at.shape[0]) / screen
    np.testing.assert_allclose(at - at[0], key - key[0], atol=2e-3)
    # Moving the key in the timing list moves the change.
    shot.strokes[1].frame = 15
    moved = _dloa(scene, shot)
    assert not np.allclose(moved[frame - shot.frame_start], at, atol=1e-3)


def test_key_timing_from_the_curve_follows_where_it_is_drawn(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _stc_shot(scene)
    stc, _ = arc_stroke_2d()
    frames = []
    for u in (0.25, 0.75):
        centre = stc[int(u * (len(stc) - 1))]
        pts, t = key_stroke_2d(bend=0.0)
        pts = pts - pts.mean(axis=0) + centre
        ref = _add(
            scene, shot, "key", pts * [1.0, 0.3] + centre * [0.0, 0.7], t, frame=1, timing="CURVE"
        )
        frames.append(ref.frame)
    assert shot.frame_start < frames[0] < frames[1] < shot.frame_end, frames


def test_wave_layer_added_and_removed(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, shot = _stc_shot(scene)
    base_keys = _rot(arm)
    v = np.linspace(0.0, 1.0, 80)
    wave = np.c_[0.3 + 0.4 * v, 0.5 + 0.05 * np.sin(6 * np.pi * v)]
    ref = _add(scene, shot, "wave", wave, np.arange(80) / 120.0)
    assert ref.role == "wave"
    waved = _rot(arm)
    assert np.max(np.abs(waved - base_keys)) > 1e-3
    ref.cycles = 3.0  # editing the wave re-solves
    assert np.max(np.abs(_rot(arm) - waved)) > 1e-3
    shot.stroke_index = len(shot.strokes) - 1
    with ctx(scene):
        assert bpy.ops.stc.remove_stroke() == {"FINISHED"}
    np.testing.assert_allclose(_rot(arm), base_keys, atol=1e-6)


def test_twist_can_angle(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, shot = _stc_shot(scene)
    base_keys = _rot(arm)
    entry = cache.cached(scene, shot)
    at = entry.solutions[0].dloa_points[20 - shot.frame_start]
    mid = at[len(at) // 2]
    can = np.c_[mid[0] + np.linspace(-0.02, 0.02, 12), mid[1] + 0.01 * np.sin(np.arange(12))]
    ref = _add(scene, shot, "twist", can, np.arange(12) / 120.0, frame=20)
    assert (ref.role, ref.frame) == ("twist", 20)
    twisted = _rot(arm)
    assert np.max(np.abs(twisted - base_keys)) > 1e-3
    ref.angle = 0.0  # a can of no twist is no can
    np.testing.assert_allclose(_rot(arm), base_keys, atol=1e-5)


def test_redrawing_the_curve_keeps_the_layers(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _stc_shot(scene)
    v = np.linspace(0.0, 1.0, 60)
    _add(
        scene,
        shot,
        "wave",
        np.c_[0.3 + 0.4 * v, 0.5 + 0.04 * np.sin(4 * np.pi * v)],
        np.arange(60) / 120.0,
    )
    before = _dloa(scene, shot).copy()
    pts, t = arc_stroke_2d(seed=5)
    _add(scene, shot, "stc", pts * [1.0, 0.7] + [0.0, 0.15], t)
    assert sorted(r.role for r in shot.strokes) == ["stc", "wave"]
    assert not np.allclose(_dloa(scene, shot), before, atol=1e-3)


@pytest.mark.parametrize(
    ("role", "match"),
    [
        ("bogus", "cannot be sketched"),
        ("secondary", "add a secondary line first"),
    ],
)
def test_strokes_that_cannot_be_used_are_refused(
    empty_scene: bpy.types.Scene, registered: None, role: str, match: str
) -> None:
    _arm, shot = _stc_shot(empty_scene)
    draw_into_shot(empty_scene, shot, *key_stroke_2d())
    with pytest.raises(SketchError, match=match):
        pickup.pick_up_stroke(empty_scene, shot, role)
    assert len(shot.strokes) == 1


def test_secondary_line_from_a_side_view(empty_scene: bpy.types.Scene, registered: None) -> None:
    """A plane shot for the chain, a second chain sticking out sideways keyed from the Right view:
    its root snaps onto the main line of action where the side plane cuts it (§7.1)."""
    scene = empty_scene
    arm, _cam, shot = new_shot_on_rig(scene, "PLANE")
    pts, t = arc_stroke_2d()
    draw_into_shot(scene, shot, (pts - [0.5, 0.45]) * 6.0 + [0.0, 1.0], t)  # metres on the plane
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    main_keys = pose_key_values(arm)

    wing, sec = add_wing(scene)
    np.testing.assert_allclose(np.cross(sec.plane_u, sec.plane_v), [1.0, 0.0, 0.0], atol=1e-9)
    for frame, bend in ((1, -0.3), (48, 0.3)):
        draw_wing_key(scene, shot, sec, frame, bend)  # (y, z) on the side plane
        if frame == 1:  # one key alone does not solve yet
            pickup.pick_up_stroke(scene, shot, "secondary", check=False)
        else:
            with ctx(scene):
                assert bpy.ops.stc.use_last_stroke(role="secondary") == {"FINISHED"}, shot.status
    assert [(r.role, r.line) for r in shot.strokes[1:]] == [("secondary", sec.name)] * 2
    assert keys.is_stc_action(stc_action(wing), solving.binding_id(shot))
    # The wing moves between its keys; the main line's keys are those of the STC alone.
    wing_rot = _rot(wing)
    assert np.max(np.abs(wing_rot[:, 0] - wing_rot[:, -1])) > 1e-2
    for p, val in main_keys.items():
        np.testing.assert_allclose(pose_key_values(arm)[p], val, atol=1e-5, err_msg=p)
    entry = cache.cached(scene, shot)
    main, side = entry.solutions
    # Snapped: the secondary root lies on the main DLOA in 3D, every frame.
    main_3d = shot_plane_world(shot, main.dloa_points)
    canvas = secondary_canvas(shot, sec)
    side_root = (
        canvas.view.origin
        + side.dloa_points[:, 0, :1] * canvas.view.u
        + side.dloa_points[:, 0, 1:] * canvas.view.v
    )
    gap = np.min(np.linalg.norm(_dense(main_3d) - side_root[:, None], axis=-1), axis=1)
    # Where the side plane (x = const) cuts the main line, the root is on the line.
    x = main_3d[..., 0] - sec.plane_origin[0]
    cuts = (x.min(axis=1) <= 0.0) & (x.max(axis=1) >= 0.0)
    assert cuts.sum() >= 5
    assert np.max(gap[cuts]) < 0.02, gap[cuts].max()
    # Turning snapping off re-solves: the root goes back to where it was drawn.
    sec.snap = False
    free = cache.cached(scene, shot).solutions[1].dloa_points
    assert not np.allclose(free[:, 0], side.dloa_points[:, 0], atol=1e-3)


def shot_plane_world(shot: Any, points: np.ndarray) -> np.ndarray:
    o, u, v = (np.array(x) for x in (shot.plane_origin, shot.plane_u, shot.plane_v))
    return o + points[..., :1] * u + points[..., 1:] * v


def _dense(lines: np.ndarray, k: int = 10) -> np.ndarray:
    """(F, S, 3) polylines resampled with k points per segment: (F, k (S - 1), 3)."""
    a = np.linspace(0.0, 1.0, k, endpoint=False)[None, None, :, None]
    seg = lines[:, :-1, None] + a * (lines[:, 1:, None] - lines[:, :-1, None])
    return seg.reshape(lines.shape[0], -1, 3)
