"""Classification of space-time curves and the synthesise() entry point."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.bounce import BouncingDloa
from space_time_sketch.stc_core.dloa.classify import (
    MODES,
    Classification,
    ComposedDloa,
    LoopParams,
    classify,
    find_loops,
    pieces,
    roll_parameters,
    synthesise,
)
from space_time_sketch.stc_core.dloa.keyframed import KeyframedDloa
from space_time_sketch.stc_core.dloa.path import PathFollowingDloa
from space_time_sketch.stc_core.dloa.roll import RollingDloa
from space_time_sketch.stc_core.dloa.singular_points import SingularParams
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.strokes.stroke import Stroke
from test_dloa_strokes import (
    VARIANTS,
    cycloid_bounce,
    make,
    omniglot_strokes,
    s_curve,
    slope_jump,
    trochoid_loop,
)

CASES = [
    ("bounce-1", cycloid_bounce(1), "bounce", 1),
    ("bounce-3", cycloid_bounce(3), "bounce", 3),
    ("roll-1", trochoid_loop(), "roll", 0),
    ("roll-2", trochoid_loop(n=900, loops=2), "roll", 0),
    ("path", s_curve(), "path", 0),
]
SG = np.linspace(0, 1, 17)
TG = np.linspace(0, 1, 60)


@pytest.mark.parametrize(("name", "raw", "kind", "n_singular"), CASES, ids=[c[0] for c in CASES])
@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("times", [True, False], ids=["timed", "untimed"])
def test_synthetic_kinds_survive_raw_input(name, raw, kind, n_singular, variant, times) -> None:  # type: ignore[no-untyped-def]
    for seed in range(2):
        s = make(raw, variant, seed, times=times)
        c = classify(s)
        assert c.kind == kind, (name, variant, seed, c.reason)
        if kind == "bounce":
            assert len(c.singular_points) == n_singular
        if kind == "roll":
            assert len(c.loops) >= 1
        d, c2 = synthesise(s, body_length=0.1 * s.length)
        assert c2.kind == kind
        x = d.evaluate(SG, TG)
        assert np.all(np.isfinite(x))


def test_kinds_build_the_matching_dloa() -> None:
    types = {"path": PathFollowingDloa, "bounce": BouncingDloa, "roll": RollingDloa}
    for _, raw, kind, _ in CASES:
        d, _ = synthesise(make(raw))
        assert isinstance(d, types[kind])


@pytest.mark.parametrize("mode", [m for m in MODES if m != "auto"])
@pytest.mark.parametrize(("name", "raw", "kind", "n_singular"), CASES, ids=[c[0] for c in CASES])
def test_mode_override_always_wins(mode, name, raw, kind, n_singular) -> None:  # type: ignore[no-untyped-def]
    s = make(raw, "noise")
    c = classify(s, mode=mode)
    assert c.kind == mode
    assert c.mode == mode
    assert "override" in c.reason
    if mode == "roll" and not c.loops:
        with pytest.raises(DloaError, match="needs a self-intersection loop"):
            synthesise(s, mode=mode)
        return
    d, c2 = synthesise(s, mode=mode)
    assert c2.kind == mode
    assert np.all(np.isfinite(d.evaluate(SG, TG)))


def test_keys_mode_is_the_stroke_as_a_static_line() -> None:
    s = make(s_curve())
    d, _ = synthesise(s, mode="keys")
    assert isinstance(d, KeyframedDloa)
    x = d.evaluate(SG, [0.0, 0.5, 1.0])
    assert_allclose(x[0], x[2], atol=1e-12)
    assert_allclose(x[0, [0, -1]], s.points[[0, -1]], atol=1e-9)


def test_to_dict_is_plain_json() -> None:
    c = classify(make(cycloid_bounce(2), "all"))
    d = c.to_dict()
    back = json.loads(json.dumps(d))
    assert back == d
    assert back["kind"] == "bounce"
    assert len(back["singular_points"]) == 2
    sp = back["singular_points"][0]
    assert set(sp) >= {"u", "position", "dwell", "turn_deg"}
    assert back["thresholds"]["singular.min_turn_deg"] == pytest.approx(
        SingularParams().min_turn_deg
    )
    assert "loop.min_arc" in back["thresholds"]
    roll = classify(make(trochoid_loop())).to_dict()
    assert roll["loops"][0]["u"][0] < roll["loops"][0]["u"][1]
    assert roll["intersections"]["count"] >= 1


def test_classification_is_frozen() -> None:
    c = classify(make(s_curve()))
    assert isinstance(c, Classification)
    with pytest.raises(AttributeError):
        c.kind = "roll"  # type: ignore[misc]
    with pytest.raises(TypeError):
        c.thresholds["x"] = 1.0  # type: ignore[index]


def test_thin_retrace_is_not_a_loop() -> None:
    # Down and back up the same line with a tiny sideways offset: crosses, encloses ~nothing.
    y = np.linspace(1, 0, 200)
    down = np.stack([0.002 * np.sin(40 * y), y], -1)
    up = np.stack([-0.002 * np.sin(40 * y[::-1]) + 0.001, y[::-1]], -1)
    s = Stroke(np.concatenate([down, up[1:]]))
    c = classify(s)
    assert c.intersections  # it does cross itself
    assert c.loops == ()
    assert find_loops(s, c.intersections, LoopParams(min_roundness=0.0))  # only roundness says no


def test_roll_parameters_use_contacts_around_the_loop() -> None:
    # A hop, a tall arch with a loop at its top, a hop: cusps at both junctions.
    th = np.linspace(0, 2 * np.pi, 300)
    hop = np.stack([th - np.sin(th), 1 - np.cos(th)], -1)
    arch = 1.5 * np.stack(
        [th - np.sin(th) + 1.5 * (1 - np.cos(th)) * np.sin(th), 5 * (1 - np.cos(th))], -1
    )
    pts = np.concatenate([hop, arch[1:] + hop[-1], hop[1:] + hop[-1] + arch[-1]])
    s = Stroke(pts, times=np.arange(len(pts)) / 100)
    c = classify(s)
    assert c.kind == "roll"
    assert len(c.singular_points) == 2
    arc = s.parameters("arc_length")
    assert_allclose([p.u for p in c.singular_points], arc[[299, 598]], atol=0.01)
    u0, u1, u2, u3 = roll_parameters(c)
    assert (u0, u3) == (c.singular_points[0].u, c.singular_points[1].u)
    assert u0 < u1 < u2 < u3


def test_loop_closing_at_the_stroke_end_still_rolls() -> None:
    # An "o" drawn from the top: the last sample lands on the first segment.
    a = np.linspace(0, 2 * np.pi, 200)
    pts = np.stack([np.sin(a), np.cos(a)], -1)
    pts[-1] = [0.005, 1.0]
    s = Stroke(pts, times=a)
    c = classify(s)
    assert c.kind == "roll"
    u = roll_parameters(c)
    assert 0.0 <= u[0] < u[1] < u[2] < u[3] <= 1.0
    d, _ = synthesise(s)
    assert np.all(np.isfinite(d.evaluate(SG, TG)))


@pytest.mark.parametrize("name", ["path", "bounce", "roll"])
def test_bundled_examples_classify_as_their_name(name: str) -> None:
    sf = read_stroke_file(package_data_path("strokes", f"{name}.json"))
    (rec,) = sf.strokes
    s = rec.stroke
    assert 200 <= s.n_points <= 600
    assert s.times is not None
    d, c = synthesise(s, body_length=1.0)
    assert c.kind == name
    assert np.all(np.isfinite(d.evaluate(SG, TG)))
    if name == "path":
        assert 5.5 < s.length < 7.5
    if name == "bounce":
        assert len(c.singular_points) == 2  # three hops
        assert all(p.slow_ratio is not None and p.slow_ratio > 3 for p in c.singular_points)
    if name == "roll":
        assert len(c.loops) == 1


def _abs_turning_deg(p: np.ndarray, n: int = 21) -> float:
    """Total absolute turning of the stroke seen as n - 1 equal-arc chords."""
    seg = np.hypot(*np.diff(p, axis=0).T)
    cum = np.concatenate([[0], np.cumsum(seg)])
    x = np.linspace(0, cum[-1], n)
    q = np.stack([np.interp(x, cum, p[:, 0]), np.interp(x, cum, p[:, 1])], -1)
    a = np.arctan2(*np.diff(q, axis=0).T[::-1])
    return float(np.degrees(np.abs(np.angle(np.exp(1j * np.diff(a)))).sum()))


C1_SCALES = (1.0, 1e-1, 1e-2, 1e-3)
"""Step sizes of the C1 check, as multiples of 1e-4 of the flight's duration."""


