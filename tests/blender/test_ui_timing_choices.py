"""The panel's parameterisation and "play as drawn" (STC_Shot), through the sketch session.

A path drawn at 1 m/s for its first 3 s and 3 m/s for the last 3 s drives a 2 m chain.
The paper (§4) says the uniform parameterisation turns drawing speed into squash and
stretch and arc length gives none; "play as drawn" ends the shot where the drawing does.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import properties, solving
from space_time_sketch.stc_core.strokes.stroke import PARAMETERISATIONS
from test_ui_support import ctx, draw_into_shot, new_shot_on_rig, pose_key_values

HZ = 120.0


def _drawn(seconds: float = 6.0) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(int(seconds * HZ) + 1) / HZ
    v = np.where(t < 0.5 * seconds, 1.0, 3.0)
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / HZ)])
    return np.stack([s - 6.0, 1.0 + 0.4 * np.sin(2 * np.pi * s / 4.0)], -1), t


def _path_shot(scene: bpy.types.Scene) -> Any:
    _arm, _cam, shot = new_shot_on_rig(scene, "PLANE")
    shot.frame_end = 145
    shot.mode = "path"
    pts, t = _drawn()
    draw_into_shot(scene, shot, pts, t)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    return shot


def _slow_fast(scene: bpy.types.Scene, shot: Any) -> float:
    """Mean body length scale in the fast half over the slow half."""
    solved, _ = solving.solve_sketch(scene, shot)
    lengths = solved[0].solution.match.lengths
    scale = (lengths / lengths[0]).mean(axis=1)
    return float(scale[92:124].mean() / scale[20:52].mean())


def test_the_panel_offers_the_stroke_parameterisations() -> None:
    assert [item[0] for item in properties.PARAMETERISATION_ITEMS] == list(PARAMETERISATIONS)


def test_uniform_stretches_with_drawing_speed_and_arc_length_does_not(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    shot = _path_shot(scene)
    assert shot.parameterisation == "uniform"
    assert _slow_fast(scene, shot) == pytest.approx(3.0, rel=0.08)
    shot.parameterisation = "arc_length"
    assert shot.kind == "path", shot.status
    assert _slow_fast(scene, shot) == pytest.approx(1.0, abs=0.03)
    # The keys written on the change follow the choice: no scale far from the rest's.
    k = pose_key_values(shot.bindings[0].armature)
    ys = np.concatenate([v[:, 1] for p, v in k.items() if p.endswith(".scale[1]")])
    assert ys.size and np.ptp(ys) < 0.1


def test_play_as_drawn_ends_the_shot_at_the_drawings_length(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    shot = _path_shot(scene)
    scene.render.fps, scene.render.fps_base = 30, 1.0
    shot.play_as_drawn = True
    assert (shot.frame_start, shot.frame_end) == (1, 1 + 180), shot.status  # 6 s x 30 fps
    k = pose_key_values(shot.bindings[0].armature)
    frames = np.concatenate([v[:, 0] for v in k.values()])
    assert (frames.min(), frames.max()) == (1.0, 181.0)
