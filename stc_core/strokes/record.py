"""Strokes with their role, placement and timing: the in-memory stroke file."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import StrokeError, StrokeFileError
from ..io._common import ERR_TOO_MANY, MAX_POINTS_PER_STROKE
from .roles import ROLES
from .stroke import PARAMETERISATIONS, Parameterisation, Stroke

ERR_PLACEMENT = "needs exactly one of 'plane' or 'camera'"
ERR_PARALLEL = "u and v are parallel"
ERR_ZERO = "is the zero vector"
ERR_ROLE = "unknown role"
ERR_TIME_RANGE = "must lie in [0, 1]"
ERR_KEY_TIME = "a 'key' stroke needs a 'time' unless the file has an 'stc' stroke to place it on"

Vec3 = tuple[float, float, float]


# -- data model -----------------------------------------------------------------
def _vec3(values: ArrayLike, where: str) -> Vec3:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise StrokeFileError("Plane", where, "must be 3 finite numbers") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise StrokeFileError("Plane", where, "must be 3 finite numbers")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Plane:
    """A drawing plane in world space: ``(a, b) -> origin + a u + b v``.

    The plane is seen orthographically along :attr:`view_direction`
    ``= -(u × v)``. ``u`` and ``v`` need not be unit or orthogonal, but must be
    finite, non-zero and not parallel.

    Examples
    --------
    >>> p = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))   # Blender's front view
    >>> p.view_direction
    (0.0, 1.0, 0.0)
    >>> p.to_world([[2.0, 3.0]]).tolist()
    [[2.0, 0.0, 3.0]]
    """

    origin: Vec3
    u: Vec3
    v: Vec3

    def __post_init__(self) -> None:
        o, u, v = _vec3(self.origin, "origin"), _vec3(self.u, "u"), _vec3(self.v, "v")
        for name, vec in (("u", u), ("v", v)):
            if not any(vec):
                raise StrokeFileError("Plane", name, ERR_ZERO)
        nu, nv = math.hypot(*u), math.hypot(*v)
        cross = np.cross(u, v)
        # Relative test so that tiny-but-valid axes are accepted.
        if float(np.linalg.norm(cross)) <= 1e-9 * nu * nv:
            raise StrokeFileError("Plane", "u", ERR_PARALLEL)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "v", v)

    @property
    def normal(self) -> Vec3:
        """Unit ``u × v`` (points towards the viewer)."""
        n = np.cross(self.u, self.v)
        n = n / np.linalg.norm(n)
        return (float(n[0]), float(n[1]), float(n[2]))

    @property
    def view_direction(self) -> Vec3:
        """Unit direction the plane is looked at along, ``-normal``."""
        n = self.normal
        return (-n[0] + 0.0, -n[1] + 0.0, -n[2] + 0.0)

    def to_world(self, ab: ArrayLike) -> FloatArray:
        """World points of plane coordinates, shape ``(..., 2) -> (..., 3)``."""
        arr = np.asarray(ab, dtype=np.float64)
        if arr.ndim == 0 or arr.shape[-1] != 2:
            raise StrokeFileError(
                "Plane", "to_world", f"needs (..., 2) coordinates, got {arr.shape}"
            )
        o, u, v = (np.asarray(x) for x in (self.origin, self.u, self.v))
        return np.asarray(o + arr[..., :1] * u + arr[..., 1:] * v, dtype=np.float64)

    def to_json(self) -> dict[str, list[float]]:
        return {"origin": list(self.origin), "u": list(self.u), "v": list(self.v)}


#: Default placement of 2D formats (InkML, SVG): the world XZ plane seen from -Y,
#: i.e. Blender's front view.
DEFAULT_PLANE: Final = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class StrokeRecord:
    """A stroke with its role in the animation.

    ``time`` is the normalised animation time in [0, 1]. A ``"key"`` stroke
    without one is placed on the file's STC where it was drawn (u* -> t*, see
    :meth:`~stc_core.shot.model.Shot.key_time`); without an STC it needs one.
    ``parameterisation`` is how the stroke should be parameterised by
    default: ``"uniform"`` (the paper's default) or ``"arc_length"`` for
    strokes without timing such as SVG paths.
    """

    stroke: Stroke
    role: str = "stc"
    time: float | None = None
    name: str | None = None
    parameterisation: Parameterisation = "uniform"

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise StrokeFileError(self.stroke.label, "role", f"{ERR_ROLE} {self.role!r}")
        if self.parameterisation not in PARAMETERISATIONS:
            raise StrokeFileError(
                self.stroke.label, "parameterisation", f"unknown {self.parameterisation!r}"
            )
        if self.time is not None and not (math.isfinite(self.time) and 0.0 <= self.time <= 1.0):
            raise StrokeFileError(self.stroke.label, "time", f"{ERR_TIME_RANGE}, got {self.time}")


@dataclass(frozen=True)
class StrokeFile:
    """The content of one stroke file. Exactly one of ``plane`` and ``camera`` is set."""

    strokes: tuple[StrokeRecord, ...]
    plane: Plane | None = None
    camera: str | None = None
    fps: float | None = None
    frame_range: tuple[int, int] | None = None
    name: str | None = None
    source: str = field(default="<memory>", compare=False)

    def __post_init__(self) -> None:
        if not self.strokes:
            raise StrokeFileError(self.source, "strokes", "needs at least one stroke")
        if (self.plane is None) == (self.camera is None):
            raise StrokeFileError(self.source, "", ERR_PLACEMENT)
        if not any(r.role == "stc" for r in self.strokes):
            for i, r in enumerate(self.strokes):
                if r.role == "key" and r.time is None:
                    raise StrokeFileError(self.source, f"strokes[{i}].time", ERR_KEY_TIME)
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise StrokeFileError(self.source, "fps", "must be positive")
        if self.frame_range is not None and not self.frame_range[0] < self.frame_range[1]:
            raise StrokeFileError(self.source, "frame_range", "start must be < end")


def make_stroke(
    points: FloatArray,
    times: FloatArray | None,
    pressure: FloatArray | None,
    source: str,
    where: str,
) -> Stroke:
    """Build a :class:`Stroke`, turning its :class:`StrokeError` into a :class:`StrokeFileError`."""
    if points.shape[0] > MAX_POINTS_PER_STROKE:
        raise StrokeFileError(
            source, where, f"{ERR_TOO_MANY} ({points.shape[0]} > {MAX_POINTS_PER_STROKE})"
        )
    label = f"{source}: {where}"
    try:
        return Stroke(points, times, pressure, label=label)
    except StrokeError as exc:
        msg = str(exc)
        msg = msg[len(label) + 2 :] if msg.startswith(label + ": ") else msg
        raise StrokeFileError(source, where, msg) from None


def resolve_placement(
    source: str, plane: Plane | None, camera: str | None
) -> tuple[Plane | None, str | None]:
    """Placement for a 2D format: the given one, else :data:`DEFAULT_PLANE`."""
    if plane is not None and camera is not None:
        raise StrokeFileError(source, "", ERR_PLACEMENT)
    if plane is None and camera is None:
        return DEFAULT_PLANE, None
    return plane, camera


def records_from_arrays(
    strokes: Sequence[tuple[str, FloatArray, FloatArray | None, FloatArray | None]],
    source: str,
    parameterisation: Parameterisation = "uniform",
) -> tuple[StrokeRecord, ...]:
    """Role-``stc`` records for 2D formats from ``(where, points, times, pressure)``."""
    return tuple(
        StrokeRecord(
            make_stroke(p, t, f, source, where), name=where, parameterisation=parameterisation
        )
        for where, p, t, f in strokes
    )
