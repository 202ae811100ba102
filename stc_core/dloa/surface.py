"""Dynamic lines of action (paper §4): the surface x(s, t) every motion is built on.

A DLOA is a 2D parametric surface ``x(s, t)`` in the coordinates of the
drawing, with ``s`` in [0, 1] along the line (0 = first end, e.g. the feet) and
``t`` in [0, 1] the normalised animation time. Every concrete kind (keyframed,
path-following, bouncing, rolling, sampled) derives from :class:`Dloa` and
offers the same three views:

- :meth:`Dloa.evaluate` — a grid, frames × samples;
- :meth:`Dloa.evaluate_at` — pointwise, ``s`` and ``t`` broadcast together;
- :meth:`Dloa.polar` — angles, lengths and root per frame (eq. 1–2), the form
  the refinement layers (over-sketch blending, waves, twist) work in.

Time outside [0, 1] is clamped (the line holds its first/last pose); so is ``s``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import OrderedDict

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import DloaError
from .polar import (
    PolarLines,
    align_turns,
    as_param,
    hermite_catmull_rom,
    linear_in_time,
    polar_decompose,
)

ERR_FRAME_RANGE = "frame_end must differ from frame_start"
ERR_N_SEGMENTS = "n_segments must be an integer >= 1"
ERR_GRID_SHAPE = "points must have shape (F, S, 2) matching the t and s grids"
ERR_GRID_ORDER = "grid must be strictly increasing"
#: How many results :meth:`Dloa.polar` keeps per DLOA, and the largest (frames × segments).
POLAR_MEMO_SIZE = 8
POLAR_MEMO_CELLS = 32_768


def frames_to_t(frames: ArrayLike, frame_start: float, frame_end: float) -> FloatArray:
    """Normalised time t of scene frames: ``frame_start`` -> 0, ``frame_end`` -> 1.

    Not clamped: frames outside the range give t outside [0, 1] (a DLOA then
    holds its end pose).

    Examples
    --------
    >>> frames_to_t([1, 13, 25], 1, 25).tolist()
    [0.0, 0.5, 1.0]
    """
    if frame_end == frame_start:
        raise DloaError(f"frames_to_t: {ERR_FRAME_RANGE} (both {frame_start})")
    f = as_param(frames, "frames_to_t: frames")
    return np.asarray((f - frame_start) / (frame_end - frame_start), dtype=np.float64)


#: The frame range asked as ``"drawn"`` ("play as drawn"): the shot lasts as long as
#: its space-time curve took to draw.
PLAY_AS_DRAWN = "drawn"


def drawn_frame_range(duration: float, fps: float, start: int = 1) -> tuple[int, int]:
    """The frames of a shot played as drawn: ``end - start = round(duration × fps)``.

    With t = 0 on the first frame and t = 1 on the last, the shot then plays in
    the time its curve was drawn in (at least one frame long).

    Examples
    --------
    >>> drawn_frame_range(2.0, 24.0)
    (1, 49)
    >>> drawn_frame_range(0.01, 24.0, start=10)
    (10, 11)
    """
    if not (np.isfinite(duration) and duration > 0):
        raise DloaError(f"play as drawn: the drawing's duration must be > 0 s, got {duration!r}")
    if not (np.isfinite(fps) and fps > 0):
        raise DloaError(f"play as drawn: fps must be a positive number, got {fps!r}")
    return int(start), int(start) + max(1, round(duration * fps))


def t_to_frames(t: ArrayLike, frame_start: float, frame_end: float) -> FloatArray:
    """Inverse of :func:`frames_to_t` (fractional frames).

    Examples
    --------
    >>> t_to_frames([0.0, 0.5, 1.0], 1, 25).tolist()
    [1.0, 13.0, 25.0]
    """
    if frame_end == frame_start:
        raise DloaError(f"t_to_frames: {ERR_FRAME_RANGE} (both {frame_start})")
    tt = as_param(t, "t_to_frames: t")
    return np.asarray(frame_start + tt * (frame_end - frame_start), dtype=np.float64)


def interp_along_s(lines: FloatArray, s_grid: FloatArray, s: FloatArray) -> FloatArray:
    """Piecewise-linear interpolation of lines (F, S, 2) at s (K,) or (F, K) -> (F, K, 2)."""
    s_c = np.clip(s, s_grid[0], s_grid[-1])
    j = np.clip(np.searchsorted(s_grid, s_c, side="right") - 1, 0, s_grid.size - 2)
    a = (s_c - s_grid[j]) / (s_grid[j + 1] - s_grid[j])
    if j.ndim == 1:
        # The same s for every frame: one small weight matrix, applied as a product.
        k = np.arange(j.size)
        w = np.zeros((j.size, s_grid.size))
        w[k, j] = 1.0 - a
        w[k, j + 1] = a
        return np.asarray(np.einsum("ks,fsd->fkd", w, lines, optimize=True), dtype=np.float64)
    jj = j[..., None]
    p0 = np.take_along_axis(lines, jj, axis=1)
    p1 = np.take_along_axis(lines, jj + 1, axis=1)
    return np.asarray(p0 + a[..., None] * (p1 - p0), dtype=np.float64)


class Dloa(ABC):
    """A dynamic line of action x(s, t); see the module docstring.

    Subclasses implement :meth:`evaluate_at`; they may override
    :meth:`evaluate` and :meth:`polar` with faster equivalents.
    """

    @abstractmethod
    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Pointwise x(s, t): ``s`` and ``t`` broadcast together; shape ``(..., 2)``."""

    def evaluate(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Grid evaluation: s shape (S,), t shape (F,) -> (F, S, 2)."""
        ss = as_param(s, "s", ndim=1)
        tt = as_param(t, "t", ndim=1)
        return self.evaluate_at(ss[None, :], tt[:, None])

    def polar(self, t: ArrayLike, n_segments: int) -> PolarLines:
        """Polar form on the uniform s grid with ``n_segments`` segments.

        Angles are unwrapped along s, then each frame is shifted by a multiple
        of 2π to stay closest to the previous frame, so they are continuous in
        t when the frames are dense enough.

        The last :data:`POLAR_MEMO_SIZE` small results (up to
        :data:`POLAR_MEMO_CELLS` frames × segments) are kept, read-only, by
        their times: a DLOA reused across re-solves (see
        :func:`~.classify.synthesise`) is read at the same frames each time.
        """
        n = _check_n_segments(n_segments)
        tt = as_param(t, "t", ndim=1)
        memo: OrderedDict[tuple[int, bytes], PolarLines] = self.__dict__.setdefault(
            "_polar_memo", OrderedDict()
        )
        key = (n, tt.tobytes())
        hit = memo.get(key)
        if hit is not None:
            memo.move_to_end(key)
            return hit
        pts = self.evaluate(np.linspace(0.0, 1.0, n + 1), tt)
        theta, lengths, root = polar_decompose(pts)
        out = PolarLines(theta=align_turns(theta), lengths=lengths, root=root)
        if tt.size * n <= POLAR_MEMO_CELLS:
            for a in (out.theta, out.lengths, out.root):
                a.flags.writeable = False  # shared by later calls
            memo[key] = out
            if len(memo) > POLAR_MEMO_SIZE:
                memo.popitem(last=False)
        return out

    def line(self, t: float, n_points: int = 65) -> FloatArray:
        """One line x(s, t) at ``n_points`` uniform s values, shape (n_points, 2)."""
        grid = self.evaluate(np.linspace(0.0, 1.0, n_points), np.array([t]))
        return np.asarray(grid[0], dtype=np.float64)


def _check_n_segments(n_segments: int) -> int:
    if isinstance(n_segments, bool) or not isinstance(n_segments, int | np.integer):
        raise DloaError(f"polar: {ERR_N_SEGMENTS}, got {n_segments!r}")
    if n_segments < 1:
        raise DloaError(f"polar: {ERR_N_SEGMENTS}, got {n_segments}")
    return int(n_segments)


class GridDloa(Dloa):
    """A DLOA computed as whole lines on a fixed s grid, linear in s between samples.

    Subclasses implement :meth:`lines` (frames -> (F, S, 2) on :attr:`s_grid`).
    Pointwise evaluation computes one line per distinct t.
    """

    s_grid: FloatArray

    @abstractmethod
    def lines(self, t: FloatArray) -> FloatArray:
        """Lines at times t (F,) on :attr:`s_grid`, shape (F, S, 2)."""

    def evaluate(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        ss = as_param(s, "s", ndim=1)
        tt = as_param(t, "t", ndim=1)
        return interp_along_s(self.lines(tt), self.s_grid, ss)

    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        ss = as_param(s, "s")
        tt = as_param(t, "t")
        ss, tt = np.broadcast_arrays(ss, tt)
        shape = ss.shape
        t_unique, inverse = np.unique(tt.reshape(-1), return_inverse=True)
        lines = self.lines(t_unique)
        out = interp_along_s(lines[inverse], self.s_grid, ss.reshape(-1, 1))
        return np.asarray(out.reshape(*shape, 2), dtype=np.float64)


class SampledDloa(GridDloa):
    """A DLOA given as samples (F, S, 2) on a t grid and an s grid.

    Linear in s; in t either cubic Hermite with Catmull-Rom tangents (C1, the
    default, see :func:`~.keyframes.hermite_catmull_rom`) applied to the
    Cartesian samples, or linear.

    Examples
    --------
    >>> pts = np.zeros((2, 2, 2)); pts[:, 1, 0] = 1.0; pts[1, :, 1] = 2.0
    >>> d = SampledDloa([0.0, 1.0], [0.0, 1.0], pts)
    >>> d.evaluate_at(0.5, 0.5).tolist()
    [0.5, 1.0]
    """

    def __init__(
        self,
        s_grid: ArrayLike,
        t_grid: ArrayLike,
        points: ArrayLike,
        *,
        t_interp: str = "cubic",
    ) -> None:
        s_g = as_param(s_grid, "SampledDloa: s_grid", ndim=1)
        t_g = as_param(t_grid, "SampledDloa: t_grid", ndim=1)
        pts = as_param(points, "SampledDloa: points")
        if pts.shape != (t_g.size, s_g.size, 2):
            raise DloaError(
                f"SampledDloa: {ERR_GRID_SHAPE}: got {pts.shape}, "
                f"expected {(t_g.size, s_g.size, 2)}"
            )
        if s_g.size < 2 or np.any(np.diff(s_g) <= 0):
            raise DloaError(f"SampledDloa: s_grid: {ERR_GRID_ORDER} with >= 2 values")
        if t_g.size < 1 or np.any(np.diff(t_g) <= 0):
            raise DloaError(f"SampledDloa: t_grid: {ERR_GRID_ORDER}")
        if t_interp not in ("cubic", "linear"):
            raise DloaError(f"SampledDloa: t_interp must be 'cubic' or 'linear', got {t_interp!r}")
        self.s_grid = s_g
        self.t_grid = t_g
        self.points = pts
        self.t_interp = t_interp

    def lines(self, t: FloatArray) -> FloatArray:
        if self.t_interp == "cubic":
            return hermite_catmull_rom(self.t_grid, self.points, t)
        return linear_in_time(self.t_grid, self.points, t)