def assert_c1_in_flight(d: object, ta: float, tb: float, length: float, label: str) -> None:
    """No kink at mid-flight: the slope jump is below 1e-6 of the flight's speed scale.

    Steps are a fraction of the flight's duration, so a brief flight (large x'') is
    checked as tightly as a long one. The curvature-free jump 2J(h) - J(2h) of
    :func:`slope_jump` assumes x'' continuous over [tm - 2h, tm + 2h]; a C1 flight may
    have x'' jump nearby (the tracked point is read on the key line with a C1, not C2,
    cubic, so x'' jumps where s*(t) crosses a vertex), and a stencil straddling that
    point reads about h·Δx'', not 0. So the jump is taken at shrinking steps and the
    smallest kept: a kink k at tm reads k at every step, a jump of x'' beside tm leaves
    the steps whose stencil does not straddle it (and reads ∝ h on those that do).
    """
    tm, h = 0.5 * (ta + tb), 1e-4 * (tb - ta)
    x = d.evaluate(SG, [tm, tm + h])  # type: ignore[attr-defined]
    speed = max(float(np.max(np.abs(x[1] - x[0]))) / h, length / (tb - ta))
    jump = min(slope_jump(d, SG, tm, f * h) for f in C1_SCALES)
    assert jump < 1e-6 * speed, (label, ta, tb, jump, speed)


