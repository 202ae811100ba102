"""The DLOA protocol: grids, pointwise evaluation, polar form, frame <-> t mapping."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.surface import Dloa, SampledDloa, frames_to_t, t_to_frames
from space_time_sketch.stc_core.errors import DloaError

RNG = np.random.default_rng(7)


class SpinningLine(Dloa):
    """A unit line spinning ``turns`` times about its root over t in [0, 1]."""

    def __init__(self, turns: float) -> None:
        self.turns = turns

    def evaluate_at(self, s, t):  # type: ignore[no-untyped-def]
        s, t = np.broadcast_arrays(np.asarray(s, float), np.asarray(t, float))
        a = 2 * np.pi * self.turns * t + 0.5 * s  # slightly bent line
        return np.stack([s * np.cos(a), s * np.sin(a)], axis=-1)


@pytest.mark.parametrize(("start", "end"), [(1, 25), (0, 100), (10, 5)])
def test_frames_to_t_round_trip(start: int, end: int) -> None:
    frames = np.linspace(min(start, end) - 3, max(start, end) + 3, 17)
    t = frames_to_t(frames, start, end)
    # Affine: equal frame steps give equal t steps of 1 / (end - start).
    assert_allclose(np.diff(t), np.diff(frames) / (end - start), atol=1e-12)
    assert_allclose(frames_to_t([start, end], start, end), [0.0, 1.0], atol=1e-15)
    assert_allclose(t_to_frames(t, start, end), frames, atol=1e-12)


@pytest.mark.parametrize("fn", [frames_to_t, t_to_frames])
def test_frame_range_must_not_be_empty(fn) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match="frame_end must differ"):
        fn([1.0], 5, 5)


def test_grid_and_pointwise_agree() -> None:
    d = SpinningLine(1.3)
    s = np.linspace(0, 1, 9)
    t = np.linspace(0, 1, 5)
    grid = d.evaluate(s, t)
    assert grid.shape == (5, 9, 2)
    assert_allclose(d.evaluate_at(s[None, :], t[:, None]), grid, atol=1e-15)


@pytest.mark.parametrize("turns", [0.3, 2.5, -3.2])
def test_polar_is_continuous_in_t_and_integrates_back(turns: float) -> None:
    d = SpinningLine(turns)
    t = np.linspace(0, 1, 400)
    p = d.polar(t, 16)
    assert p.theta.shape == (400, 16)
    assert p.lengths.shape == (400, 16)
    assert p.root.shape == (400, 2)
    # Continuous in t: no 2π jumps between consecutive frames.
    assert np.max(np.abs(np.diff(p.theta, axis=0))) < 0.2
    # The whole rotation is recovered, not wrapped into (-π, π].
    total = np.mean(p.theta[-1] - p.theta[0])
    assert total == pytest.approx(2 * np.pi * turns, abs=1e-9)
    assert_allclose(p.points(), d.evaluate(np.linspace(0, 1, 17), t), atol=1e-12)


@pytest.mark.parametrize("bad", [0, -1, 2.5, True])
def test_polar_rejects_bad_segment_count(bad) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match="n_segments"):
        SpinningLine(1).polar([0.0], bad)


def _sampled(t_interp: str) -> tuple[SampledDloa, np.ndarray, np.ndarray, np.ndarray]:
    s_grid = np.sort(np.concatenate([[0.0, 1.0], RNG.uniform(0, 1, 6)]))
    t_grid = np.array([0.0, 0.2, 0.5, 0.9, 1.0])
    pts = RNG.normal(size=(t_grid.size, s_grid.size, 2))
    return SampledDloa(s_grid, t_grid, pts, t_interp=t_interp), s_grid, t_grid, pts


@pytest.mark.parametrize("t_interp", ["cubic", "linear"])
def test_sampled_passes_through_samples(t_interp: str) -> None:
    d, s_grid, t_grid, pts = _sampled(t_interp)
    assert_allclose(d.evaluate(s_grid, t_grid), pts, atol=1e-12)
    # Linear in s between samples.
    mid = 0.5 * (s_grid[:-1] + s_grid[1:])
    assert_allclose(d.evaluate(mid, t_grid), 0.5 * (pts[:, :-1] + pts[:, 1:]), atol=1e-12)
    # Time is clamped outside [0, 1].
    assert_allclose(d.evaluate(s_grid, [-1.0, 2.0]), pts[[0, -1]], atol=1e-12)


def test_sampled_cubic_is_c1_in_t_and_linear_is_not() -> None:
    h = 1e-6
    tk = 0.5
    jumps = {}
    for kind in ("cubic", "linear"):
        d, s_grid, _, _ = _sampled(kind)
        x = d.evaluate(s_grid, [tk - h, tk, tk + h])
        left = (x[1] - x[0]) / h
        right = (x[2] - x[1]) / h
        jumps[kind] = np.max(np.abs(right - left))
    assert jumps["cubic"] < 1e-3
    assert jumps["linear"] > 1e-1


@pytest.mark.parametrize(
    ("s_grid", "t_grid", "shape", "match"),
    [
        ([0, 1], [0, 1], (2, 3, 2), "shape"),
        ([0, 0.5, 0.5], [0, 1], (2, 3, 2), "strictly increasing"),
        ([0, 1], [1, 0], (2, 2, 2), "strictly increasing"),
        ([0, 1], [0, 1], (2, 2, 3), "shape"),
    ],
)
def test_sampled_rejects_bad_input(s_grid, t_grid, shape, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match=match):
        SampledDloa(s_grid, t_grid, np.zeros(shape))


def test_sampled_rejects_nan_and_bad_queries() -> None:
    pts = np.zeros((2, 2, 2))
    pts[0, 0, 0] = np.nan
    with pytest.raises(DloaError, match="non-finite"):
        SampledDloa([0, 1], [0, 1], pts)
    d = SampledDloa([0, 1], [0, 1], np.zeros((2, 2, 2)))
    with pytest.raises(DloaError, match="non-finite"):
        d.evaluate_at(np.nan, 0.5)
    with pytest.raises(DloaError, match="1-D"):
        d.evaluate(np.zeros((2, 2)), [0.0])
