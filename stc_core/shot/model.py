"""The shot: a base DLOA with an ordered stack of refinement layers (paper §5).

A :class:`Shot` is one re-editable description of an animation:

- a **base** for the primary body line: an STC stroke synthesised by the
  classifier (:class:`StcBase`, with a mode override) or keyframed lines
  (:class:`KeyframedBase`, §4.1);
- an ordered stack of **layers** (:mod:`.layers`), each naming its body line:
  over-sketched keys (absolute), waves (relative), twist cans;
- **secondary lines**: keys drawn on other planes for other body lines, their
  root snapped to the parent line in 3D;
- the placement (a 3D :class:`~.stroke_file.Plane` or a camera name), frame
  range, fps and the **bindings** ``{body_line: (from_bone, to_bone)}``.

:meth:`Shot.evaluate` turns it into one final :class:`~.dloa.Dloa` per body
line plus the twist γ(s, t) of each. Layers are applied bottom-up in polar form
on a uniform s grid of ``n_segments`` segments: over-sketched keys replace the
shape over their interval, waves add angle offsets, so re-drawing the base
(:meth:`Shot.with_base_stroke`) keeps every layer.

Timing an over-sketched key (§5.1)
----------------------------------
:meth:`Shot.key_time` maps a new key stroke to t*: u* is the parameter of the
STC point nearest to the key stroke's arc-length midpoint. For a
path-following base, t* is the time whose window is *centred* on u*:
``w(0.5, t*) = u*``, i.e. t* = (u* - b/2)/(1 - b). For other bases (bounce,
roll, keyframed) t* is the best match: the time, on a grid of
:data:`TIME_SEARCH_SAMPLES`, at which the base line's midpoint x(0.5, t)
comes nearest to c(u*) (to the key's midpoint for a keyframed base). t* is
clamped into [:data:`KEY_TIME_MARGIN`, 1 - margin] since keys live in (0, 1).
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Final

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..dloa.classify import AUTO, STC_MODES, Classification, synthesise
from ..dloa.path import PathFollowingDloa, resolve_b
from ..dloa.polar import PolarLines, as_param, polar_integrate, resample_line
from ..dloa.surface import Dloa, GridDloa, frames_to_t
from ..errors import ShotError
from ..io.stroke_json import _raw_samples
from ..strokes.record import Plane
from ..strokes.stroke import PARAMETERISATIONS, Parameterisation, Stroke
from .common import PRIMARY
from .dynamics import DynamicsLayer, FollowThrough
from .keys import KeyAnchors, Keyframe, KeyLayer, SketchedKey, keyframed_dloa
from .layer import LAYER_KINDS, Layer, ShapeLayer
from .secondary import SecondaryLine
from .twist import ZERO_TWIST, TwistField, TwistLayer
from .wave import WaveLayer

__all__ = [
    "MODES",
    "EvaluatedShot",
    "KeyframedBase",
    "LayeredDloa",
    "Lift",
    "Shot",
    "ShotError",
    "SnappedDloa",
    "StcBase",
    "scaled_stroke",
    "snap_roots",
    "snap_roots_3d",
]

MODES: Final = STC_MODES
DEFAULT_SEGMENTS: Final = 64
TIME_SEARCH_SAMPLES: Final = 1001
KEY_TIME_MARGIN: Final = 1e-3
#: Smallest angle (degrees) between a snapped secondary plane and its parent's plane:
#: nearer to parallel, the planes' intersection with the parent line is ill-defined.
MIN_SNAP_PLANE_ANGLE: Final = 10.0


# -- bases --------------------------------------------------------------------------------
@dataclass(frozen=True)
class StcBase:
    """A space-time curve, synthesised by the classifier (``mode`` overrides it).

    ``b`` (window width) or ``body_length`` (eq. 6) may be given, not both.
    """

    stroke: Stroke
    mode: str = AUTO
    b: float | None = None
    body_length: float | None = None
    parameterisation: Parameterisation = "uniform"
    name: str | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ShotError(f"base: unknown mode {self.mode!r} (choose from {', '.join(MODES)})")
        if self.parameterisation not in PARAMETERISATIONS:
            raise ShotError(f"base: unknown parameterisation {self.parameterisation!r}")
        resolve_b(self.stroke, self.b, self.body_length, "base")  # validates b / body_length

    def synthesise(self) -> tuple[Dloa, Classification]:
        """The base DLOA and the classifier's evidence."""
        return synthesise(
            self.stroke,
            mode=self.mode,
            b=self.b,
            body_length=self.body_length,
            parameterisation=self.parameterisation,
        )


