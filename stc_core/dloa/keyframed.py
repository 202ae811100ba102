"""Keyframed lines of action (paper §4.1) and the polar machinery they use.

A line is handled in *polar form*: absolute segment angles Θ, segment lengths
L and the root x0 (eq. 2). Interpolating Ψ = [Θ, L, X0] in time with cubic
Hermite splines (Catmull-Rom tangents, eq. 3) and integrating back (eq. 1)
preserves local lengths and gives C1 motion. The same functions serve the
refinement layers (over-sketch blending, wave angle offsets, twist).

Conventions
-----------
- Angles are unwrapped along s (no 2π jump between consecutive segments);
  across keys (or frames) each line is shifted by a whole number of turns to
  be closest, on average over s, to the previous one (:func:`align_turns`).
- Hermite end tangents: at the first and last key the tangent is the one-sided
  chord slope (v1 - v0)/(t1 - t0); with two keys the interpolation is linear.
  Interior tangents are (v[k+1] - v[k-1])/(t[k+1] - t[k-1]) (non-uniform
  Catmull-Rom). Outside [t_0, t_{M-1}] the value holds (clamped time).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import DloaError
from .polar import (
    ERR_KEYS_COUNT,
    ERR_POINTS_SHAPE,
    ERR_ZERO_LENGTH,
    PolarLines,
    _check_times,
    align_turns,
    as_param,
    hermite_catmull_rom,
    polar_decompose,
    polar_integrate,
    resample_line,
)
from .surface import GridDloa


# -- the keyframed DLOA ------------------------------------------------------
class KeyframedDloa(GridDloa):
    """DLOA interpolating key lines in polar form (eq. 1-3).

    Parameters
    ----------
    key_times : array_like, shape (M,)
        Strictly increasing normalised times of the keys (usually in [0, 1]).
    key_lines : sequence of array_like (N_k, 2)
        The key lines, s = 0 at their first point. If all have the same
        number of points and ``n_points`` is None they are used as given
        (sample j at s = j/(N-1)); otherwise each is resampled by arc length
        to ``n_points`` (default: the largest N_k).
    n_points : int, optional

    Examples
    --------
    >>> d = KeyframedDloa([0.0, 1.0], [[[0, 0], [1, 0]], [[0, 0], [0, 1]]])
    >>> np.round(d.evaluate_at(1.0, 0.5), 6).tolist()  # rotated rigidly by 45°
    [0.707107, 0.707107]
    """

    def __init__(
        self,
        key_times: ArrayLike,
        key_lines: Sequence[ArrayLike],
        *,
        n_points: int | None = None,
    ) -> None:
        tk = _check_times(key_times, "KeyframedDloa")
        if len(key_lines) != tk.size:
            raise DloaError(f"KeyframedDloa: {ERR_KEYS_COUNT} ({len(key_lines)} != {tk.size})")
        lines = [as_param(k, f"KeyframedDloa: key {i}") for i, k in enumerate(key_lines)]
        for i, k in enumerate(lines):
            if k.ndim != 2 or k.shape[1] != 2 or k.shape[0] < 2:
                raise DloaError(f"KeyframedDloa: key {i}: {ERR_POINTS_SHAPE}, got {k.shape}")
            if not np.any(np.diff(k, axis=0)):
                raise DloaError(f"KeyframedDloa: key {i}: {ERR_ZERO_LENGTH}")
        counts = {k.shape[0] for k in lines}
        if n_points is None and len(counts) == 1:
            pts = np.stack(lines)
        else:
            n = max(counts) if n_points is None else n_points
            pts = np.stack([resample_line(k, n) for k in lines])
        theta, lengths, root = polar_decompose(pts)
        self.key_times = tk
        self.key_points = pts
        self.key_theta = align_turns(theta)
        self.key_lengths = lengths
        self.key_root = root
        self.s_grid = np.linspace(0.0, 1.0, pts.shape[1])

    @property
    def n_segments(self) -> int:
        return int(self.key_theta.shape[1])

    def psi(self, t: ArrayLike, *, derivative: bool = False) -> PolarLines:
        """Interpolated Ψ(t) = [Θ, L, X0] (eq. 3) on the key grid, or its time derivative."""
        tq = as_param(t, "KeyframedDloa: t", ndim=1)
        return PolarLines(
            theta=hermite_catmull_rom(self.key_times, self.key_theta, tq, derivative=derivative),
            lengths=hermite_catmull_rom(
                self.key_times, self.key_lengths, tq, derivative=derivative
            ),
            root=hermite_catmull_rom(self.key_times, self.key_root, tq, derivative=derivative),
        )

    def lines(self, t: FloatArray) -> FloatArray:
        p = self.psi(t)
        # Catmull-Rom can overshoot below zero between very different keys.
        return polar_integrate(p.theta, np.maximum(p.lengths, 0.0), p.root)

    def polar(self, t: ArrayLike, n_segments: int) -> PolarLines:
        if n_segments == self.n_segments and not isinstance(n_segments, bool):
            p = self.psi(t)  # lengths clamped as in lines(), so both views agree
            return PolarLines(p.theta, np.maximum(p.lengths, 0.0), p.root)
        return super().polar(t, n_segments)
