"""Path-following DLOA (paper §4.2, eq. 4-6): the line slides along the stroke.

``x(s, t) = c(w(s, t))`` with the window ``w(s, t) = t(1 - b) + b s`` (the
corrected eq. 5): at t = 0 the line covers c([0, b]), at t = 1 c([1 - b, 1]).
``b`` is the line's length as a fraction of the stroke's parameter range; eq. 6
estimates it as (projected body-line rest length) / (stroke length).

With the default ``uniform`` parameterisation the window covers a fixed number
of samples, so where the pen moved slowly the line is short (squash) and where
it moved fast it is long (stretch). ``arc_length`` removes that: the line's
length is then ``b`` times the stroke length at every t.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import DloaError
from ..strokes.stroke import Parameterisation, Stroke, StrokeCurve
from .polar import as_param
from .surface import Dloa

DEFAULT_B = 0.25
"""Window width used when neither ``b`` nor a body length is given."""

ERR_B_RANGE = "b must be in (0, 1]"
ERR_B_AND_BODY = "give b or body_length, not both"
ERR_BODY_LENGTH = "body_length must be a positive finite number"


def window(s: ArrayLike, t: ArrayLike, b: float) -> FloatArray:
    """The warping function w(s, t) = t(1 - b) + b s (corrected eq. 5).

    Examples
    --------
    >>> window([0.0, 1.0], [0.0, 1.0], 0.25).tolist()
    [0.0, 1.0]
    >>> float(window(1.0, 0.0, 0.25)), float(window(0.0, 1.0, 0.25))
    (0.25, 0.75)
    """
    ss = np.asarray(s, dtype=np.float64)
    tt = np.asarray(t, dtype=np.float64)
    return np.asarray(tt * (1.0 - b) + b * ss, dtype=np.float64)


def check_b(b: float, where: str = "path-following") -> float:
    """Validate a window width: finite, 0 < b <= 1, else :class:`DloaError`."""
    try:
        bf = float(b)
    except (TypeError, ValueError):
        raise DloaError(f"{where}: b is not a number: {b!r}") from None
    if not math.isfinite(bf) or bf <= 0.0 or bf > 1.0:
        hint = " (the body is longer than the stroke)" if bf > 1.0 else ""
        raise DloaError(f"{where}: {ERR_B_RANGE}, got {bf}{hint}")
    return bf


def body_fraction(body_length: float, stroke_length: float, where: str = "path-following") -> float:
    """Eq. 6: b = body-line length / stroke length, both in drawing units.

    Examples
    --------
    >>> body_fraction(1.5, 6.0)
    0.25
    """
    try:
        bl = float(body_length)
    except (TypeError, ValueError):
        raise DloaError(f"{where}: {ERR_BODY_LENGTH}, got {body_length!r}") from None
    if not math.isfinite(bl) or bl <= 0.0:
        raise DloaError(f"{where}: {ERR_BODY_LENGTH}, got {bl}")
    if not stroke_length > 0.0:
        raise DloaError(f"{where}: stroke has zero length")
    return check_b(bl / stroke_length, where)


def resolve_b(
    stroke: Stroke, b: float | None, body_length: float | None, where: str | None = None
) -> float:
    """The window width from ``b`` or ``body_length`` (eq. 6), or :data:`DEFAULT_B`."""
    label = where or stroke.label
    if b is not None and body_length is not None:
        raise DloaError(f"{label}: {ERR_B_AND_BODY}")
    if body_length is not None:
        return body_fraction(body_length, stroke.length, label)
    if b is not None:
        return check_b(b, label)
    return DEFAULT_B


class PathFollowingDloa(Dloa):
    """x(s, t) = c(start + (end - start) w(s, t)) on a stroke curve (eq. 4).

    Parameters
    ----------
    curve : StrokeCurve
        c(u), in the parameterisation chosen for the stroke.
    b : float
        Window width as a fraction of [start, end], in (0, 1].
    start, end : float
        Sub-range of the curve parameter the window travels over (the whole
        curve by default; rolling uses the loop).

    Examples
    --------
    >>> c = Stroke([[0, 0], [4, 0]]).curve("arc_length")
    >>> d = PathFollowingDloa(c, 0.25)
    >>> d.evaluate([0.0, 1.0], [0.0, 1.0]).tolist()
    [[[0.0, 0.0], [1.0, 0.0]], [[3.0, 0.0], [4.0, 0.0]]]
    """

    def __init__(self, curve: StrokeCurve, b: float, *, start: float = 0.0, end: float = 1.0):
        self.curve = curve
        self.b = check_b(b)
        if not (0.0 <= start < end <= 1.0):
            raise DloaError(f"path-following: need 0 <= start < end <= 1, got {start}, {end}")
        self.start = float(start)
        self.end = float(end)

    def window(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """The curve parameter u = w(s, t) each point reads (t clamped to [0, 1])."""
        tt = np.clip(as_param(t, "t"), 0.0, 1.0)
        ss = np.clip(as_param(s, "s"), 0.0, 1.0)
        # start + (end - start) w(s, t), folded into the t and s terms: on a grid
        # ((F, 1) and (S,)) only the sum is a full (F, S) array.
        span = self.end - self.start
        return np.asarray(
            (self.start + span * (1.0 - self.b) * tt) + (span * self.b) * ss, dtype=np.float64
        )

    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        return self.curve.evaluate(self.window(s, t))


def path_following(
    stroke: Stroke,
    *,
    b: float | None = None,
    body_length: float | None = None,
    parameterisation: Parameterisation = "uniform",
) -> PathFollowingDloa:
    """Path-following DLOA of a stroke; ``b`` given or from ``body_length`` (eq. 6).

    Examples
    --------
    >>> s = Stroke([[0, 0], [1, 0], [2, 0], [6, 0]])
    >>> d = path_following(s, body_length=1.5, parameterisation="arc_length")
    >>> d.b, d.evaluate_at(1.0, 0.0).tolist()
    (0.25, [1.5, 0.0])
    """
    bb = resolve_b(stroke, b, body_length)
    return PathFollowingDloa(stroke.curve(parameterisation), bb)
