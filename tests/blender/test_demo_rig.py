"""The demo dragon: named Rigify-style chains in the XZ plane, body lines, a skin that deforms."""

from __future__ import annotations

import itertools
import math

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Quaternion, Vector
from space_time_sketch.addon.batch import demo_rig
from space_time_sketch.addon.batch.demo_rig import DEMO_BONES
from space_time_sketch.addon.errors import DemoRigError

# (first bone, bone names in parent -> child order, parent of the first bone)
CHAINS: list[tuple[str, list[str], str | None]] = [
    ("spine", ["spine"] + [f"spine.{i:03d}" for i in range(1, 7)] + ["head"], None),
    ("tail", ["tail"] + [f"tail.{i:03d}" for i in range(1, 8)], "spine"),
    ("wing.L", ["wing.L", "wing.L.001", "wing.L.002"], "spine.003"),
    ("wing.R", ["wing.R", "wing.R.001", "wing.R.002"], "spine.003"),
    ("thigh.L", ["thigh.L", "shin.L"], "spine"),
    ("thigh.R", ["thigh.R", "shin.R"], "spine"),
    ("front_thigh.L", ["front_thigh.L", "front_shin.L"], "spine.003"),
    ("front_thigh.R", ["front_thigh.R", "front_shin.R"], "spine.003"),
]
BODY_PREFIXES = ("spine", "tail", "head")


@pytest.fixture
def dragon(empty_scene: bpy.types.Scene) -> bpy.types.Object:
    return demo_rig.build_dragon(empty_scene)


def _parent_name(rig: bpy.types.Object, name: str) -> str | None:
    p = rig.data.bones[name].parent
    return None if p is None else p.name


@pytest.mark.parametrize(("first", "names", "root_parent"), CHAINS, ids=[c[0] for c in CHAINS])
def test_named_chains(
    dragon: bpy.types.Object, first: str, names: list[str], root_parent: str | None
) -> None:
    bones = dragon.data.bones
    assert _parent_name(dragon, first) == root_parent
    for parent, child in itertools.pairwise(names):
        assert _parent_name(dragon, child) == parent
        assert bones[child].use_connect
        assert (bones[child].head_local - bones[parent].tail_local).length < 1e-6


def test_every_bone_is_in_one_chain(dragon: bpy.types.Object) -> None:
    listed = [n for _, names, _ in CHAINS for n in names]
    assert sorted(listed) == sorted(b.name for b in dragon.data.bones)


def test_bone_names_are_valid_unique_and_kept_by_blender(dragon: bpy.types.Object) -> None:
    names = [b.name for b in DEMO_BONES]
    assert len(set(names)) == len(names)
    for n in names:
        assert n and n == n.strip()
        assert len(n.encode()) <= 63  # Blender's name limit (64 bytes with the terminator)
    # Blender renames clashing or over-long names: it kept every one of ours.
    assert sorted(b.name for b in dragon.data.bones) == sorted(names)


def test_left_and_right_mirror_across_xz(dragon: bpy.types.Object) -> None:
    bones = dragon.data.bones
    mirror = Vector((1.0, -1.0, 1.0))
    lefts = [b for b in bones if b.name.endswith(".L") or ".L." in b.name]
    assert len(lefts) == 7
    for b in lefts:
        r = bones[b.name.replace(".L", ".R")]
        assert (r.head_local - b.head_local * mirror).length < 1e-6
        assert (r.tail_local - b.tail_local * mirror).length < 1e-6


def test_body_lies_in_the_xz_plane_facing_plus_x_about_4m(dragon: bpy.types.Object) -> None:
    body = [b for b in dragon.data.bones if b.name.startswith(BODY_PREFIXES)]
    assert len(body) == 16
    ends = np.array([[*b.head_local] for b in body] + [[*b.tail_local] for b in body])
    np.testing.assert_allclose(ends[:, 1], 0.0, atol=1e-6)
    length = ends[:, 0].max() - ends[:, 0].min()
    assert 3.6 <= length <= 4.4
    bones = dragon.data.bones
    assert bones["head"].tail_local.x == pytest.approx(ends[:, 0].max())  # snout leads (+X)
    assert bones["tail.007"].tail_local.x == pytest.approx(ends[:, 0].min())
    all_ends = [v for b in bones for v in (b.head_local, b.tail_local)]
    assert min(v.z for v in all_ends) >= 0.0  # stands on the ground


