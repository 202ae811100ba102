"""Property tests over the core pipeline (hypothesis, derandomised, modest example counts).

- random strokes and random chains never give NaN or inf anywhere on the way
  Stroke -> synthesise -> dloa.evaluate -> match_body_line; bad input may only be
  refused with an ``StcError``;
- classification (paper §4.2) is a property of the drawn *shape*: translating,
  rotating or uniformly scaling a stroke gives the same kind, singular points and
  loops (every threshold is relative to the stroke's length);
- scaling all sample times by k > 0 gives the same DLOA: the uniform and arc-length
  parameterisations do not look at times at all, the time parameterisation
  u = (t - t0) / (t_end - t0) is invariant under any t -> k t + c (k > 0); the
  classifier's time evidence is a ratio of times, so the kind does not change either.
  Re-timing a stroke non-uniformly changes the time-parameterised DLOA (asserted on
  one case); it does not change a uniform path-following or key DLOA (asserted). It may
  change bounce/roll contacts, whose evidence includes the pen's slowing down.

``STC_PROPERTY_EXAMPLES`` sets the examples per property (default 40; 600 also passes).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core.dloa.classify import Classification, classify, synthesise
from space_time_sketch.stc_core.errors import StcError
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.matcher import match_body_line
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.strokes.stroke import Stroke

SETTINGS = settings(
    max_examples=int(os.environ.get("STC_PROPERTY_EXAMPLES", "40")),
    derandomize=True,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.too_slow],
)
S_GRID = np.linspace(0.0, 1.0, 33)
T_GRID = np.linspace(0.0, 1.0, 13)
#: Relative tolerance of DLOA comparisons: only rounding separates the two sides.
REL_TOL = 1e-9


# -- strategies ---------------------------------------------------------------------------
def _curve(kind: int, n: int, params: list[float], seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A hand-drawn-like stroke: hops, an S, a loop or a random walk; points and times."""
    rng = np.random.default_rng(seed)
    u = np.sort(rng.uniform(0.0, 1.0, n))
    u[0], u[-1] = 0.0, 1.0
    a, b, c = params
    if kind == 0:  # cycloid hops: cusps (bounce)
        th = 2 * np.pi * (1 + 3 * abs(a)) * u
        pts = np.c_[th - np.sin(th), (1 + abs(b)) * (1 - np.cos(th))]
    elif kind == 1:  # an S curve (path)
        pts = np.c_[4 * u, (0.2 + abs(a)) * np.sin(2 * np.pi * (1 + abs(b)) * u)]
    elif kind == 2:  # a prolate cycloid arch with one loop at its bottom (roll)
        th = 3 * np.pi * (u - 0.5)
        d = 2.0 + abs(a)
        pts = np.c_[th - d * np.sin(th), d * (1 - np.cos(th)) * (1 + 0.2 * b)]
    else:  # a random walk: crossings, sharp turns, anything
        pts = np.cumsum(rng.normal(0.0, 1.0, (n, 2)), axis=0)
    pts = pts + c * 1e-3 * rng.normal(0.0, 1.0, pts.shape)  # pen jitter
    dt = rng.uniform(0.002, 0.03, n - 1) * (1 + 3 * (np.abs(np.diff(u)) < 1e-3))
    return pts, np.concatenate([[0.0], np.cumsum(dt)])


strokes = st.builds(
    _curve,
    st.integers(0, 3),
    st.integers(3, 200),
    st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
    st.integers(0, 2**16),
)


def _chain(seed: int, n_bones: int) -> np.ndarray:
    """Joints of a random chain: segments 0.05..2 long in any direction (view axis too)."""
    rng = np.random.default_rng(seed)
    d = rng.normal(0.0, 1.0, (n_bones, 3))
    if n_bones > 2:
        d[1] = [0.0, 1.0, 0.0]  # one bone along the front view's axis
    d *= (rng.uniform(0.05, 2.0, n_bones) / np.linalg.norm(d, axis=1))[:, None]
    return np.vstack([np.zeros(3), np.cumsum(d, axis=0)])


FRONT = PlaneView(origin=[0, 0, 0], u=[1, 0, 0], v=[0, 0, 1])


def _run_counting(test: Callable[..., bool], *strategies: Any) -> tuple[int, int]:
    """Run a hypothesis test that returns True (solved) or False (refused); (solved, total)."""
    seen = [0, 0]

    @SETTINGS
    @given(st.tuples(*strategies))
    def wrapped(args: tuple[Any, ...]) -> None:
        seen[1] += 1
        seen[0] += bool(test(*args))

    wrapped()
    return seen[0], seen[1]


# -- no NaN or inf anywhere ---------------------------------------------------------------
def _solve(
    stroke_data: tuple[np.ndarray, np.ndarray], chain_seed: int, n_bones: int, param: str
) -> bool:
    pts, t = stroke_data
    try:
        stroke = Stroke(pts, times=t)
        rest = make_chain_rest_pose(_chain(chain_seed, n_bones))
        line = body_line_path(rest, rest.names[0], rest.names[-1])
        body = float(
            np.linalg.norm(
                np.diff(FRONT.project(_chain(chain_seed, n_bones)), axis=0), axis=1
            ).sum()
        )
        dloa, cls = synthesise(stroke, body_length=max(body, 1e-6), parameterisation=param)  # type: ignore[arg-type]
    except StcError:
        return False
    points = dloa.evaluate(S_GRID, T_GRID)
    assert np.all(np.isfinite(points)), f"{cls.kind}: non-finite DLOA"
    try:
        res = match_body_line(rest, line, FRONT, points, S_GRID)
    except StcError:
        return False
    for name in ("rotations", "scales", "locations", "lengths", "theta", "stretch"):
        arr = getattr(res, name)
        assert np.all(np.isfinite(arr)), f"{cls.kind}: non-finite {name}"
    np.testing.assert_allclose(np.linalg.norm(res.rotations, axis=-1), 1.0, atol=1e-9)
    return True


