"""A shot drawn through a non-square camera keeps the rig's proportions (screen space)."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from rigs import front_ortho_camera, straight_chain
from space_time_sketch.addon.batch.bake import bake
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRAMES = (1, 21)


@pytest.mark.parametrize(
    ("rx", "ry", "pixel_x"), [(1920, 1080, 1.0), (1080, 1920, 1.0), (800, 600, 2.0)]
)
def test_vertical_chain_on_a_horizontal_camera_path_is_not_stretched(
    empty_scene: bpy.types.Scene, rx: int, ry: int, pixel_x: float
) -> None:
    """Constant arc-length speed: every bone keeps its rest length, on every frame."""
    front_ortho_camera(empty_scene, 10.0, (0.0, -20.0, 1.5), (rx, ry), pixel_x)
    ob = straight_chain(empty_scene)
    x = np.linspace(0.1, 0.9, 200)
    stc = Stroke(np.stack([x, np.full_like(x, 0.5)], -1))
    shot = Shot(
        StcBase(stc, "path", parameterisation="arc_length"), camera="Cam", frame_range=FRAMES
    )
    bake(shot, ob, ("bone.000", "bone.011"))
    for f in range(FRAMES[0], FRAMES[1] + 1):
        empty_scene.frame_set(f)
        for pb in ob.pose.bones:
            assert (pb.tail - pb.head).length == pytest.approx(pb.bone.length, rel=1e-3), (
                f,
                pb.name,
            )