@pytest.mark.parametrize("prefix", [*BODY_PREFIXES, "thigh", "shin", "front_"])
def test_body_and_leg_bones_bend_in_the_xz_plane(dragon: bpy.types.Object, prefix: str) -> None:
    # Rotating about local X moves the bone in the XZ plane when local X is ±Y.
    picked = [b for b in dragon.data.bones if b.name.startswith(prefix)]
    assert picked
    for b in picked:
        x_axis = b.matrix_local.col[0].xyz
        assert abs(x_axis.y) > 1 - 1e-6, (b.name, tuple(x_axis))


def _walk_up(rig: bpy.types.Object, name: str) -> list[str]:
    out = [name]
    while (p := rig.data.bones[out[-1]].parent) is not None:
        out.append(p.name)
    return out


@pytest.mark.parametrize("line", sorted(demo_rig.body_line_ends()))
def test_body_lines_are_tree_paths(dragon: bpy.types.Object, line: str) -> None:
    start, end = demo_rig.body_line_ends()[line]
    parents = {b.name: _parent_name(dragon, b.name) for b in dragon.data.bones}
    path = demo_rig.bone_path(parents, start, end)
    assert path[0] == start
    assert path[-1] == end
    assert len(set(path)) == len(path)
    for a, b in itertools.pairwise(path):
        assert parents[a] == b or parents[b] == a, (a, b)
    # It turns (goes from "up" to "down") exactly at the deepest common ancestor.
    up_start, up_end = _walk_up(dragon, start), _walk_up(dragon, end)
    common = next(x for x in up_start if x in up_end)
    assert path == up_start[: up_start.index(common) + 1] + up_end[: up_end.index(common)][::-1]


def test_spine_line_runs_tail_tip_to_head_through_the_hips(dragon: bpy.types.Object) -> None:
    parents = {b.name: _parent_name(dragon, b.name) for b in dragon.data.bones}
    path = demo_rig.bone_path(parents, *demo_rig.body_line_ends()["spine"])
    assert path[:9] == [f"tail.{i:03d}" for i in range(7, 0, -1)] + ["tail", "spine"]
    assert path[-1] == "head"
    assert len(path) == 16


@pytest.mark.parametrize(
    ("parents", "a", "b", "match"),
    [
        ({"x": None}, "x", "nope", "no bone named 'nope'"),
        ({"x": None, "y": None}, "x", "y", "different trees"),
    ],
)
def test_bone_path_bad_input(parents: dict[str, str | None], a: str, b: str, match: str) -> None:
    with pytest.raises(DemoRigError, match=match):
        demo_rig.bone_path(parents, a, b)


def _evaluated_vertices(ob: bpy.types.Object) -> np.ndarray:
    deps = bpy.context.evaluated_depsgraph_get()
    ob_eval = ob.evaluated_get(deps)
    me = ob_eval.to_mesh()
    try:
        co = np.empty(len(me.vertices) * 3, dtype=np.float64)
        me.vertices.foreach_get("co", co)
    finally:
        ob_eval.to_mesh_clear()
    mw = np.array(ob.matrix_world)
    return co.reshape(-1, 3) @ mw[:3, :3].T + mw[:3, 3]


def _group_vertices(skin: bpy.types.Object) -> dict[str, list[int]]:
    names = {g.index: g.name for g in skin.vertex_groups}
    out: dict[str, list[int]] = {n: [] for n in names.values()}
    for v in skin.data.vertices:
        assert len(v.groups) == 1
        assert v.groups[0].weight == pytest.approx(1.0)
        out[names[v.groups[0].group]].append(v.index)
    return out


def test_skin_has_one_group_per_bone_and_an_armature_modifier(dragon: bpy.types.Object) -> None:
    skin = demo_rig.skin_of(dragon)
    groups = _group_vertices(skin)
    assert sorted(groups) == sorted(b.name for b in dragon.data.bones)
    assert all(len(v) > 0 for v in groups.values())
    mods = [m for m in skin.modifiers if m.type == "ARMATURE"]
    assert len(mods) == 1
    assert mods[0].object == dragon
    assert skin.parent == dragon


