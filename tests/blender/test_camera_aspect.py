"""A shot drawn through a non-square camera keeps the rig's proportions (screen space)."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from rigs import straight_chain
from space_time_sketch.addon.batch.bake import bake
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRAMES = (1, 21)


def _front_ortho_camera(scene: bpy.types.Scene, rx: int, ry: int, pixel_x: float) -> None:
    data = bpy.data.cameras.new("Cam")
    data.type = "ORTHO"
    data.ortho_scale = 10.0
    ob = bpy.data.objects.new("Cam", data)
    scene.collection.objects.link(ob)
    ob.location = (0.0, -20.0, 1.5)
    ob.rotation_euler = (np.pi / 2, 0.0, 0.0)  # looking along +Y, up is +Z
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = rx, ry, 100
    r.pixel_aspect_x, r.pixel_aspect_y = pixel_x, 1.0
    scene.camera = ob
    bpy.context.view_layer.update()


@pytest.mark.parametrize(
    ("rx", "ry", "pixel_x"), [(1920, 1080, 1.0), (1080, 1920, 1.0), (800, 600, 2.0)]
)
def test_vertical_chain_on_a_horizontal_camera_path_is_not_stretched(
    empty_scene: bpy.types.Scene, rx: int, ry: int, pixel_x: float
) -> None:
    """Constant arc-length speed: every bone keeps its rest length, on every frame."""
    _front_ortho_camera(empty_scene, rx, ry, pixel_x)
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
