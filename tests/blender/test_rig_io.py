"""The rest pose read in bulk equals what Blender reports bone by bone."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from rigs import ALL_RIG_NAMES, INHERIT_SCALE_MODES, make_rig, straight_chain
from space_time_sketch.addon.bridge.rig_io import _topological_order, rest_pose_from_armature
from space_time_sketch.stc_core.errors import MatchError


def _vary_bone_flags(ob: bpy.types.Object) -> None:
    """Give the bones every inherit_scale mode and some inherit_rotation=False."""
    for i, b in enumerate(ob.data.bones):
        b.inherit_scale = INHERIT_SCALE_MODES[i % len(INHERIT_SCALE_MODES)]
        b.use_inherit_rotation = i % 5 != 3
    ob.location = (1.0, -2.0, 0.5)
    ob.rotation_euler = (0.3, -0.2, 1.2)
    ob.scale = (1.5, 1.5, 1.5)
    bpy.context.view_layer.update()


@pytest.mark.parametrize("rig", ALL_RIG_NAMES)
def test_rest_pose_matches_per_bone_reads(empty_scene: bpy.types.Scene, rig: str) -> None:
    ob = make_rig(empty_scene, rig)
    _vary_bone_flags(ob)
    rest = rest_pose_from_armature(ob)
    bones = ob.data.bones
    assert len(rest.names) == len(bones)
    assert set(rest.names) == {b.name for b in bones}
    for i, name in enumerate(rest.names):
        b = bones[name]
        p = rest.parents[i]
        assert (p < 0) == (b.parent is None), name
        if p >= 0:
            assert rest.names[p] == b.parent.name
            assert p < i
        np.testing.assert_allclose(rest.heads[i], tuple(b.head_local), atol=1e-6)
        np.testing.assert_allclose(rest.tails[i], tuple(b.tail_local), atol=1e-6)
        np.testing.assert_allclose(rest.matrices[i], np.array(b.matrix_local), atol=1e-6)
        assert rest.connected[i] == b.use_connect
        assert rest.inherit_scale[i] == b.inherit_scale
        assert rest.inherit_rotation[i] == b.use_inherit_rotation
    np.testing.assert_allclose(rest.world, np.array(ob.matrix_world), atol=1e-6)
    assert rest.parents.dtype == np.int64
    assert set(rest.inherit_scale) == set(INHERIT_SCALE_MODES)
    assert not rest.inherit_rotation.all()


def test_edit_mode_changes_are_read(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=3)
    bpy.ops.object.mode_set(mode="EDIT")
    ob.data.edit_bones["bone.002"].tail = (0.4, 0.0, 1.0)
    rest = rest_pose_from_armature(ob)
    bpy.ops.object.mode_set(mode="OBJECT")
    np.testing.assert_allclose(rest.tails[rest.index("bone.002")], (0.4, 0.0, 1.0), atol=1e-6)


@pytest.mark.parametrize(
    "parents",
    [[-1, 0, 1, 2], [2, -1, 1, 0], [3, 3, -1, 2, 0, 4], [-1, -1, 0, 1], [1, 2, 3, -1]],
)
def test_topological_order_puts_parents_first(parents: list[int]) -> None:
    p = np.array(parents, dtype=np.int64)
    order = _topological_order(p)
    assert sorted(order.tolist()) == list(range(len(parents)))
    pos = {int(b): k for k, b in enumerate(order)}
    for child, parent in enumerate(parents):
        if parent >= 0:
            assert pos[parent] < pos[child]


def test_not_an_armature(empty_scene: bpy.types.Scene) -> None:
    mesh = bpy.data.objects.new("Cube", bpy.data.meshes.new("Cube"))
    empty_scene.collection.objects.link(mesh)
    with pytest.raises(MatchError, match="'Cube' is not an armature"):
        rest_pose_from_armature(mesh)


def test_no_object() -> None:
    with pytest.raises(MatchError, match="no armature"):
        rest_pose_from_armature(None)  # type: ignore[arg-type]


def test_armature_without_bones(empty_scene: bpy.types.Scene) -> None:
    ob = bpy.data.objects.new("Bare", bpy.data.armatures.new("Bare"))
    empty_scene.collection.objects.link(ob)
    with pytest.raises(MatchError, match="'Bare' has no bones"):
        rest_pose_from_armature(ob)