def test_skin_boxes_sit_on_their_bones_at_rest(dragon: bpy.types.Object) -> None:
    skin = demo_rig.skin_of(dragon)
    rest = _evaluated_vertices(skin)
    groups = _group_vertices(skin)
    for b in dragon.data.bones:
        if b.name.startswith("wing"):
            continue  # membranes hang below their bones
        pts = rest[groups[b.name]]
        centre = np.array(b.head_local + b.tail_local) / 2.0
        np.testing.assert_allclose(pts.mean(axis=0), centre, atol=1e-5)


def test_skin_follows_a_rotated_spine_bone(dragon: bpy.types.Object) -> None:
    skin = demo_rig.skin_of(dragon)
    groups = _group_vertices(skin)
    rest = _evaluated_vertices(skin)
    pb = dragon.pose.bones["spine.002"]
    pb.rotation_mode = "QUATERNION"
    pb.rotation_quaternion = Quaternion((1.0, 0.0, 0.0), 0.5)
    posed = _evaluated_vertices(skin)
    moved = np.linalg.norm(posed - rest, axis=1)
    below = {b.name for b in dragon.data.bones["spine.002"].children_recursive} | {"spine.002"}
    for name, idx in groups.items():
        if name in below:
            assert moved[idx].min() > 0.01, name
        else:
            assert moved[idx].max() < 1e-5, name
    # Rotation about local X (= ±Y) keeps the body in the XZ plane.
    body = [i for n, idx in groups.items() if n.startswith(BODY_PREFIXES) for i in idx]
    np.testing.assert_allclose(posed[body, 1], rest[body, 1], atol=1e-5)


@pytest.mark.parametrize(("res_x", "res_y"), [(320, 240), (240, 320), (100, 100)])
def test_demo_camera_frames_the_dragon_from_minus_y(
    dragon: bpy.types.Object, res_x: int, res_y: int
) -> None:
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = res_x, res_y
    cam = demo_rig.demo_camera(scene, dragon)
    assert scene.camera == cam
    assert cam.data.type == "ORTHO"
    view_dir = -cam.matrix_world.col[2].xyz
    assert (view_dir - Vector((0.0, 1.0, 0.0))).length < 1e-6
    assert cam.matrix_world.col[1].xyz.z == pytest.approx(1.0)  # up is +Z
    ends = [
        dragon.matrix_world @ v for b in dragon.data.bones for v in (b.head_local, b.tail_local)
    ]
    uv = np.array([tuple(world_to_camera_view(scene, cam, p))[:2] for p in ends])
    assert uv.min() > 0.0
    assert uv.max() < 1.0
    # Tight: the dragon spans most of the frame in at least one direction.
    assert max(np.ptp(uv[:, 0]), np.ptp(uv[:, 1])) > 0.7


def test_demo_camera_keeps_extra_points_in_frame(dragon: bpy.types.Object) -> None:
    scene = bpy.context.scene
    far = np.array([[12.0, 0.0, 5.0], [-6.0, 0.0, -2.0]])
    cam = demo_rig.demo_camera(scene, dragon, points=far, make_active=False)
    assert scene.camera != cam
    uv = np.array([tuple(world_to_camera_view(scene, cam, Vector(p)))[:2] for p in far])
    assert np.all((uv > 0.0) & (uv < 1.0))


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"points": [[0.0, 0.0]]}, "points must be"),
        ({"points": [[0.0, math.nan, 0.0]]}, "points must be"),
        ({"margin": 0.0}, "margin"),
    ],
)
def test_demo_camera_bad_input(dragon: bpy.types.Object, kwargs: dict, match: str) -> None:
    n_cams = len(bpy.data.cameras)
    with pytest.raises(DemoRigError, match=match):
        demo_rig.demo_camera(bpy.context.scene, dragon, **kwargs)
    assert len(bpy.data.cameras) == n_cams


def test_build_dragon_refuses_edit_mode(dragon: bpy.types.Object) -> None:
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        with pytest.raises(DemoRigError, match="Object Mode"):
            demo_rig.build_dragon(bpy.context.scene)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")


def test_two_dragons_in_one_scene_keep_their_own_skins(empty_scene: bpy.types.Scene) -> None:
    a = demo_rig.build_dragon(empty_scene)
    b = demo_rig.build_dragon(empty_scene)
    assert a.name != b.name
    assert demo_rig.skin_of(a) != demo_rig.skin_of(b)
    assert sorted(x.name for x in b.data.bones) == sorted(x.name for x in DEMO_BONES)
