"""Camera and plane views built from Blender agree with Blender's own projection."""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Euler, Vector
from space_time_sketch.addon.bridge.view_io import camera_view, plane_view
from space_time_sketch.addon.errors import ViewError
from space_time_sketch.stc_core.errors import StcError

N_POINTS = 1000
TOL = 1e-5

# (camera type, sensor fit, resolution x, y, percentage, pixel aspect x, y, shift x, y, scale)
CAMERAS = [
    ("PERSP", "AUTO", 1920, 1080, 100, 1.0, 1.0, 0.0, 0.0, 1.0),
    ("PERSP", "AUTO", 600, 900, 50, 1.0, 1.0, 0.1, -0.05, 1.0),
    ("PERSP", "HORIZONTAL", 640, 480, 100, 2.0, 1.0, 0.0, 0.2, 1.0),
    ("PERSP", "VERTICAL", 800, 600, 75, 1.0, 1.5, -0.1, 0.0, 1.0),
    ("PERSP", "AUTO", 1280, 720, 100, 1.0, 1.0, 0.0, 0.0, 2.5),
    ("ORTHO", "AUTO", 1920, 1080, 100, 1.0, 1.0, 0.0, 0.0, 1.0),
    ("ORTHO", "VERTICAL", 500, 800, 100, 1.0, 2.0, 0.15, 0.0, 1.0),
    ("ORTHO", "HORIZONTAL", 1024, 1024, 40, 3.0, 1.0, 0.0, -0.1, 0.5),
]


def _camera(scene: bpy.types.Scene, spec: tuple, name: str = "Cam") -> bpy.types.Object:
    kind, fit, rx, ry, pct, ax, ay, sx, sy, scale = spec
    data = bpy.data.cameras.new(name)
    data.type = kind
    data.sensor_fit = fit
    data.lens = 35.0
    data.ortho_scale = 6.0
    data.shift_x, data.shift_y = sx, sy
    ob = bpy.data.objects.new(name, data)
    scene.collection.objects.link(ob)
    ob.location = (7.0, -6.0, 4.0)
    ob.rotation_euler = Euler((1.1, 0.05, 0.85))
    ob.scale = (scale, scale, scale)
    r = scene.render
    r.resolution_x, r.resolution_y, r.resolution_percentage = rx, ry, pct
    r.pixel_aspect_x, r.pixel_aspect_y = ax, ay
    scene.camera = ob
    bpy.context.view_layer.update()
    return ob


def _points_in_front(cam: bpy.types.Object, rng: np.random.Generator) -> np.ndarray:
    """Points spread over (and beyond) the view volume, all in front of the camera."""
    local = np.empty((N_POINTS, 3))
    depth = rng.uniform(1.0, 30.0, N_POINTS)
    # Half the frame is about 0.5 * depth (35 mm lens) or 3 (ortho_scale 6): go a bit beyond.
    half = 0.8 * depth if cam.data.type == "PERSP" else np.full(N_POINTS, 4.5)
    local[:, 0] = rng.uniform(-1.0, 1.0, N_POINTS) * half
    local[:, 1] = rng.uniform(-1.0, 1.0, N_POINTS) * half
    local[:, 2] = -depth
    m = np.array(cam.matrix_world.normalized())
    return local @ m[:3, :3].T + m[:3, 3]


def _blender_projection(scene: bpy.types.Scene, cam: bpy.types.Object, pts: np.ndarray):
    return np.array([tuple(world_to_camera_view(scene, cam, Vector(p))) for p in pts])


@pytest.mark.parametrize("spec", CAMERAS, ids=[f"{c[0]}-{c[1]}-{c[2]}x{c[3]}" for c in CAMERAS])
def test_camera_view_matches_world_to_camera_view(
    empty_scene: bpy.types.Scene, spec: tuple
) -> None:
    cam = _camera(empty_scene, spec)
    view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
    pts = _points_in_front(cam, np.random.default_rng(42))
    expected = _blender_projection(empty_scene, cam, pts)
    assert np.all(expected[:, 2] > 0)
    # A good share of the points must be inside the frame for this to test anything.
    inside = np.all((expected[:, :2] >= 0) & (expected[:, :2] <= 1), axis=1)
    assert inside.mean() > 0.1
    np.testing.assert_allclose(view.project(pts), expected[:, :2], atol=TOL, rtol=TOL)
    assert view.perspective == (spec[0] == "PERSP")


