"""Singular points (cusps/contacts) of raw strokes (stc_core/singular_points.py)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.singular_points import (
    SingularParams,
    clock,
    detect_singular_points,
    jitter,
)
from space_time_sketch.stc_core.strokes.stroke import Stroke
from test_dloa_strokes import (
    VARIANTS,
    cycloid_bounce,
    cycloid_cusps,
    expected_points,
    make,
    s_curve,
    trochoid_loop,
)


@pytest.mark.parametrize("k", [1, 2, 3, 4])
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("times", [True, False])
def test_cycloid_with_k_cusps_has_k_singular_points(k: int, variant: str, times: bool) -> None:
    for seed in range(3):
        s = make(cycloid_bounce(k), variant, seed, times=times)
        sp = detect_singular_points(s)
        assert len(sp) == k, (seed, [p.u for p in sp])
        # Each found where the cusp is: within 5% of a hop (hop 2, scaled like the stroke).
        want = expected_points(cycloid_cusps(k), variant, seed)
        scale = 37.0 if variant in ("similarity", "all") else 1.0
        got = np.array([p.position for p in sp])
        assert np.max(np.hypot(*(got - want).T)) < 0.1 * scale
        for p in sp:
            assert p.turn_deg >= SingularParams().min_turn_deg
            assert p.speed < 0.7  # a reversal: the smoothed curve nearly stops there
            assert_allclose(p.position, s.points[p.index])
            assert (p.dwell is None) == (not times)


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("raw", [trochoid_loop(), trochoid_loop(n=900, loops=2), s_curve()])
def test_loops_and_smooth_curves_have_none(
    variant: str, raw: tuple[np.ndarray, np.ndarray]
) -> None:
    for seed in range(3):
        for times in (True, False):
            assert detect_singular_points(make(raw, variant, seed, times=times)) == ()


def test_cusp_tip_is_located_on_the_raw_samples() -> None:
    pts, t = cycloid_bounce(2)  # samples 200 and 400 are the exact cusps
    sp = detect_singular_points(Stroke(pts, times=t))
    assert [p.index for p in sp] == [200, 400]


def _corner_strokes(times_profile: str) -> tuple[Stroke, Stroke]:
    """Two circular-arc hops meeting at a corner (a contact), and a V of straight lines with
    the same 143° turn (a corner, not a contact), at constant or slowing pen speed."""
    n = 301
    u = np.linspace(-1, 1, n)
    if times_profile == "constant":
        t = np.linspace(0, 1, n)
    else:  # slows to a near stop at the corner
        t = np.cumsum(np.concatenate([[0], 0.001 + 0.05 * np.exp(-((u[1:] / 0.05) ** 2))]))
    v = np.stack([u, 3.0 * np.abs(u)], -1)
    half = np.arctan(3.0)  # each arc leaves the ground at 71.6°: a turn of 143° between
    r = 0.5 / np.sin(half)
    f = np.linspace(0.0, 1.0, n // 2 + 1)
    phi = np.pi / 2 + half - 2 * half * f
    arc = np.stack([0.5 + r * np.cos(phi), r * (np.sin(phi) - np.cos(half))], -1)
    hops = np.concatenate([arc, arc[1:] + np.array([1.0, 0.0])])
    return Stroke(hops, times=t), Stroke(v, times=t)


def test_contacts_come_from_geometry_whatever_the_pen_speed() -> None:
    found = {}
    for profile in ("constant", "slowing"):
        hops, v = _corner_strokes(profile)
        sp = detect_singular_points(hops)
        assert len(sp) == 1, profile
        assert_allclose(sp[0].position, [1.0, 0.0], atol=0.02)
        assert sp[0].turn_deg > 110
        found[profile] = sp[0]
        # Straight flanks: a corner of a letter, not two hops meeting on the ground.
        assert detect_singular_points(v) == ()
    # The dwell is measured, for timing only: the pen lingered where it slowed.
    assert found["slowing"].dwell > 3 * found["constant"].dwell  # type: ignore[operator]
    # Without times only geometry speaks, and it says the same.
    hops, _ = _corner_strokes("constant")
    assert len(detect_singular_points(Stroke(hops.points))) == 1


def test_a_rest_at_the_contact_is_measured_as_dwell() -> None:
    pts, t = cycloid_bounce(1, n=401)
    base = detect_singular_points(Stroke(pts, times=t))[0]
    pause = 0.4
    reps = np.ones(len(pts), dtype=int)
    reps[200] = 11  # the pen rests on the cusp sample
    t2 = np.repeat(t, reps).astype(float)
    t2[201:] += np.linspace(0, pause, 10).tolist() + [pause] * (len(t2) - 211)
    rested = Stroke(np.repeat(pts, reps, axis=0), times=t2)
    assert rested.dwell[200] == pytest.approx(pause)
    got = detect_singular_points(rested)[0]
    assert got.index == base.index
    assert got.dwell == pytest.approx(base.dwell + pause, rel=1e-9)


@pytest.mark.parametrize("scale", [1e-3, 1.0, 1e4])
def test_scale_does_not_matter(scale: float) -> None:
    pts, t = cycloid_bounce(3)
    ref = detect_singular_points(Stroke(pts, times=t))
    got = detect_singular_points(Stroke(pts * scale, times=t))
    assert [p.index for p in got] == [p.index for p in ref]
    assert_allclose([p.turn_deg for p in got], [p.turn_deg for p in ref], rtol=1e-6)


def test_ends_are_not_singular() -> None:
    # A stroke that starts and ends with hooks (as pens do when they land and lift).
    u = np.linspace(0, 1, 400)
    pts = np.stack([6 * u, 0.5 * np.sin(2 * np.pi * u)], -1)
    hook = np.array([[0.05, 0.05], [0.02, 0.0]])
    pts = np.concatenate([hook[::-1] + pts[0], pts, pts[-1] - hook])
    assert detect_singular_points(Stroke(pts)) == ()


def test_clock() -> None:
    s = Stroke([[0, 0], [1, 0], [1, 0], [2, 0]], times=[0.0, 1.0, 2.0, 3.0])
    # The rest at x = 1 (from 1 s to 2 s) is counted before leaving the sample.
    assert_allclose(
        clock(s, np.array([0.0, 0.25, 0.5, 0.75, 1.0])), [0, 0.5 / 3, 2 / 3, 2.5 / 3, 1]
    )
    assert_allclose(clock(s, np.array([0.3]), use_times=False), [0.3])
    assert_allclose(clock(Stroke([[0, 0], [1, 0]]), np.array([0.4])), [0.4])


def test_params_round_trip() -> None:
    d = SingularParams().to_dict()
    assert set(d) >= {"smoothing", "window", "min_turn_deg", "flank_ratio", "end_margin"}
    assert all(isinstance(v, float) for v in d.values())
    strict = SingularParams(min_turn_deg=179.9)
    assert detect_singular_points(make(cycloid_bounce(2), "noise"), strict) == ()


def test_jitter_is_measured_whatever_the_sampling() -> None:
    """ε of isotropic Gaussian jitter within 10 %, on a curve, at even or random sampling;
    a clean curve sampled at random has none; pixel coordinates have at least 1/√12."""
    rng = np.random.default_rng(3)
    for tau in (np.linspace(0, 1, 3000), np.sort(rng.uniform(0, 1, 3000))):
        clean = np.stack([10 * tau, np.sin(2 * np.pi * tau)], -1)
        assert jitter(clean) < 1e-3
        noisy = clean + rng.normal(scale=0.01, size=clean.shape)
        assert jitter(noisy) == pytest.approx(0.01, rel=0.1)
    tau = np.linspace(0, 1, 400)
    pixels = np.round(np.stack([300 * tau, 40 * np.sin(np.pi * tau)], -1))
    assert jitter(pixels) >= 1 / np.sqrt(12) - 1e-12
    assert jitter(pixels + 0.25) == jitter(pixels)  # the grid may be offset
