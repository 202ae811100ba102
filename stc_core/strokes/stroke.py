"""The stroke model: validated pen samples and the curve c(u) they define (paper §4).

A :class:`Stroke` holds N×2 points, optional sample times in seconds and an
optional pressure. It can only exist in a valid state: construction validates
and normalises its input.

Duplicate samples
-----------------
Raw tablet and mouse input repeats the same position many times while the pen
rests. A run of *exactly identical consecutive positions* is collapsed into its
first sample. The time the pen rested is kept in :attr:`Stroke.dwell` (seconds
from the first to the last sample of the run; 0 when there are no times) and
the number of merged samples in :attr:`Stroke.multiplicity`. Pressure of a run
is its mean. Sample times keep the time of the first sample of each run, so the
stroke's duration is unchanged: the pause is the gap to the next sample, plus
the dwell.

Drawing speed and pen jitter
----------------------------
With the ``uniform`` parameterisation the drawing speed becomes squash and
stretch (paper §4): a window over a fixed share of the samples is long where
the pen was fast. Tablets and mice jitter by a pixel or two per sample, which
taken as it is would make that length jump from frame to frame. So the curve
c(u) the DLOAs read in the ``uniform`` and ``time`` parameterisations
(:meth:`Stroke.curve`) does not go through the raw samples of a timed stroke:
its positions, and with them the drawing speed, are estimated over a short
time window — a Gaussian in time applied to the pen's
path p(t) (linear between samples), of σ = :data:`SPEED_WINDOW` sampling
periods (the median time between samples: jitter is per sample, so the window
counts samples, and drawing the same stroke slower or faster gives the same
curve), widened when the pen moves little between samples compared with its
jitter (measured on the stroke, :func:`jitter`) until jitter alone changes the
speed by about :data:`SPEED_NOISE`, up to :data:`SPEED_WINDOW_MAX` times.
The path is point-reflected at both ends, so the first and last samples stay
where they are and a pen moving at constant velocity is not changed. Changes of
speed slower than a few σ are kept (a stroke drawn at 1, then 3 units/s
stretches 3×); per-sample jitter is averaged out. Strokes without times have
no pen path in time and are used as sampled, and so is the ``arc_length``
parameterisation, which has no speed to estimate.
:attr:`Stroke.points` always holds the samples as drawn.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._signal import gaussian_filter1d
from .._typing import FloatArray, IntArray
from ..errors import StrokeError

Parameterisation = Literal["uniform", "time", "arc_length"]
PARAMETERISATIONS: tuple[Parameterisation, ...] = ("uniform", "time", "arc_length")

SPEED_WINDOW = 6.0
"""σ, in sampling periods, of the time window over which :meth:`Stroke.curve` estimates pen
positions and speed (module docstring): 50 ms on a 120 Hz tablet, at least."""
SPEED_NOISE = 0.01
"""Relative error of the estimated speed that the stroke's own jitter may cause: the time
window is widened until jitter alone moves the speed by about this fraction."""
SPEED_WINDOW_MAX = 4.0
"""The widest time window, as a multiple of :data:`SPEED_WINDOW` sampling periods."""
_GRID_PER_SIGMA = 16
_MAX_GRID = 1 << 24


ERR_SHAPE = "points must be an N×2 array"
ERR_TOO_FEW = "needs at least 2 distinct points"
ERR_NOT_FINITE = "non-finite value"
ERR_TIMES_DECREASE = "sample times decrease"
ERR_LENGTH_MISMATCH = "length does not match the number of points"
ERR_NO_TIMES = "has no sample times"
ERR_NO_DURATION = "has zero duration"
ERR_PRESSURE_NEGATIVE = "negative pressure"
ERR_UNKNOWN_PARAM = "unknown parameterisation"


def _readonly(a: NDArray[np.generic]) -> NDArray[np.generic]:
    a.setflags(write=False)
    return a


def _as_float_array(values: ArrayLike, label: str, what: str) -> FloatArray:
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise StrokeError(f"{label}: {what} are not numbers ({exc})") from None
    return arr


def _first_non_finite(arr: FloatArray) -> int | None:
    bad = ~np.isfinite(arr)
    if arr.ndim > 1:
        bad = bad.any(axis=tuple(range(1, arr.ndim)))
    idx = np.flatnonzero(bad)
    return int(idx[0]) if idx.size else None


@dataclass(frozen=True, eq=False)
class Stroke:
    """A validated pen stroke.

    Parameters
    ----------
    points : array_like, shape (N, 2)
        Sample positions.
    times : array_like, shape (N,), optional
        Sample times in seconds, non-decreasing.
    pressure : array_like, shape (N,), optional
        Pen pressure, non-negative.
    label : str
        Where the stroke comes from (file and index); used in error messages.

    Raises
    ------
    StrokeError
        If the input is not a usable stroke. The message names the stroke and
        the first offending sample.

    Examples
    --------
    >>> s = Stroke([[0, 0], [0, 0], [1, 0], [2, 0]], times=[0.0, 0.5, 0.6, 0.7])
    >>> s.n_points, float(s.dwell[0]), float(s.length)
    (3, 0.5, 2.0)
    >>> s.curve("arc_length").evaluate(0.25).tolist()
    [0.5, 0.0]
    """

    points: FloatArray
    times: FloatArray | None = None
    pressure: FloatArray | None = None
    label: str = "stroke"
    dwell: FloatArray = field(init=False, repr=False)
    multiplicity: IntArray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        label = self.label
        pts = _as_float_array(self.points, label, "points")
        if pts.ndim != 2 or pts.shape[1] != 2:
            raise StrokeError(f"{label}: {ERR_SHAPE}, got shape {pts.shape}")
        n = pts.shape[0]
        bad = _first_non_finite(pts)
        if bad is not None:
            raise StrokeError(f"{label}: point {bad}: {ERR_NOT_FINITE} {pts[bad].tolist()}")

        times: FloatArray | None = None
        if self.times is not None:
            times = _as_float_array(self.times, label, "times").reshape(-1)
            if times.shape[0] != n:
                raise StrokeError(
                    f"{label}: times: {ERR_LENGTH_MISMATCH} ({times.shape[0]} != {n})"
                )
            bad = _first_non_finite(times)
            if bad is not None:
                raise StrokeError(f"{label}: time {bad}: {ERR_NOT_FINITE} {times[bad]}")
            back = np.flatnonzero(np.diff(times) < 0)
            if back.size:
                i = int(back[0]) + 1
                raise StrokeError(
                    f"{label}: time {i}: {ERR_TIMES_DECREASE} ({times[i - 1]} -> {times[i]})"
                )

        pressure: FloatArray | None = None
        if self.pressure is not None:
            pressure = _as_float_array(self.pressure, label, "pressure").reshape(-1)
            if pressure.shape[0] != n:
                raise StrokeError(
                    f"{label}: pressure: {ERR_LENGTH_MISMATCH} ({pressure.shape[0]} != {n})"
                )
            bad = _first_non_finite(pressure)
            if bad is not None:
                raise StrokeError(f"{label}: pressure {bad}: {ERR_NOT_FINITE}")
            neg = np.flatnonzero(pressure < 0)
            if neg.size:
                raise StrokeError(f"{label}: pressure {int(neg[0])}: {ERR_PRESSURE_NEGATIVE}")

        if n == 0:
            raise StrokeError(f"{label}: {ERR_TOO_FEW}, got no points")

        # Collapse runs of identical consecutive positions into their first sample.
        starts = np.ones(n, dtype=bool)
        starts[1:] = np.any(pts[1:] != pts[:-1], axis=1)
        first = np.flatnonzero(starts)
        last = np.append(first[1:] - 1, n - 1)
        if first.size < 2:
            raise StrokeError(f"{label}: {ERR_TOO_FEW}, got {n} sample(s) at one position")
        multiplicity = (last - first + 1).astype(np.int64)
        dwell = np.zeros(first.size) if times is None else times[last] - times[first]
        if pressure is not None:
            sums = np.add.reduceat(pressure, first)
            pressure = sums / multiplicity

        object.__setattr__(self, "points", _readonly(np.ascontiguousarray(pts[first])))
        object.__setattr__(self, "times", None if times is None else _readonly(times[first]))
        object.__setattr__(self, "pressure", None if pressure is None else _readonly(pressure))
        object.__setattr__(self, "dwell", _readonly(np.asarray(dwell, dtype=np.float64)))
        object.__setattr__(self, "multiplicity", _readonly(multiplicity))

    # -- basic measures ---------------------------------------------------
    @property
    def n_points(self) -> int:
        """Number of samples after collapsing duplicates."""
        return int(self.points.shape[0])

    @property
    def segment_lengths(self) -> FloatArray:
        """Lengths of the N-1 polyline segments."""
        d = np.diff(self.points, axis=0)
        return np.asarray(np.hypot(d[:, 0], d[:, 1]), dtype=np.float64)

    @property
    def length(self) -> float:
        """Total polyline length."""
        return float(self.segment_lengths.sum())

    @property
    def duration(self) -> float | None:
        """Seconds from first to last sample (including a final rest), or None."""
        if self.times is None:
            return None
        return float(self.times[-1] + self.dwell[-1] - self.times[0])

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Stroke):
            return NotImplemented
        return (
            np.array_equal(self.points, other.points)
            and _opt_equal(self.times, other.times)
            and _opt_equal(self.pressure, other.pressure)
            and np.array_equal(self.dwell, other.dwell)
        )

    __hash__ = None  # type: ignore[assignment]

    # -- parameterisations (§4) ----------------------------------------------
    def parameters(self, kind: Parameterisation = "uniform") -> FloatArray:
        """Parameter values u_j in [0, 1] of the samples.

        ``uniform`` spaces them evenly by sample index (the paper's default:
        drawing speed becomes squash and stretch); ``time`` uses the sample
        times; ``arc_length`` uses the cumulative chord length of the samples.

        Examples
        --------
        >>> Stroke([[0, 0], [1, 0], [3, 0]]).parameters("arc_length").tolist()
        [0.0, 0.3333333333333333, 1.0]
        """
        n = self.n_points
        if kind == "uniform":
            return np.linspace(0.0, 1.0, n)
        if kind == "time":
            if self.times is None:
                raise StrokeError(f"{self.label}: {ERR_NO_TIMES} for a 'time' parameterisation")
            span = float(self.times[-1] - self.times[0])
            if span <= 0.0:
                raise StrokeError(f"{self.label}: {ERR_NO_DURATION}, cannot parameterise by time")
            return np.asarray((self.times - self.times[0]) / span, dtype=np.float64)
        if kind == "arc_length":
            return _arc_fractions(self.points)
        raise StrokeError(f"{self.label}: {ERR_UNKNOWN_PARAM} {kind!r}")

    def curve(
        self, kind: Parameterisation = "uniform", *, window: float | None = SPEED_WINDOW
    ) -> StrokeCurve:
        """The piecewise-linear curve c(u) = C B(u) for a parameterisation.

        For ``uniform`` and ``time``, which carry the drawing speed, the control
        points C are the samples' positions estimated over a time window of
        σ = ``window`` sampling periods at least, widened for a slow, jittery pen
        (module docstring, :meth:`filtered_points`; ``None``: the raw
        samples). ``arc_length`` carries no speed and reads the samples as
        drawn. Sample j keeps its parameter u_j of :meth:`parameters`, so
        contacts and loops found on the samples are at the same u on the curve.
        """
        raw = window is None or kind == "arc_length"
        pts = self.points if raw else self.filtered_points(window)  # type: ignore[arg-type]
        return StrokeCurve(u=self.parameters(kind), points=pts, kind=kind)

    def filtered_points(self, window: float = SPEED_WINDOW) -> FloatArray:
        """Sample positions with jitter averaged over a Gaussian time window of ``window`` periods.

        The pen's path p(t) (linear between samples) is filtered and read back
        at the sample times; it is point-reflected at both ends, so the end
        samples are kept and uniform motion is unchanged. Where the pen moves
        little between samples against the stroke's :func:`jitter`, σ widens
        until jitter alone moves the speed by about :data:`SPEED_NOISE`, to at
        most :data:`SPEED_WINDOW_MAX` × ``window`` periods. Untimed strokes, and
        windows no wider than 0, give the samples as they are.

        Examples
        --------
        A pen moving 10 units a sample, jittering by ~0.1 (σ stays 1 period):

        >>> s = Stroke([[0, 0], [10, 0.1], [20, -0.1], [30, 0]], times=[0, 0.01, 0.02, 0.03])
        >>> np.round(s.filtered_points(1.0), 3).tolist()
        [[0.0, 0.0], [10.0, 0.008], [20.0, -0.008], [30.0, 0.0]]
        """
        if self.times is None or not window > 0.0:
            return self.points
        if window == SPEED_WINDOW:
            return self._filtered_default
        return _time_filtered(self.times, self.dwell, self.points, float(window))

    @cached_property
    def _filtered_default(self) -> FloatArray:
        assert self.times is not None
        return _time_filtered(self.times, self.dwell, self.points, SPEED_WINDOW)


def jitter(points: FloatArray) -> float:
    """Estimate of the per-sample jitter ε (standard deviation, drawing units).

    Each sample's distance from the chord of its two neighbours is, for isotropic
    Gaussian jitter, normal with variance 1.5 ε² (irregular sampling along the curve
    does not enter), so its mean absolute value is √(2/π) · √1.5 · ε ≈ 0.977 ε. The
    mean, not the median: on pixel-quantised input most triples are exactly collinear.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> line = np.stack([np.linspace(0, 10, 2001), np.zeros(2001)], -1)
    >>> round(jitter(line + rng.normal(scale=0.01, size=line.shape)), 3)
    0.01
    """
    a, b, c = points[:-2], points[1:-1], points[2:]
    chord = c - a
    rel = b - a
    n = np.hypot(chord[:, 0], chord[:, 1])
    ok = n > 0
    if not np.any(ok):
        return 0.0
    d = np.abs(chord[ok, 0] * rel[ok, 1] - chord[ok, 1] * rel[ok, 0]) / n[ok]
    eps = float(np.mean(d)) / (np.sqrt(2.0 / np.pi) * np.sqrt(1.5))
    # Coordinates on a grid (pixels) are off by up to half a step: at least step / √12.
    return float(max(eps, _grid_step(points) / np.sqrt(12.0)))


def _grid_step(points: FloatArray) -> float:
    """The step of the grid the coordinates lie on (0 when they do not).

    The smallest non-zero coordinate step, when nearly every step is a whole multiple of it.
    """
    steps = np.abs(np.diff(points, axis=0)).ravel()
    steps = steps[steps > 0]
    if steps.size < 8:
        return 0.0
    q = float(steps.min())
    k = steps / q
    on_grid = np.abs(k - np.round(k)) <= 1e-6 * np.maximum(k, 1.0)
    return q if np.mean(on_grid) >= 0.95 else 0.0


def _arc_fractions(points: FloatArray) -> FloatArray:
    """Cumulative chord length of a polyline over its total, from 0 to 1."""
    seg = np.hypot(*np.diff(points, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if not cum[-1] > 0.0:  # filtered onto one point: fall back to the samples' spacing
        return np.linspace(0.0, 1.0, points.shape[0])
    return np.asarray(cum / cum[-1], dtype=np.float64)


def _spread_equal_times(times: FloatArray, dwell: FloatArray) -> FloatArray:
    """Times with runs of equal stamps spread evenly up to the next stamp.

    Devices deliver samples in batches that share a time stamp; the pen was at
    them one after the other, so each gets its share of the time to the next
    batch (the last batch keeps its stamp).
    """
    uniq, first, counts = np.unique(times, return_index=True, return_counts=True)
    if uniq.size == times.size:
        return times
    run = np.repeat(np.arange(uniq.size), counts)
    rank = np.arange(times.size) - first[run]
    # Time left to the next stamp after the run's rests; none after the last stamp.
    busy = np.add.reduceat(dwell, first)
    nxt = np.append(uniq[1:], uniq[-1])
    share = np.maximum(nxt - uniq - busy, 0.0) / counts
    spread = times + rank * share[run]
    return np.asarray(np.maximum.accumulate(spread), dtype=np.float64)


def _time_filtered(
    times: FloatArray, dwell: FloatArray, points: FloatArray, periods: float
) -> FloatArray:
    """Gaussian filter in time of the pen path through (times, points); see filtered_points."""
    times = _spread_equal_times(times, dwell)
    moving = np.diff(times) - dwell[:-1]  # time from leaving a sample to reaching the next
    gaps = moving[moving > 0]
    if gaps.size == 0:
        return points
    period = float(np.median(gaps))
    sigma = periods * period
    # Slow pens move less than they jitter between samples: widen the window until jitter
    # alone moves the speed by SPEED_NOISE (a derivative of a Gaussian of σ on white
    # jitter ε every Δ has an error of ε √Δ / (2 π^¼ σ^1.5)).
    eps = jitter(points)
    k = max(round(periods), 1)
    chords = np.hypot(*(points[k:] - points[:-k]).T).sum() / k if points.shape[0] > k else 0.0
    speed = chords / float(moving[moving > 0].sum())
    if eps > 0.0 and speed > 0.0:
        wide = (eps * np.sqrt(period) / (2 * np.pi**0.25 * SPEED_NOISE * speed)) ** (2 / 3)
        sigma = min(max(sigma, wide), SPEED_WINDOW_MAX * sigma)
    # Work in units of σ from the first sample, so re-timing at another rate changes nothing.
    times, dwell, moving = (times - times[0]) / sigma, dwell / sigma, moving / sigma
    sigma = 1.0
    # Pauses longer than 8σ are shortened to 8σ: the kernel is ~0 across them either way,
    # and the grid then has at most 8 σ steps per sample, whatever the pauses.
    arrive = np.concatenate([[0.0], np.cumsum(np.clip(moving, 0.0, 8 * sigma))])
    rest = np.minimum(dwell, 8 * sigma)
    times = times[0] + arrive + np.concatenate([[0.0], np.cumsum(rest[:-1])])
    dwell = rest
    span = float(times[-1] + dwell[-1] - times[0])
    # Rounded, not ceiled: the same stroke re-timed must land on the same grid.
    n = min(max(round(span * _GRID_PER_SIGMA / sigma), 1) + 1, _MAX_GRID)
    step = span / (n - 1)
    grid = times[0] + step * np.arange(n)
    # The pen stays on a sample while it rests there; equal times (a jump of the pen) keep
    # the later knot, since interp needs increasing abscissae.
    tk = np.stack([times, times + dwell], -1).reshape(-1)
    pk = np.repeat(points, 2, axis=0)
    keep = np.append(np.diff(tk) > 0, True)
    tk, pk = tk[keep], pk[keep]
    path = np.stack([np.interp(grid, tk, pk[:, 0]), np.interp(grid, tk, pk[:, 1])], -1)
    pad = min(int(np.ceil(4 * sigma / step)), n - 1)
    head = 2 * path[0] - path[pad:0:-1]
    tail = 2 * path[-1] - path[-2 : -pad - 2 : -1]
    ext = np.concatenate([head, path, tail])
    smooth = gaussian_filter1d(ext, sigma / step, axis=0)[pad : pad + n]
    out = np.stack([np.interp(times, grid, smooth[:, 0]), np.interp(times, grid, smooth[:, 1])], -1)
    out[[0, -1]] = points[[0, -1]]
    out.setflags(write=False)
    return np.asarray(out, dtype=np.float64)


def _opt_equal(a: FloatArray | None, b: FloatArray | None) -> bool:
    if a is None or b is None:
        return a is None and b is None
    return bool(np.array_equal(a, b))


@dataclass(frozen=True, eq=False)
class StrokeCurve:
    """c(u) with piecewise-linear (hat) basis functions centred at ``u``.

    Examples
    --------
    >>> c = Stroke([[0, 0], [1, 0], [1, 1]]).curve()
    >>> c.evaluate([0.0, 0.25, 0.75]).tolist()
    [[0.0, 0.0], [0.5, 0.0], [1.0, 0.5]]
    """

    u: FloatArray
    points: FloatArray
    kind: Parameterisation = "uniform"

    def evaluate(self, u: ArrayLike) -> FloatArray:
        """c(u) for any array of parameters (clamped to [0, 1]); shape ``u.shape + (2,)``."""
        uu = np.asarray(u, dtype=np.float64)
        if not (self.u[0] == 0.0 and self.u[-1] == 1.0):
            uu = np.clip(uu, 0.0, 1.0)
        # (else np.interp holds the end values outside [0, 1] itself: no clipped copy)
        x = np.interp(uu, self.u, self.points[:, 0])
        y = np.interp(uu, self.u, self.points[:, 1])
        return np.stack([x, y], axis=-1)

    def tangent(self, u: ArrayLike) -> FloatArray:
        """dc/du of the segment containing each u (right segment at knots)."""
        uu = np.clip(np.asarray(u, dtype=np.float64), 0.0, 1.0)
        seg = np.clip(np.searchsorted(self.u, uu, side="right") - 1, 0, self.u.size - 2)
        du = self.u[seg + 1] - self.u[seg]
        dp = self.points[seg + 1] - self.points[seg]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(du[..., None] > 0, dp / np.where(du > 0, du, 1.0)[..., None], 0.0)
        return np.asarray(t, dtype=np.float64)

    @property
    def length(self) -> float:
        d = np.diff(self.points, axis=0)
        return float(np.hypot(d[:, 0], d[:, 1]).sum())


def times_in_drawing_order(times: ArrayLike) -> tuple[FloatArray, bool]:
    """Sample times for a stroke whose points may have been reversed after drawing.

    Reversing a stroke's point order (Grease Pencil's *Switch Direction*) carries
    each point's time with it, so the times decrease along the stroke. Such a
    stroke is read as the same drawing played backwards: the times are mirrored,
    ``t'_i = t_0 - t_i``, so the pauses and speed-ups of the drawing are kept but
    run the other way along the path. Times that neither only rise nor only fall
    are returned unchanged (:class:`Stroke` refuses them with its own message).

    Parameters
    ----------
    times : array_like, shape (N,)
        Per-point sample times in point order.

    Returns
    -------
    times : ndarray, shape (N,)
        Non-decreasing times when the input was monotone either way.
    reversed : bool
        True if the input decreased along the stroke and was mirrored.

    Examples
    --------
    >>> t, rev = times_in_drawing_order([0.5, 0.2, 0.0])
    >>> t.tolist(), rev
    ([0.0, 0.3, 0.5], True)
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    d = np.diff(t)
    if t.size >= 2 and t[-1] < t[0] and np.all(d <= 0):
        return t[0] - t, True
    return t, False
