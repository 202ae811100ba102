"""The version shims behave the same on Blender 4.5 LTS and 5.x."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
import pytest
from rigs import straight_chain
from space_time_sketch.addon.bridge import compat
from space_time_sketch.stc_core.errors import MatchError

IS_45 = bpy.app.version < (5, 0, 0)


def test_gp_collection_makes_gp_v3_objects(empty_scene: bpy.types.Scene) -> None:
    coll = compat.gp_data_collection()
    expected = bpy.data.grease_pencils_v3 if IS_45 else bpy.data.grease_pencils
    assert coll == expected
    gpd = coll.new("G")
    assert isinstance(gpd, compat.gp_data_type())
    assert compat.is_gp_data(gpd)
    ob = bpy.data.objects.new("G", gpd)
    assert ob.type == compat.GP_OBJECT_TYPE
    # It has the v3 API the reader and writer rely on.
    layer = gpd.layers.new("L", set_active=True)
    drawing = layer.frames.new(1).drawing
    drawing.add_strokes([3])
    assert drawing.attributes.domain_size("POINT") == 3


def test_is_gp_data_rejects_other_data(empty_scene: bpy.types.Scene) -> None:
    assert not compat.is_gp_data(bpy.data.meshes.new("M"))
    assert not compat.is_gp_data(None)
    if IS_45:
        # 4.5 still has legacy GP under the old name: not what we support.
        legacy = bpy.data.grease_pencils.new("Legacy")
        assert not compat.is_gp_data(legacy)


def test_ensure_channelbag_creates_once_per_slot(empty_scene: bpy.types.Scene) -> None:
    act = bpy.data.actions.new("A")
    s1 = act.slots.new(id_type="OBJECT", name="One")
    s2 = act.slots.new(id_type="OBJECT", name="Two")
    cb1 = compat.ensure_channelbag(act, s1)
    assert len(act.layers) == 1
    assert len(act.layers[0].strips) == 1
    assert act.layers[0].strips[0].type == "KEYFRAME"
    assert compat.ensure_channelbag(act, s1) == cb1
    cb2 = compat.ensure_channelbag(act, s2)
    assert cb2 != cb1
    assert (cb1.slot, cb2.slot) == (s1, s2)
    assert len(act.layers) == 1
    assert len(act.layers[0].strips[0].channelbags) == 2


def test_new_fcurve_groups(empty_scene: bpy.types.Scene) -> None:
    act = bpy.data.actions.new("A")
    cb = compat.ensure_channelbag(act, act.slots.new(id_type="OBJECT", name="O"))
    a = compat.new_fcurve(cb, 'pose.bones["b"].scale', 0, "b")
    b = compat.new_fcurve(cb, 'pose.bones["b"].scale', 1, "b")
    c = compat.new_fcurve(cb, "location", 2)
    assert a.group.name == b.group.name == "b"
    assert a.group == b.group
    assert c.group is None
    assert len(cb.groups) == 1
    assert [(f.data_path, f.array_index) for f in cb.fcurves] == [
        ('pose.bones["b"].scale', 0),
        ('pose.bones["b"].scale', 1),
        ("location", 2),
    ]


def test_action_fcurves_finds_user_keys(empty_scene: bpy.types.Scene) -> None:
    ob = bpy.data.objects.new("E", None)
    empty_scene.collection.objects.link(ob)
    for f in (1, 5):
        ob.location = (f, 0.0, 0.0)
        ob.keyframe_insert("location", frame=f)
    curves = list(compat.action_fcurves(ob.animation_data.action))
    found = sorted((c.data_path, c.array_index) for c in curves)
    assert found == [("location", i) for i in range(3)]
    x = next(c for c in curves if c.array_index == 0)
    co = np.empty(4, np.float32)
    x.keyframe_points.foreach_get("co", co)
    assert co.tolist() == [1.0, 1.0, 5.0, 5.0]


def test_bone_selection(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=3)
    for b in ob.pose.bones:
        compat.bone_select_set(ob, b.name, False)
    compat.bone_select_set(ob, "bone.001", True)
    assert [compat.bone_select_get(ob, b.name) for b in ob.pose.bones] == [False, True, False]
    # The flag lives where this Blender version keeps it.
    pb = ob.pose.bones["bone.001"]
    assert (pb.bone.select if IS_45 else pb.select) is True
    bpy.ops.object.mode_set(mode="POSE")
    try:
        assert [p.name for p in bpy.context.selected_pose_bones] == ["bone.001"]
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")


def test_bone_selection_unknown_bone(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    with pytest.raises(MatchError, match="no bone named 'ghost'"):
        compat.bone_select_get(ob, "ghost")


def _keyed_object() -> tuple[bpy.types.Object, bpy.types.Action]:
    """An object in the scene with a new action of 50 keys assigned (the depsgraph is
    tagged to re-evaluate it, as after the key writer)."""
    ob = bpy.data.objects.new("Keyed", None)
    bpy.context.scene.collection.objects.link(ob)
    act = bpy.data.actions.new("Keys")
    slot = act.slots.new(id_type="OBJECT", name=ob.name)
    ob.animation_data_create()
    ob.animation_data.action = act
    ob.animation_data.action_slot = slot
    fc = compat.new_fcurve(compat.ensure_channelbag(act, slot), "location", 0)
    fc.keyframe_points.add(50)
    fc.keyframe_points.foreach_set("co", np.c_[np.arange(1, 51), np.arange(50)].ravel())
    fc.update()
    return ob, act


def test_save_copy_writes_the_keys_without_evaluating(
    empty_scene: bpy.types.Scene, tmp_path: Path
) -> None:
    """The copy holds the assigned action and its keys; up to 5.0 saving it evaluates no
    depsgraph (no evaluated copy of the keys: what made a save need as much memory
    again as the keys, issue 15), while ``bpy.ops`` saving does."""
    evaluations: list[int] = []

    def count(*_args: object) -> None:
        evaluations.append(1)

    bpy.app.handlers.depsgraph_update_post.append(count)
    try:
        _keyed_object()
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp_path / "ops.blend"), copy=True)
        assert evaluations, "bpy.ops saving evaluates the tagged depsgraph"
        evaluations.clear()
        ob, act = _keyed_object()
        out = tmp_path / "copy.blend"
        compat.save_copy(str(out))
        from _bpy import ops as _ops  # lazy: only to know which entry point exists

        if hasattr(_ops, "call"):
            assert evaluations == []
    finally:
        bpy.app.handlers.depsgraph_update_post.remove(count)
    with bpy.data.libraries.load(str(out)) as (src, dst):
        assert ob.name in src.objects and act.name in src.actions
        dst.actions = [act.name]
    loaded = dst.actions[0]
    assert loaded is not None and loaded != act  # appended from the file
    curves = list(compat.action_fcurves(loaded))
    assert len(curves) == 1 and len(curves[0].keyframe_points) == 50
    assert curves[0].keyframe_points[49].co[1] == pytest.approx(49.0, abs=1e-6)