class _CurvatureStep:
    """x(s, t) = (t - tc)² for t > tc, else 0, on every s: C1 in t, x'' jumps by 2 at tc."""

    def __init__(self, tc: float) -> None:
        self.tc = tc

    def evaluate(self, s: np.ndarray, t: list[float]) -> np.ndarray:
        d = np.maximum(np.asarray(t, dtype=float) - self.tc, 0.0)
        return np.broadcast_to((d**2)[:, None, None], (len(t), np.size(s), 2)).copy()


def test_c1_check_passes_a_jump_of_curvature_beside_mid_flight() -> None:
    """A C1 flight whose x'' jumps just beside mid-flight (where Omniglot 0417_12#0's tracked
    point crosses the key line's vertex s = 0.25, 0.76 steps before mid-flight) is C1: the
    check passes it, at any distance of the jump, though one step alone reads ~h·Δx''."""
    ta, tb = 0.0, 1.0
    h = 1e-4 * (tb - ta)
    for off in (-0.76, -1e-3, 1e-6, 0.5, 1.9):
        f = _CurvatureStep(0.5 + off * h)
        assert_c1_in_flight(f, ta, tb, 1.0, f"x'' jump {off} steps from mid-flight")
    # One step alone: the jump of x'' 0.76 steps away reads ~h·Δx'' = 2e-4 > 1e-6.
    assert slope_jump(_CurvatureStep(0.5 - 0.76 * h), SG, 0.5, h) > 1e-6


def test_c1_check_sees_a_kink_at_takeoff() -> None:
    """The check above fails where the bounce is only C0: at a takeoff."""
    s = make(cycloid_bounce(2))
    d, _ = synthesise(s, body_length=0.1 * s.length)
    assert isinstance(d, BouncingDloa)
    hop = d.hops[1]
    with pytest.raises(AssertionError):
        assert_c1_in_flight(
            d, hop.t_takeoff - (hop.t_landing - hop.t_takeoff), hop.t_landing, s.length, ""
        )
    assert_c1_in_flight(d, hop.t_takeoff, hop.t_landing, s.length, "")