@dataclass(frozen=True)
class KeyframedBase:
    """Keyframed lines (§4.1); key times strictly increasing in [0, 1]."""

    keys: tuple[Keyframe, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "keys", tuple(self.keys))
        times = [k.time for k in self.keys]
        if not times or any(b <= a for a, b in itertools.pairwise(times)):
            raise ShotError(f"base keys: times must be strictly increasing, got {times}")

    def synthesise(self, n_points: int) -> tuple[Dloa, Classification | None]:
        return keyframed_dloa(self.keys, n_points), None


Base = StcBase | KeyframedBase


# -- evaluated DLOAs ----------------------------------------------------------------------
class LayeredDloa(GridDloa):
    """A base DLOA with layers applied in polar form, on ``n_segments`` uniform segments.

    A dynamics layer is simulated once over the shot on the layers below it:
    it needs ``duration`` (seconds from t = 0 to t = 1) and pins the line at
    ``key_times`` (the base's keys) and at the over-sketched keys below it.
    """

    def __init__(
        self,
        base: Dloa,
        layers: tuple[ShapeLayer | DynamicsLayer, ...],
        n_segments: int,
        duration: float | None = None,
        key_times: tuple[float, ...] = (),
    ):
        self.base = base
        self.layers = layers
        self.n_segments = int(n_segments)
        self.s_grid = np.linspace(0.0, 1.0, self.n_segments + 1)
        # Each key layer is anchored once on the layers below it (bottom-up); each
        # dynamics layer is simulated once on them.
        self.anchors: list[KeyAnchors | FollowThrough | None] = []
        pins = list(key_times)
        for i, layer in enumerate(layers):
            below = functools.partial(self._psi, upto=i)
            if isinstance(layer, KeyLayer):
                self.anchors.append(layer.anchor(below, self.n_segments))
                pins.extend(layer.times.tolist())
            elif isinstance(layer, DynamicsLayer) and not layer.is_rigid:
                self.anchors.append(layer.simulate(below, self.n_segments, duration, pins))
            else:
                self.anchors.append(None)

    def _psi(self, t: FloatArray, upto: int) -> PolarLines:
        tt = np.clip(t, 0.0, 1.0)
        p = self.base.polar(tt, self.n_segments)
        for layer, anchors in zip(self.layers[:upto], self.anchors, strict=False):
            if isinstance(layer, KeyLayer):
                assert isinstance(anchors, KeyAnchors)
                p = layer.apply(p, tt, anchors)
            elif isinstance(layer, DynamicsLayer):
                if isinstance(anchors, FollowThrough):
                    p = anchors.apply(p, tt)
            else:
                p = layer.apply(p, tt)
        return p

    def psi(self, t: FloatArray) -> PolarLines:
        """Polar form after every layer, at times t (F,) (clamped to [0, 1])."""
        return self._psi(t, len(self.layers))

    def polar(self, t: ArrayLike, n_segments: int) -> PolarLines:
        if n_segments == self.n_segments and not isinstance(n_segments, bool):
            return self.psi(np.atleast_1d(np.asarray(t, dtype=np.float64)))
        return super().polar(t, n_segments)

    def lines(self, t: FloatArray) -> FloatArray:
        p = self.psi(t)
        return polar_integrate(p.theta, np.maximum(p.lengths, 0.0), p.root)


