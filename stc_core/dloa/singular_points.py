"""Singular points of a hand-drawn stroke: cusps and contacts (paper §4.2, bouncing).

A singular point is where the pen turns back sharply: the smoothed curve's
tangent turns by more than ``min_turn_deg`` over a short window, its
geometric speed dips towards zero there, and — when the stroke has sample
times — the pen spent clearly longer than average around it (it slowed into
the contact). Without times only the geometric tests are used.

Every scale is relative to the stroke length, so detection does not change
with scaling, rotation, irregular sampling or duplicated samples:

1. resample the polyline at even arc-length steps (duplicates and sampling
   density disappear);
2. Gaussian-smooth the coordinates with σ = ``smoothing`` × length (hand
   jitter disappears, a cusp stays a sharp turn);
3. turn angle between the chords [i - w, i] and [i, i + w], w = ``window`` ×
   length, and geometric speed |q'| (1 on a straight line, ~0 at a reversal);
4. peaks of the turn above the threshold, at least ``min_separation`` apart and
   not within ``end_margin`` of either end; each is then placed on the raw
   sample farthest from the midpoint of its chord ends (the tip).

Time evidence: ``dwell`` is the time the pen spent within a distance w/2 of the
tip (from entering that disc to leaving it, rests recorded in
:attr:`Stroke.dwell` included); ``slow_ratio`` is that time over the median of
the same measure at samples spread along the stroke. Lengths here are those of the smoothed
curve, because jitter inflates the raw length most where the pen is slow.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .._signal import find_peaks, gaussian_filter1d
from .._typing import FloatArray
from ..strokes.stroke import Stroke


@dataclass(frozen=True)
class SingularParams:
    """Thresholds of singular-point detection; lengths are fractions of the stroke length."""

    smoothing: float = 0.008
    window: float = 0.02
    min_turn_deg: float = 115.0
    max_speed: float = 0.7
    slow_ratio: float = 1.5
    end_margin: float = 0.04
    min_separation: float = 0.06
    samples: int = 1500

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class SingularPoint:
    """A detected cusp/contact.

    Attributes
    ----------
    index : int
        Sample of the stroke (after collapsing duplicates) at the tip.
    u : float
        Arc-length parameter of that sample, in [0, 1].
    position : tuple of float
    turn_deg : float
        Tangent turn of the smoothed curve over the window.
    speed : float
        Geometric speed of the smoothed curve there (1 = straight).
    dwell : float or None
        Seconds the pen spent within the window (None without times).
    slow_ratio : float or None
        ``dwell`` over the average time for the same arc length.
    """

    index: int
    u: float
    position: tuple[float, float]
    turn_deg: float
    speed: float
    dwell: float | None
    slow_ratio: float | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "index": self.index,
            "u": self.u,
            "position": [self.position[0], self.position[1]],
            "turn_deg": self.turn_deg,
            "speed": self.speed,
            "dwell": self.dwell,
            "slow_ratio": self.slow_ratio,
        }


def arc_fractions(stroke: Stroke) -> FloatArray:
    """Arc-length parameter of each sample (same as ``stroke.parameters('arc_length')``)."""
    return stroke.parameters("arc_length")


def has_clock(stroke: Stroke) -> bool:
    """True when the stroke has sample times spanning a positive duration."""
    return stroke.times is not None and (stroke.duration or 0.0) > 0.0


def clock(stroke: Stroke, x: FloatArray, *, use_times: bool = True) -> FloatArray:
    """Drawing time at arc fractions ``x``, normalised to [0, 1] over the stroke.

    With times: the pen arrives at sample j at ``times[j]``, rests ``dwell[j]``
    and moves linearly to the next sample; at a sample the departure time is
    returned, so a rest counts before the sample's position is left. Without
    times (or ``use_times=False``) the clock is the arc fraction itself.

    Examples
    --------
    >>> s = Stroke([[0, 0], [0, 0], [1, 0], [2, 0]], times=[0.0, 1.0, 1.5, 2.0])
    >>> clock(s, np.array([0.0, 0.25, 1.0])).tolist()
    [0.5, 0.625, 1.0]
    """
    xx = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    u = arc_fractions(stroke)
    if not (use_times and has_clock(stroke)):
        return xx
    assert stroke.times is not None  # has_clock
    arr = stroke.times
    dep = arr + stroke.dwell
    k = np.clip(np.searchsorted(u, xx, side="right") - 1, 0, u.size - 2)
    frac = np.clip((xx - u[k]) / (u[k + 1] - u[k]), 0.0, 1.0)
    time = dep[k] + frac * (arr[k + 1] - dep[k])
    time = np.where(xx >= 1.0, dep[-1], time)
    return np.asarray((time - arr[0]) / (dep[-1] - arr[0]), dtype=np.float64)


def detect_singular_points(
    stroke: Stroke, params: SingularParams | None = None
) -> tuple[SingularPoint, ...]:
    """Singular points (cusps/contacts) of a raw stroke; see the module docstring.

    Examples
    --------
    >>> th = np.linspace(0, 4 * np.pi, 400)  # a cycloid with one interior cusp
    >>> s = Stroke(np.stack([th - np.sin(th), 1 - np.cos(th)], -1), times=th)
    >>> [round(p.position[0], 3) for p in detect_singular_points(s)]
    [6.283]
    """
    prm = params or SingularParams()
    u = arc_fractions(stroke)
    length = stroke.length
    m = int(max(prm.samples, 16))
    x = np.linspace(0.0, 1.0, m)
    q = np.stack([np.interp(x, u, stroke.points[:, 0]), np.interp(x, u, stroke.points[:, 1])], -1)
    step = 1.0 / (m - 1)
    q = gaussian_filter1d(q, max(prm.smoothing / step, 0.5), axis=0)
    w = max(round(prm.window / step), 1)
    if m <= 2 * w + 2:
        return ()
    a = q[w:-w] - q[: -2 * w]
    b = q[2 * w :] - q[w:-w]
    turn = np.zeros(m)
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    turn[w:-w] = np.abs(np.arctan2(cross, np.einsum("kd,kd->k", a, b)))
    speed = np.ones(m)
    dq = np.gradient(q, axis=0)
    speed[:] = np.hypot(dq[:, 0], dq[:, 1]) / (step * length)
    smooth_length = float(np.hypot(*np.diff(q, axis=0).T).sum())
    margin = x < prm.end_margin
    margin |= x > 1.0 - prm.end_margin
    turn[margin] = 0.0
    peaks = find_peaks(
        turn,
        height=np.deg2rad(prm.min_turn_deg),
        distance=max(round(prm.min_separation / step), 1),
    )
    timed = has_clock(stroke)
    radius = 0.5 * prm.window * smooth_length
    typical = _typical_time_in_ball(stroke, u, radius) if timed and peaks.size else 0.0
    out: list[SingularPoint] = []
    for pk in peaks:
        # The geometric speed dips around a reversal; take its minimum nearby.
        lo, hi = max(pk - w, 0), min(pk + w, m - 1)
        sp = float(speed[lo : hi + 1].min())
        if sp > prm.max_speed:
            continue
        # The tip: the raw sample in the window farthest from the chord ends' midpoint.
        in_win = np.flatnonzero((u >= x[lo]) & (u <= x[hi]))
        if in_win.size == 0:
            in_win = np.array([int(np.argmin(np.abs(u - x[pk])))])
        centre = 0.5 * (q[lo] + q[hi])
        dist = np.hypot(*(stroke.points[in_win] - centre).T)
        j = int(in_win[np.argmax(dist)])
        dwell: float | None = None
        ratio: float | None = None
        if timed:
            dwell = _time_in_ball(stroke, j, radius)
            ratio = dwell / typical if typical > 0 else float("inf")
            if ratio < prm.slow_ratio:
                continue
        out.append(
            SingularPoint(
                index=j,
                u=float(u[j]),
                position=(float(stroke.points[j, 0]), float(stroke.points[j, 1])),
                turn_deg=float(np.rad2deg(turn[pk])),
                speed=sp,
                dwell=dwell,
                slow_ratio=ratio,
            )
        )
    return tuple(out)


def _time_in_ball(stroke: Stroke, j: int, radius: float) -> float:
    """Seconds the pen stayed within ``radius`` of sample j (entering to leaving).

    Only a neighbourhood of j is searched, doubled until the pen is seen
    outside the disc on both sides (or the stroke ends).
    """
    assert stroke.times is not None
    pts = stroke.points
    n = stroke.n_points
    m = 64
    while True:
        lo, hi = max(j - m, 0), min(j + m, n - 1)
        d = np.hypot(*(pts[lo : hi + 1] - pts[j]).T)
        outside = np.flatnonzero(d > radius) + lo
        left = outside[outside < j]
        right = outside[outside > j]
        if (left.size or lo == 0) and (right.size or hi == n - 1):
            break
        m *= 2
    first = int(left[-1]) + 1 if left.size else 0
    last = int(right[0]) - 1 if right.size else n - 1
    return float(stroke.times[last] + stroke.dwell[last] - stroke.times[first])


def _typical_time_in_ball(stroke: Stroke, u: FloatArray, radius: float, n: int = 48) -> float:
    """Median time in the disc over samples spread evenly in arc length (ends excluded)."""
    probes = np.unique(np.searchsorted(u, np.linspace(0.1, 0.9, n)).clip(0, u.size - 1))
    return float(np.median([_time_in_ball(stroke, int(k), radius) for k in probes]))
