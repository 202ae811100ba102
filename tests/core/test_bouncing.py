"""Bouncing DLOA (paper §4.2, eq. 7): keys at contacts, timing, trajectory, correction."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.bounce import (
    BouncingDloa,
    bouncing,
    off_ground_angle,
    tracked_point,
)
from space_time_sketch.stc_core.dloa.singular_points import detect_singular_points
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.strokes.stroke import Stroke
from test_dloa_strokes import cycloid_bounce, make


def _bounce(
    k: int = 2, variant: str = "clean", times: bool = True, b: float = 0.12
) -> tuple[BouncingDloa, Stroke]:
    s = make(cycloid_bounce(k), variant, seed=1, times=times)
    sp = detect_singular_points(s)
    assert len(sp) == k
    return bouncing(s, [p.u for p in sp], b=b), s


@pytest.mark.parametrize(
    ("k", "variant", "times"), [(1, "clean", True), (2, "all", True), (3, "noise", False)]
)
def test_structure_and_foot_on_contacts(k: int, variant: str, times: bool) -> None:
    d, s = _bounce(k, variant, times)
    assert len(d.hops) == k + 1
    kt = d.intermediate.key_times
    assert np.all(np.diff(kt) > 0)
    assert kt[0] >= 0
    assert kt[-1] <= 1
    # At every key time the foot (s = 0) is on its contact.
    foot = d.evaluate(np.array([0.0]), kt)[:, 0]
    want = np.repeat(d.contacts, 2, axis=0)[1:-1]
    assert_allclose(foot, want, atol=1e-9 * s.length)
    # On the ground the foot stays pinned.
    for h0, h1, c in zip(d.hops[:-1], d.hops[1:], d.contacts[1:-1], strict=True):
        tg = np.linspace(h0.t_landing, h1.t_takeoff, 9)
        assert_allclose(
            d.evaluate(np.array([0.0]), tg)[:, 0], np.broadcast_to(c, (9, 2)), atol=1e-9
        )


def test_key_lines_are_windows_of_the_stroke() -> None:
    d, s = _bounce(2)
    c = s.curve("arc_length")
    beta = min(0.12, 0.5 * min(h.u_landing - h.u_takeoff for h in d.hops))
    sl = d.intermediate.s_grid
    for k, h in enumerate(d.hops):
        assert_allclose(
            d.intermediate.key_points[2 * k], c.evaluate(h.u_takeoff + beta * sl), atol=1e-12
        )
        assert_allclose(
            d.intermediate.key_points[2 * k + 1], c.evaluate(h.u_landing - beta * sl), atol=1e-12
        )


def test_tracked_point_passes_through_the_apex() -> None:
    d, s = _bounce(2)
    c = s.curve("arc_length")
    for h in d.hops:
        tm = 0.5 * (h.t_takeoff + h.t_landing)
        s_star, traj = d.tracking(np.array([tm]))
        assert_allclose(traj[0], c.evaluate(0.5 * (h.u_takeoff + h.u_landing)), atol=1e-12)
        assert_allclose(d.evaluate_at(s_star[0], tm), traj[0], atol=1e-9)
        assert s_star[0] == pytest.approx(0.5 * (h.s_takeoff + h.s_landing))


def test_c1_in_flight_and_continuous_at_contacts() -> None:
    d, s = _bounce(2)
    sg = np.linspace(0, 1, 17)
    h = 1e-6
    for hop in d.hops:
        for tt in np.linspace(hop.t_takeoff, hop.t_landing, 7)[1:-1]:
            x = d.evaluate(sg, [tt - h, tt, tt + h])
            left, right = (x[1] - x[0]) / h, (x[2] - x[1]) / h
            speed = np.max(np.abs(right))
            assert np.max(np.abs(right - left)) < 1e-3 * max(speed, 1.0)
    # C0 everywhere: no jump at takeoff or landing.
    for tk in d.intermediate.key_times[1:-1]:
        x = d.evaluate(sg, [tk - 1e-9, tk + 1e-9])
        assert np.max(np.abs(x[1] - x[0])) < 1e-6 * s.length


def test_finite_and_views_agree() -> None:
    d, _ = _bounce(3, "all")
    t = np.linspace(-0.1, 1.1, 240)
    sg = np.linspace(0, 1, 33)
    grid = d.evaluate(sg, t)
    assert np.all(np.isfinite(grid))
    assert_allclose(d.evaluate_at(sg[None, :], t[:, None]), grid, atol=1e-12)
    assert_allclose(d.polar(t, 32).points(), grid, atol=1e-9)
    p8 = d.polar(t, 8)
    assert_allclose(p8.points(), d.evaluate(np.linspace(0, 1, 9), t), atol=1e-9)


def test_resting_longer_at_a_contact_keeps_the_line_longer_on_the_ground() -> None:
    pts, t = cycloid_bounce(1, n=401)
    base = bouncing(Stroke(pts, times=t), [0.5], b=0.1)
    reps = np.ones(len(pts), dtype=int)
    reps[200] = 21
    t2 = np.repeat(t, reps).astype(float)
    t2[201:221] += np.linspace(0.03, 0.6, 20)
    t2[221:] += 0.6
    rested = bouncing(Stroke(np.repeat(pts, reps, axis=0), times=t2), [0.5], b=0.1)

    def ground(d: BouncingDloa) -> float:
        return d.hops[1].t_takeoff - d.hops[0].t_landing

    assert ground(rested) > ground(base) + 0.2
    # Without times the ground phase comes from arc length alone.
    geo = bouncing(Stroke(pts), [0.5], b=0.1)
    assert ground(geo) == pytest.approx(0.04, rel=1e-9)


@pytest.mark.parametrize(
    ("angle", "s_star"), [(0.0, 0.0), (30.0, 0.0), (45.0, 0.125), (60.0, 0.25), (90.0, 0.5)]
)
def test_tracked_point_from_off_ground_angle(angle: float, s_star: float) -> None:
    assert tracked_point(angle, 30.0) == pytest.approx(s_star)
    a = np.deg2rad(angle)
    line = np.array([[0.0, 0.0], [np.cos(a), np.sin(a)]])
    assert off_ground_angle(line, np.array([2.0, 0.0])) == pytest.approx(angle, abs=1e-9)
    assert off_ground_angle(line[::-1], np.array([-1.0, 0.0])) == pytest.approx(angle, abs=1e-9)


def test_steep_takeoff_tracks_the_middle() -> None:
    # Tall narrow hops: lines leave the ground steeply, so s* moves up the line.
    pts, t = cycloid_bounce(1, hop=0.5, height=3.0)
    d = bouncing(Stroke(pts, times=t), [0.5], b=0.05)
    assert all(h.s_takeoff > 0.2 for h in d.hops)
    flat, tf = cycloid_bounce(1, hop=6.0, height=0.3)
    d2 = bouncing(Stroke(flat, times=tf), [0.5], b=0.05)
    assert all(h.s_takeoff == 0.0 for h in d2.hops)


def test_no_contact_is_a_single_hop() -> None:
    pts, t = cycloid_bounce(0)
    d = bouncing(Stroke(pts, times=t), [], b=0.2)
    assert len(d.hops) == 1
    assert np.all(np.isfinite(d.evaluate(np.linspace(0, 1, 5), np.linspace(0, 1, 11))))


@pytest.mark.parametrize(
    ("contacts", "b", "match"),
    [
        ([0.0], 0.1, "strictly inside"),
        ([1.2], 0.1, "strictly inside"),
        ([0.4, 0.4], 0.1, "distinct"),
        ([0.5], 0.0, r"b must be in \(0, 1\]"),
        ([0.5], 1.5, r"b must be in \(0, 1\]"),
        ([np.nan], 0.1, "non-finite"),
    ],
)
def test_bad_input(contacts: list[float], b: float, match: str) -> None:
    pts, t = cycloid_bounce(1)
    with pytest.raises(DloaError, match=match):
        bouncing(Stroke(pts, times=t), contacts, b=b)
