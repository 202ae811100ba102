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
(both, ``3s² - 2s³``).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import StcError

__all__ = ["RETIME_PRESETS", "retime_samples", "retime_stroke", "stroke_time"]

_CURVES: dict[str, Callable[[FloatArray], FloatArray]] = {
    "linear": lambda s: s,
    "ease_in": lambda s: s * s,
    "ease_out": lambda s: 1.0 - (1.0 - s) ** 2,
    "ease_in_out": lambda s: s * s * (3.0 - 2.0 * s),
}
#: The preset time curves, in the order the UI lists them.
RETIME_PRESETS: tuple[str, ...] = tuple(_CURVES)

#: Samples of the time curve used to invert it (it is smooth; linear inversion error ~1e-9).
_TABLE = 4097


def _check(preset: str) -> Callable[[FloatArray], FloatArray]:
    curve = _CURVES.get(preset)
    if curve is None:
        raise StcError(f"unknown time curve {preset!r} (choose from {', '.join(RETIME_PRESETS)})")
    return curve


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
    points: ArrayLike, times: ArrayLike, preset: str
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
    preset : str
        One of :data:`RETIME_PRESETS`.

    Returns
    -------
    points : ndarray, shape (N, D)
    times : ndarray, shape (N,)
        Evenly spaced over the stroke's own start and duration.
    """
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64).reshape(-1)
    curve = _check(preset)
    if p.ndim != 2 or p.shape[0] != t.size:
        raise StcError(f"points {p.shape} and times {t.shape} do not match")
    if t.size < 2 or not t[-1] > t[0]:
        return p.copy(), t.copy()
    s = np.linspace(0.0, 1.0, t.size)
    at = t[0] + (t[-1] - t[0]) * curve(s)
    out = np.column_stack([np.interp(at, t, p[:, k]) for k in range(p.shape[1])])
    return out, t[0] + (t[-1] - t[0]) * s
