"""Singular points of a hand-drawn stroke: cusps and contacts (paper §4.2, bouncing).

A singular point is where the curve turns sharply *against* its bending: the
hops on both sides arch one way, and at the contact the direction turns the
other way within a short arc length (a cusp turns back by 180°, two parabolic
hops meet at a corner). It is found from the geometry alone, whatever the pen
speed; the time the pen spent there (the dwell) is measured for the contact's
timing (:mod:`.bounce`), as the paper uses it, not to decide.

Every scale is relative to the stroke length, so detection does not change
with scaling, rotation, irregular sampling, duplicated samples or speed:

1. resample the polyline at even arc-length steps (duplicates, sampling
   density and pen speed disappear);
2. Gaussian-smooth the coordinates with σ = ``smoothing`` × length (hand
   jitter disappears, a cusp stays a sharp turn);
3. signed turn θ_w between the chords [i - w, i] and [i, i + w],
   w = ``window`` × length; candidates are peaks of |θ_w| above
   ``min_turn_deg``, at least ``min_separation`` apart and not within
   ``end_margin`` of either end;
4. a candidate is *sharp* when the turn is concentrated: over chords twice as
   long the turn is at most ``sharpness`` × |θ_w| (a smooth bend turns twice
   as much over twice the arc, a corner does not);
5. it is a *contact* when both flanks — from 1.5 w to half the way to the next
   comparable candidate or end, at most ``flank`` × length — bend the same way,
   each by at least ``flank_each`` × |θ_w| and on average by ``flank_ratio`` ×
   |θ_w|, and the corner turns against them
   (hops arching over the ground; an L-shaped corner between straight strokes,
   or an S-bend, is not a contact). A turn of ``reversal_deg`` or more is a
   reversal, whose sign is not measurable: its flanks need only agree;
6. the tip is the sample farthest from the line through the window's ends.

Time evidence, reported for timing: ``dwell`` is the time the pen spent within
a distance w/2 of the tip (from entering that disc to leaving it, rests
recorded in :attr:`Stroke.dwell` included); ``slow_ratio`` is that time over
the median of the same measure at samples spread along the stroke. Lengths
here are those of the smoothed curve, because jitter inflates the raw length
most where the pen is slow.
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

    sample_smoothing: float = 1.5
    smoothing: float = 0.004
    window: float = 0.012
    min_turn_deg: float = 30.0
    sharpness: float = 1.6
    flank: float = 0.25
    flank_ratio: float = 0.15
    flank_each: float = 0.03
    reversal_deg: float = 150.0
    end_margin: float = 0.04
    min_separation: float = 0.05
    samples: int = 2000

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
    # Per-sample jitter first (σ in samples): it would lengthen the arc between samples
    # and put its wiggles into the even arc-length resampling.
    pre = gaussian_filter1d(stroke.points, prm.sample_smoothing, axis=0)
    pre[[0, -1]] = stroke.points[[0, -1]]
    seg = np.hypot(*np.diff(pre, axis=0).T)
    length = float(seg.sum())
    if not length > 0.0:
        return ()
    v = np.concatenate([[0.0], np.cumsum(seg)]) / length
    m = int(max(prm.samples, 16))
    x = np.linspace(0.0, 1.0, m)
    q = np.stack([np.interp(x, v, pre[:, 0]), np.interp(x, v, pre[:, 1])], -1)
    step = 1.0 / (m - 1)
    q = gaussian_filter1d(q, max(prm.smoothing / step, 0.5), axis=0)
    w = max(round(prm.window / step), 1)
    if m <= 4 * w + 2:
        return ()
    turn = _signed_turn(q, w)
    turn2 = _signed_turn(q, 2 * w)
    heading = _heading(q, w)
    dq = np.gradient(q, axis=0)
    speed = np.hypot(dq[:, 0], dq[:, 1]) / (step * length)
    smooth_length = float(np.hypot(*np.diff(q, axis=0).T).sum())
    mag = np.abs(turn)
    mag[(x < prm.end_margin) | (x > 1.0 - prm.end_margin)] = 0.0
    peaks = find_peaks(
        mag,
        height=np.deg2rad(prm.min_turn_deg),
        distance=max(round(prm.min_separation / step), 1),
    )
    # Sharp: over twice the arc the turn does not grow (a smooth bend's would double).
    sharp = [int(k) for k in peaks if abs(turn2[k]) <= prm.sharpness * mag[k]]
    f_max = max(round(prm.flank / step), 3 * w)
    timed = has_clock(stroke)
    radius = 0.5 * prm.window * smooth_length
    typical = _typical_time_in_ball(stroke, u, radius) if timed and sharp else 0.0
    out: list[SingularPoint] = []
    for pk in sharp:
        # Flanks end half the way to the next comparable turn (or the stroke's end).
        rivals = [k for k in sharp if k != pk and mag[k] >= 0.5 * mag[pk]]
        left_end = max((k for k in rivals if k < pk), default=0)
        right_end = min((k for k in rivals if k > pk), default=m - 1)
        lo_f = max(pk - min(f_max, (pk - left_end) // 2), 0)
        hi_f = min(pk + min(f_max, (right_end - pk) // 2), m - 1)
        a, b = pk - (3 * w) // 2, pk + (3 * w) // 2  # clear of the corner's chords
        if a <= lo_f or hi_f <= b:
            continue
        left = _wrap(heading[a] - heading[lo_f])
        right = _wrap(heading[hi_f] - heading[b])
        bend = np.sign(left + right)
        need = prm.flank_ratio * mag[pk]
        if (
            min(left * bend, right * bend) < prm.flank_each * mag[pk]
            or left * bend + right * bend < 2 * need
        ):
            continue  # the flanks do not both arch the same way, or hardly at all
        # Against the arching (a near-reversal has no reliable sign of its own).
        if np.sign(turn[pk]) == bend and mag[pk] < np.deg2rad(prm.reversal_deg):
            continue
        lo, hi = max(pk - w, 0), min(pk + w, m - 1)
        sp = float(speed[lo : hi + 1].min())
        # The tip: the sample in the window farthest from the line through the window's
        # ends (the corner of a V, the bottom of a cusp); read on the jitter-filtered
        # samples so that noise cannot pick it.
        in_win = np.flatnonzero((v >= x[lo]) & (v <= x[hi]))
        if in_win.size == 0:
            in_win = np.array([int(np.argmin(np.abs(v - x[pk])))])
        chord = q[hi] - q[lo]
        rel = pre[in_win] - 0.5 * (q[lo] + q[hi])
        c_len = float(np.hypot(*chord))
        if c_len > 1e-9 * smooth_length:
            dist = np.abs(rel[:, 0] * chord[1] - rel[:, 1] * chord[0]) / c_len
        else:
            dist = np.hypot(*rel.T)
        j = int(in_win[np.argmax(dist)])
        dwell: float | None = None
        ratio: float | None = None
        if timed:
            dwell = _time_in_ball(stroke, j, radius)
            ratio = dwell / typical if typical > 0 else float("inf")
        out.append(
            SingularPoint(
                index=j,
                u=float(u[j]),
                position=(float(stroke.points[j, 0]), float(stroke.points[j, 1])),
                turn_deg=float(np.rad2deg(mag[pk])),
                speed=sp,
                dwell=dwell,
                slow_ratio=ratio,
            )
        )
    return tuple(out)


def _wrap(a: FloatArray | float) -> float:
    """Angle difference wrapped to (-π, π]."""
    return float(np.angle(np.exp(1j * np.asarray(a))))


def _signed_turn(q: FloatArray, w: int) -> FloatArray:
    """Signed angle from chord [i - w, i] to chord [i, i + w] (0 within w of the ends)."""
    m = q.shape[0]
    out = np.zeros(m)
    if m <= 2 * w:
        return out
    a = q[w:-w] - q[: -2 * w]
    b = q[2 * w :] - q[w:-w]
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    out[w:-w] = np.arctan2(cross, np.einsum("kd,kd->k", a, b))
    return out


def _heading(q: FloatArray, w: int) -> FloatArray:
    """Direction of the chord centred on each sample, w long (one-sided at the ends)."""
    m = q.shape[0]
    h = max(w // 2, 1)
    i = np.arange(m)
    d = q[np.minimum(i + h, m - 1)] - q[np.maximum(i - h, 0)]
    return np.asarray(np.arctan2(d[:, 1], d[:, 0]), dtype=np.float64)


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
