"""The key writer: keys evaluate back, the user's animation survives, bad input is refused."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from rigs import midroot_rig, rigify_metarig, straight_chain
from space_time_sketch.addon.bridge import compat
from space_time_sketch.addon.bridge.keys import (
    BINDING_KEY,
    MARKER_KEY,
    PREVIOUS_TRACK_PREFIX,
    write_pose_action,
)
from space_time_sketch.addon.errors import KeyWriteError

TOL = 1e-5


def _random_keys(
    rng: np.random.Generator, n_frames: int, n_bones: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    frames = np.arange(1, n_frames + 1, dtype=np.float64)
    q = rng.normal(size=(n_frames, n_bones, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    q[..., 0] = np.abs(q[..., 0])  # keep w >= 0 so neighbouring keys interpolate sensibly
    s = rng.uniform(0.5, 1.5, size=(n_frames, n_bones, 3))
    return frames, q, s


def _evaluate(ob: bpy.types.Object, names: list[str], frame: int, subframe: float = 0.0) -> Any:
    bpy.context.scene.frame_set(frame, subframe=subframe)
    q = np.array([tuple(ob.pose.bones[n].rotation_quaternion) for n in names])
    s = np.array([tuple(ob.pose.bones[n].scale) for n in names])
    return q, s


def _snapshot(action: bpy.types.Action) -> dict[tuple[str, int], np.ndarray]:
    """Every keyframe's co, handles and interpolation, per F-Curve."""
    out: dict[tuple[str, int], np.ndarray] = {}
    for fc in compat.action_fcurves(action):
        n = len(fc.keyframe_points)
        arrs = []
        for prop in ("co", "handle_left", "handle_right"):
            a = np.empty(2 * n, dtype=np.float32)
            fc.keyframe_points.foreach_get(prop, a)
            arrs.append(a)
        interp = np.empty(n, dtype=np.int32)
        fc.keyframe_points.foreach_get("interpolation", interp)
        arrs.append(interp.astype(np.float32))
        out[(fc.data_path, fc.array_index)] = np.concatenate(arrs)
    return out


def _existing_action(ob: bpy.types.Object, names: list[str]) -> bpy.types.Action:
    """An action made the way a user makes one: keyframe_insert on pose bones."""
    for f, angle in ((1, 0.0), (10, 0.7), (20, -0.3)):
        for n in names:
            pb = ob.pose.bones[n]
            if pb.rotation_mode == "QUATERNION":
                pb.rotation_quaternion = (np.cos(angle), np.sin(angle), 0.0, 0.0)
                pb.keyframe_insert("rotation_quaternion", frame=f)
            else:
                pb.rotation_euler = (angle, 0.5 * angle, 0.0)
                pb.keyframe_insert("rotation_euler", frame=f)
            pb.location = (0.0, angle, 0.0)
            pb.keyframe_insert("location", frame=f)
    act = ob.animation_data.action
    assert act is not None
    return act


def test_keys_evaluate_back(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene)
    names = [b.name for b in ob.pose.bones]
    rng = np.random.default_rng(7)
    frames, q, s = _random_keys(rng, 12, len(names))
    write_pose_action(ob, names, frames, q, s)
    for k, f in enumerate(frames.astype(int)):
        got_q, got_s = _evaluate(ob, names, int(f))
        np.testing.assert_allclose(got_q, q[k], atol=TOL)
        np.testing.assert_allclose(got_s, s[k], atol=TOL)


def test_keys_interpolate_linearly(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=3)
    names = [b.name for b in ob.pose.bones]
    frames, q, s = _random_keys(np.random.default_rng(3), 4, len(names))
    write_pose_action(ob, names, frames, q, s)
    # Channels are interpolated independently, so half-way is the plain average.
    got_q, got_s = _evaluate(ob, names, 2, subframe=0.5)
    np.testing.assert_allclose(got_q, 0.5 * (q[1] + q[2]), atol=TOL)
    np.testing.assert_allclose(got_s, 0.5 * (s[1] + s[2]), atol=TOL)


