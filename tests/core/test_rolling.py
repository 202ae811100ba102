"""Rolling DLOA (paper §4.2, eq. 8 in polar form, centre-of-mass correction)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.classify import classify, roll_parameters
from space_time_sketch.stc_core.dloa.roll import N_SEGMENTS, RollingDloa, rolling
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.strokes.stroke import Stroke
from test_dloa_strokes import make, trochoid_loop

SG = np.linspace(0, 1, N_SEGMENTS + 1)  # the rolling DLOA's own s grid


def _roll(
    variant: str = "clean", kind: str = "uniform", b: float = 0.12
) -> tuple[RollingDloa, Stroke]:
    s = make(trochoid_loop(), variant, seed=2)
    c = classify(s)
    assert c.kind == "roll"
    return rolling(s, roll_parameters(c), b=b, parameterisation=kind), s  # type: ignore[arg-type]


def _com(x: np.ndarray) -> np.ndarray:
    return (x.sum(1) - 0.5 * (x[:, 0] + x[:, -1])) / (x.shape[1] - 1)


@pytest.mark.parametrize("variant", ["clean", "all"])
def test_starts_and_ends_on_the_key_lines(variant: str) -> None:
    d, s = _roll(variant)
    c = s.curve("arc_length")
    u0, _, _, u3 = d.u
    x = d.evaluate(SG, [0.0, 1.0])
    assert_allclose(x[0], c.evaluate(np.clip(u0 + 0.12 * SG, 0, 1)), atol=1e-9 * s.length)
    assert_allclose(x[1], c.evaluate(np.clip(u3 - 0.12 * SG, 0, 1)), atol=1e-9 * s.length)


@pytest.mark.parametrize("kind", ["uniform", "arc_length"])
def test_shape_follows_the_loop_between_the_intersections(kind: str) -> None:
    d, s = _roll(kind=kind)
    c = d.curve  # the stroke with its jitter filtered out
    raw = s.curve(kind)  # type: ignore[arg-type]
    # Filtering moves points by much less than the line length.
    assert np.max(np.hypot(*(c.points - raw.points).T)) < 0.01 * s.length
    t = np.linspace(d.t1, d.t2, 25)
    x = d.evaluate(SG, t)
    p = d.window_start(t)
    bar = c.evaluate(p[:, None] + d.b_loop * SG)
    # Same shape as the path-following line, up to the trajectory translation.
    assert_allclose(x - x[:, :1], bar - bar[:, :1], atol=1e-9 * s.length)
    # The window runs from the self-intersection to the other one.
    assert_allclose(c.evaluate([p[0], p[-1] + d.b_loop]), c.evaluate([d.p1, d.p2]), atol=1e-12)


def test_centre_of_mass_follows_the_trajectory() -> None:
    d, s = _roll()
    t = np.linspace(0, 1, 201)
    assert_allclose(_com(d.evaluate(SG, t)), d.trajectory(t), atol=1e-9 * s.length)
    apex = s.curve("arc_length").evaluate(0.5 * (d.u[1] + d.u[2]))
    assert_allclose(d.trajectory([d.t_air])[0], apex, atol=1e-12)
    # It moves forward: no backward motion along the stroke's overall direction.
    ahead = s.points[-1] - s.points[0]
    assert np.all(np.diff(d.trajectory(t) @ ahead) > -1e-9)


def test_weight_is_a_c1_blend_that_vanishes_over_the_loop() -> None:
    d, _ = _roll()
    assert d.weight(np.array([0.0, 1.0])).tolist() == [1.0, 1.0]
    assert np.all(d.weight(np.linspace(d.t1, d.t2, 50)) == 0.0)
    h = 1e-7
    for tk in (d.t1, d.t2):
        w = d.weight(np.array([tk - h, tk, tk + h]))
        assert abs(w[0] - w[1]) / h < 1e-4
        assert abs(w[2] - w[1]) / h < 1e-4


def test_continuous_and_frame_independent() -> None:
    d, s = _roll("all")
    t = np.linspace(-0.05, 1.05, 3001)
    x = d.evaluate(SG, t)
    assert np.all(np.isfinite(x))
    step = np.max(np.linalg.norm(np.diff(x, axis=0), axis=-1))
    assert step < 0.01 * s.length  # no jump from frame to frame
    p = d.polar(t, N_SEGMENTS)
    assert np.max(np.abs(np.diff(p.theta, axis=0))) < 0.2
    # One frame alone gives the same line as inside a batch (no hidden state in t).
    for k in (0, 700, 1500, 2999):
        assert_allclose(d.evaluate(SG, t[k : k + 1])[0], x[k], atol=1e-12)
    assert_allclose(d.evaluate_at(SG[None, :], t[:, None]), x, atol=1e-12)
    assert_allclose(p.points(), x, atol=1e-9)


def test_rotation_continues_the_sense_of_the_loop() -> None:
    d, _ = _roll()
    p = d.polar(np.linspace(0, 1, 501), N_SEGMENTS)
    total = np.mean(p.theta[-1] - p.theta[0])
    # The loop turns the line once; landing adds a half turn in the same sense.
    assert np.sign(total) == d.sense
    assert abs(total) > 1.5 * np.pi


@pytest.mark.parametrize(
    "u", [(0.0, 0.5, 0.4, 1.0), (0.3, 0.2, 0.6, 1.0), (0.0, 0.2, 0.6, 1.2), (0.0, 0.0, 0.6, 1.0)]
)
def test_bad_parameters(u: tuple[float, float, float, float]) -> None:
    pts, t = trochoid_loop()
    with pytest.raises(DloaError, match="u0 < u1 < u2 < u3"):
        rolling(Stroke(pts, times=t), u, b=0.1)


def test_bad_b() -> None:
    pts, t = trochoid_loop()
    with pytest.raises(DloaError, match=r"b must be in \(0, 1\]"):
        rolling(Stroke(pts, times=t), (0.0, 0.3, 0.7, 1.0), b=0.0)
