"""The singular-point detector before contacts came from geometry, kept for the bench only.

It needed the pen to linger at a contact (``slow_ratio``) and a turn of at least 115°.
bench/bench_contacts.py scores it beside :func:`~space_time_sketch.stc_core.dloa.
singular_points.detect_singular_points` on the same strokes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.dloa.singular_points import has_clock
from space_time_sketch.stc_core.strokes.stroke import Stroke


@dataclass(frozen=True)
class LegacyParams:
    """Thresholds of singular-point detection; lengths are fractions of the stroke length."""

    smoothing: float = 0.008
    window: float = 0.02
    min_turn_deg: float = 115.0
    max_speed: float = 0.7
    slow_ratio: float = 1.5
    end_margin: float = 0.04
    min_separation: float = 0.06
    samples: int = 1500


def arc_fractions(stroke: Stroke) -> FloatArray:
    """Arc-length parameter of each sample."""
    return stroke.parameters("arc_length")


def detect_singular_points(
    stroke: Stroke, params: LegacyParams | None = None
) -> list[tuple[float, float]]:
    """Singular points (cusps/contacts) of a raw stroke; see the module docstring.

    Examples
    --------
    >>> th = np.linspace(0, 4 * np.pi, 400)  # a cycloid with one interior cusp
    >>> s = Stroke(np.stack([th - np.sin(th), 1 - np.cos(th)], -1), times=th)
    >>> [round(p.position[0], 3) for p in detect_singular_points(s)]
    [6.283]
    """
    prm = params or LegacyParams()
    u = arc_fractions(stroke)
    length = stroke.length
    m = int(max(prm.samples, 16))
    x = np.linspace(0.0, 1.0, m)
    q = np.stack([np.interp(x, u, stroke.points[:, 0]), np.interp(x, u, stroke.points[:, 1])], -1)
    step = 1.0 / (m - 1)
    q = gaussian_filter1d(q, sigma=max(prm.smoothing / step, 0.5), axis=0, mode="nearest")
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
    peaks, _ = find_peaks(
        turn,
        height=np.deg2rad(prm.min_turn_deg),
        distance=max(round(prm.min_separation / step), 1),
    )
    timed = has_clock(stroke)
    radius = 0.5 * prm.window * smooth_length
    typical = _typical_time_in_ball(stroke, u, radius) if timed and peaks.size else 0.0
    out: list[tuple[float, float]] = []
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
        if timed:
            dwell = _time_in_ball(stroke, j, radius)
            ratio = dwell / typical if typical > 0 else float("inf")
            if ratio < prm.slow_ratio:
                continue
        out.append((float(stroke.points[j, 0]), float(stroke.points[j, 1])))
    return out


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
