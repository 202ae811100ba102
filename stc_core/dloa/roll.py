"""Rolling DLOA from a stroke with a self-intersection loop (paper §4.2, eq. 8).

Given arc fractions (u0, u1, u2, u3) — takeoff, the loop's self-intersection
(c(u1) = c(u2)) and landing — the DLOA blends:

- x̄: a path-following line (eq. 4) whose window travels the loop: its start
  goes linearly in time from u1 (at t1) to u2 - b (at t2), in the stroke's
  chosen parameterisation, and continues along the stroke on the same line
  before t1 and after t2 (clamped to the stroke's ends);
- x̃: the key lines at takeoff, c(u0 + β s), and landing, c(u3 - β s)
  (s = 0 on the ground, as for bouncing), interpolated with eq. 3.

The blend is eq. 8 in polar form (angles, lengths and root blended): the
weight of x̃ is 1 at t = 0, falls to 0 at t1 with the Hermite smoothstep,
stays 0 over the loop, and rises back to 1 at t = 1. Angles of x̄ are
anchored to the stroke's own unwrapped tangent, so the blend is the same
however the frames are requested; x̃ is brought to the closest whole turn at
takeoff, and at landing to the turn that continues the loop's sense of
rotation (the line keeps rolling forward instead of spinning back).

Centre-of-mass correction: T(t) is the quadratic in time through the
blended line's centre of mass at t = 0, the loop's middle c(u_air),
u_air = (u1 + u2)/2, at its drawing time, and the centre of mass at t = 1;
Δx(t) = T(t) - m̂(t) is added to the whole line. (The paper's T passes
through c(u0) and c(u3); using the key lines' centres of mass there keeps the
feet, not the middle of the body, on the takeoff and landing points.)

Times t1, t2, t_air come from the drawing clock between u0 and u3.

Hand jitter is filtered out of the curve the loop window reads (Gaussian,
σ = 0.5 % of the stroke length, :func:`smoothed_curve`): the polar blend
needs segment angles that do not flip between frames, which raw jittery
samples cannot give.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._signal import gaussian_filter1d
from .._typing import FloatArray
from ..errors import DloaError
from ..strokes.stroke import Parameterisation, Stroke, StrokeCurve
from .keyframed import KeyframedDloa
from .polar import (
    TWO_PI,
    PolarLines,
    as_param,
    blend_polar,
    polar_decompose,
    polar_integrate,
    smoothstep,
    unwrap,
)
from .singular_points import clock, has_clock
from .surface import GridDloa

N_SEGMENTS = 32
MIN_PHASE = 0.02
SMOOTHING = 0.005
"""Gaussian σ, as a fraction of the stroke length, of the jitter filter on the loop."""


def smoothed_curve(stroke: Stroke, kind: Parameterisation, sigma: float) -> StrokeCurve:
    """c(u) with hand jitter filtered out: the same samples and parameters, positions smoothed.

    Positions are Gaussian-filtered along arc length (σ = ``sigma`` × length),
    so the result does not depend on the sampling; the ends are kept.
    """
    arc = stroke.parameters("arc_length")
    m = 2048
    x = np.linspace(0.0, 1.0, m)
    q = np.stack(
        [np.interp(x, arc, stroke.points[:, 0]), np.interp(x, arc, stroke.points[:, 1])], -1
    )
    q = gaussian_filter1d(q, sigma * (m - 1), axis=0)
    pts = np.stack([np.interp(arc, x, q[:, 0]), np.interp(arc, x, q[:, 1])], -1)
    pts[[0, -1]] = stroke.points[[0, -1]]
    return StrokeCurve(u=stroke.parameters(kind), points=pts, kind=kind)


def _lagrange3(t: FloatArray, nodes: tuple[float, float, float], pts: FloatArray) -> FloatArray:
    """Quadratic through pts[k] at times nodes[k]; t (F,) -> (F, 2)."""
    a, b, c = nodes
    tt = t[:, None]
    la = (tt - b) * (tt - c) / ((a - b) * (a - c))
    lb = (tt - a) * (tt - c) / ((b - a) * (b - c))
    lc = (tt - a) * (tt - b) / ((c - a) * (c - b))
    return np.asarray(la * pts[0] + lb * pts[1] + lc * pts[2], dtype=np.float64)


def _fill_nan_rows(d: FloatArray) -> FloatArray:
    """Replace NaN rows by the nearest earlier valid row (the first valid one at the start)."""
    ok = ~np.isnan(d[:, 0])
    if not np.any(ok):
        return np.tile([1.0, 0.0], (d.shape[0], 1))
    idx = np.maximum.accumulate(np.where(ok, np.arange(d.shape[0]), -1))
    idx = np.where(idx < 0, int(np.argmax(ok)), idx)
    return np.asarray(d[idx], dtype=np.float64)


class RollingDloa(GridDloa):
    """The rolling DLOA; build it with :func:`rolling`."""

    def __init__(
        self,
        stroke: Stroke,
        u: tuple[float, float, float, float],
        *,
        b: float,
        parameterisation: Parameterisation = "uniform",
        n_segments: int = N_SEGMENTS,
    ) -> None:
        label = stroke.label
        x0, x1, x2, x3 = (float(v) for v in u)
        if not (0.0 <= x0 < x1 < x2 < x3 <= 1.0):
            raise DloaError(f"{label}: rolling needs 0 <= u0 < u1 < u2 < u3 <= 1, got {u}")
        if not 0.0 < b <= 1.0:
            raise DloaError(f"{label}: b must be in (0, 1], got {b}")
        self.u = (x0, x1, x2, x3)
        self.n = int(n_segments)
        self.s_grid = np.linspace(0.0, 1.0, self.n + 1)
        arc = stroke.parameters("arc_length")
        par = stroke.parameters(parameterisation)
        self.curve = smoothed_curve(stroke, parameterisation, SMOOTHING)
        arc_curve = stroke.curve("arc_length")
        # Loop in the chosen parameterisation; window width b there (eq. 6).
        p1, p2 = (float(np.interp(v, arc, par)) for v in (x1, x2))
        self.b_loop = min(float(b), p2 - p1)
        self.p1, self.p2 = p1, p2

        # Timing from the drawing clock between takeoff and landing.
        use_times = has_clock(stroke)
        c = clock(stroke, np.array([x0, x1, x2, 0.5 * (x1 + x2), x3]), use_times=use_times)
        if use_times and not (c[0] < c[1] < c[2] < c[4]):
            c = clock(stroke, np.array([x0, x1, x2, 0.5 * (x1 + x2), x3]), use_times=False)
        tn = (c - c[0]) / (c[4] - c[0])
        t1 = float(np.clip(tn[1], MIN_PHASE, 1 - 3 * MIN_PHASE))
        t2 = float(np.clip(tn[2], t1 + MIN_PHASE, 1 - MIN_PHASE))
        self.t1, self.t2 = t1, t2
        self.t_air = float(np.clip(tn[3], t1, t2))

        # Dense table, along p, of the unwrapped angle of the chord from the
        # window's start to its end: smooth at the body's scale, so jitter cannot
        # make it skip a turn. Each line's angles are put closest to it.
        pp = np.linspace(0.0, 1.0, 4097)
        d = self.curve.evaluate(np.clip(pp + self.b_loop, 0, 1)) - self.curve.evaluate(pp)
        d[np.hypot(d[:, 0], d[:, 1]) == 0] = np.nan
        d = _fill_nan_rows(d)
        self._pp = pp
        self._ref = unwrap(np.arctan2(d[:, 1], d[:, 0]))

        beta = float(b)
        takeoff = arc_curve.evaluate(np.clip(x0 + beta * self.s_grid, 0.0, 1.0))
        landing = arc_curve.evaluate(np.clip(x3 - beta * self.s_grid, 0.0, 1.0))
        self.keys = KeyframedDloa([0.0, 1.0], [takeoff, landing])

        # Whole turns for x̃: closest at takeoff; continuing the loop's sense at landing.
        ends = np.array([0.0, 1.0])
        bar = self._bar_polar(ends)
        til = self.keys.psi(ends)
        self._turn_a = float(np.round(np.mean(bar.theta[0] - til.theta[0]) / TWO_PI))
        sense = np.sign(np.interp(p2, pp, self._ref) - np.interp(p1, pp, self._ref)) or 1.0
        d_end = float(np.mean(til.theta[1] - bar.theta[1]))
        lo = -0.5 * np.pi if sense > 0 else -1.5 * np.pi
        self._turn_b = float(np.floor((lo + TWO_PI - d_end) / TWO_PI))
        self.sense = float(sense)

        m_ends = self._com(self._blended(ends).points())
        apex = arc_curve.evaluate(0.5 * (x1 + x2))
        self._traj_pts = np.stack([m_ends[0], apex, m_ends[1]])
        self.apex = apex

    # -- pieces -----------------------------------------------------------------
    def window_start(self, t: FloatArray) -> FloatArray:
        """Start p(t) of the path-following window in the curve parameter."""
        span = self.p2 - self.p1 - self.b_loop
        return np.asarray(self.p1 + span * (t - self.t1) / (self.t2 - self.t1), dtype=np.float64)

    def weight(self, t: FloatArray) -> FloatArray:
        """Weight of the key lines x̃ in the blend (eq. 8): 1 at the ends, 0 over the loop."""
        w_in = 1.0 - smoothstep(t / self.t1)
        w_out = smoothstep((t - self.t2) / (1.0 - self.t2))
        return np.asarray(np.where(t < self.t1, w_in, np.where(t > self.t2, w_out, 0.0)))

    def _bar_polar(self, t: FloatArray) -> PolarLines:
        p = self.window_start(t)
        pts = self.curve.evaluate(np.clip(p[:, None] + self.b_loop * self.s_grid, 0.0, 1.0))
        # The curve is jitter-filtered, so plain unwrapping is safe here.
        theta, lengths, root = polar_decompose(pts, robust=False)
        ref = np.interp(np.clip(p, 0.0, 1.0), self._pp, self._ref)
        theta = theta + TWO_PI * np.round((ref - theta.mean(axis=1)) / TWO_PI)[:, None]
        return PolarLines(theta, lengths, root)

    def _blended(self, t: FloatArray) -> PolarLines:
        tc = np.clip(t, 0.0, 1.0)
        turns = np.where(tc < 0.5 * (self.t1 + self.t2), self._turn_a, self._turn_b)
        return blend_polar(self._bar_polar(tc), self.keys.psi(tc), self.weight(tc), turns=turns)

    @staticmethod
    def _com(points: FloatArray) -> FloatArray:
        """Centre of mass of lines (F, S, 2) sampled uniformly in s (trapezoid rule)."""
        n = points.shape[1] - 1
        total = points.sum(axis=1) - 0.5 * (points[:, 0] + points[:, -1])
        return np.asarray(total / n, dtype=np.float64)

    def trajectory(self, t: ArrayLike) -> FloatArray:
        """T(t), the path the centre of mass follows, shape (F, 2)."""
        tt = np.clip(as_param(t, "t", ndim=1), 0.0, 1.0)
        return _lagrange3(tt, (0.0, self.t_air, 1.0), self._traj_pts)

    def polar(self, t: ArrayLike, n_segments: int) -> PolarLines:
        if n_segments != self.n or isinstance(n_segments, bool):
            return super().polar(t, n_segments)
        tt = as_param(t, "t", ndim=1)
        p = self._blended(tt)
        pts = polar_integrate(p.theta, p.lengths, p.root)
        shift = self.trajectory(tt) - self._com(pts)
        return PolarLines(p.theta, p.lengths, p.root + shift)

    def lines(self, t: FloatArray) -> FloatArray:
        p = self._blended(t)
        pts = polar_integrate(p.theta, p.lengths, p.root)
        return pts + (self.trajectory(t) - self._com(pts))[:, None, :]


def rolling(
    stroke: Stroke,
    u: tuple[float, float, float, float],
    *,
    b: float,
    parameterisation: Parameterisation = "uniform",
    n_segments: int = N_SEGMENTS,
) -> RollingDloa:
    """Rolling DLOA for arc fractions u = (u0, u1, u2, u3); see the module docstring.

    Examples
    --------
    >>> th = np.linspace(0, 2 * np.pi, 600)
    >>> s = Stroke(np.stack([th + 2 * np.sin(th), -2 * np.cos(th)], -1), times=th)
    >>> d = rolling(s, (0.0, 0.3, 0.7, 1.0), b=0.15)
    >>> bool(np.all(np.isfinite(d.evaluate(np.linspace(0, 1, 9), np.linspace(0, 1, 30)))))
    True
    """
    return RollingDloa(stroke, u, b=b, parameterisation=parameterisation, n_segments=n_segments)
