"""Views: 2D drawing coordinates <-> 3D, checked against independent formulas."""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching.view import CameraView, PlaneView

RNG = np.random.default_rng(7)


def _camera_matrix(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    """A camera at ``eye`` whose -Z looks at ``target`` (Y roughly up)."""
    fwd = (target - eye) / np.linalg.norm(target - eye)
    up = np.array([0.0, 0.0, 1.0]) if abs(fwd[2]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = np.cross(fwd, up)
    x /= np.linalg.norm(x)
    y = np.cross(x, fwd)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, y, -fwd, eye
    return m


def perspective_camera(
    eye: np.ndarray, target: np.ndarray, lens: float = 50.0, sensor: float = 36.0, aspect=1.5
) -> tuple[CameraView, dict[str, float]]:
    """Blender's perspective projection (sensor fit horizontal) and the frame it implies."""
    near, far = 0.1, 100.0
    sx = 2 * lens / sensor
    sy = sx * aspect  # frame is 1/aspect as tall as it is wide
    proj = np.array(
        [
            [sx, 0, 0, 0],
            [0, sy, 0, 0],
            [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0, 0, -1, 0],
        ]
    )
    cam = _camera_matrix(eye, target)
    frame = {"half_w": sensor / (2 * lens), "half_h": sensor / (2 * lens) / aspect}
    return CameraView(proj @ np.linalg.inv(cam), cam, perspective=True), frame


def reference_world_to_camera_view(cam: np.ndarray, frame: dict[str, float], p: np.ndarray):
    """Independent re-derivation of bpy_extras world_to_camera_view for a perspective camera:
    camera-local coordinates, frame corners scaled to the point's depth."""
    local = (np.linalg.inv(cam) @ np.append(p, 1.0))[:3]
    z = -local[2]
    half_w, half_h = frame["half_w"] * z, frame["half_h"] * z
    return np.array([(local[0] + half_w) / (2 * half_w), (local[1] + half_h) / (2 * half_h)])


def test_perspective_projection_matches_the_camera_frame_formula() -> None:
    view, frame = perspective_camera(np.array([3.0, -8.0, 2.0]), np.array([0.0, 0.0, 1.0]))
    pts = RNG.normal(size=(50, 3))
    got = view.project(pts)
    want = np.array([reference_world_to_camera_view(view.camera_matrix, frame, p) for p in pts])
    np.testing.assert_allclose(got, want, atol=1e-12)


def test_point_in_front_of_the_camera_projects_to_the_frame_centre() -> None:
    view, _ = perspective_camera(np.array([0.0, -10.0, 0.0]), np.zeros(3))
    np.testing.assert_allclose(view.project(np.array([0.0, 5.0, 0.0])), [0.5, 0.5], atol=1e-12)


@pytest.mark.parametrize("perspective", [True, False])
def test_camera_unproject_lands_on_the_plane_and_projects_back(perspective: bool) -> None:
    eye, target = np.array([2.0, -6.0, 3.0]), np.array([0.0, 0.0, 1.0])
    if perspective:
        view, _ = perspective_camera(eye, target)
    else:
        cam = _camera_matrix(eye, target)
        scale = 0.25
        proj = np.diag([scale, scale * 1.5, -0.02, 1.0])
        proj[2, 3] = -1.0
        view = CameraView(proj @ np.linalg.inv(cam), cam, perspective=False)
    pp = np.array([0.5, 0.2, 1.0])
    uv = RNG.uniform(0, 1, size=(4, 6, 2))
    pts = view.unproject_to_plane(uv, pp)
    assert pts.shape == (4, 6, 3)
    np.testing.assert_allclose((pts - pp) @ view.forward, 0.0, atol=1e-9)
    np.testing.assert_allclose(view.project(pts), uv, atol=1e-9)
    np.testing.assert_allclose(view.forward, -view.camera_matrix[:3, 2], atol=1e-12)


def test_camera_view_direction_is_the_ray_through_the_point() -> None:
    eye = np.array([1.0, -5.0, 2.0])
    view, _ = perspective_camera(eye, np.zeros(3))
    at = np.array([[0.3, 0.0, 0.1], [2.0, 1.0, -1.0]])
    d = view.view_direction(at)
    np.testing.assert_allclose(d, (at - eye) / np.linalg.norm(at - eye, axis=1)[:, None])
    assert view.eye is not None
    np.testing.assert_allclose(view.eye, eye)


@pytest.mark.parametrize(
    ("u", "v"),
    [
        ([1, 0, 0], [0, 0, 1]),
        ([2, 0, 0], [0, 0, 0.5]),
        ([1, 1, 0], [0, 0.3, 1]),  # neither unit nor orthogonal
    ],
)
def test_plane_view_round_trip(u: list[float], v: list[float]) -> None:
    origin = np.array([0.2, -1.0, 0.4])
    view = PlaneView(origin, u, v)
    n = -np.cross(u, v) / np.linalg.norm(np.cross(u, v))
    np.testing.assert_allclose(view.forward, n)
    np.testing.assert_allclose(view.view_direction(np.zeros((2, 3))), [n, n])
    ab = RNG.normal(size=(10, 2))
    on_drawing = origin + ab[:, :1] * np.array(u) + ab[:, 1:] * np.array(v)
    np.testing.assert_allclose(view.project(on_drawing), ab, atol=1e-12)
    pp = np.array([3.0, 2.0, -1.0])
    cast = view.unproject_to_plane(ab, pp)
    np.testing.assert_allclose((cast - pp) @ n, 0.0, atol=1e-12)
    # Casting moves along the view direction only: the cast points project back.
    np.testing.assert_allclose(view.project(cast), ab, atol=1e-12)
    np.testing.assert_allclose(np.cross(cast - on_drawing, n), 0.0, atol=1e-12)


def test_plane_view_projects_along_the_view_direction() -> None:
    view = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    p = np.array([[0.5, 7.0, -2.0]])
    np.testing.assert_allclose(view.project(p), [[0.5, -2.0]])
    assert view.eye is None and view.perspective is False


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: PlaneView([0, 0, 0], [1, 0, 0], [2, 0, 0]), "parallel or zero"),
        (lambda: PlaneView([0, 0], [1, 0, 0], [0, 1, 0]), "origin: expected 3"),
        (lambda: PlaneView([0, 0, np.nan], [1, 0, 0], [0, 1, 0]), "origin: expected 3 finite"),
        (lambda: CameraView(np.zeros((4, 4)), np.eye(4), True), "singular"),
        (lambda: CameraView(np.eye(3), np.eye(4), True), "world_to_ndc"),
        (lambda: PlaneView([0, 0, 0], [1, 0, 0], [0, 1, 0]).project([[1, 2]]), "3 values"),
        (
            lambda: PlaneView([0, 0, 0], [1, 0, 0], [0, 1, 0]).unproject_to_plane(
                [[np.nan, 0.0]], [0, 0, 0]
            ),
            "non-finite",
        ),
    ],
)
def test_bad_input_raises(make, message: str) -> None:
    with pytest.raises(MatchError, match=message):
        make()


def test_point_in_the_eye_plane_cannot_be_projected() -> None:
    view, _ = perspective_camera(np.array([0.0, -10.0, 0.0]), np.zeros(3))
    with pytest.raises(MatchError, match="eye plane"):
        view.project(np.array([1.0, -10.0, 0.0]))
