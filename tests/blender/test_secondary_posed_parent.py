"""Secondary lines hanging off a posed body line follow their own DLOA (paper §5.1, §7.1).

Two wings are parented to a spine bone; the spine follows a path with turns, so
its bones rotate from frame to frame. Blender evaluates a wing as the spine's
posed matrices times the wing's own channels: the wing's channels must be solved
against that posed frame, or the evaluated wing turns with the spine instead of
following the DLOA drawn for it. Everything here is read back from the
depsgraph after baking.
"""

from __future__ import annotations

from collections.abc import Iterator

import bpy
import numpy as np
import pytest
from rigs import BoneSpec, build_rig, spine_specs
from space_time_sketch.addon.batch.bake import bake, solve
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.solve import Solution
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

BONE = 0.5
N_SPINE = 4
BODY = BONE * N_SPINE
FRAMES = (1, 25)
FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
WING_X = 0.75  # both wings hang off spine.001 (x in [0.5, 1.0]), above its axis
SIDE = Plane((WING_X, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
SPINE_LINE = ("spine.000", f"spine.{N_SPINE - 1:03d}")
WINGS = {"wing_l": ("wing.L", "wing_tip.L"), "wing_r": ("wing.R", "wing_tip.R")}
ANGLE_TOL = np.radians(0.5)
LENGTH_TOL = 0.01
ROOT_TOL = 1e-4 * BODY


def _winged_rig(scene: bpy.types.Scene) -> bpy.types.Object:
    specs = spine_specs(N_SPINE, BONE)
    for side, y in (("L", 1.0), ("R", -1.0)):
        specs += [
            BoneSpec(
                f"wing.{side}", (WING_X, 0.0, 1.1), (WING_X, 0.4 * y, 1.1), parent="spine.001"
            ),
            BoneSpec(
                f"wing_tip.{side}",
                (WING_X, 0.4 * y, 1.1),
                (WING_X, 0.8 * y, 1.1),
                parent=f"wing.{side}",
                connect=True,
            ),
        ]
    return build_rig(scene, "Winged", specs)


def _shot() -> Shot:
    # A path with turns: the spine bends and rotates by tens of degrees about Y.
    x = np.linspace(0.0, 8.0, 161)
    stc = Stroke(np.stack([x, 1.0 + 0.8 * np.sin(x)], axis=-1), times=x / 4.0)
    secondaries = []
    for name, y in (("wing_l", 1.0), ("wing_r", -1.0)):
        up = Stroke([[0.0, 1.1], [0.4 * y, 1.3], [0.8 * y, 1.6]])
        down = Stroke([[0.0, 1.1], [0.45 * y, 0.9], [0.85 * y, 0.6]])
        keys = (Keyframe(up, 0.0), Keyframe(down, 0.5), Keyframe(up, 1.0))
        secondaries.append(SecondaryLine(name, keys, SIDE))
    return Shot(
        StcBase(stc, "path"),
        plane=FRONT,
        secondaries=tuple(secondaries),
        bindings=dict(WINGS),
        frame_range=FRAMES,
    )


def _frames(scene: bpy.types.Scene) -> Iterator[int]:
    for i, f in enumerate(range(FRAMES[0], FRAMES[1] + 1)):
        scene.frame_set(f)
        yield i


def _on_side(p: np.ndarray) -> np.ndarray:
    """World points (..., 3) in the side plane's (u, v) coordinates."""
    rel = p - np.asarray(SIDE.origin)
    return np.stack([rel @ np.asarray(SIDE.u), rel @ np.asarray(SIDE.v)], axis=-1)


def _dloa_segments(sol: Solution, frame: int) -> np.ndarray:
    """The secondary DLOA's segments between the chain's joints (K, 2), in plane coordinates."""
    pts = sol.dloa_points[frame]
    s = sol.match.s_values
    joints = np.stack([np.interp(s, sol.s_grid, pts[:, c]) for c in range(2)], axis=-1)
    return np.asarray(joints[1:] - joints[:-1])


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    cross = a[0] * b[1] - a[1] * b[0]
    return float(abs(np.arctan2(cross, a @ b)))


def _world_segment(ob: bpy.types.Object, name: str) -> tuple[np.ndarray, np.ndarray]:
    pb = ob.pose.bones[name]
    return np.array(ob.matrix_world @ pb.head), np.array(ob.matrix_world @ pb.tail)


@pytest.mark.parametrize("stretch", [True, False])
def test_wings_follow_their_own_dloa_while_the_spine_turns(
    empty_scene: bpy.types.Scene, stretch: bool
) -> None:
    """Every wing bone's image on the side plane lies along the wing's DLOA, every frame.

    With stretch its projected length is the DLOA segment's (§6, ``l_i(t)``);
    without, the bone keeps its rest length. The wing root stays where the spine
    carries it: at its rest place in the spine bone's posed frame, which without
    stretch is its rest distance from the spine bone's head.
    """
    ob = _winged_rig(empty_scene)
    shot = _shot()
    sols = {sol.line_name: sol for sol in solve(shot, ob, SPINE_LINE, stretch=stretch)}
    bake(shot, ob, SPINE_LINE, stretch=stretch)
    parent = ob.pose.bones["spine.001"]
    rest_y = np.array(parent.bone.matrix_local.col[1][:3])
    turned = 0.0
    for i in _frames(empty_scene):
        turned = max(turned, float(np.arccos(np.clip(np.array(parent.y_axis) @ rest_y, -1, 1))))
        for line, bones in WINGS.items():
            segments = _dloa_segments(sols[line], i)
            for k, name in enumerate(bones):
                head, tail = _world_segment(ob, name)
                image = _on_side(tail) - _on_side(head)
                where = f"frame {FRAMES[0] + i}, {name}"
                assert _angle(image, segments[k]) < ANGLE_TOL, where
                pb = ob.pose.bones[name]
                if stretch:
                    ratio = np.linalg.norm(image) / np.linalg.norm(segments[k])
                else:
                    ratio = (pb.tail - pb.head).length / pb.bone.length
                assert abs(ratio - 1.0) < LENGTH_TOL, where
            root = ob.pose.bones[bones[0]]
            rest_local = parent.bone.matrix_local.inverted() @ root.bone.head_local
            assert (parent.matrix @ rest_local - root.head).length < ROOT_TOL
            if not stretch:
                rest_dist = (root.bone.head_local - parent.bone.head_local).length
                assert abs((root.head - parent.head).length - rest_dist) < ROOT_TOL
    assert turned > np.radians(20.0)  # the spine really rotated under the wings
