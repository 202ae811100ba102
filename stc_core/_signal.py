"""Two small 1-D signal tools in numpy, so importing the core does not pull in ``scipy.signal``.

``scipy.signal`` imports ``scipy.stats`` and costs most of a second at start-up,
for one peak search; ``scipy.ndimage`` is cheaper but still heavy for one
filter. Both functions here give the same results as their SciPy namesakes for
the arguments the core uses (tested against SciPy).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from ._typing import FloatArray, IntArray


def gaussian_filter1d(values: ArrayLike, sigma: float, axis: int = 0) -> FloatArray:
    """Gaussian smoothing along *axis*, edges extended with the nearest value.

    Same kernel as ``scipy.ndimage.gaussian_filter1d(..., mode="nearest")``:
    truncated at 4 σ, radius ``int(4 σ + 0.5)``, weights summing to one.

    Examples
    --------
    >>> gaussian_filter1d([0.0, 0.0, 1.0, 0.0, 0.0], 1.0).round(4).tolist()
    [0.054, 0.242, 0.3989, 0.242, 0.054]
    """
    x = np.asarray(values, dtype=np.float64)
    radius = int(4.0 * float(sigma) + 0.5)
    if radius == 0 or x.shape[axis] == 0:
        return x.copy()
    k = np.arange(-radius, radius + 1, dtype=np.float64)
    w = np.exp(-0.5 * (k / float(sigma)) ** 2)
    w /= w.sum()
    moved = np.moveaxis(x, axis, 0)
    n = moved.shape[0]
    idx = np.clip(np.arange(-radius, n + radius), 0, n - 1)
    padded = moved[idx]
    out = np.zeros_like(moved)
    for j, wj in enumerate(w):  # 2·radius + 1 vectorised passes, not a loop over samples
        out += wj * padded[j : j + n]
    return np.moveaxis(out, 0, axis)


def find_peaks(values: ArrayLike, *, height: float, distance: int = 1) -> IntArray:
    """Indices of local maxima at least *height* high and *distance* samples apart.

    As ``scipy.signal.find_peaks(values, height=height, distance=distance)[0]``:
    a flat peak counts once, at its middle sample (rounded down); the ends are
    never peaks; when two peaks are closer than *distance*, the higher one is
    kept (ties in the order SciPy visits them).

    Examples
    --------
    >>> find_peaks([0, 2, 0, 3, 3, 0, 1, 0], height=1.0).tolist()
    [1, 3, 6]
    >>> find_peaks([0, 2, 0, 3, 0], height=1.0, distance=3).tolist()
    [3]
    """
    x = np.asarray(values, dtype=np.float64)
    n = x.size
    if n < 3:
        return np.zeros(0, dtype=np.int64)
    rising = np.flatnonzero(np.diff(x) > 0) + 1  # x[i] > x[i-1]
    peaks: list[int] = []
    # Walk each rise to the end of its plateau; a plateau that then falls is a peak.
    i_max = n - 1
    for i in rising:
        if i >= i_max:
            continue
        j = i
        while j + 1 < i_max and x[j + 1] == x[i]:
            j += 1
        if x[j + 1] < x[i]:
            mid = (i + j) // 2
            if not peaks or peaks[-1] != mid:
                peaks.append(mid)
    p = np.array(peaks, dtype=np.int64)
    p = p[x[p] >= height] if p.size else p
    if distance > 1 and p.size > 1:
        keep = np.ones(p.size, dtype=bool)
        order = _scipy_priority_order(x[p])
        for k in order:
            if not keep[k]:
                continue
            j = k - 1
            while j >= 0 and p[k] - p[j] < distance:
                keep[j] = False
                j -= 1
            j = k + 1
            while j < p.size and p[j] - p[k] < distance:
                keep[j] = False
                j += 1
        p = p[keep]
    return p


def _scipy_priority_order(priority: FloatArray) -> IntArray:
    """The order in which ``scipy.signal._peak_finding_utils._select_by_peak_distance``
    visits peaks: ``argsort`` (quicksort on the priorities), walked from the end."""
    return np.argsort(priority)[::-1].astype(np.int64)
