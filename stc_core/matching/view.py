"""Drawing coordinates <-> 3D world: the views a DLOA is drawn in (paper §6).

A view turns 3D world points into the 2D coordinates strokes are drawn in and
casts 2D points back onto a 3D plane facing the view.

* :class:`PlaneView` — an orthographic drawing plane: 2D ``(a, b)`` is the
  world point ``origin + a u + b v``; the view looks along ``-(u × v)``.
* :class:`CameraView` — a Blender camera: 2D is the normalised camera frame
  coordinate in [0, 1] from the bottom-left, exactly as
  ``bpy_extras.object_utils.world_to_camera_view`` returns it.
* :class:`ScreenView` — the same camera in isotropic screen space: 2D is
  ``(x · aspect, y)`` for the normalised ``(x, y)``, ``aspect`` being the
  frame's width over its height as displayed (pixel aspect included), so the
  frame is ``aspect`` wide and 1 high and lengths and angles are those seen on
  screen. The paper works in screen space: strokes drawn in a camera's frame
  are analysed, interpolated and matched there, and mapped back to the
  normalised frame only to be shown.

Both offer ``project``, ``unproject_to_plane``, ``view_direction`` (the unit
direction of the viewing ray through a point) and ``forward`` (the normal of
the planes rays are cast onto). ``eye`` is the camera position for a
perspective view and ``None`` for orthographic ones.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import MatchError

_EPS = 1e-12


class View(Protocol):
    """What matching needs from a view."""

    @property
    def forward(self) -> FloatArray: ...

    @property
    def eye(self) -> FloatArray | None: ...

    def project(self, points3d: ArrayLike) -> FloatArray: ...

    def unproject_to_plane(self, points2d: ArrayLike, plane_point: ArrayLike) -> FloatArray: ...

    def view_direction(self, at: ArrayLike) -> FloatArray: ...


def _vec3(value: ArrayLike, what: str) -> FloatArray:
    try:
        arr = np.array(value, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"view: {what}: not numbers ({exc})") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise MatchError(f"view: {what}: expected 3 finite numbers, got {arr.tolist()}")
    return arr


def _points(values: ArrayLike, dim: int, what: str) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"view: {what}: not numbers ({exc})") from None
    if arr.ndim == 0 or arr.shape[-1] != dim:
        raise MatchError(f"view: {what}: last axis must have {dim} values, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MatchError(f"view: {what}: non-finite value")
    return arr


def _unit(v: FloatArray, what: str) -> FloatArray:
    n = float(np.linalg.norm(v))
    if n < _EPS:
        raise MatchError(f"view: {what} has zero length")
    return v / n


def _cast(
    origins: FloatArray, dirs: FloatArray, plane_point: FloatArray, normal: FloatArray
) -> FloatArray:
    """Intersect rays ``origins + λ dirs`` with the plane through plane_point, normal ``normal``."""
    denom = dirs @ normal
    if np.any(np.abs(denom) < _EPS):
        raise MatchError("view: a viewing ray is parallel to the projection plane")
    lam = ((plane_point - origins) @ normal) / denom
    return np.asarray(origins + lam[..., None] * dirs, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class PlaneView:
    """Orthographic drawing plane.

    Parameters
    ----------
    origin, u, v : array_like, shape (3,)
        2D ``(a, b)`` maps to ``origin + a u + b v``; u and v need not be unit
        or orthogonal but must span a plane.

    Examples
    --------
    >>> pv = PlaneView(origin=[0, 0, 0], u=[1, 0, 0], v=[0, 0, 1])   # front view
    >>> (pv.view_direction([0, 0, 0]) + 0.0).tolist()
    [0.0, 1.0, 0.0]
    >>> pv.project([[2.0, 5.0, 3.0]]).tolist()
    [[2.0, 3.0]]
    >>> pv.unproject_to_plane([[2.0, 3.0]], plane_point=[0, 5, 0]).tolist()
    [[2.0, 5.0, 3.0]]
    """

    origin: FloatArray
    u: FloatArray
    v: FloatArray
    _dir: FloatArray = field(init=False, repr=False)
    _gram_inv: FloatArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        o = _vec3(self.origin, "origin")
        u = _vec3(self.u, "u")
        v = _vec3(self.v, "v")
        n = np.cross(u, v)
        if np.linalg.norm(n) < 1e-9 * max(1.0, float(np.linalg.norm(u) * np.linalg.norm(v))):
            raise MatchError("view: plane axes u and v are parallel or zero")
        gram = np.array([[u @ u, u @ v], [u @ v, v @ v]])
        for name, arr in (("origin", o), ("u", u), ("v", v)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # + 0.0 turns -0.0 into 0.0 so printed directions read naturally.
        object.__setattr__(self, "_dir", -_unit(n, "u × v") + 0.0)
        object.__setattr__(self, "_gram_inv", np.linalg.inv(gram))

    @property
    def forward(self) -> FloatArray:
        """Unit view direction ``-(u × v)/|u × v|`` (also the cast-plane normal)."""
        return self._dir.copy()

    @property
    def eye(self) -> FloatArray | None:
        """None: the view is orthographic."""
        return None

    @property
    def perspective(self) -> bool:
        """False: the view is orthographic."""
        return False

    def project(self, points3d: ArrayLike) -> FloatArray:
        """Orthographic projection of (..., 3) world points to (..., 2) plane coordinates."""
        p = _points(points3d, 3, "points3d") - self.origin
        rhs = np.stack([p @ self.u, p @ self.v], axis=-1)
        return np.asarray(rhs @ self._gram_inv.T, dtype=np.float64)

    def unproject_to_plane(self, points2d: ArrayLike, plane_point: ArrayLike) -> FloatArray:
        """Cast (..., 2) drawing points along the view onto the plane through ``plane_point``."""
        ab = _points(points2d, 2, "points2d")
        pp = _vec3(plane_point, "plane_point")
        # One matrix product, then a shift along the (unit) view direction: the
        # orthographic case of _cast, without broadcasting rays.
        on_drawing = ab @ np.stack([self.u, self.v]) + self.origin
        shift = pp @ self._dir - on_drawing @ self._dir
        return np.asarray(on_drawing + shift[..., None] * self._dir, dtype=np.float64)

    def view_direction(self, at: ArrayLike) -> FloatArray:
        """The constant unit view direction, broadcast to ``at``'s shape."""
        a = _points(at, 3, "at")
        return np.asarray(np.broadcast_to(self._dir, a.shape).copy(), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class CameraView:
    """A Blender camera as a view.

    Parameters
    ----------
    world_to_ndc : array_like, shape (4, 4)
        ``projection @ inverse(camera.matrix_world)`` with
        ``projection = camera.calc_matrix_camera(depsgraph, x=W, y=H)``.
    camera_matrix : array_like, shape (4, 4)
        ``camera.matrix_world``: its translation is the eye, its -Z the forward axis.
    perspective : bool
        True for a perspective camera (``type == 'PERSP'``), False for orthographic.

    Examples
    --------
    >>> cam = np.eye(4); cam[:3, 3] = [0, 0, 10]             # at z=10 looking down -Z
    >>> proj = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, -0.2], [0, 0, -1, 0]])
    >>> cv = CameraView(proj @ np.linalg.inv(cam), cam, perspective=True)
    >>> cv.project([[1.0, 0.0, 0.0]]).tolist()
    [[0.55, 0.5]]
    >>> np.round(cv.unproject_to_plane([[0.55, 0.5]], [0, 0, 0]), 9).tolist()
    [[1.0, 0.0, 0.0]]
    """

    world_to_ndc: FloatArray
    camera_matrix: FloatArray
    perspective: bool
    _ndc_to_world: FloatArray = field(init=False, repr=False)
    _eye: FloatArray = field(init=False, repr=False)
    _forward: FloatArray = field(init=False, repr=False)
    _aspect: float = field(init=False, repr=False)

    def __post_init__(self) -> None:
        m = _points(self.world_to_ndc, 4, "world_to_ndc")
        c = _points(self.camera_matrix, 4, "camera_matrix")
        if m.shape != (4, 4) or c.shape != (4, 4):
            raise MatchError(f"view: camera matrices must be 4×4, got {m.shape} and {c.shape}")
        if abs(np.linalg.det(m)) < _EPS:
            raise MatchError("view: world_to_ndc is singular")
        m = m.copy()
        c = c.copy()
        m.setflags(write=False)
        c.setflags(write=False)
        object.__setattr__(self, "world_to_ndc", m)
        object.__setattr__(self, "camera_matrix", c)
        object.__setattr__(self, "perspective", bool(self.perspective))
        object.__setattr__(self, "_ndc_to_world", np.linalg.inv(m))
        object.__setattr__(self, "_eye", c[:3, 3].copy())
        object.__setattr__(self, "_forward", -_unit(c[:3, 2].copy(), "camera Z axis"))
        # world_to_ndc = projection @ inverse(camera_matrix): the projection's diagonal
        # scales camera x and y to the frame, so their ratio is the frame's shape.
        proj = m @ c
        sx, sy = abs(float(proj[0, 0])), abs(float(proj[1, 1]))
        if not (sx > _EPS and sy > _EPS and np.isfinite(sy / sx)):
            raise MatchError("view: the camera projection has no frame size (zero x or y scale)")
        object.__setattr__(self, "_aspect", sy / sx)

    @property
    def forward(self) -> FloatArray:
        """Unit camera forward axis (-Z of ``camera_matrix``): the cast-plane normal."""
        return self._forward.copy()

    @property
    def aspect(self) -> float:
        """Frame width over height as displayed (world units at a depth; pixel aspect included).

        Read from the projection, ``|P[1, 1] / P[0, 0]|`` with
        ``P = world_to_ndc @ camera_matrix``.
        """
        return self._aspect

    def screen_view(self) -> ScreenView:
        """This camera in isotropic screen space (see the module docstring)."""
        return ScreenView(self)

    @property
    def eye(self) -> FloatArray | None:
        """Camera position for a perspective camera, None when orthographic."""
        return self._eye.copy() if self.perspective else None

    def project(self, points3d: ArrayLike) -> FloatArray:
        """(..., 3) world points to (..., 2) camera frame coordinates in [0, 1] (bottom-left 0)."""
        p = _points(points3d, 3, "points3d")
        m = self.world_to_ndc
        h = p @ m[:3, :3].T + m[:3, 3]
        w = p @ m[3, :3] + m[3, 3]
        if np.any(np.abs(w) < _EPS):
            raise MatchError("view: a point lies in the camera's eye plane and cannot be projected")
        ndc = h[..., :2] / w[..., None]
        return np.asarray((ndc + 1.0) * 0.5, dtype=np.float64)

    def _unproject_ndc(self, xy: FloatArray, z: float) -> FloatArray:
        inv = self._ndc_to_world
        h = xy[..., :1] * inv[:, 0] + xy[..., 1:] * inv[:, 1] + z * inv[:, 2] + inv[:, 3]
        return np.asarray(h[..., :3] / h[..., 3:], dtype=np.float64)

    def unproject_to_plane(self, points2d: ArrayLike, plane_point: ArrayLike) -> FloatArray:
        """Cast (..., 2) frame points through the camera onto the plane through ``plane_point``.

        The plane faces the camera (normal = :attr:`forward`).
        """
        xy = _points(points2d, 2, "points2d") * 2.0 - 1.0
        pp = _vec3(plane_point, "plane_point")
        near = self._unproject_ndc(xy, -1.0)
        far = self._unproject_ndc(xy, 0.5)
        if self.perspective:
            origins = np.broadcast_to(self._eye, near.shape)
            dirs = far - self._eye
        else:
            origins = near
            dirs = far - near
        return _cast(origins, dirs, pp, self._forward)

    def view_direction(self, at: ArrayLike) -> FloatArray:
        """Unit direction of the viewing ray through ``at`` (..., 3), away from the camera."""
        a = _points(at, 3, "at")
        if not self.perspective:
            return np.asarray(np.broadcast_to(self._forward, a.shape).copy(), dtype=np.float64)
        d = a - self._eye
        n = np.linalg.norm(d, axis=-1, keepdims=True)
        if np.any(n < _EPS):
            raise MatchError("view: view direction asked at the camera's eye")
        return np.asarray(d / n, dtype=np.float64)


@dataclass(frozen=True, eq=False)
class ScreenView:
    """A camera in isotropic screen space: 2D ``(x · aspect, y)`` for frame coordinates (x, y).

    Parameters
    ----------
    camera : CameraView

    Examples
    --------
    >>> cam = np.eye(4); cam[:3, 3] = [0, 0, 10]
    >>> proj = np.diag([1.0 / 1.6, 1.0 / 0.9, -0.1, 1.0])          # 16:9 orthographic
    >>> sv = CameraView(proj @ np.linalg.inv(cam), cam, perspective=False).screen_view()
    >>> np.round(sv.scale, 12).tolist()
    [1.777777777778, 1.0]
    >>> np.round(sv.project([[0.8, 0.45, 0.0], [0.0, 0.0, 0.0]]), 9).tolist()
    [[1.333333333, 0.75], [0.888888889, 0.5]]
    """

    camera: CameraView

    @property
    def scale(self) -> FloatArray:
        """``(aspect, 1)``: frame coordinates times this are screen coordinates."""
        return np.array([self.camera.aspect, 1.0])

    @property
    def forward(self) -> FloatArray:
        return self.camera.forward

    @property
    def eye(self) -> FloatArray | None:
        return self.camera.eye

    @property
    def perspective(self) -> bool:
        return self.camera.perspective

    def to_screen(self, points2d: ArrayLike) -> FloatArray:
        """(..., 2) normalised frame coordinates to screen coordinates."""
        return np.asarray(_points(points2d, 2, "points2d") * self.scale, dtype=np.float64)

    def to_frame(self, points2d: ArrayLike) -> FloatArray:
        """(..., 2) screen coordinates back to normalised frame coordinates."""
        return np.asarray(_points(points2d, 2, "points2d") / self.scale, dtype=np.float64)

    def project(self, points3d: ArrayLike) -> FloatArray:
        """(..., 3) world points to (..., 2) screen coordinates."""
        return np.asarray(self.camera.project(points3d) * self.scale, dtype=np.float64)

    def unproject_to_plane(self, points2d: ArrayLike, plane_point: ArrayLike) -> FloatArray:
        """Cast (..., 2) screen points through the camera onto the plane through ``plane_point``."""
        return self.camera.unproject_to_plane(self.to_frame(points2d), plane_point)

    def view_direction(self, at: ArrayLike) -> FloatArray:
        return self.camera.view_direction(at)
