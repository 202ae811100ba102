"""The stroke model (stc_core/stroke.py): validation, duplicate collapsing, parameterisations."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.errors import StrokeError
from space_time_sketch.stc_core.strokes.stroke import (
    ERR_LENGTH_MISMATCH,
    ERR_NO_DURATION,
    ERR_NO_TIMES,
    ERR_NOT_FINITE,
    ERR_PRESSURE_NEGATIVE,
    ERR_SHAPE,
    ERR_TIMES_DECREASE,
    ERR_TOO_FEW,
    ERR_UNKNOWN_PARAM,
    PARAMETERISATIONS,
    Stroke,
    times_in_drawing_order,
)

GOOD = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"points": [1.0, 2.0, 3.0]}, ERR_SHAPE),
        ({"points": [[0, 0, 0], [1, 1, 1]]}, ERR_SHAPE),
        ({"points": np.zeros((0, 2))}, ERR_TOO_FEW),
        ({"points": [[1.0, 2.0]]}, ERR_TOO_FEW),
        ({"points": [[1.0, 2.0]] * 5}, ERR_TOO_FEW),
        ({"points": [[0, 0], [np.nan, 1]]}, ERR_NOT_FINITE),
        ({"points": [[0, 0], [1, np.inf]]}, ERR_NOT_FINITE),
        ({"points": [["a", 0], [1, 1]]}, "not numbers"),
        ({"points": GOOD, "times": [0.0, 1.0]}, ERR_LENGTH_MISMATCH),
        ({"points": GOOD, "times": [0.0, np.nan, 1.0]}, ERR_NOT_FINITE),
        ({"points": GOOD, "times": [0.0, 2.0, 1.0]}, ERR_TIMES_DECREASE),
        ({"points": GOOD, "pressure": [0.5, 0.5]}, ERR_LENGTH_MISMATCH),
        ({"points": GOOD, "pressure": [0.5, np.inf, 0.5]}, ERR_NOT_FINITE),
        ({"points": GOOD, "pressure": [0.5, -0.1, 0.5]}, ERR_PRESSURE_NEGATIVE),
    ],
)
def test_bad_input_is_refused_with_its_message(kwargs: dict[str, object], message: str) -> None:
    with pytest.raises(StrokeError, match=message) as info:
        Stroke(**kwargs, label="my stroke")
    assert str(info.value).startswith("my stroke: ")


def test_point_index_is_named() -> None:
    with pytest.raises(StrokeError, match="point 2"):
        Stroke([[0, 0], [1, 1], [np.nan, 0]])
    with pytest.raises(StrokeError, match="time 3"):
        Stroke([[0, 0], [1, 1], [2, 0], [3, 0]], times=[0, 1, 2, 1.5])


@pytest.mark.parametrize(
    ("stroke", "kind", "message"),
    [
        (Stroke(GOOD), "time", ERR_NO_TIMES),
        (Stroke(GOOD, times=[1.0, 1.0, 1.0]), "time", ERR_NO_DURATION),
        (Stroke(GOOD), "speed", ERR_UNKNOWN_PARAM),
    ],
)
def test_bad_parameterisation_is_refused(stroke: Stroke, kind: str, message: str) -> None:
    with pytest.raises(StrokeError, match=message):
        stroke.parameters(kind)


def _raw_with_repeats(
    rng: np.random.Generator, n: int
) -> tuple[FloatArray, FloatArray, NDArray[np.int64]]:
    """Distinct positions, each repeated 1..4 times, with increasing times."""
    base = np.cumsum(rng.normal(size=(n, 2)) + 0.1, axis=0)
    reps = rng.integers(1, 5, size=n)
    pts = np.repeat(base, reps, axis=0)
    times = np.cumsum(rng.uniform(0.0, 0.05, size=pts.shape[0]))
    return np.asarray(pts, dtype=np.float64), np.asarray(times, dtype=np.float64), reps


@pytest.mark.parametrize("seed", range(5))
def test_collapsing_keeps_dwell_duration_and_counts(seed: int) -> None:
    rng = np.random.default_rng(seed)
    pts, times, reps = _raw_with_repeats(rng, 30)
    pressure = rng.uniform(0, 1, size=pts.shape[0])
    s = Stroke(pts, times=times, pressure=pressure)
    ends = np.cumsum(reps) - 1
    starts = ends - reps + 1
    assert s.n_points == reps.size
    np.testing.assert_array_equal(s.multiplicity, reps)
    np.testing.assert_array_equal(s.points, pts[starts])
    np.testing.assert_array_equal(s.times, times[starts])
    np.testing.assert_allclose(s.dwell, times[ends] - times[starts], rtol=0, atol=1e-15)
    assert s.duration == pytest.approx(times[-1] - times[0], abs=1e-12)
    means = np.array([pressure[a : b + 1].mean() for a, b in zip(starts, ends, strict=True)])
    np.testing.assert_allclose(s.pressure, means, rtol=1e-12)


def test_non_consecutive_repeats_are_kept() -> None:
    s = Stroke([[0, 0], [1, 0], [0, 0]])
    assert s.n_points == 3


def test_arrays_are_read_only() -> None:
    s = Stroke(GOOD, times=[0, 1, 2])
    for arr in (s.points, s.times, s.dwell, s.multiplicity):
        with pytest.raises(ValueError, match="read-only"):
            arr[0] = 0


@st.composite
def strokes(draw: st.DrawFn) -> Stroke:
    n = draw(st.integers(2, 40))
    pts = draw(hnp.arrays(np.float64, (n, 2), elements=st.floats(-1e3, 1e3, width=32)))
    if np.unique(pts, axis=0).shape[0] < 2:
        pts[-1] = pts[0] + 1.0
    steps = draw(hnp.arrays(np.float64, n, elements=st.floats(1e-3, 1.0)))
    return Stroke(pts, times=np.cumsum(steps))


@settings(max_examples=100, deadline=None)
@given(strokes())
def test_parameterisations_are_monotone_from_0_to_1(s: Stroke) -> None:
    for kind in PARAMETERISATIONS:
        u = s.parameters(kind)
        assert u.shape == (s.n_points,)
        assert u[0] == 0.0
        assert u[-1] == pytest.approx(1.0, abs=1e-12)
        assert np.all(np.diff(u) >= 0.0), kind
        assert np.all((u >= 0.0) & (u <= 1.0 + 1e-12))


@settings(max_examples=100, deadline=None)
@given(strokes())
def test_evaluate_at_knots_reproduces_the_samples(s: Stroke) -> None:
    for kind in PARAMETERISATIONS:
        c = s.curve(kind, window=None)
        keep = np.append(np.diff(c.u) > 1e-12, True)  # knots that do not coincide with the next
        scale = 1.0 + np.abs(s.points).max()
        np.testing.assert_allclose(c.evaluate(c.u[keep]), s.points[keep], rtol=0, atol=1e-9 * scale)


def test_arc_length_parameter_is_proportional_to_length() -> None:
    s = Stroke([[0, 0], [3, 4], [3, 10]])
    np.testing.assert_allclose(s.parameters("arc_length"), [0.0, 5 / 11, 1.0], rtol=1e-15)
    assert s.length == pytest.approx(11.0, rel=1e-15)
    np.testing.assert_allclose(s.parameters("uniform"), [0.0, 0.5, 1.0], rtol=1e-15)


@pytest.mark.parametrize("shape", [(), (7,), (3, 4), (2, 3, 5)])
def test_evaluate_and_tangent_are_vectorised(shape: tuple[int, ...]) -> None:
    rng = np.random.default_rng(1)
    c = Stroke(rng.normal(size=(10, 2))).curve("arc_length")
    u = rng.uniform(0, 1, size=shape)
    assert c.evaluate(u).shape == (*shape, 2)
    assert c.tangent(u).shape == (*shape, 2)
    flat = c.evaluate(np.ravel(u)).reshape((*shape, 2))
    np.testing.assert_array_equal(c.evaluate(u), flat)


def test_tangent_matches_central_difference_inside_segments() -> None:
    c = Stroke([[0, 0], [1, 0], [1, 2], [4, 2]]).curve("uniform")
    u = np.array([0.1, 0.5, 0.9])  # away from knots at 0, 1/3, 2/3, 1
    h = 1e-7
    fd = (c.evaluate(u + h) - c.evaluate(u - h)) / (2 * h)
    np.testing.assert_allclose(c.tangent(u), fd, rtol=1e-6, atol=1e-6)


def test_equality_compares_samples() -> None:
    assert Stroke(GOOD) == Stroke(np.array(GOOD))
    assert Stroke(GOOD) != Stroke(GOOD, times=[0, 1, 2])
    assert Stroke(GOOD) != Stroke([[0, 0], [1, 0], [1, 2]])


# -- a stroke whose point order was reversed after drawing ---------------------------------
@given(
    gaps=hnp.arrays(
        np.float64, st.integers(2, 40), elements=st.floats(0.0, 0.1, allow_subnormal=False)
    )
)
@settings(max_examples=60)
def test_reversed_times_play_the_drawing_backwards(gaps: NDArray[np.float64]) -> None:
    t = np.concatenate([[0.0], np.cumsum(gaps)])
    if t[-1] <= 0:
        return
    back, rev = times_in_drawing_order(t[::-1])
    assert rev
    assert np.all(np.diff(back) >= 0)
    # The same pauses, in reverse order: the gaps are the drawing's gaps reversed.
    np.testing.assert_allclose(np.diff(back), gaps[::-1], atol=1e-12)
    assert back[0] == 0.0
    same, rev_fwd = times_in_drawing_order(t)
    assert not rev_fwd
    np.testing.assert_array_equal(same, t)


def test_times_that_go_back_and_forth_are_left_for_stroke_to_refuse() -> None:
    t = [0.0, 0.2, 0.1, 0.3]
    out, rev = times_in_drawing_order(t)
    assert not rev
    np.testing.assert_array_equal(out, t)
    pts = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]]
    with pytest.raises(StrokeError, match=ERR_TIMES_DECREASE):
        Stroke(pts, times=out)
