"""Secondary lines on the same rig stay attached (paper §7.1), evaluated through the depsgraph.

A wing parented to the spine is carried by the hierarchy: baking a shot whose
wing line snaps to the main line must not move the wing's root a second time.
"""

from __future__ import annotations

import dataclasses

import bpy
import numpy as np
import pytest
from mathutils import Vector
from rigs import BoneSpec, build_rig, front_ortho_camera, spine_specs
from space_time_sketch.addon.batch.bake import bake, solve
from space_time_sketch.addon.bridge.view_io import camera_view
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

BONE = 0.5
N_SPINE = 4
BODY = BONE * N_SPINE
FRAMES = (1, 25)
FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
WING_X = 0.75  # the wing hangs off spine.001 (x in [0.5, 1.0]), above its axis
SIDE = Plane((WING_X, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
TOL = 1e-4 * BODY


def _winged_rig(scene: bpy.types.Scene, parented: bool) -> bpy.types.Object:
    specs = spine_specs(N_SPINE, BONE)
    specs += [
        BoneSpec(
            "wing.L",
            (WING_X, 0.0, 1.1),
            (WING_X, 0.4, 1.1),
            parent="spine.001" if parented else None,
        ),
        BoneSpec(
            "wing_tip.L", (WING_X, 0.4, 1.1), (WING_X, 0.8, 1.1), parent="wing.L", connect=True
        ),
    ]
    return build_rig(scene, "Winged", specs)


def _shot() -> Shot:
    x = np.linspace(0.0, 8.0, 161)
    stc = Stroke(np.stack([x, 1.0 + 0.6 * np.sin(x)], axis=-1), times=x / 4.0)
    up = Stroke([[0.0, 1.1], [0.4, 1.3], [0.8, 1.6]])
    down = Stroke([[0.0, 1.1], [0.4, 0.9], [0.8, 0.6]])
    keys = (Keyframe(up, 0.0), Keyframe(down, 0.5), Keyframe(up, 1.0))
    wing = SecondaryLine("wing", keys, SIDE)
    return Shot(
        StcBase(stc, "path"),
        plane=FRONT,
        secondaries=(wing,),
        bindings={"wing": ("wing.L", "wing_tip.L")},
        frame_range=FRAMES,
    )


def _frames(scene: bpy.types.Scene):  # type: ignore[no-untyped-def]
    for f in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(f)
        yield f


@pytest.mark.parametrize("stretch", [True, False])
def test_wing_parented_to_the_spine_stays_attached(
    empty_scene: bpy.types.Scene, stretch: bool
) -> None:
    """The wing root keeps its place in its parent's (posed, possibly stretched) frame."""
    ob = _winged_rig(empty_scene, parented=True)
    bake(_shot(), ob, ("spine.000", f"spine.{N_SPINE - 1:03d}"), stretch=stretch)
    wing, parent = ob.pose.bones["wing.L"], ob.pose.bones["spine.001"]
    rest_local = parent.bone.matrix_local.inverted() @ wing.bone.head_local
    rest_dist = (wing.bone.head_local - parent.bone.head_local).length
    moved = 0.0
    for _ in _frames(empty_scene):
        assert (parent.matrix @ rest_local - wing.head).length < TOL
        if not stretch:
            assert abs((wing.head - parent.head).length - rest_dist) < TOL
        moved = max(moved, (wing.head - wing.bone.head_local).length)
    assert moved > BONE  # the spine really carried the wing


def test_unparented_wing_still_snaps_to_the_main_line(empty_scene: bpy.types.Scene) -> None:
    """A chain the hierarchy does not carry gets its root put on the snapped line."""
    ob = _winged_rig(empty_scene, parented=False)
    line = ("spine.000", f"spine.{N_SPINE - 1:03d}")
    wing_sol = solve(_shot(), ob, line)[1]
    bake(_shot(), ob, line)
    for i, _ in enumerate(_frames(empty_scene)):
        root = SIDE.to_world(wing_sol.dloa_points[i, 0])
        head = ob.matrix_world @ ob.pose.bones["wing.L"].head
        assert (head - Vector(root)).length < TOL


def test_camera_shots_snap_secondary_lines_too(empty_scene: bpy.types.Scene) -> None:
    """Drawn through a camera, the main line is lifted to the body's depth, then cut."""
    cam = front_ortho_camera(empty_scene, 6.0, (1.0, -20.0, 1.0))
    ob = _winged_rig(empty_scene, parented=False)
    shot = _shot()
    # The same path in the camera's normalised frame (frame 6 wide, 3.375 high, centred at x=1).
    w, h = 6.0, 6.0 * 1080 / 1920
    x = np.linspace(-0.5, 3.0, 161)
    world = np.stack([x, 1.0 + 0.4 * np.sin(2.0 * x)], axis=-1)
    framed = Stroke((world - [1.0, 1.0]) / [w, h] + 0.5, times=x)
    shot = dataclasses.replace(shot, base=StcBase(framed, "path"), plane=None, camera="Cam")
    line = ("spine.000", f"spine.{N_SPINE - 1:03d}")
    main, _wing = solve(shot, ob, line)
    view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
    root = np.array(ob.pose.bones["spine.000"].bone.head_local)
    bake(shot, ob, line)
    cut = 0
    for i, _ in enumerate(_frames(empty_scene)):
        lifted = view.unproject_to_plane(main.dloa_points[i], root)
        head = np.array(ob.matrix_world @ ob.pose.bones["wing.L"].head)
        assert abs(head[0] - WING_X) < TOL  # on the wing's plane
        if not lifted[:, 0].min() < WING_X < lifted[:, 0].max():
            continue  # the wing's plane misses the body on this frame
        cut += 1
        seg = lifted[1:] - lifted[:-1]
        x = np.clip(
            np.einsum("ij,ij->i", head - lifted[:-1], seg) / np.einsum("ij,ij->i", seg, seg), 0, 1
        )
        assert np.linalg.norm(lifted[:-1] + x[:, None] * seg - head, axis=1).min() < TOL
    assert cut >= 5