def snap_roots(
    parent_lines: FloatArray,
    parent_plane: Plane,
    plane: Plane,
    free_roots: FloatArray,
) -> tuple[FloatArray, FloatArray]:
    """Roots on ``plane`` where it cuts the parent polylines (paper §7.1), per frame.

    Parameters
    ----------
    parent_lines : ndarray, shape (F, S, 2)
        The parent DLOA's lines (piecewise linear in s) in ``parent_plane`` coordinates.
    parent_plane, plane : Plane
        Planes of the parent line and of the secondary line.
    free_roots : ndarray, shape (F, 2)
        The secondary line's own roots in ``plane`` coordinates; when the plane
        cuts the parent more than once, the crossing nearest to it is used.

    Returns
    -------
    roots : ndarray, shape (F, 2)
        In ``plane`` coordinates.
    snapped : ndarray of bool, shape (F,)
        False where the plane misses the parent line; the root is then the
        parent point nearest to the plane, projected onto it.

    Examples
    --------
    >>> front = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))
    >>> side = Plane((0.5, 0, 0), (0, 1, 0), (0, 0, 1))
    >>> line = np.array([[[0.0, 0.0], [1.0, 1.0]]])
    >>> r, ok = snap_roots(line, front, side, np.zeros((1, 2)))
    >>> r.tolist(), ok.tolist()
    ([[0.0, 0.5]], [True])
    """
    return snap_roots_3d(parent_plane.to_world(parent_lines), plane, free_roots)


