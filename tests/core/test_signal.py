"""The numpy peak search and Gaussian filter equal SciPy's for the arguments the core uses."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal
from scipy.ndimage import gaussian_filter1d as scipy_gaussian
from scipy.signal import find_peaks as scipy_find_peaks
from space_time_sketch.stc_core._signal import find_peaks, gaussian_filter1d


@pytest.mark.parametrize("seed", range(20))
@pytest.mark.parametrize("sigma", [0.1, 0.5, 1.0, 2.7, 12.0])
def test_gaussian_filter_equals_scipy_nearest(seed: int, sigma: float) -> None:
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(int(rng.integers(1, 200)), 2)).cumsum(axis=0)
    assert_allclose(
        gaussian_filter1d(x, sigma, axis=0),
        scipy_gaussian(x, sigma=sigma, axis=0, mode="nearest"),
        rtol=0,
        atol=1e-12 * max(1.0, float(np.abs(x).max())),
    )


@pytest.mark.parametrize("seed", range(40))
@pytest.mark.parametrize("distance", [1, 2, 5, 17])
def test_find_peaks_equals_scipy(seed: int, distance: int) -> None:
    rng = np.random.default_rng(seed)
    n = int(rng.integers(0, 300))
    # Quantised values give plateaus and ties, the cases that need care.
    x = np.round(rng.random(n) * 6) / 6
    height = float(rng.random())
    expected, _ = scipy_find_peaks(x, height=height, distance=distance)
    assert_array_equal(find_peaks(x, height=height, distance=distance), expected)


def test_find_peaks_on_a_flat_signal_finds_none() -> None:
    assert find_peaks(np.ones(10), height=0.0).size == 0
    assert find_peaks([1.0, 2.0], height=0.0).size == 0
