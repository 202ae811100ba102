"""What the keys look like in Blender: only the bones that need them, sparse Bézier keys,
NLA-strip output and library-override rigs — each checked through the depsgraph.

A Rigify cat metarig (a rig nobody here made) gets a path-following stroke along its
tail and spine; every bone's head and tail is read from the evaluated object on every
frame and compared between outputs.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import bpy
import numpy as np
import pytest
from rigs import rigify_metarig
from space_time_sketch.addon.batch import api
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file
from space_time_sketch.addon.bridge import compat, keys, rig_io
from space_time_sketch.addon.errors import ConvertError, KeyWriteError
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.solve import SPARSE_TOLERANCE

LINE = ("tail.004", "spine.006")
FRAMES = (1, 60)
#: Two writes of the same keys play the same motion up to float32 rounding.
SAME_MOTION = 1e-5
#: A Combine strip's quaternions go through Blender's quaternion power (an acos in
#: float32: ~3e-4 rad near the identity), so its motion matches to ~1e-4 of the length.
SAME_MOTION_COMBINE = 2e-4


def _stroke_file(tmp: Path, body_length: float) -> Path:
    rng = np.random.default_rng(0)
    n = 240
    u = np.linspace(0.0, 1.0, n)
    w = u + 0.08 * np.sin(2 * math.pi * u)
    pts = np.c_[2.5 * body_length * w, 0.3 * body_length * np.sin(2 * math.pi * w)]
    pts += rng.normal(0.0, body_length * 5e-4, (n, 2))
    t = np.cumsum(np.r_[0.0, rng.uniform(0.006, 0.012, n - 1)])
    data = {
        "format": "stc-stroke",
        "version": 1,
        # Rigify animals face -Y: the side view, head towards -Y.
        "plane": {"origin": [0.0, 0.0, 0.0], "u": [0.0, -1.0, 0.0], "v": [0.0, 0.0, 1.0]},
        "fps": 24,
        "strokes": [{"points": pts.tolist(), "t": t.tolist(), "role": "stc", "name": "stc"}],
    }
    path = tmp / "path.json"
    path.write_text(json.dumps(data))
    return path


def _cat(name: str = "metarig_cat") -> bpy.types.Object:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = rigify_metarig(bpy.context.scene, "cat")
    ob.name = name
    return ob


def _body_length(ob: bpy.types.Object) -> float:
    """The body line's rest length (the cat's object transform is the identity)."""
    rest = rig_io.rest_pose_from_armature(ob)
    return float(rest.lengths[list(body_line_path(rest, *LINE).bones)].sum())


@pytest.fixture
def stroke(tmp_path: Path) -> Path:
    return _stroke_file(tmp_path, _body_length(_cat()))


def _evaluated_joints(ob: bpy.types.Object) -> np.ndarray:
    """World heads and tails of every bone on every frame, from the evaluated object."""
    scene = bpy.context.scene
    out = []
    for f in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(f)
        ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mw = np.array(ev.matrix_world)
        pts = [
            np.r_[np.array(getattr(pb, e)), 1.0] for pb in ev.pose.bones for e in ("head", "tail")
        ]
        out.append((np.array(pts) @ mw.T)[:, :3])
    return np.array(out)


def _curves(act: bpy.types.Action) -> list:
    return list(compat.action_fcurves(act))


def _n_keys(act: bpy.types.Action) -> int:
    return sum(len(fc.keyframe_points) for fc in _curves(act))


def _bone_of(path: str) -> str:
    return path.split('"')[1]


# -- key only what is needed -----------------------------------------------------------------


def test_only_line_bones_and_their_compensation_are_keyed(stroke: Path) -> None:
    ob = _cat()
    sol = api.solve(stroke, ob, LINE, frames=FRAMES)[0]
    line = set(sol.body_line.names)
    act = api.bake(stroke, ob, LINE, frames=FRAMES)
    by_bone: dict[str, set[str]] = {}
    for fc in _curves(act):
        by_bone.setdefault(_bone_of(fc.data_path), set()).add(fc.data_path.rsplit(".", 1)[1])
    assert line <= set(by_bone)
    for name, props in by_bone.items():
        if name in line:
            assert {"rotation_quaternion", "scale"} <= props, name
        else:
            # Off the line only the scale that keeps a bone's length is keyed, below the line.
            assert props == {"scale"}, (name, props)
            assert any(p.name in line for p in ob.data.bones[name].parent_recursive), name
    # A bone is keyed off the line exactly when the stretch would change its length.
    for name in {b.name for b in ob.data.bones} - line:
        b = list(sol.match.bone_names).index(name)
        changed = float(np.max(np.abs(sol.match.scales[:, b] - 1.0))) > 1e-6
        assert (name in by_bone) == changed, name
    assert any(name not in by_bone for name in ob.pose.bones)


def test_rigid_bones_leave_the_rest_of_the_rig_unkeyed(stroke: Path) -> None:
    ob = _cat()
    sol = api.solve(stroke, ob, LINE, frames=FRAMES, stretch=False)[0]
    act = api.bake(stroke, ob, LINE, frames=FRAMES, stretch=False)
    keyed = {_bone_of(fc.data_path) for fc in _curves(act)}
    assert keyed == set(sol.body_line.names)
    assert len(ob.pose.bones) - len(keyed) > 100


# -- sparse keys -----------------------------------------------------------------------------


def test_sparse_keys_play_within_tolerance_of_every_frame(stroke: Path) -> None:
    ob = _cat()
    length = _body_length(ob)
    dense = api.bake(stroke, ob, LINE, frames=FRAMES)
    n_dense = _n_keys(dense)
    dense_paths = {fc.data_path for fc in _curves(dense)}
    want = _evaluated_joints(ob)
    ob = _cat()
    sparse = api.bake(stroke, ob, LINE, frames=FRAMES, key_mode="sparse")
    got = _evaluated_joints(ob)
    n_sparse = _n_keys(sparse)
    worst = float(np.max(np.linalg.norm(got - want, axis=-1)))
    print(
        f"sparse keys: {n_sparse} vs {n_dense} ({n_dense / n_sparse:.1f}x fewer), "
        f"worst joint {100 * worst / length:.3f} % of body length"
    )
    assert worst <= SPARSE_TOLERANCE * length
    assert n_sparse * 1.5 <= n_dense
    # Ordinary Bézier keys with aligned handles, as the graph editor makes them.
    assert {fc.data_path for fc in _curves(sparse)} == dense_paths
    for fc in _curves(sparse):
        n = len(fc.keyframe_points)
        for prop in ("handle_left_type", "handle_right_type", "interpolation"):
            vals = {getattr(k, prop) for k in fc.keyframe_points}
            assert vals == ({"BEZIER"} if prop == "interpolation" else {"ALIGNED"}), prop
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        assert np.all(np.diff(co[0::2]) > 0)


def test_sparse_rotations_stay_sign_continuous(stroke: Path) -> None:
    ob = _cat()
    api.bake(stroke, ob, LINE, frames=FRAMES, key_mode="sparse")
    sol = api.solve(stroke, ob, LINE, frames=FRAMES)[0]
    scene = bpy.context.scene
    q = []
    for f in range(FRAMES[0], FRAMES[1] + 1):
        scene.frame_set(f)
        q.append([tuple(ob.pose.bones[n].rotation_quaternion) for n in sol.body_line.names])
    qa = np.array(q)
    dots = np.einsum("fbc,fbc->fb", qa[1:], qa[:-1])
    assert np.all(dots > 0.99)


# -- NLA output ------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("output", "blend", "tol"),
    [("nla-replace", "REPLACE", SAME_MOTION), ("nla-combine", "COMBINE", SAME_MOTION_COMBINE)],
)
def test_nla_strip_plays_the_same_motion(stroke: Path, output: str, blend: str, tol: float) -> None:
    ob = _cat()
    length = _body_length(ob)
    api.bake(stroke, ob, LINE, frames=FRAMES)
    want = _evaluated_joints(ob)
    ob = _cat()
    act = api.bake(stroke, ob, LINE, frames=FRAMES, output=output)
    ad = ob.animation_data
    assert ad.action is None  # the active action is left as it was
    (track,) = ad.nla_tracks
    assert track.name == f"{keys.NLA_TRACK_PREFIX}{LINE[0]}:{LINE[1]}"
    (strip,) = track.strips
    assert strip.action == act and strip.blend_type == blend
    assert keys.is_stc_action(act)
    got = _evaluated_joints(ob)
    assert float(np.max(np.linalg.norm(got - want, axis=-1))) <= tol * length
    # Baking again replaces our strip rather than piling up tracks and actions.
    n_actions = len(bpy.data.actions)
    again = api.bake(stroke, ob, LINE, frames=FRAMES, output=output)
    assert len(ad.nla_tracks) == 1 and len(ad.nla_tracks[0].strips) == 1
    assert ad.nla_tracks[0].strips[0].action == again
    assert len(bpy.data.actions) == n_actions


def test_nla_output_keeps_the_users_active_action(stroke: Path) -> None:
    ob = _cat()
    pb = ob.pose.bones["thigh.L"]
    pb.keyframe_insert("location", frame=1)
    user = ob.animation_data.action
    api.bake(stroke, ob, LINE, frames=FRAMES, output="nla-combine")
    assert ob.animation_data.action == user
    assert [t.mute for t in ob.animation_data.nla_tracks] == [False]


# -- library overrides -----------------------------------------------------------------------


def _override_file(tmp: Path, editable: bool) -> bpy.types.Object:
    ob = _cat("CatRig")
    col = bpy.data.collections.new("Character")
    bpy.context.scene.collection.children.link(col)
    col.objects.link(ob)
    bpy.context.scene.collection.objects.unlink(ob)
    ob.pose.bones["thigh.L"].keyframe_insert("location", frame=1)
    ob.animation_data.action.name = "LibAction"
    lib = tmp / "character.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(lib), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(lib), link=True) as (_src, dst):
        dst.collections = ["Character"]
    bpy.context.scene.collection.children.link(dst.collections[0])
    dst.collections[0].override_hierarchy_create(
        bpy.context.scene, bpy.context.view_layer, do_fully_editable=editable
    )
    ov = next(o for o in bpy.data.objects if o.type == "ARMATURE" and o.library is None)
    assert ov.override_library is not None
    return ov


def test_library_override_rig_converts(stroke: Path, tmp_path: Path) -> None:
    ob = _cat()
    length = _body_length(ob)
    api.bake(stroke, ob, LINE, frames=FRAMES)
    want = _evaluated_joints(ob)

    ov = _override_file(tmp_path, editable=True)
    linked = ov.animation_data.action
    assert linked.library is not None
    act = api.bake(stroke, ov, LINE, frames=FRAMES)
    assert act.library is None and keys.is_stc_action(act)
    assert ov.animation_data.action == act
    # The library's action is kept where Blender shows animation, muted.
    (track,) = ov.animation_data.nla_tracks
    assert track.mute and track.strips[0].action == linked
    out = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(out), check_existing=False)
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    ov = next(o for o in bpy.data.objects if o.type == "ARMATURE" and o.library is None)
    assert keys.is_stc_action(ov.animation_data.action)
    got = _evaluated_joints(ov)
    assert float(np.max(np.linalg.norm(got - want, axis=-1))) <= SAME_MOTION * length


def test_convert_file_drives_the_override_of_a_linked_rig(stroke: Path, tmp_path: Path) -> None:
    ov = _override_file(tmp_path, editable=True)
    name = ov.name
    shot = tmp_path / "shot_file.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot), check_existing=False)
    out = tmp_path / "out.blend"
    # No --armature: the linked original behind the override is not a second candidate.
    result = convert_file(stroke, out, ConvertOptions(rig=shot, line=LINE, frames=FRAMES))
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    (ov,) = [o for o in bpy.data.objects if o.name == name and o.library is None]
    assert ov.override_library is not None
    assert keys.is_stc_action(ov.animation_data.action)
    assert result.keys == _n_keys(ov.animation_data.action)


def test_system_override_refused_without_change(stroke: Path, tmp_path: Path) -> None:
    ov = _override_file(tmp_path, editable=False)
    # What the Outliner's "Clear Editable" does: the override becomes a system one.
    ov.override_library.is_system_override = True
    before = (ov.animation_data.action, len(ov.animation_data.nla_tracks), len(bpy.data.actions))
    with pytest.raises(KeyWriteError, match="system library override"):
        api.bake(stroke, ov, LINE, frames=FRAMES)
    after = (ov.animation_data.action, len(ov.animation_data.nla_tracks), len(bpy.data.actions))
    assert after == before


# -- through files ---------------------------------------------------------------------------


def test_convert_file_sparse_to_nla(stroke: Path, tmp_path: Path) -> None:
    ob = _cat("CatRig")
    rig = tmp_path / "cat.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(rig), check_existing=False)
    del ob
    out = tmp_path / "out.blend"
    opts = ConvertOptions(
        rig=rig, line=LINE, frames=FRAMES, key_mode="sparse", output_as="nla-combine"
    )
    result = convert_file(stroke, out, opts)
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    ad = bpy.data.objects["CatRig"].animation_data
    (strip,) = ad.nla_tracks[0].strips
    assert strip.blend_type == "COMBINE"
    assert result.keys == _n_keys(strip.action)
    assert result.keys * 1.5 <= len(result.bones) * 7 * (FRAMES[1] - FRAMES[0] + 1)


@pytest.mark.parametrize(
    ("field", "value", "flag"),
    [("key_mode", "some", "--keys"), ("output_as", "nla", "--output-as")],
)
def test_convert_options_refuse_unknown_choices(
    tmp_path: Path, field: str, value: str, flag: str
) -> None:
    with pytest.raises(ConvertError, match=f"{flag}: unknown"):
        ConvertOptions(rig=tmp_path / "r.blend", line=LINE, **{field: value})