def test_smooth_omniglot_strokes_are_not_bounces_and_all_synthesise() -> None:
    """Smooth: no self-intersection and total absolute turning below 150°."""
    kinds: dict[str, int] = {}
    n_smooth = n_flights = 0
    for s in omniglot_strokes():
        c = classify(s)
        kinds[c.kind] = kinds.get(c.kind, 0) + 1
        if not c.intersections and _abs_turning_deg(s.points) < 150.0:
            n_smooth += 1
            assert c.kind != "bounce", (s.label, c.to_dict()["singular_points"])
        d, _ = synthesise(s)
        assert np.all(np.isfinite(d.evaluate(SG, np.linspace(0, 1, 12)))), s.label
        if isinstance(d, BouncingDloa):  # C1 in t inside every flight
            for hop in d.hops:
                n_flights += 1
                assert_c1_in_flight(d, hop.t_takeoff, hop.t_landing, s.length, s.label)
    assert n_smooth > 100
    assert n_flights > 100
    assert set(kinds) == {"path", "bounce", "roll"}  # real strokes give all three


def test_bad_mode_and_parameterisation() -> None:
    s = make(s_curve())
    with pytest.raises(DloaError, match="unknown mode 'jump'"):
        classify(s, mode="jump")
    with pytest.raises(DloaError, match="unknown mode"):
        synthesise(s, mode="jump")
    with pytest.raises(DloaError, match="unknown parameterisation"):
        synthesise(s, parameterisation="speed")  # type: ignore[arg-type]
    with pytest.raises(DloaError, match="not both"):
        synthesise(s, b=0.2, body_length=1.0)


def _chord_turning_deg(d: object, n: int = 2001) -> float:
    """Total rotation of the body line's chord (s = 0 to s = 1) from t = 0 to t = 1."""
    t = np.linspace(0, 1, n)
    x = d.evaluate(np.array([0.0, 1.0]), t)  # type: ignore[attr-defined]
    v = x[:, 1] - x[:, 0]
    a = np.unwrap(np.arctan2(v[:, 1], v[:, 0]))
    return float(np.degrees(abs(a[-1] - a[0])))


def test_every_loop_rolls() -> None:
    """Each loop of a trochoid adds one whole turn of the body (within 30°)."""
    turns = []
    for loops in (1, 2, 3):
        s = make(trochoid_loop(n=600 * loops, loops=loops))
        d, c = synthesise(s, b=0.1)
        assert c.kind == "roll"
        assert len(c.loops) == loops
        turns.append(_chord_turning_deg(d))
    assert_allclose(np.diff(turns), 360.0, atol=30.0)


def _hop_roll_hop() -> Stroke:
    th = np.linspace(0, 2 * np.pi, 300)
    hop = np.stack([th - np.sin(th), 1 - np.cos(th)], -1)
    arch = 1.5 * np.stack(
        [th - np.sin(th) + 1.5 * (1 - np.cos(th)) * np.sin(th), 5 * (1 - np.cos(th))], -1
    )
    pts = np.concatenate([hop, arch[1:] + hop[-1], hop[1:] + hop[-1] + arch[-1]])
    return Stroke(pts, times=np.arange(len(pts)) / 100)


def test_hop_roll_hop_is_played_in_order_along_the_stroke() -> None:
    s = _hop_roll_hop()
    d, c = synthesise(s, b=0.05)
    assert [p.kind for p in pieces(c)] == ["bounce", "roll", "bounce"]
    assert isinstance(d, ComposedDloa)
    foot = d.evaluate(np.array([0.0]), np.array([0.0, 1.0]))[:, 0]
    # The motion starts on the first hop's takeoff and ends on the last hop's landing.
    assert_allclose(foot, s.points[[0, -1]], atol=1e-9 * s.length)
    # While the pen is at each contact the foot is on it (the ground phases).
    for p, mid in zip(c.singular_points, (1, 3), strict=True):
        lo, hi = d.bounds[mid], d.bounds[mid + 1]
        x = d.evaluate(np.array([0.0]), np.linspace(lo, hi, 5))[:, 0]
        assert_allclose(x, np.tile(p.position, (5, 1)), atol=0.02 * s.length)
    # The roll in the middle turns the body by a whole turn; the hops do not.
    roll = d.parts[2]
    assert isinstance(roll, RollingDloa)
    assert _chord_turning_deg(roll) > 300.0
    # No jump where one part hands over to the next.
    for tb in d.bounds[1:-1]:
        x = d.evaluate(SG, [tb - 1e-9, tb + 1e-9])
        assert np.max(np.abs(x[1] - x[0])) < 1e-3 * s.length
