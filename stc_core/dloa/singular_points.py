"""Singular points of a hand-drawn stroke: cusps and contacts (paper §4.2, bouncing).

A singular point is where the curve turns sharply *against* its bending: the
hops on both sides arch one way, and at the contact the direction turns the
other way within a short arc length (a cusp turns back by 180°, two parabolic
hops meet at a corner). It is found from the geometry alone, whatever the pen
speed; the time the pen spent there (the dwell) is measured for the contact's
timing (:mod:`.bounce`), as the paper uses it, not to decide.

Every scale is relative to the stroke length or to the jitter measured on the
stroke itself, so detection does not change with scaling, rotation, irregular
sampling, duplicated samples or speed:

1. the jitter ε is estimated from the samples (:func:`jitter`); samples within
   ``gather`` × ε of each other become one (their mean), so that where the pen
   slows jitter cannot scribble; they are smoothed by up to ``sample_smoothing``
   samples, in proportion to ε over the sample spacing (clean input keeps its
   corners);
2. the polyline is resampled at even arc-length steps (duplicates, sampling
   density and pen speed disappear);
3. the signed turn θ_w at each sample is the angle between the least-squares
   lines of the samples over the arc [i - w, i] and over [i, i + w]. w is
   ``window`` × length, widened until jitter moves a fitted line's direction
   by about ``noise_turn_deg`` (ε √(12 h / w) / w, h the sample spacing) and to
   ``spacing_window`` samples, at most ``max_window`` × length: a turn measured
   on the scale of the stroke's own noise. Candidates are peaks of |θ_w| above
   ``min_turn_deg``, at least ``min_separation`` and 2 w apart and not within
   ``end_margin`` of either end;
4. a candidate is *sharp* when the turn is concentrated and real: over twice
   the arc the turn is at most ``sharpness`` × |θ_w| (a smooth bend turns twice
   as much over twice the arc, a corner does not) and at least
   ``persistence`` × |θ_w| with the same sign (a jitter wiggle cancels out);
5. it is a *contact* when both flanks — from 1.5 w to half the way to the next
   comparable candidate or end, at most ``flank`` × length, on the curve
   smoothed with σ = ``smoothing`` / ``window`` × w — bend the same way, each by
   at least ``flank_each`` × |θ_w| and on average at a rate of ``flank_ratio`` ×
   |θ_w| per arc from the corner to the flank's end, and the corner turns
   against them
   (hops arching over the ground; an L-shaped corner between straight strokes,
   or an S-bend, is not a contact). A turn of ``reversal_deg`` or more is a
   reversal, whose sign is not measurable: its flanks need only agree;
6. the tip is the sample farthest from the line through the window's ends.

Time evidence, reported for timing: ``dwell`` is the time the pen spent within
a distance ``window``/2 of the tip (from entering that disc to leaving it, rests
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
from .._typing import FloatArray, IntArray
from ..strokes.stroke import Stroke, jitter


@dataclass(frozen=True)
class SingularParams:
    """Thresholds of singular-point detection; lengths are fractions of the stroke length."""

    sample_smoothing: float = 1.5
    smoothing_jitter: float = 2.0
    gather: float = 2.0
    smoothing: float = 0.004
    window: float = 0.012
    noise_turn_deg: float = 3.5
    spacing_window: float = 5.0
    max_window: float = 0.1
    min_turn_deg: float = 30.0
    sharpness: float = 1.6
    persistence: float = 0.5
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
    eps = jitter(stroke.points)
    # Samples within a few jitters of each other are one (their mean): where the pen
    # slows, jitter alone would draw a scribble into the arc-length resampling.
    group = _gather(stroke.points, prm.gather * eps)
    starts = np.flatnonzero(np.diff(group, prepend=-1))
    pts = np.add.reduceat(stroke.points, starts, axis=0)
    pts /= np.diff(np.append(starts, group.size))[:, None]
    pts[[0, -1]] = stroke.points[[0, -1]]
    # Then per-sample jitter, in proportion to it (σ in samples): it would lengthen the
    # arc between samples; on clean input the smoothing would only round the corners.
    spacing = float(np.hypot(*np.diff(pts, axis=0).T).mean()) if pts.shape[0] > 1 else 0.0
    per_step = prm.smoothing_jitter * eps / spacing if spacing > 0 else 0.0
    sigma_pre = prm.sample_smoothing * min(1.0, per_step)
    pre = gaussian_filter1d(pts, sigma_pre, axis=0)
    pre[[0, -1]] = pts[[0, -1]]
    seg = np.hypot(*np.diff(pre, axis=0).T)
    length = float(seg.sum())
    if not length > 0.0:
        return ()
    v_pre = np.concatenate([[0.0], np.cumsum(seg)]) / length
    v = v_pre[group]  # arc fraction of each sample, through its group
    m = int(max(prm.samples, 16))
    x = np.linspace(0.0, 1.0, m)
    q_fit = np.stack([np.interp(x, v_pre, pre[:, 0]), np.interp(x, v_pre, pre[:, 1])], -1)
    step = 1.0 / (m - 1)
    window = _window(eps / length, pts.shape[0], prm)
    w = max(round(window / step), 1)
    if m <= 4 * w + 2:
        return ()
    # The turn is read on line fits, which average jitter without blurring the corner;
    # headings of the flanks and the speed on the curve smoothed in proportion to w.
    q = gaussian_filter1d(q_fit, max(prm.smoothing / prm.window * window / step, 0.5), axis=0)
    turn = _fit_turn(q_fit, w)
    turn2 = _fit_turn(q_fit, 2 * w)
    heading = _heading(q, w)
    dq = np.gradient(q, axis=0)
    speed = np.hypot(dq[:, 0], dq[:, 1]) / (step * length)
    smooth_length = float(np.hypot(*np.diff(q, axis=0).T).sum())
    mag = np.abs(turn)
    mag[(x < prm.end_margin) | (x > 1.0 - prm.end_margin)] = 0.0
    peaks = find_peaks(
        mag,
        height=np.deg2rad(prm.min_turn_deg),
        distance=max(round(prm.min_separation / step), 2 * w, 1),
    )
    # Sharp: over twice the arc the turn does not grow much (a smooth bend's would double)
    # and persists (a jitter wiggle's cancels out; a reversal's sign is not measurable).
    rev = mag >= np.deg2rad(prm.reversal_deg)
    same = (np.sign(turn2) == np.sign(turn)) | rev
    ok = same & (np.abs(turn2) <= prm.sharpness * mag) & (np.abs(turn2) >= prm.persistence * mag)
    sharp = [int(k) for k in peaks if ok[k]]
    f_max = max(round(prm.flank / step), 3 * w)
    pre_raw = gaussian_filter1d(stroke.points, sigma_pre, axis=0)  # for the tips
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
        # What the flanks must bend is a rate: per arc from the corner to the flank's end
        # (the first 1.5 w are hidden by the chords).
        span = (a - lo_f + hi_f - b) / max(pk - lo_f + hi_f - pk, 1)
        need = prm.flank_ratio * mag[pk] * span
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
        rel = pre_raw[in_win] - 0.5 * (q[lo] + q[hi])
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


def _window(eps: float, n: int, prm: SingularParams) -> float:
    """Chord length w (fraction of the stroke) for jitter ``eps`` (a fraction of the
    stroke) on ``n`` evenly spread samples.

    A line fitted to the N = w / h samples (spacing h) of a chord has a direction error
    of about ε √(12 / N) / w; w is widened until that is ``noise_turn_deg`` and to
    ``spacing_window`` samples, from ``window`` up to ``max_window``.
    """
    h = 1.0 / max(n - 1, 1)
    noisy = (eps * np.sqrt(12.0 * h) / np.deg2rad(prm.noise_turn_deg)) ** (2.0 / 3.0)
    wide = max(noisy, prm.spacing_window * h)
    return float(np.clip(wide, prm.window, max(prm.max_window, prm.window)))


def _gather(points: FloatArray, radius: float) -> IntArray:
    """Group id of each sample: a group runs on while within ``radius`` of its first sample."""
    n = points.shape[0]
    if not radius > 0.0:
        return np.arange(n)
    xs, ys = points[:, 0].tolist(), points[:, 1].tolist()
    r2 = radius * radius
    ids = [0] * n
    g, ax, ay = 0, xs[0], ys[0]
    for i in range(1, n):
        dx, dy = xs[i] - ax, ys[i] - ay
        if dx * dx + dy * dy > r2:
            g, ax, ay = g + 1, xs[i], ys[i]
        ids[i] = g
    return np.asarray(ids, dtype=np.int64)


def _wrap(a: FloatArray | float) -> float:
    """Angle difference wrapped to (-π, π]."""
    return float(np.angle(np.exp(1j * np.asarray(a))))


def _fit_turn(q: FloatArray, w: int) -> FloatArray:
    """Signed angle from the least-squares line of samples [i - w, i] to that of
    [i, i + w], each oriented along the stroke (0 within w of the ends).

    The lines are the principal axes of the samples, from running sums of their
    moments, so the cost does not grow with w.
    """
    m = q.shape[0]
    out = np.zeros(m)
    if m <= 2 * w + 1:
        return out
    c = q - q.mean(axis=0)
    x, y = c[:, 0], c[:, 1]
    sums = [np.concatenate([[0.0], np.cumsum(a)]) for a in (x, y, x * x, x * y, y * y)]
    n = w + 1

    def direction(start: IntArray) -> FloatArray:
        sx, sy, sxx, sxy, syy = (a[start + n] - a[start] for a in sums)
        mx, my = sx / n, sy / n
        cxx, cxy, cyy = sxx / n - mx * mx, sxy / n - mx * my, syy / n - my * my
        phi = 0.5 * np.arctan2(2 * cxy, cxx - cyy)
        d = np.stack([np.cos(phi), np.sin(phi)], -1)
        # Oriented along the stroke: the way from the first sample to the last.
        along = np.einsum("kd,kd->k", d, q[start + w] - q[start])
        return np.asarray(np.where(along[:, None] < 0, -d, d), dtype=np.float64)

    i = np.arange(w, m - w)
    a, b = direction(i - w), direction(i)
    cross = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
    out[i] = np.arctan2(cross, np.einsum("kd,kd->k", a, b))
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


def _times_in_ball(stroke: Stroke, js: IntArray, radius: float) -> FloatArray:
    """:func:`_time_in_ball` of every sample in *js*, the neighbourhoods searched together.

    The same windows as there (64 samples each side, doubled for the samples not
    yet seen leaving the disc), as one array per round; samples still unresolved
    when a window is wider than :data:`_BATCH_WINDOW` are done one by one.
    """
    assert stroke.times is not None
    pts, n = stroke.points, stroke.n_points
    out = np.empty(js.size)
    todo = np.arange(js.size)
    m = 64
    while todo.size and 2 * m + 1 <= _BATCH_WINDOW:
        j = js[todo]
        off = np.arange(-m, m + 1)
        idx = j[:, None] + off
        inside_stroke = (idx >= 0) & (idx <= n - 1)
        rel = pts[idx.clip(0, n - 1)] - pts[j][:, None, :]
        outside = inside_stroke & (np.hypot(rel[..., 0], rel[..., 1]) > radius)
        left = np.where(outside & (off < 0), idx, -1).max(axis=1)
        right = np.where(outside & (off > 0), idx, n).min(axis=1)
        done = ((left >= 0) | (j - m <= 0)) & ((right < n) | (j + m >= n - 1))
        first, last = left[done] + 1, right[done] - 1
        out[todo[done]] = stroke.times[last] + stroke.dwell[last] - stroke.times[first]
        todo = todo[~done]
        m *= 2
    for i in todo:
        out[i] = _time_in_ball(stroke, int(js[i]), radius)
    return out


#: Widest neighbourhood (samples) :func:`_times_in_ball` searches as one array.
_BATCH_WINDOW = 1025


def _typical_time_in_ball(stroke: Stroke, u: FloatArray, radius: float, n: int = 48) -> float:
    """Median time in the disc over samples spread evenly in arc length (ends excluded)."""
    probes = np.unique(np.searchsorted(u, np.linspace(0.1, 0.9, n)).clip(0, u.size - 1))
    return float(np.median(_times_in_ball(stroke, probes, radius)))
