"""Grease Pencil v3 strokes: read what the Draw tool leaves, write the same, find new strokes."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from mathutils import Euler
from space_time_sketch.addon.bridge import compat
from space_time_sketch.addon.bridge.gpencil_io import (
    SEEN_ATTRIBUTE,
    mark_seen,
    read_strokes,
    write_stroke_file_object,
    write_strokes,
)
from space_time_sketch.addon.bridge.view_io import camera_view, plane_view
from space_time_sketch.addon.errors import GreasePencilError
from space_time_sketch.stc_core.errors import StrokeError
from space_time_sketch.stc_core.strokes.record import Plane, StrokeFile, StrokeRecord
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = plane_view((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
TOL = 2e-5  # positions and times are float32 in Blender


def _new_gp_object(scene: bpy.types.Scene, name: str = "Sketch") -> bpy.types.Object:
    gpd = compat.gp_data_collection().new(name)
    ob = bpy.data.objects.new(name, gpd)
    scene.collection.objects.link(ob)
    mat = bpy.data.materials.new("Ink")
    bpy.data.materials.create_gpencil_data(mat)
    gpd.materials.append(mat)
    gpd.layers.new("Lines", set_active=True)
    return ob


def _draw_like_the_tool(
    ob: bpy.types.Object,
    strokes: list[tuple[np.ndarray, np.ndarray]],
    *,
    layer: str = "Lines",
    frame: int = 1,
) -> None:
    """Append strokes (layer-space points, delta_time) the way the Draw tool stores them."""
    ly = ob.data.layers[layer]
    fr = ly.get_frame_at(frame)
    if fr is None or fr.frame_number != frame:
        fr = ly.frames.new(frame)
    d = fr.drawing
    A = d.attributes
    n0 = A.domain_size("POINT")
    d.add_strokes([len(p) for p, _ in strokes])
    n = A.domain_size("POINT")
    new_pos = np.concatenate([p for p, _ in strokes])
    new_dt = np.concatenate([t for _, t in strokes])
    for attr, width, new in (
        ("position", 3, new_pos),
        ("delta_time", 1, new_dt),
        ("radius", 1, np.full(n - n0, 0.02)),
        ("opacity", 1, np.full(n - n0, 0.9)),
    ):
        a = A.get(attr)
        if a is None:
            a = A.new(attr, "FLOAT_VECTOR" if width == 3 else "FLOAT", "POINT")
        key = "vector" if width == 3 else "value"
        buf = np.empty(n * width, dtype=np.float32)
        a.data.foreach_get(key, buf)
        buf[n0 * width :] = np.asarray(new, dtype=np.float32).ravel()
        a.data.foreach_set(key, buf)
    d.tag_positions_changed()


def _random_stroke_2d(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    pts = np.cumsum(rng.normal(scale=0.1, size=(n, 2)), axis=0)
    dt = np.concatenate([[0.0], np.cumsum(rng.uniform(0.005, 0.03, n - 1))])
    return pts, dt


def test_reads_tool_strokes_in_world_space(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    ob.location = (1.0, 2.0, 3.0)
    ob.scale = (2.0, 2.0, 2.0)
    ob.data.layers["Lines"].translation = (0.5, 0.0, 0.0)
    bpy.context.view_layer.update()
    rng = np.random.default_rng(0)
    local = [rng.normal(size=(n, 3)) for n in (5, 9, 3)]
    dts = [np.linspace(0.0, 0.1 * n, n) for n in (5, 9, 3)]
    _draw_like_the_tool(ob, list(zip(local, dts, strict=True)))

    got = read_strokes(ob, to_2d=lambda w: w[:, [0, 2]])
    assert len(got) == 3
    for s, p, t in zip(got, local, dts, strict=True):
        world = np.array([1.0, 2.0, 3.0]) + 2.0 * (p + np.array([0.5, 0.0, 0.0]))  # by hand
        np.testing.assert_allclose(s.points, world[:, [0, 2]], atol=TOL)
        np.testing.assert_allclose(s.times, t, atol=TOL)
    assert got[1].label == f"{ob.name}/Lines/frame 1/stroke 1"


def test_rotated_object_and_layer(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    ob.rotation_euler = Euler((0.4, -0.7, 1.1))
    ly = ob.data.layers["Lines"]
    ly.rotation = (0.2, 0.0, -0.5)
    bpy.context.view_layer.update()
    p = np.random.default_rng(1).normal(size=(6, 3))
    _draw_like_the_tool(ob, [(p, np.linspace(0, 1, 6))])
    (s,) = read_strokes(ob, to_2d=lambda w: w[:, :2])
    rot_ob = np.array(ob.rotation_euler.to_matrix())
    rot_ly = np.array(Euler(tuple(ly.rotation)).to_matrix())
    expected = p @ (rot_ob @ rot_ly).T
    np.testing.assert_allclose(s.points, expected[:, :2], atol=TOL)


@pytest.mark.parametrize("kind", ["plane", "camera"])
def test_write_then_read_round_trip(empty_scene: bpy.types.Scene, kind: str) -> None:
    rng = np.random.default_rng(2)
    strokes = []
    for n in (12, 30, 4):
        pts, dt = _random_stroke_2d(rng, n)
        if kind == "camera":
            pts = 0.5 + 0.3 * pts / np.abs(pts).max()
        strokes.append(Stroke(pts, times=dt + 3.0))  # absolute times: written relative
    if kind == "plane":
        view = plane_view((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.2, 1.0))
        plane_point = np.array([0.0, 1.0, 0.0])
    else:
        cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
        empty_scene.collection.objects.link(cam)
        cam.location = (6.0, -7.0, 3.0)
        cam.rotation_euler = Euler((1.2, 0.0, 0.8))
        bpy.context.view_layer.update()
        view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
        plane_point = np.zeros(3)
    ob = write_strokes(
        "Out", strokes, lambda p: view.unproject_to_plane(p, plane_point), empty_scene.collection
    )
    back = read_strokes(ob, to_2d=view.project)
    assert len(back) == len(strokes)
    for s, b in zip(strokes, back, strict=True):
        np.testing.assert_allclose(b.points, s.points, atol=1e-4 * (1 + np.abs(s.points).max()))
        np.testing.assert_allclose(b.times, s.times - s.times[0], atol=TOL * 10)


def test_written_layout_is_the_draw_tools(empty_scene: bpy.types.Scene) -> None:
    tool = _new_gp_object(empty_scene, "Tool")
    _draw_like_the_tool(tool, [(np.random.default_rng(3).normal(size=(4, 3)), np.arange(4.0))])
    ours = write_strokes(
        "Ours",
        [Stroke([[0, 0], [1, 0], [1, 1]], times=[0, 0.1, 0.2])],
        lambda p: np.c_[p[:, 0], np.zeros(len(p)), p[:, 1]],
        empty_scene.collection,
        radius=0.03,
        opacity=0.5,
    )

    def layout(ob: bpy.types.Object) -> set[tuple[str, str, str]]:
        d = ob.data.layers.active.frames[0].drawing
        return {(a.name, a.domain, a.data_type) for a in d.attributes if a.domain == "POINT"}

    assert layout(ours) == layout(tool)
    assert ours.type == compat.GP_OBJECT_TYPE
    assert compat.is_gp_data(ours.data)
    assert ours.data.materials[0].grease_pencil is not None
    d = ours.data.layers["STC"].frames[0].drawing
    r = np.empty(3, np.float32)
    d.attributes["radius"].data.foreach_get("value", r)
    np.testing.assert_allclose(r, 0.03, atol=1e-7)
    assert ours.data.layers.active.name == "STC"


def test_only_unseen_finds_new_strokes(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    rng = np.random.default_rng(4)
    _draw_like_the_tool(ob, [(rng.normal(size=(5, 3)), np.arange(5.0)) for _ in range(2)])
    assert len(read_strokes(ob, only_unseen=True, to_2d=lambda w: w[:, :2])) == 2
    assert mark_seen(ob) == 2
    assert read_strokes(ob, only_unseen=True, to_2d=lambda w: w[:, :2]) == []
    new = rng.normal(size=(7, 3))
    _draw_like_the_tool(ob, [(new, np.arange(7.0))])
    got = read_strokes(ob, only_unseen=True, to_2d=lambda w: w[:, :2])
    assert len(got) == 1
    np.testing.assert_allclose(got[0].points, new[:, :2], atol=TOL)
    assert got[0].label.endswith("stroke 2")
    assert len(read_strokes(ob, to_2d=lambda w: w[:, :2])) == 3
    assert mark_seen(ob, indices=[2]) == 1
    assert mark_seen(ob) == 0
    attr = ob.data.layers["Lines"].frames[0].drawing.attributes[SEEN_ATTRIBUTE]
    assert (attr.domain, attr.data_type) == ("CURVE", "INT8")


def test_written_strokes_are_seen_unless_asked(empty_scene: bpy.types.Scene) -> None:
    s = [Stroke([[0, 0], [1, 0]], times=[0, 1])]
    to3 = lambda p: np.c_[p, np.zeros(len(p))]  # noqa: E731
    a = write_strokes("A", s, to3, empty_scene.collection)
    b = write_strokes("B", s, to3, empty_scene.collection, mark_as_seen=False)
    assert read_strokes(a, only_unseen=True, to_2d=lambda w: w[:, :2]) == []
    assert len(read_strokes(b, only_unseen=True, to_2d=lambda w: w[:, :2])) == 1


def test_frame_selection(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    rng = np.random.default_rng(5)
    _draw_like_the_tool(ob, [(rng.normal(size=(3, 3)), np.arange(3.0))], frame=1)
    _draw_like_the_tool(ob, [(rng.normal(size=(4, 3)), np.arange(4.0))] * 2, frame=10)
    f = lambda w: w[:, :2]  # noqa: E731
    assert len(read_strokes(ob, frame=1, to_2d=f)) == 1
    assert len(read_strokes(ob, frame=12, to_2d=f)) == 2  # frame 10's drawing is still shown
    empty_scene.frame_set(4)
    assert len(read_strokes(ob, to_2d=f)) == 1
    empty_scene.frame_set(0)
    assert read_strokes(ob, to_2d=f) == []  # nothing drawn before frame 1


def test_degenerate_strokes(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    click = np.zeros((3, 3))  # a click: the pen did not move
    good = np.random.default_rng(6).normal(size=(4, 3))
    _draw_like_the_tool(ob, [(click, np.arange(3.0)), (good, np.arange(4.0))])
    f = lambda w: w[:, :2]  # noqa: E731
    assert len(read_strokes(ob, to_2d=f)) == 1
    with pytest.raises(StrokeError, match="stroke 0"):
        read_strokes(ob, to_2d=f, skip_degenerate=False)


def test_non_finite_position_is_a_stroke_error(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    p = np.random.default_rng(7).normal(size=(4, 3))
    p[2, 1] = np.nan
    _draw_like_the_tool(ob, [(p, np.arange(4.0))])
    with pytest.raises(StrokeError, match=r"Sketch/Lines/frame 1/stroke 0: point 2"):
        read_strokes(ob, to_2d=lambda w: w[:, :2])


def test_reader_errors(empty_scene: bpy.types.Scene) -> None:
    ob = _new_gp_object(empty_scene)
    _draw_like_the_tool(ob, [(np.eye(3), np.arange(3.0))])
    empty = bpy.data.objects.new("Empty", None)
    with pytest.raises(GreasePencilError, match="'Empty' is not a Grease Pencil object"):
        read_strokes(empty, to_2d=FRONT.project)
    with pytest.raises(GreasePencilError, match="no Grease Pencil object"):
        read_strokes(None, to_2d=FRONT.project)
    with pytest.raises(GreasePencilError, match=r"no layer named 'Nope'.*'Lines'"):
        read_strokes(ob, layer="Nope", to_2d=FRONT.project)
    with pytest.raises(GreasePencilError, match="to_2d must map"):
        read_strokes(ob, to_2d=lambda w: w)
    with pytest.raises(GreasePencilError, match="out of range"):
        mark_seen(ob, indices=[5])


def test_writer_errors_create_nothing(empty_scene: bpy.types.Scene) -> None:
    n_obj, n_gp = len(bpy.data.objects), len(compat.gp_data_collection())
    s = [Stroke([[0, 0], [1, 0]])]
    with pytest.raises(GreasePencilError, match="no strokes"):
        write_strokes("X", [], FRONT.unproject_to_plane, empty_scene.collection)
    with pytest.raises(GreasePencilError, match="to_world must map"):
        write_strokes("X", s, lambda p: p, empty_scene.collection)
    with pytest.raises(GreasePencilError, match="non-finite"):
        write_strokes("X", s, lambda p: np.full((len(p), 3), np.nan), empty_scene.collection)
    with pytest.raises(GreasePencilError, match="radius"):
        write_strokes("X", s, lambda p: np.c_[p, p[:, :1]], empty_scene.collection, radius=0)
    assert (len(bpy.data.objects), len(compat.gp_data_collection())) == (n_obj, n_gp)


def test_stroke_file_object_on_its_plane(empty_scene: bpy.types.Scene) -> None:
    plane = Plane((0.0, 2.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
    s = Stroke([[0, 0], [1, 0.5], [2, 0]], times=[0, 0.2, 0.4])
    sf = StrokeFile(strokes=(StrokeRecord(s),), plane=plane, name="jump")
    ob = write_stroke_file_object(empty_scene, sf)
    assert ob.name == "jump"
    (back,) = read_strokes(ob, to_2d=lambda w: w[:, [0, 2]])
    np.testing.assert_allclose(back.points, s.points, atol=TOL)
    d = ob.data.layers.active.frames[0].drawing
    pos = np.empty(9, np.float32)
    d.attributes["position"].data.foreach_get("vector", pos)
    np.testing.assert_allclose(pos.reshape(3, 3)[:, 1], 2.0, atol=TOL)  # on the plane y = 2
