"""Refinement layers of a shot (paper §5): over-sketched keys, waves, twist, secondary lines.

Every layer is a small frozen dataclass that names the body line it applies to
(``"primary"`` by default) and works on the *polar form* of a DLOA (eq. 1–2):
per frame, segment angles Θ (F, n), lengths L (F, n) and root X0 (F, 2).

- :class:`KeyLayer` — over-sketched keys, **absolute** (§5.1). Key k is blended
  over its influence interval [lo_k, hi_k] ∋ t_k with the Hermite weight of
  eq. 8: ``ω = smoothstep((t - lo)/(t_k - lo))`` rising, ``smoothstep((hi -
  t)/(hi - t_k))`` falling, 0 outside. ω(t_k) = 1 (the key shape exactly),
  ω = 0 outside the interval (the base exactly), ω' = 0 at lo, t_k, hi (C1).
  Automatic intervals run to the neighbouring keys, at most ``span`` away:
  lo_k = max(t_k - span, t_{k-1}, 0), hi_k = min(t_k + span, t_{k+1}, 1), so
  between two close keys the weights sum to one and the base drops out.
- :class:`WaveLayer` — a wave stroke, **relative** (§5.2): angle offsets
  Δθ(s, t) = ∠(x_ref, c'(w_π(s, t))), x_ref = c(1) - c(0), added to Θ with
  basis weight 1.
- :class:`TwistLayer` — cans (s, t, γ) interpolated into γ(s, t) (§5.3).
- :class:`SecondaryLine` — keys for another body line drawn on its own 3D
  plane, optionally looped, root snapped to its parent line (§5.1, §7.1); the
  snapping itself is done by :mod:`.shot`.

The periodic warp w_π
---------------------
A window of width ``b_w`` (:attr:`WaveLayer.width`) in the wave stroke's
parameter space slides through it ``cycles`` times over the shot::

    x(s, t) = phase + b_w s - P · cycles · t,    w_π = wrap(x)

``wrap`` is ``"repeat"`` (u = x mod 1, P = 1; the stroke's angle profile is
read as periodic, linear across the seam from its last to its first segment)
or ``"mirror"`` (u = x mod 2 folded back into [0, 1], P = 2; C0 with no seam
for a stroke that is not periodic). With ``cycles > 0`` a feature of the wave
travels from s = 0 to s = 1 (a tail driven from its root); negative cycles
reverse it. The angle profile Δθ(u) takes each stroke segment's angle to
x_ref at the segment's mid-parameter and is linear in between, so the offsets
are continuous in s and t.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import ClassVar, Final, Literal

import numpy as np
from numpy.typing import ArrayLike

from .classify import MAX_COORDINATE
from .dloa import FloatArray, GridDloa, PolarLines, as_param
from .errors import StcError
from .keyframes import (
    TWO_PI,
    KeyframedDloa,
    hermite_catmull_rom,
    polar_decompose,
    resample_line,
    smoothstep,
)
from .stroke import PARAMETERISATIONS, Parameterisation, Stroke
from .stroke_file import Plane

PRIMARY: Final = "primary"
"""Name of the body line the base DLOA drives."""
DEFAULT_SPAN: Final = 0.25
"""Half-width of an automatic key influence interval, in normalised time."""
Wrap = Literal["repeat", "mirror"]
WRAPS: Final[tuple[Wrap, ...]] = ("repeat", "mirror")

ERR_KEY_TIME = "over-sketched key time must lie in (0, 1)"
ERR_KEY_ORDER = "key times must be strictly increasing"
ERR_INTERVAL = "interval must satisfy 0 <= lo < time < hi <= 1"
ERR_SPAN = "span must be in (0, 1]"
ERR_WIDTH = "width must be in (0, 1]"
ERR_WRAP = "wrap must be 'repeat' or 'mirror'"
ERR_CAN_PLACE = "a can needs exactly one of 't' and 'key'"
ERR_CAN_S = "can s must lie in [0, 1]"
ERR_CAN_DUP = "two cans at the same (s, t)"
ERR_NAME = "body line name must be a non-empty string"
ERR_PERIOD = "period must be positive and longer than the span of the key times"
ERR_NO_REF = "wave stroke has coincident end points (no reference axis c(1) - c(0))"


#: Largest twist angle of a can, in radians (about 1600 turns).
MAX_TWIST_ANGLE = 1e4
ERR_CAN_ANGLE = "angle beyond the limit"


class ShotError(StcError):
    """A shot or one of its layers is inconsistent (bad times, unknown body line...)."""


def _finite(value: float, what: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ShotError(f"{what}: not a number: {value!r}") from None
    if not math.isfinite(f):
        raise ShotError(f"{what}: must be finite, got {f}")
    return f


def _check_extent(stroke: Stroke, what: str) -> None:
    """Refuse coordinates whose lengths overflow (arc length or key polar form → NaN)."""
    big = np.flatnonzero(np.any(np.abs(stroke.points) > MAX_COORDINATE, axis=1))
    if big.size:
        i = int(big[0])
        raise ShotError(f"{what}: {stroke.label}: point {i}: coordinate beyond "
                        f"{MAX_COORDINATE:g} {stroke.points[i].tolist()} (rescale the drawing)")


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not name:
        raise ShotError(f"{what}: {ERR_NAME}, got {name!r}")
    return name


def key_polar(stroke: Stroke, n_segments: int) -> PolarLines:
    """One frame of polar form of a key stroke resampled by arc length to ``n_segments``.

    Examples
    --------
    >>> p = key_polar(Stroke([[0, 0], [0, 2]]), 2)
    >>> np.round(p.theta, 6).tolist(), p.lengths.tolist(), p.root.tolist()
    ([[1.570796, 1.570796]], [[1.0, 1.0]], [[0.0, 0.0]])
    """
    pts = resample_line(stroke.points, n_segments + 1)
    theta, lengths, root = polar_decompose(pts)
    return PolarLines(theta=theta[None], lengths=lengths[None], root=root[None])


# -- keyframes ----------------------------------------------------------------------
@dataclass(frozen=True)
class Keyframe:
    """A key line drawn at a normalised time in [0, 1] (base keys, secondary keys)."""

    stroke: Stroke
    time: float
    name: str | None = None

    def __post_init__(self) -> None:
        t = _finite(self.time, f"key {self.name or ''}".strip())
        if not 0.0 <= t <= 1.0:
            raise ShotError(f"key {self.name!r}: time must lie in [0, 1], got {t}")
        object.__setattr__(self, "time", t)
        _check_extent(self.stroke, f"key {self.name or ''}".strip())


def keyframed_dloa(keys: Sequence[Keyframe], n_points: int) -> KeyframedDloa:
    """The §4.1 keyframed DLOA of ``keys`` (times increasing), resampled to ``n_points``."""
    times = [k.time for k in keys]
    if not keys or any(b <= a for a, b in itertools.pairwise(times)):
        raise ShotError(f"keyframes: {ERR_KEY_ORDER}, got {times}")
    return KeyframedDloa(times, [k.stroke.points for k in keys], n_points=n_points)


# -- over-sketched keys (§5.1) --------------------------------------------------------
@dataclass(frozen=True)
class SketchedKey:
    """A key stroke over-sketched at time ``time`` in (0, 1).

    ``interval`` is the influence interval ``(lo, hi)`` with lo < time < hi,
    or None for the automatic one (see the module docstring).
    """

    stroke: Stroke
    time: float
    interval: tuple[float, float] | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        label = f"over-sketched key {self.name!r}" if self.name else "over-sketched key"
        _check_extent(self.stroke, label)
        t = _finite(self.time, label)
        if not 0.0 < t < 1.0:
            raise ShotError(f"{label}: {ERR_KEY_TIME}, got {t}")
        object.__setattr__(self, "time", t)
        if self.interval is not None:
            lo, hi = (_finite(x, f"{label}: interval") for x in self.interval)
            if not 0.0 <= lo < t < hi <= 1.0:
                raise ShotError(f"{label}: {ERR_INTERVAL}, got ({lo}, {hi}) for time {t}")
            object.__setattr__(self, "interval", (lo, hi))


@dataclass(frozen=True)
class KeyLayer:
    """Over-sketched keys of one body line, blended absolutely (eq. 8 in polar form).

    Examples
    --------
    >>> k = SketchedKey(Stroke([[0, 0], [0, 1]]), 0.5)
    >>> KeyLayer((k,)).intervals().tolist()
    [[0.25, 0.75]]
    """

    keys: tuple[SketchedKey, ...]
    body_line: str = PRIMARY
    span: float = DEFAULT_SPAN
    kind: ClassVar[str] = "keys"

    def __post_init__(self) -> None:
        _check_name(self.body_line, "key layer")
        object.__setattr__(self, "keys", tuple(self.keys))
        sp = _finite(self.span, "key layer: span")
        if not 0.0 < sp <= 1.0:
            raise ShotError(f"key layer: {ERR_SPAN}, got {sp}")
        object.__setattr__(self, "span", sp)
        times = [k.time for k in self.keys]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ShotError(f"key layer {self.body_line!r}: {ERR_KEY_ORDER}, got {times}")

    @property
    def times(self) -> FloatArray:
        return np.array([k.time for k in self.keys], dtype=np.float64)

    def intervals(self) -> FloatArray:
        """Influence intervals (M, 2): explicit ones as given, automatic ones from neighbours."""
        tk = self.times
        prev = np.concatenate([[0.0], tk[:-1]])
        nxt = np.concatenate([tk[1:], [1.0]])
        lo = np.maximum(tk - self.span, prev)
        hi = np.minimum(tk + self.span, nxt)
        for i, k in enumerate(self.keys):
            if k.interval is not None:
                lo[i], hi[i] = k.interval
        return np.stack([lo, hi], axis=-1)

    def weights(self, t: ArrayLike) -> FloatArray:
        """Blend weights ω_k(t), shape (F, M); rows are scaled down where they sum above 1."""
        tt = np.clip(as_param(t, "key layer: t", ndim=1), 0.0, 1.0)
        tk = self.times
        iv = self.intervals()
        lo, hi = iv[:, 0], iv[:, 1]
        x = tt[:, None]
        rising = smoothstep((x - lo) / (tk - lo))
        falling = smoothstep((hi - x) / (hi - tk))
        w = np.where(x <= tk, rising, falling)
        total = w.sum(axis=1, keepdims=True)
        # Only user-edited overlapping intervals can push the sum above one.
        return np.asarray(w / np.maximum(total, 1.0), dtype=np.float64)

    def apply(self, polar: PolarLines, t: FloatArray) -> PolarLines:
        """Blend the keys over ``polar`` (the lines below this layer at times ``t``)."""
        if not self.keys:
            return polar
        w = self.weights(t)
        n = polar.n_segments
        theta, lengths, root = polar.theta.copy(), polar.lengths.copy(), polar.root.copy()
        for i, key in enumerate(self.keys):
            kp = key_polar(key.stroke, n)
            # Per frame, the key is turned by whole turns to be closest to the
            # base on average, so the result does not depend on which frames
            # are evaluated together.
            turns = np.round(np.mean(polar.theta - kp.theta, axis=-1) / TWO_PI)
            wi = w[:, i : i + 1]
            theta += wi * (kp.theta + TWO_PI * turns[:, None] - polar.theta)
            lengths += wi * (kp.lengths - polar.lengths)
            root += wi * (kp.root - polar.root)
        return PolarLines(theta=theta, lengths=lengths, root=root)

    def with_key(self, key: SketchedKey) -> KeyLayer:
        """A layer with ``key`` inserted in time order; its neighbours' intervals reset."""
        times = [k.time for k in self.keys]
        if key.time in times:
            raise ShotError(f"key layer {self.body_line!r}: a key already sits at t = {key.time}")
        i = int(np.searchsorted(np.array(times, dtype=np.float64), key.time))
        keys = list(self.keys)
        for j in (i - 1, i):
            if 0 <= j < len(keys):
                keys[j] = _reset(keys[j])
        keys.insert(i, key)
        return KeyLayer(tuple(keys), self.body_line, self.span)

    def with_key_moved(self, index: int, time: float) -> KeyLayer:
        """A layer with key ``index`` moved to ``time``; the order must be kept.

        The moved key and its neighbours get automatic intervals again.
        """
        m = len(self.keys)
        if isinstance(index, bool) or not isinstance(index, int) or not -m <= index < m:
            raise ShotError(f"key layer {self.body_line!r}: no key {index!r} (has {m})")
        i = index % m
        t = _finite(time, "move key: time")
        if not 0.0 < t < 1.0:
            raise ShotError(f"move key: {ERR_KEY_TIME}, got {t}")
        lo = self.keys[i - 1].time if i > 0 else 0.0
        hi = self.keys[i + 1].time if i + 1 < m else 1.0
        if not lo < t < hi:
            raise ShotError(
                f"move key: time {t} would change the key order (must lie in ({lo}, {hi}))"
            )
        keys = list(self.keys)
        keys[i] = SketchedKey(keys[i].stroke, t, None, keys[i].name)
        for j in (i - 1, i + 1):
            if 0 <= j < m:
                keys[j] = _reset(keys[j])
        return KeyLayer(tuple(keys), self.body_line, self.span)