@pytest.mark.parametrize("param", ["uniform", "time", "arc_length"])
def test_pipeline_never_gives_nan_or_inf(param: str) -> None:
    solved, total = _run_counting(
        lambda s, seed, n: _solve(s, seed, n, param),
        strokes,
        st.integers(0, 2**16),
        st.integers(1, 8),
    )
    # The strategies make mostly usable input: the property must be exercised, not skipped.
    assert solved >= 0.8 * total, f"only {solved}/{total} cases solved"


# -- classification is a property of the shape --------------------------------------------
def _signature(c: Classification) -> tuple[str, int, int]:
    return c.kind, len(c.singular_points), len(c.loops)


def _similar(pts: np.ndarray, angle: float, scale: float, shift: tuple[float, float]) -> np.ndarray:
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    return scale * pts @ rot.T + np.asarray(shift)


@SETTINGS
@given(
    strokes,
    st.floats(-np.pi, np.pi),
    st.floats(1e-3, 1e3),
    st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)),
)
def test_classification_invariant_under_similarity(
    stroke_data: tuple[np.ndarray, np.ndarray],
    angle: float,
    scale: float,
    shift: tuple[float, float],
) -> None:
    pts, t = stroke_data
    ref = classify(Stroke(pts, times=t))
    moved = classify(Stroke(_similar(pts, angle, scale, shift), times=t))
    assert _signature(moved) == _signature(ref)
    # The evidence sits at the same places along the stroke.
    np.testing.assert_allclose(
        [p.u for p in moved.singular_points], [p.u for p in ref.singular_points], atol=1e-6
    )


@pytest.mark.parametrize(
    ("name", "move"),
    [
        ("translate", lambda p: p + np.array([123.25, -71.5])),
        ("rotate", lambda p: _similar(p, 2.0, 1.0, (0.0, 0.0))),
        ("scale", lambda p: 37.0 * p),
        ("shrink", lambda p: 1e-3 * p),
    ],
)
@pytest.mark.parametrize("kind", [0, 1, 2])
def test_classification_invariant_on_each_kind(
    name: str, move: Callable[[np.ndarray], np.ndarray], kind: int
) -> None:
    pts, t = _curve(kind, 300, [0.2, 0.1, 0.0], seed=kind)
    ref = classify(Stroke(pts, times=t))
    assert ref.kind == ("bounce", "path", "roll")[kind]  # the shapes are what they claim
    assert _signature(classify(Stroke(move(pts), times=t))) == _signature(ref)


# -- time scaling --------------------------------------------------------------------------
def _lines(
    pts: np.ndarray, t: np.ndarray | None, param: str, mode: str = "auto"
) -> tuple[str, np.ndarray]:
    dloa, cls = synthesise(Stroke(pts, times=t), b=0.3, mode=mode, parameterisation=param)  # type: ignore[arg-type]
    return cls.kind, dloa.evaluate(S_GRID, T_GRID)


def _same_lines(a: np.ndarray, b: np.ndarray, pts: np.ndarray) -> None:
    scale = float(np.ptp(pts, axis=0).max())
    np.testing.assert_allclose(a, b, rtol=0.0, atol=REL_TOL * scale)


@pytest.mark.parametrize("param", ["uniform", "time", "arc_length"])
def test_time_scaling_keeps_the_dloa(param: str) -> None:
    def check(stroke_data: tuple[np.ndarray, np.ndarray], k: float, c: float) -> bool:
        pts, t = stroke_data
        kind, ref = _lines(pts, t, param)
        kind2, got = _lines(pts, k * t + c, param)
        assert kind2 == kind
        _same_lines(got, ref, pts)
        return True

    solved, total = _run_counting(check, strokes, st.floats(1e-3, 1e3), st.floats(-10.0, 10.0))
    assert solved == total


def test_uniform_dloa_ignores_times_but_for_the_jitter_window() -> None:
    """Uniform path following reads the samples by index; the times only place the jitter
    window, which counts sampling periods: every regular timing (any rate, any start) gives
    the same DLOA. A static key line reads the samples and ignores any re-timing."""

    def check(stroke_data: tuple[np.ndarray, np.ndarray], seed: int) -> bool:
        pts, t = stroke_data
        rng = np.random.default_rng(seed)
        other = np.cumsum(rng.uniform(0.0, 1.0, t.size))  # any non-decreasing re-timing
        _, ref = _lines(pts, None, "uniform", "keys")
        _, got = _lines(pts, other, "uniform", "keys")
        _same_lines(got, ref, pts)
        rate, start = rng.uniform(1e-2, 1e2), rng.uniform(-10.0, 10.0)
        regular = np.arange(t.size, dtype=np.float64)
        _, ref = _lines(pts, regular, "uniform", "path")
        _, got = _lines(pts, start + rate * regular, "uniform", "path")
        _same_lines(got, ref, pts)
        return True

    _run_counting(check, strokes, st.integers(0, 2**16))


def test_time_parameterisation_does_follow_the_times() -> None:
    """The counterpart: a non-uniform re-timing moves the time-parameterised DLOA."""
    pts, t = _curve(1, 200, [0.2, 0.1, 0.0], seed=1)
    _, ref = _lines(pts, t, "time", "path")
    _, warped = _lines(pts, t[-1] * (t / t[-1]) ** 2, "time", "path")
    assert np.max(np.abs(warped - ref)) > 1e-3 * float(np.ptp(pts, axis=0).max())
