"""Polar form of lines of action (paper eq. 1–2) and its interpolation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import FloatArray
from ..errors import DloaError

ERR_NOT_FINITE = "non-finite value"


@dataclass(frozen=True, eq=False)
class PolarLines:
    """Polar form of F lines with n segments each (paper eq. 1–2).

    Attributes
    ----------
    theta : ndarray, shape (F, n)
        Absolute angle of each segment to the x axis, unwrapped along s and
        continuous from frame to frame.
    lengths : ndarray, shape (F, n)
        Segment lengths.
    root : ndarray, shape (F, 2)
        Position of the first point (s = 0).
    """

    theta: FloatArray
    lengths: FloatArray
    root: FloatArray

    @property
    def n_frames(self) -> int:
        return int(self.theta.shape[0])

    @property
    def n_segments(self) -> int:
        return int(self.theta.shape[-1])

    def points(self) -> FloatArray:
        """Integrate back to points (F, n + 1, 2) with eq. 1."""
        pass  # import of own module removed  # keyframes builds on this module

        return polar_integrate(self.theta, self.lengths, self.root)


def as_param(values: ArrayLike, name: str, *, ndim: int | None = None) -> FloatArray:
    """Validate s or t values: finite floats (optionally of a given ndim)."""
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise DloaError(f"{name}: not numbers ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise DloaError(f"{name}: expected a {ndim}-D array, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise DloaError(f"{name}: {ERR_NOT_FINITE}")
    return arr


TWO_PI = 2.0 * np.pi

ERR_POINTS_SHAPE = "points must have shape (..., N, 2) with N >= 2"
ERR_ZERO_LENGTH = "line has zero length"
ERR_TIMES = "key times must be finite and strictly increasing"
ERR_KEYS_COUNT = "needs as many key lines as key times"


# -- polar form (eq. 1-2) ---------------------------------------------------
def polar_decompose(
    points: ArrayLike, *, robust: bool = True
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Angles, lengths and root of polylines (eq. 2).

    Parameters
    ----------
    points : array_like, shape (..., N, 2)
    robust : bool
        Unwrap against chords (default) rather than segment to segment
        (``np.unwrap``; faster, fine for smooth lines).

    Returns
    -------
    theta : ndarray, shape (..., N - 1)
        Absolute segment angles, unwrapped along the line (each segment
        within π of the chord over its neighbourhood, whose angle is
        unwrapped: robust to jitter, see ``_unwrap_to_chords``). A zero-length
        segment takes the angle of the previous non-zero one (the next one at
        the start), so it adds no spurious turn.
    lengths : ndarray, shape (..., N - 1)
    root : ndarray, shape (..., 2)

    Examples
    --------
    >>> th, ln, x0 = polar_decompose([[0, 0], [1, 0], [1, 1]])
    >>> np.round(th, 6).tolist(), ln.tolist(), x0.tolist()
    ([0.0, 1.570796], [1.0, 1.0], [0.0, 0.0])
    """
    pts = as_param(points, "polar_decompose: points")
    if pts.ndim < 2 or pts.shape[-1] != 2 or pts.shape[-2] < 2:
        raise DloaError(f"polar_decompose: {ERR_POINTS_SHAPE}, got shape {pts.shape}")
    d = np.diff(pts, axis=-2)
    lengths = np.hypot(d[..., 0], d[..., 1])
    theta = np.arctan2(d[..., 1], d[..., 0])
    zero = lengths == 0.0
    if np.any(zero):
        theta = _fill_undefined(theta, zero)
    theta = _unwrap_to_chords(pts, theta) if robust else unwrap(theta)
    return theta, np.asarray(lengths, dtype=np.float64), np.asarray(pts[..., 0, :])


def unwrap(theta: ArrayLike) -> FloatArray:
    """Remove 2π jumps between consecutive angles along the last axis.

    Like ``np.unwrap`` (period 2π) but a few times faster: each step is
    reduced to the nearest equivalent in [-π, π].

    Examples
    --------
    >>> np.round(unwrap([3.0, -3.0, 3.1]), 6).tolist()
    [3.0, 3.283185, 3.1]
    """
    th = np.asarray(theta, dtype=np.float64)
    if th.shape[-1] < 2:
        return th.copy()
    turns = np.cumsum(np.round(np.diff(th, axis=-1) / TWO_PI), axis=-1)
    out = th.copy()
    out[..., 1:] -= TWO_PI * turns
    return out


