"""Retiming: a time curve from shot time to stroke time, applied to a stroke before the solve.

The space-time curve's sample times say when the pen passed each point; played
as drawn, shot time equals stroke time. A *time curve* ``r`` maps normalised
shot time ``s`` in [0, 1] to normalised stroke time ``r(s)`` in [0, 1]
(increasing, ``r(0) = 0``, ``r(1) = 1``): the frame at shot time ``s`` shows what
the pen drew at stroke time ``r(s)``. Retiming a stroke moves each sample to the
shot time that shows it, ``s_i = r⁻¹(u_i)`` with ``u_i`` its normalised stroke
time, so the solver sees an ordinary timed stroke.

Presets name the usual shapes: ``linear`` (as drawn), ``ease_in`` (slow start,
``r(s) = s²``), ``ease_out`` (slow end, ``1 - (1 - s)²``) and ``ease_in_out``
(both, ``3s² - 2s³``). Each is a cubic in ``s``, so one Bézier segment with
handles at a third of the shot draws it exactly (:data:`PRESET_HANDLES`): the
animator's editable time curve starts as a preset. An edited curve reaches the
solve as a :class:`TimeCurve`, its stroke time at each frame of the shot,
checked once (finite, within [0, 1], never going back).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import StcError

__all__ = [
    "PRESET_HANDLES",
    "RETIME_PRESETS",
    "TimeCurve",
    "retime_samples",
    "retime_stroke",
    "stroke_time",
]

_CURVES: dict[str, Callable[[FloatArray], FloatArray]] = {
    "linear": lambda s: s,
    "ease_in": lambda s: s * s,
    "ease_out": lambda s: 1.0 - (1.0 - s) ** 2,
    "ease_in_out": lambda s: s * s * (3.0 - 2.0 * s),
}
#: The preset time curves, in the order the UI lists them.
RETIME_PRESETS: tuple[str, ...] = tuple(_CURVES)

#: Stroke time of each preset's Bézier handles at shot time 1/3 and 2/3 (its cubic's
#: Bernstein coefficients: ``r(s) = 3s(1-s)² h₁ + 3s²(1-s) h₂ + s³``).
PRESET_HANDLES: dict[str, tuple[float, float]] = {
    "linear": (1.0 / 3.0, 2.0 / 3.0),
    "ease_in": (0.0, 1.0 / 3.0),
    "ease_out": (2.0 / 3.0, 1.0),
    "ease_in_out": (0.0, 1.0),
}

#: Samples of the time curve used to invert it (it is smooth; linear inversion error ~1e-9).
_TABLE = 4097


def _check(preset: str) -> Callable[[FloatArray], FloatArray]:
    curve = _CURVES.get(preset)
    if curve is None:
        raise StcError(f"unknown time curve {preset!r} (choose from {', '.join(RETIME_PRESETS)})")
    return curve


@dataclass(frozen=True, eq=False)
class TimeCurve:
    """A time curve given by its stroke time at each frame of the shot (e.g. an F-curve's).

    Parameters
    ----------
    frames : array_like, shape (F,)
        The shot's frames, increasing (F >= 2); only used to name a bad frame.
    stroke_times : array_like, shape (F,)
        Normalised stroke time shown at each frame: finite, within [0, 1]
        (``TOLERANCE`` either side), never decreasing.

    Examples
    --------
    >>> TimeCurve([1, 2, 3], [0.0, 0.25, 1.0]).at([0.0, 0.25, 1.0]).tolist()
    [0.0, 0.125, 1.0]
    >>> try:
    ...     TimeCurve([1, 2, 3], [0.0, 0.6, 0.5])
    ... except StcError as exc:
    ...     print(exc)  # doctest: +NORMALIZE_WHITESPACE
    the time curve goes back from stroke time 0.6 at frame 2 to 0.5 at frame 3:
    it must never go back
    """

    frames: FloatArray
    stroke_times: FloatArray

    #: How far outside [0, 1] a stroke time may stray (an F-curve's float rounding).
    TOLERANCE = 1e-6

    def __init__(self, frames: ArrayLike, stroke_times: ArrayLike) -> None:
        f = np.asarray(frames, dtype=np.float64).reshape(-1)
        r = np.asarray(stroke_times, dtype=np.float64).reshape(-1)
        if f.size < 2 or f.size != r.size or not np.all(np.diff(f) > 0):
            raise StcError(
                f"a time curve needs its stroke time at two or more increasing frames "
                f"(got {f.size} frames, {r.size} times)"
            )
        bad = np.flatnonzero(~np.isfinite(r))
        if bad.size:
            raise StcError(f"the time curve has no value at frame {f[bad[0]]:g}")
        tol = self.TOLERANCE
        out = np.flatnonzero((r < -tol) | (r > 1.0 + tol))
        if out.size:
            i = int(out[0])
            raise StcError(
                f"the time curve reaches stroke time {r[i]:.3g} at frame {f[i]:g}: stroke "
                "time runs from 0 (where the drawing starts) to 1 (where it ends)"
            )
        back = np.flatnonzero(np.diff(r) < -tol)
        if back.size:
            i = int(back[0])
            raise StcError(
                f"the time curve goes back from stroke time {r[i]:.3g} at frame {f[i]:g} "
                f"to {r[i + 1]:.3g} at frame {f[i + 1]:g}: it must never go back"
            )
        object.__setattr__(self, "frames", f)
        object.__setattr__(self, "stroke_times", np.clip(np.maximum.accumulate(r), 0.0, 1.0))

    @classmethod
    def preset(cls, preset: str, frames: ArrayLike) -> TimeCurve:
        """The preset time curve *preset* sampled at *frames*."""
        f = np.asarray(frames, dtype=np.float64).reshape(-1)
        s = (f - f[0]) / (f[-1] - f[0]) if f.size > 1 and f[-1] > f[0] else f * 0.0
        return cls(f, _check(preset)(s))

    @property
    def plays_as_drawn(self) -> bool:
        """True if the curve is the straight line from 0 to 1 (within ``TOLERANCE``).

        >>> TimeCurve([1, 2, 3], [0.0, 0.5, 1.0]).plays_as_drawn
        True
        """
        f = self.frames
        line = (f - f[0]) / (f[-1] - f[0])
        return bool(np.all(np.abs(self.stroke_times - line) <= self.TOLERANCE))

    def at(self, shot_time: ArrayLike) -> FloatArray:
        """Stroke time at normalised *shot_time* (linear between frames, clipped to [0, 1])."""
        f = self.frames
        s = np.clip(np.asarray(shot_time, dtype=np.float64), 0.0, 1.0)
        return np.asarray(
            np.interp(f[0] + s * (f[-1] - f[0]), f, self.stroke_times), dtype=np.float64
        )


def _curve_of(curve: str | TimeCurve) -> Callable[[FloatArray], FloatArray]:
    return curve.at if isinstance(curve, TimeCurve) else _check(curve)


def stroke_time(shot_time: ArrayLike, preset: str) -> FloatArray:
    """Normalised stroke time shown at normalised *shot_time* (clipped to [0, 1]).

    Examples
    --------
    >>> stroke_time([0.0, 0.5, 1.0], "ease_in").tolist()
    [0.0, 0.25, 1.0]
    """
    s = np.clip(np.asarray(shot_time, dtype=np.float64), 0.0, 1.0)
    return np.asarray(_check(preset)(s), dtype=np.float64)


def retime_samples(times: ArrayLike, preset: str) -> FloatArray:
    """Sample times of a stroke retimed by the time curve *preset* (same start and duration).

    Parameters
    ----------
    times : array_like, shape (N,)
        Non-decreasing sample times (seconds).
    preset : str
        One of :data:`RETIME_PRESETS`.

    Returns
    -------
    ndarray, shape (N,)
        ``t_0 + T · r⁻¹((t_i - t_0) / T)``: non-decreasing, first and last times
        unchanged. A stroke with no duration is returned as it is.
    """
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    curve = _check(preset)
    if t.size < 2 or preset == "linear" or not t[-1] > t[0]:
        return t.copy()
    span = t[-1] - t[0]
    u = (t - t[0]) / span
    s_table = np.linspace(0.0, 1.0, _TABLE)
    r_table = curve(s_table)
    return np.asarray(t[0] + span * np.interp(u, r_table, s_table), dtype=np.float64)


def retime_stroke(
    points: ArrayLike, times: ArrayLike, preset: str | TimeCurve
) -> tuple[FloatArray, FloatArray]:
    """The stroke resampled so that sample *j* is what the pen drew at stroke time ``r(s_j)``.

    The new samples are evenly spaced in shot time, ``s_j = j / (N - 1)``, so a
    solver that reads timing from the samples' order (uniform parameterisation)
    or from their times sees the same retimed motion. Points between drawn
    samples are interpolated linearly in drawing time.

    Parameters
    ----------
    points : array_like, shape (N, D)
    times : array_like, shape (N,)
        Non-decreasing sample times (seconds).
    preset : str or TimeCurve
        One of :data:`RETIME_PRESETS`, or the animator's own time curve.

    Returns
    -------
    points : ndarray, shape (N, D)
    times : ndarray, shape (N,)
        Evenly spaced over the stroke's own start and duration.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    curve = _curve_of(preset)
    if p.ndim != 2 or p.shape[0] != t.size:
        raise StcError(f"points {p.shape} and times {t.shape} do not match")
    if t.size < 2 or not t[-1] > t[0]:
        return p.copy(), t.copy()
    s = np.linspace(0.0, 1.0, t.size)
    at = t[0] + (t[-1] - t[0]) * curve(s)
    out = np.column_stack([np.interp(at, t, p[:, k]) for k in range(p.shape[1])])
    return out, t[0] + (t[-1] - t[0]) * s