def snap_roots_3d(
    parent_points: FloatArray, plane: Plane, free_roots: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """:func:`snap_roots` for a parent line already in 3D, ``parent_points`` (F, S, 3)."""
    X = np.asarray(parent_points, dtype=np.float64)
    o = np.asarray(plane.origin)
    n = np.asarray(plane.normal)
    d = (X - o) @ n  # signed distances (F, S)
    d0, d1 = d[:, :-1], d[:, 1:]
    crosses = (np.minimum(d0, d1) <= 0.0) & (np.maximum(d0, d1) >= 0.0)
    denom = d0 - d1
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(denom != 0.0, d0 / np.where(denom != 0.0, denom, 1.0), 0.0)
    a = np.clip(a, 0.0, 1.0)
    cand = X[:, :-1] + a[..., None] * (X[:, 1:] - X[:, :-1])  # (F, S-1, 3)
    free_w = plane.to_world(free_roots)
    dist = np.linalg.norm(cand - free_w[:, None, :], axis=-1)
    dist = np.where(crosses, dist, np.inf)
    j = np.argmin(dist, axis=1)
    f = np.arange(X.shape[0])
    snapped = np.isfinite(dist[f, j])
    best = cand[f, j]
    if not np.all(snapped):
        near = np.argmin(np.abs(d), axis=1)
        miss = X[f, near] - d[f, near][:, None] * n  # projected onto the plane
        best = np.where(snapped[:, None], best, miss)
    return _plane_coords(plane, best), snapped


def _plane_coords(plane: Plane, points: FloatArray) -> FloatArray:
    """Coordinates (a, b) with origin + a u + b v = point, for points on the plane."""
    u, v = np.asarray(plane.u), np.asarray(plane.v)
    basis = np.stack([u, v], axis=-1)  # (3, 2)
    gram = basis.T @ basis
    rhs = (points - np.asarray(plane.origin)) @ basis  # (F, 2)
    return np.asarray(np.linalg.solve(gram, rhs.T).T, dtype=np.float64)


#: Lines of a view (..., 2) -> the 3D points (..., 3) they stand for.
Lift = Callable[[FloatArray], FloatArray]


class SnappedDloa(GridDloa):
    """A secondary line translated each frame so its root lies on its parent line (3D)."""

    def __init__(self, inner: GridDloa, parent: GridDloa, lift: Lift, plane: Plane) -> None:
        self.inner = inner
        self.parent = parent
        self.lift = lift
        self.plane = plane
        self.s_grid = inner.s_grid

    def roots(self, t: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Snapped roots (F, 2) in this line's plane coordinates and the snapped mask (F,)."""
        own = self.inner.lines(t)
        return snap_roots_3d(self.lift(self.parent.lines(t)), self.plane, own[:, 0])

    def lines(self, t: FloatArray) -> FloatArray:
        own = self.inner.lines(t)
        roots, _ = snap_roots_3d(self.lift(self.parent.lines(t)), self.plane, own[:, 0])
        return np.asarray(own - own[:, :1] + roots[:, None, :], dtype=np.float64)


@dataclass(frozen=True, eq=False)
class EvaluatedShot:
    """The final DLOA, twist field and plane of every body line of a shot."""

    dloas: dict[str, Dloa]
    twist: dict[str, TwistField]
    planes: dict[str, Plane | None]
    classification: Classification | None = None

    def lines(self, t: ArrayLike, n_points: int = 65) -> dict[str, FloatArray]:
        """Every body line's points (F, n_points, 2) at times t (F,)."""
        s = np.linspace(0.0, 1.0, n_points)
        return {name: d.evaluate(s, t) for name, d in self.dloas.items()}


# -- the shot ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Shot:
    """A re-editable animation: base, layers, secondary lines, placement, timing, bindings.

    Examples
    --------
    >>> stc = Stroke([[0, 0], [1, 0], [2, 0], [3, 0], [4, 0]])
    >>> shot = Shot(StcBase(stc, mode="path", b=0.25), camera="Camera")
    >>> d = shot.evaluate().dloas["primary"]
    >>> np.round(d.evaluate_at([0.0, 1.0], 0.0), 9).tolist()
    [[0.0, 0.0], [1.0, 0.0]]
    """

    base: Base
    layers: tuple[Layer, ...] = ()
    secondaries: tuple[SecondaryLine, ...] = ()
    plane: Plane | None = None
    camera: str | None = None
    fps: float | None = None
    frame_range: tuple[int, int] | None = None
    bindings: Mapping[str, tuple[str, str]] = field(default_factory=dict)
    n_segments: int = DEFAULT_SEGMENTS
    name: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.base, StcBase | KeyframedBase):
            raise ShotError(f"shot: base must be StcBase or KeyframedBase, got {self.base!r:.60}")
        object.__setattr__(self, "layers", tuple(self.layers))
        object.__setattr__(self, "secondaries", tuple(self.secondaries))
        bindings = dict(self.bindings)
        for line, bones in bindings.items():
            if not isinstance(bones, tuple | list) or len(bones) != 2:
                raise ShotError(f"shot: binding {line!r} must be (from_bone, to_bone)")
        object.__setattr__(self, "bindings", {k: tuple(v) for k, v in bindings.items()})
        if (self.plane is None) == (self.camera is None):
            raise ShotError("shot: needs exactly one of 'plane' or 'camera'")
        if self.camera is not None and (not isinstance(self.camera, str) or not self.camera):
            raise ShotError("shot: camera must be a non-empty name")
        if self.fps is not None and not (np.isfinite(self.fps) and self.fps > 0):
            raise ShotError(f"shot: fps must be positive, got {self.fps}")
        if self.frame_range is not None:
            start, end = self.frame_range
            if not start < end:
                raise ShotError(f"shot: frame_range start must be < end, got {self.frame_range}")
        n = self.n_segments
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or not 1 <= n <= 4096:
            raise ShotError(f"shot: n_segments must be an integer in [1, 4096], got {n!r}")
        object.__setattr__(self, "n_segments", int(n))
        names = [PRIMARY]
        for sec in self.secondaries:
            if sec.name in names:
                raise ShotError(f"shot: two body lines named {sec.name!r}")
            if sec.parent not in names:
                raise ShotError(
                    f"secondary line {sec.name!r}: parent {sec.parent!r} must be 'primary' "
                    "or an earlier secondary line"
                )
            if sec.snap and (self.plane is not None or sec.parent != PRIMARY):
                self._check_snap_plane(sec)
            names.append(sec.name)
        for i, layer in enumerate(self.layers):
            if not isinstance(layer, tuple(LAYER_KINDS.values())):
                raise ShotError(f"shot: layers[{i}] is not a layer: {layer!r:.60}")
            if layer.body_line not in names:
                raise ShotError(f"shot: layers[{i}] names unknown body line {layer.body_line!r}")
        for line, bones in self.bindings.items():
            if line not in names:
                raise ShotError(f"shot: binding for unknown body line {line!r}")
            if not all(isinstance(b, str) and b for b in bones):
                raise ShotError(f"shot: binding {line!r} must be (from_bone, to_bone) names")
        for line in names:
            # Unplaced keys get distinct stand-in times: only names are checked here.
            times = {
                k: -1.0 - i if t is None else t
                for i, (k, t) in enumerate(self._key_times(line).items())
            }
            for layer in self.layers:
                if isinstance(layer, TwistLayer) and layer.body_line == line:
                    layer.field(times, check=True)  # unknown key names, duplicate cans

    def _check_snap_plane(self, sec: SecondaryLine, normal: ArrayLike | None = None) -> None:
        """Refuse a snapped secondary line whose plane is (nearly) parallel to its parent's.

        ``normal`` is the parent's plane normal for a camera shot's main line
        (the camera's forward axis, known only with the camera).
        """
        if normal is None:
            if sec.parent == PRIMARY:
                assert self.plane is not None
                normal = self.plane.normal
            else:
                normal = next(s.plane for s in self.secondaries if s.name == sec.parent).normal
        n = np.asarray(normal, dtype=np.float64)
        cos = abs(float(np.dot(n / np.linalg.norm(n), sec.plane.normal)))
        angle = float(np.degrees(np.arccos(min(cos, 1.0))))
        if angle < MIN_SNAP_PLANE_ANGLE:
            raise ShotError(
                f"secondary line {sec.name!r}: its plane is {angle:.1f}° from the plane of "
                f"{sec.parent!r} (snapping needs at least {MIN_SNAP_PLANE_ANGLE:g}°): it cannot "
                "cut the parent line; draw it from another view or turn snapping off"
            )

    # -- queries ---------------------------------------------------------------------
    @property
    def body_lines(self) -> tuple[str, ...]:
        """Names of the body lines: ``"primary"`` then the secondary lines in order."""
        return (PRIMARY, *(s.name for s in self.secondaries))

    def _key_times(self, body_line: str) -> dict[str, float | None]:
        """Named keys of a body line (base, secondary, over-sketched) -> time, for cans.

        A name given to two keys of the line is left out, so a can on it is refused.
        """
        keys: list[Keyframe | SketchedKey] = []
        if body_line == PRIMARY and isinstance(self.base, KeyframedBase):
            keys.extend(self.base.keys)
        for sec in self.secondaries:
            if sec.name == body_line:
                keys.extend(sec.keys)
        for layer in self.layers:
            if isinstance(layer, KeyLayer) and layer.body_line == body_line:
                keys.extend(layer.keys)
        names = [k.name for k in keys if k.name]
        return {k.name: k.time for k in keys if k.name and names.count(k.name) == 1}

    def key_layer(self, body_line: str = PRIMARY) -> tuple[int, KeyLayer] | None:
        """Index and layer of the first key layer of a body line, if any."""
        for i, layer in enumerate(self.layers):
            if isinstance(layer, KeyLayer) and layer.body_line == body_line:
                return i, layer
        return None

    def t_of_frames(self, frames: ArrayLike) -> FloatArray:
        """Normalised time of scene frames through :attr:`frame_range`."""
        if self.frame_range is None:
            raise ShotError("shot: has no frame_range")
        return frames_to_t(frames, *self.frame_range)

    # -- evaluation --------------------------------------------------------------------
    def base_dloa(self) -> tuple[Dloa, Classification | None]:
        """The primary line's base DLOA (before layers) and the classifier's evidence."""
        if isinstance(self.base, StcBase):
            return self.base.synthesise()
        return self.base.synthesise(self.n_segments + 1)

    def check_camera_snapping(self, forward: ArrayLike) -> None:
        """Refuse snapped secondary lines of a camera shot parallel to the camera's view plane."""
        for sec in self.secondaries:
            if sec.snap and sec.parent == PRIMARY:
                self._check_snap_plane(sec, forward)

    @property
    def duration(self) -> float | None:
        """Seconds from t = 0 to t = 1 (frame range and fps), when the shot has both."""
        if self.frame_range is None or self.fps is None:
            return None
        return float(self.frame_range[1] - self.frame_range[0]) / float(self.fps)

    def evaluate(self, lift: Lift | None = None, duration: float | None = None) -> EvaluatedShot:
        """Final DLOA and twist of every body line (unplaced keys placed first).

        ``lift`` turns main-view lines (..., 2) into 3D points (..., 3): a
        camera shot needs it to snap secondary lines to its main line (the
        body's depth comes from the rig, see :func:`stc_core.solve.solve_shot`);
        a plane shot lifts with its plane. ``duration`` (seconds, default
        :attr:`duration`) is what a dynamics layer simulates over.
        """
        if not self.is_placed:
            return self.placed().evaluate(lift, duration)
        seconds = self.duration if duration is None else duration
        base, cls = self.base_dloa()
        base_keys = (
            tuple(k.time for k in self.base.keys) if isinstance(self.base, KeyframedBase) else ()
        )
        dloas: dict[str, GridDloa] = {
            PRIMARY: LayeredDloa(
                base, self._shape_layers(PRIMARY), self.n_segments, seconds, base_keys
            )
        }
        planes: dict[str, Plane | None] = {PRIMARY: self.plane}
        for sec in self.secondaries:
            inner = LayeredDloa(
                sec.dloa(self.n_segments + 1),
                self._shape_layers(sec.name),
                self.n_segments,
                seconds,
                _secondary_key_times(sec),
            )
            if sec.snap:
                parent_plane = planes[sec.parent]
                if parent_plane is not None:
                    up: Lift = parent_plane.to_world
                elif lift is not None:
                    up = lift
                else:
                    raise ShotError(
                        f"secondary line {sec.name!r}: snapping to a line drawn through camera "
                        f"{self.camera!r} needs the body's depth: solve the shot on a rig "
                        "(or turn snapping off)"
                    )
                dloas[sec.name] = SnappedDloa(inner, dloas[sec.parent], up, sec.plane)
            else:
                dloas[sec.name] = inner
            planes[sec.name] = sec.plane
        twist = {name: self._twist(name) for name in self.body_lines}
        return EvaluatedShot(dict[str, Dloa](dloas), twist, planes, cls)

    def _shape_layers(self, body_line: str) -> tuple[ShapeLayer | DynamicsLayer, ...]:
        return tuple(
            layer
            for layer in self.layers
            if isinstance(layer, ShapeLayer | DynamicsLayer) and layer.body_line == body_line
        )

    def _twist(self, body_line: str) -> TwistField:
        layers = [x for x in self.layers if isinstance(x, TwistLayer) and x.body_line == body_line]
        if not layers:
            return ZERO_TWIST
        cans = tuple(c for layer in layers for c in layer.cans)
        times = {k: t for k, t in self._key_times(body_line).items() if t is not None}
        window = None
        if body_line == PRIMARY and any(c.u is not None for c in cans):
            base, _ = self.base_dloa()
            if not isinstance(base, PathFollowingDloa):
                kind = "keyframed" if isinstance(self.base, KeyframedBase) else type(base).__name__
                raise ShotError(
                    f"twist layer {body_line!r}: cans at 'u' need a path-following STC base "
                    f"(this base is {kind})"
                )
            window = base.window
        return TwistLayer(cans, body_line).field(times, window)

    def can_u(self, point: ArrayLike) -> float:
        """The STC parameter u of the curve point nearest to a drawn point (for cans at u)."""
        if not isinstance(self.base, StcBase):
            raise ShotError("shot: the base is keyframed; it has no STC to place a can on")
        p = as_param(point, "shot: can point", ndim=1)
        if p.shape != (2,):
            raise ShotError(f"shot: a can point is 2 numbers, got {p.tolist()}")
        curve = self.base.stroke.curve(self.base.parameterisation)
        return _nearest_parameter(curve.u, curve.points, p)

    def scaled_drawing(self, scale: ArrayLike) -> Shot:
        """The shot with the strokes drawn in its main view scaled by ``scale`` (sx, sy).

        Strokes of the primary line (base, its key, wave and can strokes) are
        scaled; secondary lines, drawn on their own planes, are not. Sample
        times, rest times and pressure are kept. A camera shot is analysed in
        screen space this way (:class:`~stc_core.matching.view.ScreenView`).
        """
        k = np.asarray(scale, dtype=np.float64).reshape(-1)
        if k.shape != (2,) or not np.all(np.isfinite(k)) or np.any(k <= 0.0):
            raise ShotError(f"shot: drawing scale must be 2 positive numbers, got {k.tolist()}")
        if np.all(k == 1.0):
            return self
        base: Base
        if isinstance(self.base, StcBase):
            base = dataclasses.replace(self.base, stroke=scaled_stroke(self.base.stroke, k))
        else:
            base = KeyframedBase(
                tuple(
                    dataclasses.replace(x, stroke=scaled_stroke(x.stroke, k))
                    for x in self.base.keys
                )
            )
        layers: list[Layer] = []
        for layer in self.layers:
            if layer.body_line != PRIMARY:
                layers.append(layer)
            elif isinstance(layer, KeyLayer):
                keys = tuple(
                    dataclasses.replace(x, stroke=scaled_stroke(x.stroke, k)) for x in layer.keys
                )
                layers.append(dataclasses.replace(layer, keys=keys))
            elif isinstance(layer, WaveLayer):
                layers.append(dataclasses.replace(layer, stroke=scaled_stroke(layer.stroke, k)))
            elif isinstance(layer, TwistLayer):
                cans = tuple(
                    c
                    if c.stroke is None
                    else dataclasses.replace(c, stroke=scaled_stroke(c.stroke, k))
                    for c in layer.cans
                )
                layers.append(dataclasses.replace(layer, cans=cans))
            else:
                layers.append(layer)
        return dataclasses.replace(self, base=base, layers=tuple(layers))

    # -- editing (each returns a new shot) -------------------------------------------------
    def with_base_stroke(self, stroke: Stroke) -> Shot:
        """The shot with its STC re-drawn; every layer (absolute and relative) is kept."""
        if not isinstance(self.base, StcBase):
            raise ShotError("shot: the base is keyframed; it has no STC stroke to re-draw")
        return dataclasses.replace(self, base=dataclasses.replace(self.base, stroke=stroke))

    def key_time(self, stroke: Stroke) -> float:
        """t* of a key stroke sketched over the base (module docstring), in (0, 1)."""
        mid = resample_line(stroke.points, 3)[1]
        base, _ = self.base_dloa()
        if isinstance(self.base, StcBase):
            curve = self.base.stroke.curve(self.base.parameterisation)
            u_star = _nearest_parameter(curve.u, curve.points, mid)
            if isinstance(base, PathFollowingDloa):
                v = (u_star - base.start) / (base.end - base.start)
                t_star = 0.5 if base.b >= 1.0 else (v - 0.5 * base.b) / (1.0 - base.b)
                return _clamp_key_time(t_star)
            target = curve.evaluate(u_star)
        else:
            target = mid
        t = np.linspace(0.0, 1.0, TIME_SEARCH_SAMPLES)
        centre = base.evaluate(np.array([0.5]), t)[:, 0]
        return _clamp_key_time(float(t[np.argmin(np.linalg.norm(centre - target, axis=-1))]))

    @property
    def is_placed(self) -> bool:
        """Whether every over-sketched key has a time."""
        return all(x.placed for x in self.layers if isinstance(x, KeyLayer))

    def placed(self) -> Shot:
        """The shot with every key that has no time placed at its :meth:`key_time`.

        Each key layer is put back in time order; two keys landing on the same
        time are refused, naming the layer and the time.
        """
        if self.is_placed:
            return self
        layers = list(self.layers)
        for i, layer in enumerate(layers):
            if not isinstance(layer, KeyLayer) or layer.placed:
                continue
            keys = sorted(
                (
                    k
                    if k.time is not None
                    else SketchedKey(k.stroke, self.key_time(k.stroke), None, k.name)
                    for k in layer.keys
                ),
                key=lambda k: float(k.time or 0.0),
            )
            for a, b in itertools.pairwise(keys):
                if a.time == b.time:
                    raise ShotError(
                        f"key layer {layer.body_line!r}: two keys land at t = {a.time} "
                        "(give one of them a 'time')"
                    )
            layers[i] = KeyLayer(tuple(keys), layer.body_line, layer.span)
        return dataclasses.replace(self, layers=tuple(layers))

    def with_keys_on_frames(self, t_frames: ArrayLike) -> Shot:
        """The shot with every over-sketched key moved to the nearest of the times ``t_frames``.

        So a key is met exactly on a frame (its blend weight is 1 only at t_k).
        A key stays where it is when the move would leave (0, 1) or its
        explicit interval, or change the order of its layer's keys.
        """
        grid = np.sort(as_param(t_frames, "shot: frame times", ndim=1))
        shot = self.placed()
        layers = list(shot.layers)
        for i, layer in enumerate(layers):
            if not isinstance(layer, KeyLayer) or not layer.keys:
                continue
            tk = layer.times
            near = grid[np.argmin(np.abs(grid[None, :] - tk[:, None]), axis=1)]
            iv = layer.intervals()
            ok = (near > 0.0) & (near < 1.0) & (near > iv[:, 0]) & (near < iv[:, 1])
            new = np.where(ok, near, tk)
            if np.any(np.diff(new) <= 0.0):
                new = tk
            keys = tuple(
                dataclasses.replace(k, time=float(t)) for k, t in zip(layer.keys, new, strict=True)
            )
            layers[i] = KeyLayer(keys, layer.body_line, layer.span)
        return dataclasses.replace(shot, layers=tuple(layers))

    def insert_key(
        self,
        stroke: Stroke,
        time: float | None = None,
        *,
        body_line: str = PRIMARY,
        name: str | None = None,
    ) -> Shot:
        """The shot with a key over-sketched at ``time`` (default: :meth:`key_time`).

        The key joins the body line's first key layer (a new one is put at the
        bottom of the stack, right over the base); intervals of its neighbours
        are reset to automatic.
        """
        if body_line not in self.body_lines:
            raise ShotError(f"insert key: unknown body line {body_line!r}")
        t = self.key_time(stroke) if time is None else time
        key = SketchedKey(stroke, t, None, name)
        found = self.placed().key_layer(body_line)
        layers = list(self.layers)
        if found is None:
            layers.insert(0, KeyLayer((key,), body_line))
        else:
            i, layer = found
            layers[i] = layer.with_key(key)
        return dataclasses.replace(self, layers=tuple(layers))

    def move_key(self, index: int, time: float, *, body_line: str = PRIMARY) -> Shot:
        """The shot with over-sketched key ``index`` of a body line moved to ``time``.

        ``time`` must lie in (0, 1) and keep the key order.
        """
        found = self.key_layer(body_line)
        if found is None:
            raise ShotError(f"move key: body line {body_line!r} has no over-sketched keys")
        i, layer = found
        layers = list(self.layers)
        layers[i] = layer.with_key_moved(index, time)
        return dataclasses.replace(self, layers=tuple(layers))


def _secondary_key_times(sec: SecondaryLine) -> tuple[float, ...]:
    """Times in [0, 1] a secondary line's keys are met at (every repeat of a looped one)."""
    times = np.array([k.time for k in sec.keys], dtype=np.float64)
    if sec.period is None or times.size == 1:
        return tuple(times.tolist())
    first = math.floor((0.0 - times[-1]) / sec.period)
    last = math.ceil((1.0 - times[0]) / sec.period)
    every = (times[None, :] + sec.period * np.arange(first, last + 1)[:, None]).ravel()
    return tuple(np.sort(every[(every >= 0.0) & (every <= 1.0)]).tolist())


def scaled_stroke(stroke: Stroke, k: FloatArray) -> Stroke:
    """The stroke with its points scaled by k (2,); times, rest times and pressure kept."""
    # Expanded to raw samples, so that the new stroke collapses to the same dwell.
    pts, times, pressure = _raw_samples(stroke)
    return Stroke(pts * k, times, pressure, label=stroke.label)


def _clamp_key_time(t: float) -> float:
    return float(np.clip(t, KEY_TIME_MARGIN, 1.0 - KEY_TIME_MARGIN))


def _nearest_parameter(u: FloatArray, points: FloatArray, p: FloatArray) -> float:
    """Parameter of the point of the polyline (u_j, points_j) nearest to p."""
    a, b = points[:-1], points[1:]
    d = b - a
    dd = np.einsum("ij,ij->i", d, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        x = np.where(dd > 0, np.einsum("ij,ij->i", p - a, d) / np.where(dd > 0, dd, 1.0), 0.0)
    x = np.clip(x, 0.0, 1.0)
    q = a + x[:, None] * d
    j = int(np.argmin(np.linalg.norm(q - p, axis=-1)))
    return float(u[j] + x[j] * (u[j + 1] - u[j]))