def _reset(key: SketchedKey) -> SketchedKey:
    return SketchedKey(key.stroke, key.time, None, key.name)


# -- waves (§5.2) -----------------------------------------------------------------------
@dataclass(frozen=True)
class WaveLayer:
    """A periodic wave added to the angles of a body line (relative layer).

    Parameters
    ----------
    stroke : Stroke
        The wave curve c(u).
    cycles : float
        Passes of the window through the wave per shot (the period in t is 1 / cycles).
    width : float
        Window width b_w in the wave's parameter space, in (0, 1].
    phase : float
        Window start at t = 0, in wave parameter units.
    wrap : {"repeat", "mirror"}
        How w_π leaves [0, 1] (module docstring).
    parameterisation : str
        Parameterisation of c(u); arc length by default (the wave's shape, not
        its drawing speed, matters).
    """

    stroke: Stroke
    cycles: float = 1.0
    width: float = 0.5
    phase: float = 0.0
    wrap: Wrap = "repeat"
    body_line: str = PRIMARY
    name: str | None = None
    parameterisation: Parameterisation = "arc_length"
    kind: ClassVar[str] = "wave"

    def __post_init__(self) -> None:
        _check_name(self.body_line, "wave layer")
        _check_extent(self.stroke, "wave layer")
        for attr in ("cycles", "width", "phase"):
            object.__setattr__(self, attr, _finite(getattr(self, attr), f"wave layer: {attr}"))
        if not 0.0 < self.width <= 1.0:
            raise ShotError(f"wave layer: {ERR_WIDTH}, got {self.width}")
        if self.wrap not in WRAPS:
            raise ShotError(f"wave layer: {ERR_WRAP}, got {self.wrap!r}")
        if self.parameterisation not in PARAMETERISATIONS:
            raise ShotError(f"wave layer: unknown parameterisation {self.parameterisation!r}")
        if not np.any(self.stroke.points[-1] != self.stroke.points[0]):
            raise ShotError(f"wave layer {self.name!r}: {ERR_NO_REF}")
        self.stroke.parameters(self.parameterisation)  # fails early for "time" without times

    def profile(self) -> tuple[FloatArray, FloatArray]:
        """Δθ(u): segment mid-parameters (K,) and their angles to x_ref (K,), unwrapped.

        Examples
        --------
        >>> u, a = WaveLayer(Stroke([[0, 0], [1, 1], [2, 0]])).profile()
        >>> u.tolist(), np.round(np.degrees(a), 6).tolist()
        ([0.25, 0.75], [45.0, -45.0])
        """
        curve = self.stroke.curve(self.parameterisation)
        pts = curve.points
        ref = pts[-1] - pts[0]
        d = np.diff(pts, axis=0)
        cross = ref[0] * d[:, 1] - ref[1] * d[:, 0]
        dot = ref[0] * d[:, 0] + ref[1] * d[:, 1]
        angle = np.unwrap(np.arctan2(cross, dot))
        du = np.diff(curve.u)
        keep = du > 0  # a time parameterisation can give zero-width segments
        mid = 0.5 * (curve.u[:-1] + curve.u[1:])
        return np.asarray(mid[keep]), np.asarray(angle[keep])

    def warp(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """w_π(s, t) in [0, 1] (module docstring); s and t broadcast together."""
        ss = np.asarray(s, dtype=np.float64)
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        period = 1.0 if self.wrap == "repeat" else 2.0
        x = self.phase + self.width * ss - period * self.cycles * tt
        if self.wrap == "repeat":
            return np.asarray(np.mod(x, 1.0), dtype=np.float64)
        y = np.mod(x, 2.0)
        return np.asarray(np.where(y <= 1.0, y, 2.0 - y), dtype=np.float64)

    def offsets(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Δθ(s, t) for s broadcast against t (e.g. s (n,), t (F, 1) -> (F, n))."""
        u_mid, angle = self.profile()
        u = self.warp(s, t)
        if self.wrap == "repeat" and u_mid.size > 1:
            return np.asarray(np.interp(u, u_mid, angle, period=1.0), dtype=np.float64)
        return np.asarray(np.interp(u, u_mid, angle), dtype=np.float64)

    def apply(self, polar: PolarLines, t: FloatArray) -> PolarLines:
        """Add Δθ at the segment mid-points of ``polar`` (basis weight b_wave = 1)."""
        n = polar.n_segments
        s_mid = (np.arange(n) + 0.5) / n
        d = self.offsets(s_mid[None, :], t[:, None])
        return PolarLines(theta=polar.theta + d, lengths=polar.lengths, root=polar.root)


# -- twist (§5.3) -------------------------------------------------------------------------
@dataclass(frozen=True)
class TwistCan:
    """A can: twist ``angle`` (radians) at line parameter ``s`` and time ``t`` or key ``key``.

    A can placed on a key (``key`` = the key's name) follows the key's time
    when the key is moved. ``stroke`` is the can as drawn (role ``twist``),
    kept for display only.
    """

    s: float
    angle: float
    t: float | None = None
    key: str | None = None
    stroke: Stroke | None = None

    def __post_init__(self) -> None:
        if (self.t is None) == (self.key is None):
            raise ShotError(f"twist can: {ERR_CAN_PLACE}")
        s = _finite(self.s, "twist can: s")
        if not 0.0 <= s <= 1.0:
            raise ShotError(f"twist can: {ERR_CAN_S}, got {s}")
        object.__setattr__(self, "s", s)
        angle = _finite(self.angle, "twist can: angle")
        if abs(angle) > MAX_TWIST_ANGLE:  # its interpolation would overflow
            raise ShotError(f"twist can: {ERR_CAN_ANGLE} ({MAX_TWIST_ANGLE:g}), got {angle}")
        object.__setattr__(self, "angle", angle)
        if self.t is not None:
            t = _finite(self.t, "twist can: t")
            if not 0.0 <= t <= 1.0:
                raise ShotError(f"twist can: t must lie in [0, 1], got {t}")
            object.__setattr__(self, "t", t)
        elif not isinstance(self.key, str) or not self.key:
            raise ShotError(f"twist can: key must be a key name, got {self.key!r}")


@dataclass(frozen=True)
class TwistLayer:
    """Cans of one body line; see :meth:`field`."""

    cans: tuple[TwistCan, ...]
    body_line: str = PRIMARY
    kind: ClassVar[str] = "twist"

    def __post_init__(self) -> None:
        _check_name(self.body_line, "twist layer")
        object.__setattr__(self, "cans", tuple(self.cans))
        if not self.cans:
            raise ShotError("twist layer: needs at least one can")

    def field(self, key_times: Mapping[str, float]) -> TwistField:
        """γ(s, t) from the cans; ``key_times`` resolves cans placed on keys by name."""
        placed: dict[float, dict[float, float]] = {}
        for can in self.cans:
            if can.key is not None:
                if can.key not in key_times:
                    raise ShotError(
                        f"twist can: no key named {can.key!r} on {self.body_line!r} "
                        "(or the name is not unique)"
                    )
                t = key_times[can.key]
            else:
                assert can.t is not None
                t = can.t
            row = placed.setdefault(t, {})
            if can.s in row:
                raise ShotError(f"twist layer {self.body_line!r}: {ERR_CAN_DUP} ({can.s}, {t})")
            row[can.s] = can.angle
        times = sorted(placed)
        groups = tuple(
            (
                np.array(sorted(placed[t]), dtype=np.float64),
                np.array([placed[t][s] for s in sorted(placed[t])], dtype=np.float64),
            )
            for t in times
        )
        return TwistField(np.array(times, dtype=np.float64), groups)


@dataclass(frozen=True, eq=False)
class TwistField:
    """γ(s, t): Catmull-Rom Hermite in s across the cans of one time, then in t across times.

    Cans of the same time give a C1 profile γ_j(s) (constant beyond the first
    and last can); profiles of different times are interpolated with the
    Hermite/Catmull-Rom spline of eq. 3 (held before the first and after the
    last time). It passes exactly through every can. No cans: γ = 0.

    Examples
    --------
    >>> f = TwistLayer((TwistCan(0.0, 0.0, t=0.0), TwistCan(1.0, 1.0, t=0.0))).field({})
    >>> f.evaluate([0.0, 0.5, 1.0], [0.3]).tolist()
    [[0.0, 0.5, 1.0]]
    """

    times: FloatArray
    groups: tuple[tuple[FloatArray, FloatArray], ...] = field(default=())

    def evaluate(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Grid evaluation: s (S,), t (F,) -> (F, S)."""
        ss = np.clip(as_param(s, "twist: s", ndim=1), 0.0, 1.0)
        tt = as_param(t, "twist: t", ndim=1)
        if not self.groups:
            return np.zeros((tt.size, ss.size))
        profiles = np.stack([hermite_catmull_rom(sk, gk, ss) for sk, gk in self.groups])
        return hermite_catmull_rom(self.times, profiles, tt)

    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Pointwise γ: s and t broadcast together."""
        ss, tt = np.broadcast_arrays(as_param(s, "twist: s"), as_param(t, "twist: t"))
        s_u, s_i = np.unique(ss.reshape(-1), return_inverse=True)
        t_u, t_i = np.unique(tt.reshape(-1), return_inverse=True)
        grid = self.evaluate(s_u, t_u)
        return np.asarray(grid[t_i, s_i].reshape(ss.shape), dtype=np.float64)


ZERO_TWIST: Final = TwistField(np.zeros(0))


# -- secondary lines ------------------------------------------------------------------------
@dataclass(frozen=True)
class SecondaryLine:
    """Keys for another body line, drawn on their own plane (§5.1 "secondary lines").

    Parameters
    ----------
    name : str
        The body line this line drives.
    keys : tuple of Keyframe
        Key lines in ``plane`` coordinates, times strictly increasing.
    plane : Plane
        Where the keys were drawn (3D).
    parent : str
        Body line whose final DLOA the root snaps to (``"primary"`` or an
        earlier secondary line).
    period : float or None
        Loop: the keys repeat every ``period`` of normalised time (cyclic
        Catmull-Rom, C1 across the loop); must exceed the span of the key
        times. None plays them once.
    snap : bool
        Snap the root to the intersection of ``plane`` and the parent line.
    """

    name: str
    keys: tuple[Keyframe, ...]
    plane: Plane
    parent: str = PRIMARY
    period: float | None = None
    snap: bool = True

    def __post_init__(self) -> None:
        _check_name(self.name, "secondary line")
        _check_name(self.parent, f"secondary line {self.name!r}: parent")
        if self.name == PRIMARY:
            raise ShotError(f"secondary line: the name {PRIMARY!r} is the base's")
        if self.parent == self.name:
            raise ShotError(f"secondary line {self.name!r}: cannot be its own parent")
        object.__setattr__(self, "keys", tuple(self.keys))
        times = [k.time for k in self.keys]
        if not times or any(b <= a for a, b in itertools.pairwise(times)):
            raise ShotError(f"secondary line {self.name!r}: {ERR_KEY_ORDER}, got {times}")
        if self.period is not None:
            p = _finite(self.period, f"secondary line {self.name!r}: period")
            if not p > times[-1] - times[0]:
                raise ShotError(f"secondary line {self.name!r}: {ERR_PERIOD}, got {p}")
            object.__setattr__(self, "period", p)

    def dloa(self, n_points: int) -> GridDloa:
        """The keyframed (and possibly looped) DLOA of the keys, before snapping."""
        if self.period is None or len(self.keys) == 1:
            return keyframed_dloa(self.keys, n_points)
        return LoopedDloa(self.keys, self.period, n_points)


class LoopedDloa(GridDloa):
    """Keys repeated with a period: cyclic Catmull-Rom over copies of the keys one period away."""

    def __init__(self, keys: Sequence[Keyframe], period: float, n_points: int) -> None:
        times = np.array([k.time for k in keys], dtype=np.float64)
        m = times.size
        # Two copies each side give every key in the base period a cyclic tangent.
        ext_t = np.concatenate([times[-2:] - period, times, times[:2] + period])
        idx = np.concatenate([np.arange(m)[-2:], np.arange(m), np.arange(m)[:2]])
        self.inner = KeyframedDloa(ext_t, [keys[i].stroke.points for i in idx], n_points=n_points)
        self.t0 = float(times[0])
        self.period = float(period)
        self.s_grid = self.inner.s_grid

    def local_time(self, t: FloatArray) -> FloatArray:
        tt = np.clip(t, 0.0, 1.0)
        return np.asarray(self.t0 + np.mod(tt - self.t0, self.period), dtype=np.float64)

    def lines(self, t: FloatArray) -> FloatArray:
        return self.inner.lines(self.local_time(t))


Layer = KeyLayer | WaveLayer | TwistLayer
LAYER_KINDS: Final = {"keys": KeyLayer, "wave": WaveLayer, "twist": TwistLayer}