@pytest.mark.parametrize("spec", CAMERAS, ids=[f"{c[0]}-{c[1]}-{c[2]}x{c[3]}" for c in CAMERAS])
def test_screen_view_is_isotropic_with_the_displayed_frame_aspect(
    empty_scene: bpy.types.Scene, spec: tuple
) -> None:
    """Screen x is the frame x times the displayed aspect (pixel aspect included)."""
    _, _, rx, ry, _, ax, ay, *_ = spec
    cam = _camera(empty_scene, spec)
    view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
    assert view.aspect == pytest.approx((rx * ax) / (ry * ay), rel=1e-6)
    # Equal world steps along the camera's x and y, at one depth, are equal on screen.
    m = np.array(cam.matrix_world.normalized())
    centre = m[:3, 3] - 12.0 * m[:3, 2]
    step = 0.7
    pts = np.array([centre, centre + step * m[:3, 0], centre + step * m[:3, 1]])
    sv = view.screen_view()
    q = sv.project(pts)
    dx, dy = np.linalg.norm(q[1] - q[0]), np.linalg.norm(q[2] - q[0])
    assert dx == pytest.approx(dy, rel=1e-6)
    np.testing.assert_allclose(np.dot(q[1] - q[0], q[2] - q[0]), 0.0, atol=1e-6 * dx * dy)


def test_unproject_inverts_project(empty_scene: bpy.types.Scene) -> None:
    cam = _camera(empty_scene, CAMERAS[1])
    view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
    pts = _points_in_front(cam, np.random.default_rng(5))[:50]
    for p in pts:
        back = view.unproject_to_plane(view.project(p[None]), plane_point=p)
        np.testing.assert_allclose(back[0], p, atol=1e-6 * (1 + np.abs(p).max()))


def test_animated_camera_uses_current_frame(empty_scene: bpy.types.Scene) -> None:
    cam = _camera(empty_scene, CAMERAS[0])
    cam.keyframe_insert("location", frame=1)
    cam.location = (-3.0, -9.0, 2.0)
    cam.keyframe_insert("location", frame=20)
    empty_scene.frame_set(13)
    view = camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())
    pts = _points_in_front(cam, np.random.default_rng(8))[:100]
    expected = _blender_projection(empty_scene, cam, pts)
    np.testing.assert_allclose(view.project(pts), expected[:, :2], atol=TOL)
    np.testing.assert_allclose(view.eye, np.array(cam.matrix_world.translation), atol=1e-6)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda sc: None, "no camera"),
        (lambda sc: bpy.data.objects.new("NotACam", None), "'NotACam' is not a camera"),
        (lambda sc: bpy.data.objects.new("Lamp", bpy.data.lights.new("L", "POINT")), "'Lamp'"),
    ],
)
def test_camera_view_rejects_non_cameras(empty_scene: bpy.types.Scene, make, message) -> None:
    with pytest.raises(ViewError, match=message):
        camera_view(empty_scene, make(empty_scene), bpy.context.evaluated_depsgraph_get())


def test_panoramic_camera_rejected(empty_scene: bpy.types.Scene) -> None:
    cam = _camera(empty_scene, CAMERAS[0], name="Pano")
    cam.data.type = "PANO"
    with pytest.raises(ViewError, match="'Pano' is PANO"):
        camera_view(empty_scene, cam, bpy.context.evaluated_depsgraph_get())


def test_plane_view_from_mathutils() -> None:
    pv = plane_view(Vector((1.0, 2.0, 3.0)), Vector((1.0, 0.0, 0.0)), Vector((0.0, 0.0, 2.0)))
    ab = np.array([[0.5, -1.0], [2.0, 0.25]])
    world = 1.0 * np.array([1.0, 2.0, 3.0]) + ab[:, :1] * [1, 0, 0] + ab[:, 1:] * [0, 0, 2]
    np.testing.assert_allclose(pv.project(world), ab, atol=1e-12)


@pytest.mark.parametrize(
    ("origin", "u", "v"),
    [
        ((0, 0), (1, 0, 0), (0, 1, 0)),
        ((0, 0, 0), (1, 0, 0), (2, 0, 0)),
        ((0, 0, float("nan")), (1, 0, 0), (0, 1, 0)),
    ],
)
def test_plane_view_bad_input(origin, u, v) -> None:
    with pytest.raises(StcError):
        plane_view(origin, u, v)
