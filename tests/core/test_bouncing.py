"""Bouncing DLOA (paper §4.2, eq. 7): keys at contacts, timing, trajectory, correction."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.bounce import (
    BouncingDloa,
    bouncing,
    off_ground_angle,
    smooth_point_on_lines,
    tracked_point,
)
from space_time_sketch.stc_core.dloa.classify import synthesise
from space_time_sketch.stc_core.dloa.singular_points import detect_singular_points
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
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


@pytest.mark.parametrize("param", ["arc_length", "uniform", "time"])
def test_key_lines_are_windows_of_the_stroke(param: str) -> None:
    """Keys are c_p(p_c ± β s) in the chosen parameter p, β = min(b, half the shortest hop)."""
    s = make(cycloid_bounce(2), "clean", seed=1)
    sp = detect_singular_points(s)
    d = bouncing(s, [p.u for p in sp], b=0.12, parameterisation=param)  # type: ignore[arg-type]
    c = s.curve(param)  # type: ignore[arg-type]
    arc, par = s.parameters("arc_length"), c.u
    pu = [(np.interp(h.u_takeoff, arc, par), np.interp(h.u_landing, arc, par)) for h in d.hops]
    beta = min(0.12, 0.5 * min(b - a for a, b in pu))
    sl = d.intermediate.s_grid
    for k, (pa, pb) in enumerate(pu):
        assert_allclose(d.intermediate.key_points[2 * k], c.evaluate(pa + beta * sl), atol=1e-12)
        assert_allclose(
            d.intermediate.key_points[2 * k + 1], c.evaluate(pb - beta * sl), atol=1e-12
        )


def test_tracked_point_passes_through_the_apex() -> None:
    d, s = _bounce(2)
    c = s.curve()  # the curve the keys are read on; hops are arc fractions of the samples
    arc = s.parameters("arc_length")
    for h in d.hops:
        tm = 0.5 * (h.t_takeoff + h.t_landing)
        s_star, traj = d.tracking(np.array([tm]))
        apex = c.evaluate(np.interp(0.5 * (h.u_takeoff + h.u_landing), arc, c.u))
        assert_allclose(traj[0], apex, atol=1e-12)
        # The tracked point of the corrected line (read C1 in s) is on T; the polyline
        # between grid points is within a fraction of a segment of it.
        line = d.evaluate(d.intermediate.s_grid, [tm])
        assert_allclose(smooth_point_on_lines(line, s_star)[0], traj[0], atol=1e-9)
        seg = float(np.hypot(*np.diff(line[0], axis=0).T).max())
        assert np.hypot(*(d.evaluate_at(s_star[0], tm) - traj[0])) < 0.25 * seg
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
    # Arc-length keys: the angle is the hop's shape, not how fast the pen left the cusp.
    d = bouncing(Stroke(pts, times=t), [0.5], b=0.05, parameterisation="arc_length")
    assert all(h.s_takeoff > 0.2 for h in d.hops)
    flat, tf = cycloid_bounce(1, hop=6.0, height=0.3)
    d2 = bouncing(Stroke(flat, times=tf), [0.5], b=0.05, parameterisation="arc_length")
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


def _key_arc_lengths(d: BouncingDloa) -> np.ndarray:
    k = d.intermediate.key_points
    return np.asarray(np.hypot(*np.diff(k, axis=1).transpose(2, 0, 1)).sum(axis=1))


def _two_hops_second_drawn_twice_as_fast() -> Stroke:
    """Two equal parabolic hops at constant pen speed; the second has half the samples."""

    def hop(n: int, x0: float) -> np.ndarray:
        # Samples at even arc length along y = 1 - x², x in [-1, 1].
        xs = np.linspace(-1, 1, 4001)
        p = np.stack([xs, 1 - xs**2], -1)
        cum = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        at = np.linspace(0, cum[-1], n)
        return np.stack([np.interp(at, cum, p[:, 0]) + x0, np.interp(at, cum, p[:, 1])], -1)

    pts = np.concatenate([hop(401, 0.0), hop(201, 2.0)[1:]])
    return Stroke(pts, times=np.arange(len(pts)) / 100.0)


def test_bounce_keys_follow_the_stroke_parameterisation() -> None:
    """Uniform parameterisation: keys cover equal sample counts, so their lengths follow the
    pen speed (the second hop, drawn twice as fast, has keys twice as long); arc length:
    every key has the same length."""
    s = _two_hops_second_drawn_twice_as_fast()
    u_contact = float(s.parameters("arc_length")[400])
    uni = _key_arc_lengths(bouncing(s, [u_contact], b=0.1, parameterisation="uniform"))
    arc = _key_arc_lengths(bouncing(s, [u_contact], b=0.1, parameterisation="arc_length"))
    # Keys: takeoff/landing of hop 1, then of hop 2. At the stroke's ends the speeds are
    # 1 and 2; at the contact the speed estimate blends them over a few sampling periods.
    assert uni[3] / uni[0] == pytest.approx(2.0, rel=0.02)
    assert uni[2] / uni[1] == pytest.approx(2.0, rel=0.1)
    assert_allclose(arc, arc[0], rtol=1e-3)
    assert_allclose(arc[0], 0.1 * s.length, rtol=0.02)


def test_bundled_bounce_squashes_and_stretches_with_drawing_speed() -> None:
    s = read_stroke_file(package_data_path("strokes", "bounce.json")).strokes[0].stroke
    ratio = {}
    for p in ("uniform", "arc_length"):
        d, c = synthesise(s, parameterisation=p)  # type: ignore[arg-type]
        assert isinstance(d, BouncingDloa), c.reason
        lengths = _key_arc_lengths(d)
        ratio[p] = lengths.max() / lengths.min()
    assert ratio["uniform"] > 1.5
    assert ratio["arc_length"] < 1.1