def test_action_structure(empty_scene: bpy.types.Scene) -> None:
    ob = midroot_rig(empty_scene)
    names = ["root", "fwd.002", "side.L"]
    frames, q, s = _random_keys(np.random.default_rng(1), 5, len(names))
    act = write_pose_action(ob, names, frames, q, s, binding="sketch-1")
    ad = ob.animation_data
    assert ad.action == act
    assert len(act.slots) == 1
    assert act.slots[0].target_id_type == "OBJECT"
    assert ad.action_slot == act.slots[0]
    assert act[MARKER_KEY] == 1
    assert act[BINDING_KEY] == "sketch-1"
    curves = list(compat.action_fcurves(act))
    assert len(curves) == 7 * len(names)
    seen = {(fc.data_path, fc.array_index): fc for fc in curves}
    for n in names:
        for prop, count in (("rotation_quaternion", 4), ("scale", 3)):
            for i in range(count):
                fc = seen[(f'pose.bones["{n}"].{prop}', i)]
                assert fc.group is not None
                assert fc.group.name == n
                assert len(fc.keyframe_points) == len(frames)
                assert {k.interpolation for k in fc.keyframe_points} == {"LINEAR"}


def test_no_scales_writes_rotation_only(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    names = [b.name for b in ob.pose.bones]
    frames, q, _ = _random_keys(np.random.default_rng(2), 3, 2)
    act = write_pose_action(ob, names, frames, q, None)
    paths = {fc.data_path for fc in compat.action_fcurves(act)}
    assert paths == {f'pose.bones["{n}"].rotation_quaternion' for n in names}


def test_existing_action_kept_unchanged(empty_scene: bpy.types.Scene) -> None:
    ob = rigify_metarig(empty_scene, "cat")
    user_bones = [pb.name for pb in ob.pose.bones][:6]
    old = _existing_action(ob, user_bones)
    old_slot = ob.animation_data.action_slot
    old_name = old.name
    before = _snapshot(old)
    assert before, "the user's action must have keys for this test to mean anything"

    keyed = [pb.name for pb in ob.pose.bones][3:9]
    frames, q, s = _random_keys(np.random.default_rng(5), 8, len(keyed))
    act = write_pose_action(ob, keyed, frames, q, s)

    assert act != old
    assert bpy.data.actions.get(old_name) == old
    assert old.use_fake_user
    after = _snapshot(old)
    assert after.keys() == before.keys()
    for key, arr in before.items():
        np.testing.assert_array_equal(after[key], arr, err_msg=str(key))
    assert not is_marked(old)
    tracks = [t for t in ob.animation_data.nla_tracks if t.name == PREVIOUS_TRACK_PREFIX + old_name]
    assert len(tracks) == 1
    assert tracks[0].mute
    (strip,) = tracks[0].strips
    assert strip.action == old
    assert strip.action_slot == old_slot


def is_marked(action: bpy.types.Action) -> bool:
    return MARKER_KEY in action


def test_rotation_mode_only_on_keyed_bones(empty_scene: bpy.types.Scene) -> None:
    ob = rigify_metarig(empty_scene, "basic_quadruped")
    modes = {pb.name: pb.rotation_mode for pb in ob.pose.bones}
    euler = [n for n, m in modes.items() if m != "QUATERNION"]
    assert len(euler) >= 2, "the metarig should have non-quaternion bones"
    keyed = [euler[0], next(n for n, m in modes.items() if m == "QUATERNION")]
    frames, q, s = _random_keys(np.random.default_rng(4), 3, 2)
    write_pose_action(ob, keyed, frames, q, s)
    for pb in ob.pose.bones:
        expected = "QUATERNION" if pb.name in keyed else modes[pb.name]
        assert pb.rotation_mode == expected, pb.name


def test_rewrite_same_binding_replaces_in_place(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=4)
    names = [b.name for b in ob.pose.bones]
    rng = np.random.default_rng(11)
    frames, q, s = _random_keys(rng, 6, 4)
    first = write_pose_action(ob, names, frames, q, s, binding="a")
    n_actions = len(bpy.data.actions)
    frames2, q2, s2 = _random_keys(rng, 9, 4)
    second = write_pose_action(ob, names, frames2, q2, s2, binding="a")
    assert second == first
    assert len(bpy.data.actions) == n_actions
    assert len(ob.animation_data.nla_tracks) == 0
    assert len(list(compat.action_fcurves(second))) == 7 * 4
    for k in (0, 8):
        got_q, got_s = _evaluate(ob, names, int(frames2[k]))
        np.testing.assert_allclose(got_q, q2[k], atol=TOL)
        np.testing.assert_allclose(got_s, s2[k], atol=TOL)


def test_other_binding_or_replace_false_keeps_ours(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    names = [b.name for b in ob.pose.bones]
    frames, q, s = _random_keys(np.random.default_rng(12), 3, 2)
    a = write_pose_action(ob, names, frames, q, s, binding="a")
    b = write_pose_action(ob, names, frames, q, s, binding="b")
    c = write_pose_action(ob, names, frames, q, s, binding="b", replace=False)
    assert len({a, b, c}) == 3
    kept = [t.strips[0].action for t in ob.animation_data.nla_tracks]
    assert kept == [a, b]
    assert all(t.mute for t in ob.animation_data.nla_tracks)


def test_replace_true_refuses_foreign_action(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    names = [b.name for b in ob.pose.bones]
    old = _existing_action(ob, names)
    before = _snapshot(old)
    n_actions = len(bpy.data.actions)
    frames, q, s = _random_keys(np.random.default_rng(13), 3, 2)
    with pytest.raises(KeyWriteError, match="refusing to replace"):
        write_pose_action(ob, names, frames, q, s, replace=True)
    assert ob.animation_data.action == old
    assert len(bpy.data.actions) == n_actions
    assert len(ob.animation_data.nla_tracks) == 0
    assert _snapshot(old).keys() == before.keys()


def _linked_action(tmp_path: Path) -> bpy.types.Action:
    lib_act = bpy.data.actions.new("LibAction")
    lib_path = tmp_path / "lib.blend"
    bpy.data.libraries.write(str(lib_path), {lib_act}, fake_user=True)
    bpy.data.actions.remove(lib_act)
    with bpy.data.libraries.load(str(lib_path), link=True) as (_src, dst):
        dst.actions = ["LibAction"]
    linked = dst.actions[0]
    assert linked.library is not None
    return linked


def test_linked_action_refused_without_change(empty_scene: bpy.types.Scene, tmp_path: Path) -> None:
    ob = straight_chain(empty_scene, n=2)
    linked = _linked_action(tmp_path)
    ob.animation_data_create()
    ob.animation_data.action = linked
    n_actions = len(bpy.data.actions)
    frames, q, s = _random_keys(np.random.default_rng(14), 3, 2)
    with pytest.raises(KeyWriteError, match="LibAction"):
        write_pose_action(ob, [b.name for b in ob.pose.bones], frames, q, s)
    assert ob.animation_data.action == linked
    assert len(ob.animation_data.nla_tracks) == 0
    assert len(bpy.data.actions) == n_actions


def test_linked_object_refused(empty_scene: bpy.types.Scene, tmp_path: Path) -> None:
    ob = straight_chain(empty_scene, n=2, name="LibRig")
    lib_path = tmp_path / "rig.blend"
    bpy.data.libraries.write(str(lib_path), {ob}, fake_user=True)
    bpy.data.objects.remove(ob)
    with bpy.data.libraries.load(str(lib_path), link=True) as (_src, dst):
        dst.objects = ["LibRig"]
    linked = dst.objects[0]
    empty_scene.collection.objects.link(linked)
    n_actions = len(bpy.data.actions)
    frames, q, s = _random_keys(np.random.default_rng(15), 3, 2)
    with pytest.raises(KeyWriteError, match="LibRig"):
        write_pose_action(linked, [b.name for b in linked.pose.bones], frames, q, s)
    assert len(bpy.data.actions) == n_actions


_Q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 2, 1))
_S = np.ones((3, 2, 3))
_F = np.array([1.0, 2.0, 3.0])
_NAN_Q = _Q.copy()
_NAN_Q[1, 0, 2] = np.nan

BAD_INPUTS = [
    # (bones, frames, rotations, scales, message)
    (["bone.000", "bone.001"], _F[:2], _Q, _S, r"rotations must have shape"),
    (["bone.000", "bone.001"], _F, _Q[:, :1], _S, r"rotations must have shape"),
    (["bone.000", "bone.001"], _F, _Q, _S[..., :2], r"scales must have shape"),
    (["bone.000", "bone.001"], _F, _NAN_Q, _S, r"rotations: non-finite value at frame index 1"),
    (["bone.000", "bone.001"], np.array([1.0, 3.0, 3.0]), _Q, _S, r"increase strictly"),
    (["bone.000", "bone.001"], np.zeros((0,)), _Q[:0], _S[:0], r"non-empty"),
    (["bone.000", "nope"], _F, _Q, _S, r"no pose bone named 'nope'"),
    (["bone.000", "bone.000"], _F, _Q, _S, r"listed twice"),
    ([], _F, _Q[:, :0], _S[:, :0], r"no bones"),
    (["bone.000", "bone.001"], [[1.0, "x"]], _Q, _S, r"not numbers"),
]


@pytest.mark.parametrize(("bones", "frames", "rots", "scales", "message"), BAD_INPUTS)
def test_bad_input_refused_without_change(
    empty_scene: bpy.types.Scene,
    bones: list[str],
    frames: Any,
    rots: Any,
    scales: Any,
    message: str,
) -> None:
    ob = straight_chain(empty_scene, n=2)
    with pytest.raises(KeyWriteError, match=message):
        write_pose_action(ob, bones, frames, rots, scales)
    assert len(bpy.data.actions) == 0
    assert ob.animation_data is None


def test_not_an_armature(empty_scene: bpy.types.Scene) -> None:
    ob = bpy.data.objects.new("JustAnEmpty", None)
    empty_scene.collection.objects.link(ob)
    with pytest.raises(KeyWriteError, match="JustAnEmpty"):
        write_pose_action(ob, ["a"], _F, _Q[:, :1], None)


def test_kept_action_plays_at_its_own_frames(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    pb = ob.pose.bones[0]
    pb.keyframe_insert("location", frame=-3.5)
    pb.location = (1.0, 0.0, 0.0)
    pb.keyframe_insert("location", frame=7.0)
    old = ob.animation_data.action
    write_pose_action(ob, [b.name for b in ob.pose.bones], _F, _Q, _S)
    (strip,) = ob.animation_data.nla_tracks[0].strips
    assert (strip.frame_start, strip.frame_end) == tuple(old.frame_range) == (-3.5, 7.0)
    assert (strip.action_frame_start, strip.action_frame_end) == (-3.5, 7.0)


def test_bone_names_needing_escapes(empty_scene: bpy.types.Scene) -> None:
    ob = straight_chain(empty_scene, n=2)
    ob.data.bones[0].name = 'odd "name" \\ here'
    names = [b.name for b in ob.pose.bones]
    frames, q, s = _random_keys(np.random.default_rng(21), 3, 2)
    write_pose_action(ob, names, frames, q, s)
    got_q, got_s = _evaluate(ob, names, 2)
    np.testing.assert_allclose(got_q, q[1], atol=TOL)
    np.testing.assert_allclose(got_s, s[1], atol=TOL)


def test_shared_stc_action_is_not_rewritten(empty_scene: bpy.types.Scene) -> None:
    a = straight_chain(empty_scene, n=2, name="A")
    b = straight_chain(empty_scene, n=2, name="B")
    names = [pb.name for pb in a.pose.bones]
    frames, q, s = _random_keys(np.random.default_rng(22), 3, 2)
    shared = write_pose_action(a, names, frames, q, s, binding="x")
    b.animation_data_create()
    b.animation_data.action = shared
    b.animation_data.action_slot = shared.slots[0]
    before = _snapshot(shared)
    new = write_pose_action(a, names, frames, q[::-1].copy(), s, binding="x")
    assert new != shared
    assert b.animation_data.action == shared
    after = _snapshot(shared)
    for key, arr in before.items():
        np.testing.assert_array_equal(after[key], arr)
