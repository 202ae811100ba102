"""Secondary lines of a camera shot in the panel snap too (paper §7.1).

Drawn through a camera, the main line has no 3D plane of its own: it is lifted
to the plane through the body's root facing the camera (where the matcher puts
the body), and a secondary line's root snaps where its plane cuts it there.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.bridge import shot_strips
from space_time_sketch.addon.sketch import cache, pickup, solving
from space_time_sketch.addon.sketch.canvas import shot_view
from test_ui_support import add_wing, ctx, draw_wing_key, stc_shot

#: Snapped roots lie on the main line within this (metres; the body is 2 m long).
GAP = 0.02


def _wing_line(scene: bpy.types.Scene, shot: Any, axis: str) -> Any:
    """A four-bone chain at x = 0.3 as a secondary line keyed from *axis*, with two keys."""
    _wing, sec = add_wing(scene, axis)
    for frame, bend in ((1, -0.3), (48, 0.3)):
        draw_wing_key(scene, shot, sec, frame, bend)
        pickup.pick_up_stroke(scene, shot, "secondary", check=False)
    return sec


def test_camera_shot_secondary_root_snaps_to_the_lifted_main_line(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, _cam, shot = stc_shot(scene)
    sec = _wing_line(scene, shot, "RIGHT")
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}, shot.status
    entry = cache.cached(scene, shot)
    assert entry is not None, shot.status
    main, side = entry.solutions
    lifted = shot_view(scene, shot).unproject_to_plane(main.dloa_points, main.line_root_world)
    o, u, v = (np.array(x) for x in (sec.plane_origin, sec.plane_u, sec.plane_v))
    root = o + side.dloa_points[:, 0, :1] * u + side.dloa_points[:, 0, 1:] * v
    x = lifted[..., 0] - o[0]
    cuts = (x.min(axis=1) <= 0.0) & (x.max(axis=1) >= 0.0)
    assert cuts.sum() >= 5
    a = np.linspace(0.0, 1.0, 10, endpoint=False)[None, None, :, None]
    dense = (lifted[:, :-1, None] + a * (lifted[:, 1:, None] - lifted[:, :-1, None])).reshape(
        lifted.shape[0], -1, 3
    )
    gap = np.min(np.linalg.norm(dense - root[:, None], axis=-1), axis=1)
    assert np.max(gap[cuts]) < GAP, gap[cuts].max()
    # Snapping off: the root goes back to where both keys were drawn, (0, 0.5) on the plane.
    sec.snap = False
    free = cache.cached(scene, shot).solutions[1].dloa_points
    np.testing.assert_allclose(free[:, 0], np.broadcast_to([0.0, 0.5], free[:, 0].shape), atol=1e-6)
    assert np.max(np.linalg.norm(free[cuts, 0] - side.dloa_points[cuts, 0], axis=-1)) > 2 * GAP


def test_camera_shot_refuses_a_snapped_line_facing_the_camera(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """A plane parallel to the camera's view plane cannot cut the main line: a clear error."""
    scene = empty_scene
    arm, _cam, shot = stc_shot(scene)
    before = cache.cached(scene, shot)
    assert before is not None
    _wing_line(scene, shot, "FRONT")
    with ctx(scene), pytest.raises(RuntimeError, match="cannot cut the parent line"):
        bpy.ops.stc.bake()
    assert "turn snapping off" in shot.status
    wing = bpy.data.objects["Wing"]
    binding = solving.binding_id(shot)
    # Each shot's keys play on the shot's own NLA strip (nothing written on a refusal).
    assert shot_strips.shot_action(wing, binding) is None
    shot.secondaries[-1].snap = False
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}, shot.status
    assert shot_strips.shot_action(wing, binding) is not None
    assert shot_strips.shot_action(arm, binding) is not None