def _unwrap_to_chords(pts: FloatArray, theta: FloatArray) -> FloatArray:
    """Unwrap segment angles against the unwrapped angles of longer chords.

    Plain unwrapping decides each turn from one pair of segments, so a jittery
    line whose segments nearly reverse can gain or lose a whole turn for all
    the segments after it, differently from frame to frame. Chords spanning
    ±k segments do not reverse; each segment takes the whole turn that puts it
    closest to its chord, so a jitter reversal only affects that segment.
    """
    n = theta.shape[-1]
    k = max(2, n // 16)
    j = np.arange(n)
    # take, not fancy indexing: the same gather, several times faster on (F, n, 2).
    chord = np.take(pts, np.minimum(j + 1 + k, n), axis=-2) - np.take(
        pts, np.maximum(j - k, 0), axis=-2
    )
    ref = np.arctan2(chord[..., 1], chord[..., 0])
    flat = (chord[..., 0] == 0.0) & (chord[..., 1] == 0.0)
    if np.any(flat):
        ref = np.where(flat, theta, ref)
    ref = unwrap(ref)
    return np.asarray(theta + TWO_PI * np.round((ref - theta) / TWO_PI), dtype=np.float64)


def _fill_undefined(theta: FloatArray, undefined: NDArray[np.bool_]) -> FloatArray:
    """Forward-fill angles of zero-length segments along the last axis (back-fill leading)."""
    n = theta.shape[-1]
    idx = np.where(~undefined, np.arange(n), -1)
    idx = np.maximum.accumulate(idx, axis=-1)
    # Leading undefined entries: use the first defined one.
    first = np.argmax(~undefined, axis=-1)[..., None]
    idx = np.where(idx < 0, first, idx)
    return np.asarray(np.take_along_axis(theta, idx, axis=-1), dtype=np.float64)


def align_turns(theta: ArrayLike, axis: int = 0) -> FloatArray:
    """Shift each line's angles by whole turns to be closest to the previous line.

    ``theta`` has lines along ``axis`` and segments along the last axis. The
    shift of line k is 2π·n_k with n_k chosen so that the mean over s of
    ``theta[k] + 2π n_k - theta_aligned[k-1]`` is within [-π, π].

    Examples
    --------
    >>> a = align_turns([[0.1, 0.2], [0.1 + 2 * np.pi, 0.2 + 2 * np.pi]])
    >>> np.round(a, 12).tolist()
    [[0.1, 0.2], [0.1, 0.2]]
    """
    th = np.moveaxis(np.asarray(theta, dtype=np.float64), axis, 0)
    if th.shape[0] < 2:
        return np.moveaxis(th.copy(), 0, axis)
    step = np.mean(th[:-1] - th[1:], axis=-1)  # (M-1, ...)
    # round(x + n) = round(x) + n for integer n: the shifts accumulate.
    turns = np.concatenate([np.zeros((1, *step.shape[1:])), np.cumsum(np.round(step / TWO_PI), 0)])
    out = th + TWO_PI * turns[..., None]
    return np.asarray(np.moveaxis(out, 0, axis), dtype=np.float64)


def polar_integrate(theta: ArrayLike, lengths: ArrayLike, root: ArrayLike) -> FloatArray:
    """Points from angles, lengths and root (eq. 1): x_j = x0 + Σ_{n<j} l_n R(θ_n) x̄.

    Shapes: theta, lengths (..., n); root (..., 2) -> points (..., n + 1, 2).

    Examples
    --------
    >>> polar_integrate([0.0, np.pi / 2], [1.0, 2.0], [1.0, 1.0]).round(12).tolist()
    [[1.0, 1.0], [2.0, 1.0], [2.0, 3.0]]
    """
    th = np.asarray(theta, dtype=np.float64)
    ln = np.asarray(lengths, dtype=np.float64)
    x0 = np.asarray(root, dtype=np.float64)
    steps = np.stack([ln * np.cos(th), ln * np.sin(th)], axis=-1)
    out = np.empty((*steps.shape[:-2], steps.shape[-2] + 1, 2))
    out[..., 0, :] = 0.0
    np.cumsum(steps, axis=-2, out=out[..., 1:, :])
    out += x0[..., None, :]
    return out


def resample_line(points: ArrayLike, n_points: int) -> FloatArray:
    """Resample a polyline (N, 2) to ``n_points`` points evenly spaced in arc length.

    The first and last points are kept; all new points lie on the polyline.

    Examples
    --------
    >>> resample_line([[0, 0], [1, 0], [3, 0]], 4).tolist()
    [[0.0, 0.0], [1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]
    """
    pts = as_param(points, "resample_line: points")
    if pts.ndim != 2 or pts.shape[1] != 2 or pts.shape[0] < 2:
        raise DloaError(f"resample_line: {ERR_POINTS_SHAPE}, got shape {pts.shape}")
    if isinstance(n_points, bool) or not isinstance(n_points, int | np.integer) or n_points < 2:
        raise DloaError(f"resample_line: n_points must be an integer >= 2, got {n_points!r}")
    seg = np.hypot(*np.diff(pts, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    if cum[-1] <= 0.0:
        raise DloaError(f"resample_line: {ERR_ZERO_LENGTH}")
    keep = np.concatenate([[True], seg > 0])  # np.interp needs increasing abscissae
    target = np.linspace(0.0, cum[-1], int(n_points))
    x = np.interp(target, cum[keep], pts[keep, 0])
    y = np.interp(target, cum[keep], pts[keep, 1])
    return np.stack([x, y], axis=-1)


# -- interpolation in time (eq. 3) ------------------------------------------
#: Smallest gap between two key times (relative to max(1, |t|)): closer keys would make
#: the Catmull-Rom tangents overflow (a value step over a subnormal gap is inf).
MIN_KEY_GAP = 1e-9


def _check_times(times: ArrayLike, where: str) -> FloatArray:
    tk = as_param(times, f"{where}: times", ndim=1)
    if tk.size < 1 or np.any(np.diff(tk) <= 0):
        raise DloaError(f"{where}: {ERR_TIMES}, got {tk.tolist()}")
    gap = np.diff(tk)
    if gap.size and float(gap.min()) < MIN_KEY_GAP * max(1.0, float(np.abs(tk).max())):
        i = int(np.argmin(gap))
        raise DloaError(
            f"{where}: times {tk[i]!r} and {tk[i + 1]!r} are closer than {MIN_KEY_GAP:g}"
        )
    return tk


def catmull_rom_tangents(times: FloatArray, values: FloatArray) -> FloatArray:
    """Tangents dv/dt at the keys: central chords inside, one-sided chords at the ends."""
    m = np.zeros_like(values)
    if times.size < 2:
        return m
    m[1:-1] = (values[2:] - values[:-2]) / _bcast(times[2:] - times[:-2], values)
    m[0] = (values[1] - values[0]) / (times[1] - times[0])
    m[-1] = (values[-1] - values[-2]) / (times[-1] - times[-2])
    return m


def _bcast(a: FloatArray, like: FloatArray) -> FloatArray:
    return a.reshape(a.shape + (1,) * (like.ndim - 1))


def hermite_catmull_rom(
    times: ArrayLike, values: ArrayLike, t: ArrayLike, *, derivative: bool = False
) -> FloatArray:
    """Cubic Hermite interpolation with Catmull-Rom tangents (eq. 3).

    Parameters
    ----------
    times : array_like, shape (M,)
        Strictly increasing key times.
    values : array_like, shape (M, ...)
        Key values (any trailing shape).
    t : array_like, shape (F,)
        Query times, clamped to [times[0], times[-1]].
    derivative : bool
        Return d/dt instead of the value (0 outside the key range).

    Returns
    -------
    ndarray, shape (F, ...)

    Examples
    --------
    >>> hermite_catmull_rom([0.0, 1.0, 2.0], [0.0, 1.0, 4.0], [0.0, 1.0, 1.5]).tolist()
    [0.0, 1.0, 2.375]
    """
    tk = _check_times(times, "hermite_catmull_rom")
    v = as_param(values, "hermite_catmull_rom: values")
    if v.ndim < 1 or v.shape[0] != tk.size:
        raise DloaError(
            f"hermite_catmull_rom: values need {tk.size} keys on axis 0, got shape {v.shape}"
        )
    tq = as_param(t, "hermite_catmull_rom: t", ndim=1)
    if tk.size == 1:
        out = np.zeros_like(v[0]) if derivative else v[0]
        return np.asarray(np.broadcast_to(out, (tq.size, *v.shape[1:])).copy())
    m = catmull_rom_tangents(tk, v)
    tc = np.clip(tq, tk[0], tk[-1])
    k = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, tk.size - 2)
    h = tk[k + 1] - tk[k]
    x = (tc - tk[k]) / h
    x2, x3 = x * x, x * x * x
    if derivative:
        inside = (tq >= tk[0]) & (tq <= tk[-1])
        w00 = (6 * x2 - 6 * x) / h
        w10 = 3 * x2 - 4 * x + 1
        w01 = (-6 * x2 + 6 * x) / h
        w11 = 3 * x2 - 2 * x
        w00, w10, w01, w11 = (w * inside for w in (w00, w10, w01, w11))
    else:
        w00 = 2 * x3 - 3 * x2 + 1
        w10 = (x3 - 2 * x2 + x) * h
        w01 = -2 * x3 + 3 * x2
        w11 = (x3 - x2) * h
    return np.asarray(
        _bcast(w00, v) * v[k]
        + _bcast(w10, v) * m[k]
        + _bcast(w01, v) * v[k + 1]
        + _bcast(w11, v) * m[k + 1],
        dtype=np.float64,
    )


def linear_in_time(times: ArrayLike, values: ArrayLike, t: ArrayLike) -> FloatArray:
    """Piecewise-linear interpolation of key values (M, ...) at t (F,), clamped."""
    tk = _check_times(times, "linear_in_time")
    v = as_param(values, "linear_in_time: values")
    tq = as_param(t, "linear_in_time: t", ndim=1)
    if tk.size == 1:
        return np.asarray(np.broadcast_to(v[0], (tq.size, *v.shape[1:])).copy())
    tc = np.clip(tq, tk[0], tk[-1])
    k = np.clip(np.searchsorted(tk, tc, side="right") - 1, 0, tk.size - 2)
    a = _bcast((tc - tk[k]) / (tk[k + 1] - tk[k]), v)
    return np.asarray((1 - a) * v[k] + a * v[k + 1], dtype=np.float64)


def smoothstep(x: ArrayLike) -> FloatArray:
    """Hermite blend weight 3x² - 2x³ on [0, 1] (clamped): 0 -> 0, 1 -> 1, zero slopes.

    This is the Hermite basis h01 with zero tangents, the weight eq. 8 uses in
    place of t.

    Examples
    --------
    >>> smoothstep([-1.0, 0.0, 0.5, 1.0, 2.0]).tolist()
    [0.0, 0.0, 0.5, 1.0, 1.0]
    """
    xc = np.clip(np.asarray(x, dtype=np.float64), 0.0, 1.0)
    return np.asarray(xc * xc * (3.0 - 2.0 * xc), dtype=np.float64)


def blend_polar(
    a: PolarLines, b: PolarLines, weight: ArrayLike, *, turns: ArrayLike | None = None
) -> PolarLines:
    """Blend two polar line sets per frame (eq. 8 in polar form): (1-w)·a + w·b.

    ``weight`` has shape (F,) (1 -> all ``b``). The angles of ``b`` are shifted
    by ``turns`` whole turns (scalar or (F,)) before blending; by default one
    constant number of turns brings ``b`` closest to ``a`` on average over the
    frames where 0 < w < 1 (all frames if none), so the blend stays continuous.

    Examples
    --------
    >>> pa = PolarLines(np.zeros((1, 2)), np.ones((1, 2)), np.zeros((1, 2)))
    >>> pb = PolarLines(np.full((1, 2), 2 * np.pi + 1.0), np.ones((1, 2)), np.ones((1, 2)))
    >>> np.round(blend_polar(pa, pb, [0.5]).theta, 12).tolist()
    [[0.5, 0.5]]
    """
    if a.theta.shape != b.theta.shape:
        raise DloaError(f"blend_polar: shapes differ {a.theta.shape} vs {b.theta.shape}")
    w = as_param(weight, "blend_polar: weight", ndim=1)
    if w.size != a.n_frames:
        raise DloaError(f"blend_polar: weight needs {a.n_frames} values, got {w.size}")
    diff = np.mean(a.theta - b.theta, axis=-1)
    if turns is None:
        active = (w > 0) & (w < 1)
        sel = diff[active] if np.any(active) else diff
        n = np.full(w.size, np.round(np.mean(sel) / TWO_PI))
    else:
        n = np.broadcast_to(np.asarray(turns, dtype=np.float64), w.shape)
    b_theta = b.theta + TWO_PI * n[:, None]
    wc = w[:, None]
    return PolarLines(
        theta=(1 - wc) * a.theta + wc * b_theta,
        lengths=(1 - wc) * a.lengths + wc * b.lengths,
        root=(1 - wc) * a.root + wc * b.root,
    )
