"""Bouncing DLOA from a stroke with singular points (paper §4.2, eq. 7).

The stroke is cut at its contacts: its two ends and the singular points in
between. Each stretch between two contacts is one hop.

Key lines. At every contact a warping window (eq. 5, width β) picks two key
LOAs from the stroke in its own parameterisation p, as path following and
rolling do: the *landing* line ``c(p_c - β s)`` (the end of the incoming arc)
and the *takeoff* line ``c(p_c + β s)`` (the start of the outgoing one). Both
have s = 0 on the contact, so s = 0 is the bottom tip of the line.
β = min(b, half the shortest hop in p), b being the body length as a fraction
of the stroke (eq. 6). With the default ``uniform`` parameterisation a key
covers a fixed number of samples, so the pen's speed around a contact shows:
where it slowed into the ground the key is short (squash), where it left fast
the key is long (stretch). ``arc_length`` gives keys of one length.

Span. A bounce may cover only the stretch [u_start, u_end] of a stroke (the
hops between two rolls, see :mod:`.classify`); its time t ∈ [0, 1] then runs
over the drawing time of that stretch.

Timing. Key times come from the drawing clock (sample times plus rests, see
:func:`~.singular_points.clock`): the landing key is at the time the pen
entered a window of ± ``ground_window`` (arc fraction) around the contact,
the takeoff key at the time it left it. So the longer the pen lingered at a
contact, the longer the character stays on the ground; hops last as long as
the arcs took to draw. Without usable times the clock is the arc length.

Intermediate DLOA. The keys are interpolated with eq. 3 (:class:`KeyframedDloa`).

Trajectory. Per hop, T(t) is the parabola in time through takeoff, apex and
landing: the apex is c(u_air), u_air = (u1 + u2)/2 (arc-length midpoint of
the hop, at mid hop time). The tracked point s*(t) goes linearly in hop time
from s1* (takeoff) to s2* (landing); s_k* = 0 (bottom tip) for off-ground
angles below ``takeoff_threshold_deg`` and rises linearly to 0.5 (mid-line)
for a vertical line. The off-ground angle is the angle between the key line
(first to last point) and the hop's ground chord c(u2) - c(u1).

So that the line does not jump at takeoff or landing, the parabola starts
and ends where the tracked point *is* when the foot stands on the contact:
x̂(s1*, t_takeoff) and x̂(s2*, t_landing) (for s* = 0 these are c(u1), c(u2)
exactly, as in the paper). On the ground the foot (s = 0) is pinned to the
contact. The tracked point is read on the polyline x̂(·, t) with a C1 cubic in
s through its vertices, so that crossing a vertex puts no kink in Δx(t).
The correction Δx(t) = T(t) - x̂(s*(t), t) is added to every point
(eq. 7). The result is C1 in t within each flight and each ground phase and
continuous (C0) at takeoff and landing, as a bounce should be.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import DloaError
from ..strokes.stroke import Parameterisation, Stroke
from .keyframed import KeyframedDloa
from .polar import PolarLines, as_param
from .singular_points import clock, has_clock
from .surface import Dloa

DEFAULT_GROUND_WINDOW = 0.02
DEFAULT_TAKEOFF_THRESHOLD_DEG = 30.0
KEY_POINTS = 33


@dataclass(frozen=True)
class Hop:
    """One flight: from the contact at ``u_takeoff`` to the one at ``u_landing`` (arc fractions)."""

    u_takeoff: float
    u_landing: float
    t_takeoff: float
    t_landing: float
    s_takeoff: float
    s_landing: float
    angle_takeoff_deg: float
    angle_landing_deg: float
    start: tuple[float, float]
    apex: tuple[float, float]
    end: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "u": [self.u_takeoff, self.u_landing],
            "t": [self.t_takeoff, self.t_landing],
            "s_star": [self.s_takeoff, self.s_landing],
            "angle_deg": [self.angle_takeoff_deg, self.angle_landing_deg],
        }


def off_ground_angle(line: FloatArray, ground: FloatArray) -> float:
    """Angle in degrees, in [0, 90], between a line's chord and the ground direction.

    Examples
    --------
    >>> round(off_ground_angle(np.array([[0.0, 0.0], [1.0, 1.0]]), np.array([-1.0, 0.0])), 9)
    45.0
    """
    v = line[-1] - line[0]
    nv, ng = float(np.hypot(*v)), float(np.hypot(*ground))
    if nv == 0.0 or ng == 0.0:
        return 90.0
    c = abs(float(np.dot(v, ground))) / (nv * ng)
    return float(np.rad2deg(np.arccos(min(c, 1.0))))


def tracked_point(angle_deg: float, threshold_deg: float) -> float:
    """s* from the off-ground angle: 0 below the threshold, 0.5 for a vertical line.

    Examples
    --------
    >>> [tracked_point(a, 30.0) for a in (10.0, 60.0, 90.0)]
    [0.0, 0.25, 0.5]
    """
    if angle_deg <= threshold_deg:
        return 0.0
    return 0.5 * min((angle_deg - threshold_deg) / (90.0 - threshold_deg), 1.0)


def smooth_point_on_lines(lines: FloatArray, s: FloatArray) -> FloatArray:
    """Point at s[f] of each line f (F, S, 2) on a uniform s grid, C1 in s (Catmull-Rom).

    The lines are polylines; reading a moving point s*(t) on them linearly
    would put a kink in t wherever s* crosses a vertex. The cubic goes through
    every vertex, so at s = 0 it is the line's first point.

    Examples
    --------
    >>> line = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 1.0]]])
    >>> smooth_point_on_lines(line, np.array([0.5])).round(4).tolist()
    [[1.0, 0.0]]
    """
    n = lines.shape[1] - 1
    x = np.clip(s, 0.0, 1.0) * n
    j = np.clip(np.floor(x).astype(np.int64), 0, n - 1)
    a = (x - j)[:, None]
    f = np.arange(lines.shape[0])
    p0, p1 = lines[f, j], lines[f, j + 1]
    pm = lines[f, np.maximum(j - 1, 0)]
    pp = lines[f, np.minimum(j + 2, n)]
    # Catmull-Rom tangents; one-sided at the ends.
    m0 = np.where((j > 0)[:, None], 0.5 * (p1 - pm), p1 - p0)
    m1 = np.where((j + 1 < n)[:, None], 0.5 * (pp - p0), p1 - p0)
    h00, h10 = 2 * a**3 - 3 * a**2 + 1, a**3 - 2 * a**2 + a
    h01, h11 = -2 * a**3 + 3 * a**2, a**3 - a**2
    return np.asarray(h00 * p0 + h10 * m0 + h01 * p1 + h11 * m1, dtype=np.float64)


def _parabola(p0: FloatArray, pm: FloatArray, p1: FloatArray, tau: FloatArray) -> FloatArray:
    """Quadratic through p0 (τ=0), pm (τ=0.5), p1 (τ=1); shapes (F, 2)."""
    t = tau[:, None]
    return np.asarray(
        p0 * (1 - t) * (1 - 2 * t) + pm * 4 * t * (1 - t) + p1 * t * (2 * t - 1), dtype=np.float64
    )


class BouncingDloa(Dloa):
    """x(s, t) = x̂(s, t) + Δx(t) (eq. 7); build it with :func:`bouncing`."""

    def __init__(
        self,
        intermediate: KeyframedDloa,
        hops: Sequence[Hop],
        contacts: FloatArray,
    ) -> None:
        self.intermediate = intermediate
        self.hops = tuple(hops)
        self.contacts = contacts  # (K + 1, 2) contact positions
        self._ta = np.array([h.t_takeoff for h in self.hops])
        self._tb = np.array([h.t_landing for h in self.hops])
        self._s1 = np.array([h.s_takeoff for h in self.hops])
        self._s2 = np.array([h.s_landing for h in self.hops])
        self._p0 = np.array([h.start for h in self.hops])
        self._pm = np.array([h.apex for h in self.hops])
        self._p1 = np.array([h.end for h in self.hops])

    def tracking(self, t: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """s*(t) and the trajectory T(t) the point s* follows; shapes (F,), (F, 2)."""
        tt = as_param(t, "t", ndim=1)
        tc = np.clip(tt, self._ta[0], self._tb[-1])
        h = np.clip(np.searchsorted(self._ta, tc, side="right") - 1, 0, len(self.hops) - 1)
        tau = np.clip((tc - self._ta[h]) / (self._tb[h] - self._ta[h]), 0.0, 1.0)
        air = tc <= self._tb[h]
        s_star = np.where(air, (1 - tau) * self._s1[h] + tau * self._s2[h], 0.0)
        traj = _parabola(self._p0[h], self._pm[h], self._p1[h], tau)
        traj = np.where(air[:, None], traj, self.contacts[h + 1])
        return s_star, traj

    def correction(self, t: ArrayLike) -> FloatArray:
        """Δx(t) = T(t) - x̂(s*(t), t), shape (F, 2); x̂ read C1 in s (smooth_point_on_lines)."""
        tt = as_param(t, "t", ndim=1)
        s_star, traj = self.tracking(tt)
        tracked = smooth_point_on_lines(self.intermediate.lines(tt), s_star)
        return np.asarray(traj - tracked, dtype=np.float64)

    def evaluate(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        tt = as_param(t, "t", ndim=1)
        return self.intermediate.evaluate(s, tt) + self.correction(tt)[:, None, :]

    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        ss, tt = np.broadcast_arrays(as_param(s, "s"), as_param(t, "t"))
        t_unique, inverse = np.unique(tt.reshape(-1), return_inverse=True)
        dx = self.correction(t_unique)[inverse].reshape(*tt.shape, 2)
        return self.intermediate.evaluate_at(ss, tt) + dx

    def polar(self, t: ArrayLike, n_segments: int) -> PolarLines:
        tt = as_param(t, "t", ndim=1)
        p = self.intermediate.polar(tt, n_segments)
        return PolarLines(p.theta, p.lengths, p.root + self.correction(tt))


def bouncing(
    stroke: Stroke,
    contacts_u: Sequence[float],
    *,
    b: float,
    parameterisation: Parameterisation = "uniform",
    span: tuple[float, float] = (0.0, 1.0),
    ground_window: float = DEFAULT_GROUND_WINDOW,
    takeoff_threshold_deg: float = DEFAULT_TAKEOFF_THRESHOLD_DEG,
    n_points: int = KEY_POINTS,
) -> BouncingDloa:
    """Bouncing DLOA of a stroke whose interior contacts are at arc fractions ``contacts_u``.

    ``b`` is the body length as a fraction of the stroke (eq. 6); key lines
    are read in ``parameterisation``. ``span`` (arc fractions) is the stretch
    of the stroke the hops cover, the whole stroke by default. With no
    interior contact the span is one hop from its start to its end.

    Examples
    --------
    >>> th = np.linspace(0, 4 * np.pi, 400)
    >>> s = Stroke(np.stack([th - np.sin(th), 1 - np.cos(th)], -1), times=th)
    >>> d = bouncing(s, [0.5], b=0.2)
    >>> len(d.hops), np.round(d.evaluate_at(0.0, 0.0), 6).tolist()
    (2, [0.0, 0.0])
    """
    label = stroke.label
    lo, hi = (float(v) for v in span)
    if not 0.0 <= lo < hi <= 1.0:
        raise DloaError(f"{label}: bounce span must satisfy 0 <= start < end <= 1, got {span}")
    xs = np.sort(as_param(list(contacts_u), f"{label}: contacts", ndim=1))
    if np.any((xs <= lo) | (xs >= hi)):
        raise DloaError(
            f"{label}: contacts must lie strictly inside ({lo:g}, {hi:g}), got {xs.tolist()}"
        )
    x = np.concatenate([[lo], xs, [hi]])
    hop_len = np.diff(x)
    if np.any(hop_len <= 0.0):
        raise DloaError(f"{label}: contacts must be distinct, got {xs.tolist()}")
    if not 0.0 < b <= 1.0:
        raise DloaError(f"{label}: b must be in (0, 1], got {b}")
    arc = stroke.parameters("arc_length")
    curve = stroke.curve(parameterisation)
    par = curve.u
    px = np.interp(x, arc, par)  # contacts in the chosen parameter
    hop_par = np.diff(px)
    if np.any(hop_par <= 0.0):
        raise DloaError(f"{label}: a hop has no extent in the {parameterisation!r} parameter")
    beta = min(float(b), 0.5 * float(hop_par.min()))
    s_line = np.linspace(0.0, 1.0, n_points)

    # Ground windows around interior contacts: a quarter of a hop at most.
    delta = np.minimum(ground_window, 0.25 * np.minimum(hop_len[:-1], hop_len[1:]))
    key_x = np.concatenate([[x[0]], np.stack([xs - delta, xs + delta], -1).reshape(-1), [x[-1]]])
    key_t = _span_clock(stroke, key_x, use_times=True)
    if not (has_clock(stroke) and np.all(np.diff(key_t) > 1e-6)):
        key_t = _span_clock(stroke, key_x, use_times=False)

    lines = []
    for k in range(x.size - 1):
        lines.append(curve.evaluate(px[k] + beta * s_line))  # takeoff of hop k
        lines.append(curve.evaluate(px[k + 1] - beta * s_line))  # landing of hop k
    inter = KeyframedDloa(key_t, lines)

    # Contacts and apexes on the same curve as the keys, so the feet stay on the contacts.
    contacts = curve.evaluate(px)
    hops = []
    for k in range(x.size - 1):
        ground = contacts[k + 1] - contacts[k]
        a1 = off_ground_angle(lines[2 * k], ground)
        a2 = off_ground_angle(lines[2 * k + 1], ground)
        s1 = tracked_point(a1, takeoff_threshold_deg)
        s2 = tracked_point(a2, takeoff_threshold_deg)
        ta, tb = float(key_t[2 * k]), float(key_t[2 * k + 1])
        p0 = smooth_point_on_lines(inter.lines(np.array([ta])), np.array([s1]))[0]
        p1 = smooth_point_on_lines(inter.lines(np.array([tb])), np.array([s2]))[0]
        apex = curve.evaluate(np.interp(0.5 * (x[k] + x[k + 1]), arc, par))
        hops.append(
            Hop(
                u_takeoff=float(x[k]),
                u_landing=float(x[k + 1]),
                t_takeoff=ta,
                t_landing=tb,
                s_takeoff=s1,
                s_landing=s2,
                angle_takeoff_deg=a1,
                angle_landing_deg=a2,
                start=(float(p0[0]), float(p0[1])),
                apex=(float(apex[0]), float(apex[1])),
                end=(float(p1[0]), float(p1[1])),
            )
        )
    return BouncingDloa(inter, hops, contacts)


def _span_clock(stroke: Stroke, key_x: FloatArray, *, use_times: bool) -> FloatArray:
    """Drawing clock at ``key_x`` rescaled so the span's first key is 0 and its last 1."""
    c = clock(stroke, key_x, use_times=use_times)
    width = float(c[-1] - c[0])
    if width <= 0.0:
        return np.asarray((key_x - key_x[0]) / (key_x[-1] - key_x[0]), dtype=np.float64)
    return np.asarray((c - c[0]) / width, dtype=np.float64)
