"""In the panel too, a secondary line hanging off the posed main line follows its own DLOA.

The interactive solve matches a wing parented to the spine on top of the
spine's posed matrices per frame (paper §7.1), as the converter does; read
back from the depsgraph after baking.
"""

from __future__ import annotations

import bpy
import numpy as np
from space_time_sketch.addon.sketch import cache, pickup, shots
from space_time_sketch.addon.sketch.canvas import secondary_canvas
from test_ui_support import arc_stroke_2d, ctx, draw_into_shot, draw_stroke, scene_with_rig

ANGLE_TOL = np.radians(0.5)


def _add_wing(arm: bpy.types.Object) -> None:
    """A two-bone wing along +Y off bone.003 (z in [0.75, 1.0]) of the test chain."""
    with ctx(bpy.context.scene, arm):
        bpy.ops.object.mode_set(mode="EDIT")
        ebones = arm.data.edit_bones
        wing = ebones.new("wing")
        wing.head, wing.tail = (0.0, 0.05, 0.9), (0.0, 0.45, 0.9)
        wing.parent = ebones["bone.003"]
        tip = ebones.new("wing_tip")
        tip.head, tip.tail = (0.0, 0.45, 0.9), (0.0, 0.85, 0.9)
        tip.parent, tip.use_connect = wing, True
        bpy.ops.object.mode_set(mode="OBJECT")


def test_panel_wing_on_the_posed_spine_follows_its_dloa(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    _add_wing(arm)
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = "bone.000", "bone.007"
    with ctx(scene, arm):
        bpy.ops.stc.new_shot(view="CAMERA")
    shot = shots.active_shot(scene)
    draw_into_shot(scene, shot, *arc_stroke_2d())
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}, shot.status
    with ctx(scene, arm):
        assert bpy.ops.stc.add_secondary(
            axis="RIGHT", armature=arm.name, from_bone="wing", to_bone="wing_tip"
        ) == {"FINISHED"}
    sec = shot.secondaries[-1]
    canvas = secondary_canvas(shot, sec)
    o, u, v = (np.array(x) for x in (sec.plane_origin, sec.plane_u, sec.plane_v))
    out = np.sign(u[1])  # the plane's u along the wing (world ±Y)
    for frame, lift in ((1, 0.3), (48, -0.3)):
        scene.frame_set(frame)
        w = np.linspace(0.0, 1.0, 30)
        pts = np.c_[out * 0.8 * w, 0.9 - o[2] + lift * w * w]
        draw_stroke(scene, canvas.sketch, pts, np.arange(30) / 120.0, canvas.view, sec.plane_origin)
        pickup.pick_up_stroke(scene, shot, "secondary", check=False)
    with ctx(scene):
        assert bpy.ops.stc.bake() == {"FINISHED"}, shot.status
    entry = cache.cached(scene, shot)
    assert entry is not None, shot.status
    side = entry.solutions[1]
    spine = arm.pose.bones["bone.003"]
    turned = 0.0
    for i, frame in enumerate(range(scene.frame_start, scene.frame_end + 1)):
        scene.frame_set(frame)
        turned = max(turned, float(np.arccos(np.clip(spine.y_axis[2], -1.0, 1.0))))
        pts = side.dloa_points[i]
        s = side.match.s_values
        joints = np.stack([np.interp(s, side.s_grid, pts[:, c]) for c in range(2)], axis=-1)
        for k, name in enumerate(("wing", "wing_tip")):
            pb = arm.pose.bones[name]
            d = np.array(arm.matrix_world @ pb.tail) - np.array(arm.matrix_world @ pb.head)
            image = np.array([d @ u, d @ v])
            seg = joints[k + 1] - joints[k]
            cross = image[0] * seg[1] - image[1] * seg[0]
            assert abs(np.arctan2(cross, image @ seg)) < ANGLE_TOL, (frame, name)
    assert turned > np.radians(10.0)  # the spine really turned under the wing
