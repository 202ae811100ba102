"""Refinement layers (paper §5): key blending (eq. 8), waves, twist cans, looped secondary keys."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.keyframed import KeyframedDloa
from space_time_sketch.stc_core.dloa.polar import PolarLines, polar_integrate, resample_line
from space_time_sketch.stc_core.errors import ShotError
from space_time_sketch.stc_core.shot.keys import Keyframe, KeyLayer, SketchedKey
from space_time_sketch.stc_core.shot.model import LayeredDloa
from space_time_sketch.stc_core.shot.secondary import LoopedDloa, SecondaryLine
from space_time_sketch.stc_core.shot.twist import TwistCan, TwistLayer
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

N = 48  # segments of the layered lines
H = 1e-7  # central-difference step in t


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _arc(bend: float, n: int = 30, length: float = 2.0, root=(0.0, 0.0)) -> np.ndarray:
    """A circular arc of total turning ``bend`` radians starting along +y."""
    s = np.linspace(0.0, 1.0, n)
    ang = np.pi / 2 + bend * s
    step = np.stack([np.cos(ang), np.sin(ang)], -1) * length / (n - 1)
    return np.asarray(root) + np.concatenate([[[0.0, 0.0]], np.cumsum(step[:-1], 0)])


def _moving_base() -> KeyframedDloa:
    """A C1 keyframed base that bends one way, then the other, and moves its root."""
    return KeyframedDloa(
        [0.0, 0.45, 1.0], [_arc(0.8), _arc(-0.6, root=(1.0, 0.2)), _arc(1.2, root=(2.0, 0.0))]
    )


def _key_stroke(seed: int) -> Stroke:
    r = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 25)
    c = r.normal(size=4)
    pts = np.stack([0.5 + c[0] * 0.3 * s + 0.4 * np.sin(3 * s + c[1]), 2.0 * s + c[2] * 0.2], -1)
    return Stroke(pts + c[3])


def _points(d: LayeredDloa, t) -> np.ndarray:
    return d.lines(np.atleast_1d(np.asarray(t, dtype=float)))


# -- over-sketched keys ---------------------------------------------------------------------------
KEY_CASES = [
    # (key time, explicit interval or None, seed)
    (0.5, None, 1),
    (0.3, (0.1, 0.7), 2),
    (0.8, None, 3),
    (0.15, (0.0, 0.4), 4),
]


@pytest.mark.parametrize(("tk", "interval", "seed"), KEY_CASES)
def test_blend_reaches_key_exactly_at_tk(tk, interval, seed):
    key = _key_stroke(seed)
    d = LayeredDloa(_moving_base(), (KeyLayer((SketchedKey(key, tk, interval),)),), N)
    assert_allclose(_points(d, tk)[0], resample_line(key.points, N + 1), atol=1e-12)


@pytest.mark.parametrize(("tk", "interval", "seed"), KEY_CASES)
def test_blend_is_base_outside_its_interval(tk, interval, seed):
    layer = KeyLayer((SketchedKey(_key_stroke(seed), tk, interval),))
    lo, hi = layer.intervals()[0]
    base = _moving_base()
    d = LayeredDloa(base, (layer,), N)
    t = np.concatenate([np.linspace(0.0, lo, 7), np.linspace(hi, 1.0, 7)])
    p = base.polar(t, N)
    assert_allclose(_points(d, t), polar_integrate(p.theta, p.lengths, p.root), atol=1e-12)


@pytest.mark.parametrize(("tk", "interval", "seed"), KEY_CASES)
def test_blend_is_c1_at_the_interval_ends(tk, interval, seed):
    """Central differences at lo and hi: value and velocity equal the base's (ω = ω' = 0)."""
    layer = KeyLayer((SketchedKey(_key_stroke(seed), tk, interval),))
    lo, hi = layer.intervals()[0]
    base = _moving_base()
    bare = LayeredDloa(base, (), N)
    d = LayeredDloa(base, (layer,), N)
    for end in (lo, hi):
        if not H <= end <= 1.0 - H:
            continue  # time is clamped there: the line holds its pose
        t = np.array([end - H, end, end + H])
        x, x0 = _points(d, t), _points(bare, t)
        vel = (x[2] - x[0]) / (2 * H)
        vel0 = (x0[2] - x0[0]) / (2 * H)
        left, right = (x[1] - x[0]) / H, (x[2] - x[1]) / H
        assert_allclose(x[1], x0[1], atol=1e-12)
        assert_allclose(vel, vel0, atol=1e-3)
        # A kink (linear weight) would make these differ by |key - base| / (t_k - lo) ~ 1.
        assert_allclose(left, right, atol=1e-3)


def test_smoothstep_blend_differs_from_linear_ramp():
    """The C1 check above is sharp: inside the interval the one-sided slopes at lo differ by
    less than for a linear weight, whose kink would show as an O(1) jump."""
    key = _key_stroke(5)
    layer = KeyLayer((SketchedKey(key, 0.5, (0.3, 0.7)),))
    w = layer.weights(np.array([0.3 - H, 0.3, 0.3 + H]))[:, 0]
    assert w[0] == 0.0
    assert w[2] < 10 * (H / 0.2) ** 2  # quadratic start, not linear


def test_auto_intervals_meet_the_neighbours_and_sum_to_one():
    keys = tuple(SketchedKey(_key_stroke(i), t) for i, t in enumerate([0.2, 0.35, 0.8]))
    layer = KeyLayer(keys, span=0.3)
    iv = layer.intervals()
    assert_allclose(iv, [[0.0, 0.35], [0.2, 0.65], [0.5, 1.0]])
    t = np.linspace(0.2, 0.35, 11)
    assert_allclose(layer.weights(t).sum(axis=1), 1.0, atol=1e-12)


def test_inserting_a_key_resets_the_neighbours_intervals():
    a = SketchedKey(_key_stroke(1), 0.2, (0.05, 0.6))
    b = SketchedKey(_key_stroke(2), 0.7, (0.3, 0.95))
    c = SketchedKey(_key_stroke(3), 0.9, (0.75, 1.0))
    layer = KeyLayer((a, b, c)).with_key(SketchedKey(_key_stroke(4), 0.5))
    assert [k.time for k in layer.keys] == [0.2, 0.5, 0.7, 0.9]
    assert [k.interval for k in layer.keys] == [None, None, None, (0.75, 1.0)]


def test_two_keys_interpolate_without_the_base_between_them():
    k1, k2 = _key_stroke(6), _key_stroke(7)
    layer = KeyLayer((SketchedKey(k1, 0.4), SketchedKey(k2, 0.6)), span=0.5)
    base = _moving_base()
    d = LayeredDloa(base, (layer,), N)
    other = LayeredDloa(KeyframedDloa([0.0, 1.0], [_arc(2.0), _arc(-2.0)]), (layer,), N)
    t = np.linspace(0.4, 0.6, 9)
    assert_allclose(_points(d, t), _points(other, t), atol=1e-12)


@pytest.mark.parametrize(
    ("time", "interval"),
    [(0.0, None), (1.0, None), (float("nan"), None), (0.5, (0.5, 0.8)), (0.5, (0.2, 1.5))],
)
def test_bad_sketched_keys_are_refused(time, interval):
    with pytest.raises(ShotError):
        SketchedKey(_key_stroke(1), time, interval)


def test_key_layer_refuses_unordered_keys():
    with pytest.raises(ShotError, match="strictly increasing"):
        KeyLayer((SketchedKey(_key_stroke(1), 0.6), SketchedKey(_key_stroke(2), 0.4)))


# -- waves ----------------------------------------------------------------------------------------
AMP, PERIODS, WAVE_N = 0.12, 2, 4001


def _wave_stroke(rotation: float) -> Stroke:
    x = np.linspace(0.0, 1.0, WAVE_N)
    pts = np.stack([x, AMP * np.sin(2 * np.pi * PERIODS * x)], -1)
    return Stroke(pts @ _rot(rotation).T + [0.3, -0.2])


def _analytic_relative_angle(u: np.ndarray) -> np.ndarray:
    """Tangent angle of y = A sin(2πkx) to its chord (the x axis) at arc-length fraction u."""
    x = np.linspace(0.0, 1.0, 200_001)
    dy = AMP * 2 * np.pi * PERIODS * np.cos(2 * np.pi * PERIODS * x)
    speed = np.sqrt(1 + dy**2)
    arc = np.concatenate([[0.0], np.cumsum(0.5 * (speed[1:] + speed[:-1]) * np.diff(x))])
    xu = np.interp(u, arc / arc[-1], x)
    return np.arctan(AMP * 2 * np.pi * PERIODS * np.cos(2 * np.pi * PERIODS * xu))


def _straight_base() -> KeyframedDloa:
    return KeyframedDloa([0.0], [[[0.0, 0.0], [3.0, 0.0]]])


@pytest.mark.parametrize("rotation", [0.0, 0.6, 2.5])
@pytest.mark.parametrize(("cycles", "width", "phase"), [(1.0, 0.5, 0.0), (3.0, 0.25, 0.1)])
def test_wave_on_a_straight_line_reproduces_its_relative_angles(rotation, cycles, width, phase):
    wave = WaveLayer(_wave_stroke(rotation), cycles=cycles, width=width, phase=phase)
    d = LayeredDloa(_straight_base(), (wave,), N)
    t = np.linspace(0.0, 1.0, 13)
    theta = d.psi(t).theta
    s_mid = (np.arange(N) + 0.5) / N
    u = np.mod(phase + width * s_mid[None, :] - cycles * t[:, None], 1.0)
    # Angles are only defined up to whole turns; compare on the circle.
    diff = np.angle(np.exp(1j * (theta - _analytic_relative_angle(u))))
    assert np.abs(diff).max() < 2e-3


def test_wave_moved_onto_a_bent_line_adds_the_same_offsets():
    wave = WaveLayer(_wave_stroke(0.3), cycles=2.0, width=0.4)
    t = np.linspace(0.0, 1.0, 17)
    straight, bent = _straight_base(), _moving_base()
    off_straight = LayeredDloa(straight, (wave,), N).psi(t).theta - straight.polar(t, N).theta
    pb = bent.polar(t, N)
    out = LayeredDloa(bent, (wave,), N).psi(t)
    assert_allclose(out.theta - pb.theta, off_straight, atol=1e-12)
    assert_allclose(out.lengths, pb.lengths, atol=0)
    assert_allclose(out.root, pb.root, atol=0)


@pytest.mark.parametrize("wrap", ["repeat", "mirror"])
def test_wave_is_periodic_in_time_with_period_one_over_cycles(wrap):
    wave = WaveLayer(_wave_stroke(0.0), cycles=4.0, width=0.3, wrap=wrap)
    s = np.linspace(0.0, 1.0, 21)[None, :]
    t = np.linspace(0.0, 0.75, 31)[:, None]
    assert_allclose(wave.offsets(s, t + 0.25), wave.offsets(s, t), atol=1e-9)


def test_wave_features_travel_from_root_to_tip():
    wave = WaveLayer(_wave_stroke(0.0), cycles=1.0, width=0.5)
    s = np.linspace(0.0, 0.5, 11)
    dt = 0.05
    # A feature at s at time t sits at s + cycles·dt/width at time t + dt.
    assert_allclose(wave.offsets(s + dt / 0.5, 0.3 + dt), wave.offsets(s, 0.3), atol=1e-12)


def test_mirror_wrap_is_continuous_for_a_non_periodic_wave():
    stroke = Stroke([[0.0, 0.0], [1.0, 0.5], [2.0, 0.2], [3.0, 1.0]])
    wave = WaveLayer(stroke, cycles=1.5, width=0.4, wrap="mirror")
    t = np.linspace(0.0, 1.0, 100_001)[:, None]
    off = wave.offsets(np.array([0.0, 0.7]), t)
    assert np.abs(np.diff(off, axis=0)).max() < 1e-3


@pytest.mark.parametrize(
    "kwargs",
    [{"width": 0.0}, {"width": 1.5}, {"cycles": float("inf")}, {"wrap": "loop"}],
)
def test_bad_wave_parameters_are_refused(kwargs):
    with pytest.raises(ShotError):
        WaveLayer(_wave_stroke(0.0), **kwargs)


def test_closed_wave_stroke_has_no_reference_axis():
    with pytest.raises(ShotError, match="reference axis"):
        WaveLayer(Stroke([[0, 0], [1, 1], [2, 0], [0, 0]]))


# -- twist ----------------------------------------------------------------------------------------
CAN_SETS = [
    [TwistCan(0.3, 0.5, t=0.4)],
    [TwistCan(0.0, 0.0, t=0.0), TwistCan(1.0, 1.2, t=0.0), TwistCan(0.5, -0.4, t=0.6)],
    [
        TwistCan(0.1, 0.2, t=0.2),
        TwistCan(0.6, 1.0, t=0.2),
        TwistCan(0.9, -0.5, t=0.2),
        TwistCan(0.4, 2.0, t=0.5),
        TwistCan(0.2, -1.0, t=0.9),
        TwistCan(0.8, 0.3, t=0.9),
    ],
]


@pytest.mark.parametrize("cans", CAN_SETS)
def test_twist_is_exact_at_the_cans(cans):
    field = TwistLayer(tuple(cans)).field({})
    got = field.evaluate_at([c.s for c in cans], [c.t for c in cans])
    assert_allclose(got, [c.angle for c in cans], atol=1e-12)


@pytest.mark.parametrize("cans", CAN_SETS)
def test_twist_is_continuous_in_s_and_t(cans):
    field = TwistLayer(tuple(cans)).field({})
    h = 1e-4
    s = np.arange(0.0, 1.0 + h / 2, h)
    t = np.arange(0.0, 1.0 + h / 2, 50 * h)
    g = field.evaluate(s, t)
    assert np.isfinite(g).all()
    # Hermite pieces have bounded slope: neighbouring samples differ by O(h).
    assert np.abs(np.diff(g, axis=1)).max() < 200 * h
    assert np.abs(np.diff(field.evaluate(t[::5], s), axis=0)).max() < 200 * h


def test_can_on_a_key_follows_the_key_time():
    layer = TwistLayer((TwistCan(0.0, 0.0, t=0.0), TwistCan(1.0, 1.0, key="up")))
    for tk in (0.3, 0.7):
        assert_allclose(layer.field({"up": tk}).evaluate_at(1.0, tk), 1.0, atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"s": 0.5, "angle": 0.0}, "exactly one"),
        ({"s": 0.5, "angle": 0.0, "t": 0.2, "key": "k"}, "exactly one"),
        ({"s": 1.5, "angle": 0.0, "t": 0.2}, "s must"),
        ({"s": 0.5, "angle": float("nan"), "t": 0.2}, "finite"),
    ],
)
def test_bad_cans_are_refused(kwargs, match):
    with pytest.raises(ShotError, match=match):
        TwistCan(**kwargs)


def test_duplicate_cans_and_unknown_keys_are_refused():
    with pytest.raises(ShotError, match="same"):
        TwistLayer((TwistCan(0.5, 0.0, t=0.2), TwistCan(0.5, 1.0, t=0.2))).field({})
    with pytest.raises(ShotError, match="no key"):
        TwistLayer((TwistCan(0.5, 0.0, key="missing"),)).field({})


# -- looped secondary keys ------------------------------------------------------------------------
SIDE = Plane((0.5, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))


def _wing_keys() -> tuple[Keyframe, ...]:
    return (
        Keyframe(Stroke(_arc(0.5)), 0.0),
        Keyframe(Stroke(_arc(-0.9)), 0.1),
        Keyframe(Stroke(_arc(0.2)), 0.2),
    )


def test_looped_keys_repeat_with_the_period_and_hit_each_key():
    keys = _wing_keys()
    d = LoopedDloa(keys, 0.3, 31)
    t = np.linspace(0.0, 0.7, 23)
    assert_allclose(d.lines(t + 0.3), d.lines(t), atol=1e-12)
    for k in keys:
        assert_allclose(
            d.lines(np.array([k.time]))[0], resample_line(k.stroke.points, 31), atol=1e-12
        )


def test_looped_keys_are_c1_across_the_seam():
    d = LoopedDloa(_wing_keys(), 0.3, 31)
    t = np.array([0.3 - H, 0.3, 0.3 + H])
    x = d.lines(t)
    assert_allclose((x[1] - x[0]) / H, (x[2] - x[1]) / H, atol=1e-2)


@pytest.mark.parametrize(("period", "match"), [(0.2, "period"), (0.1, "period"), (-1.0, "period")])
def test_secondary_period_must_exceed_the_key_span(period, match):
    with pytest.raises(ShotError, match=match):
        SecondaryLine("wing", _wing_keys(), SIDE, period=period)


def test_secondary_line_cannot_be_named_primary():
    with pytest.raises(ShotError):
        SecondaryLine("primary", _wing_keys(), SIDE)


def test_polar_apply_keeps_frame_count():
    """A layer applied to one frame or many gives the same lines (no cross-frame coupling)."""
    layer = KeyLayer((SketchedKey(_key_stroke(8), 0.5),))
    base = _moving_base()
    d = LayeredDloa(base, (layer, WaveLayer(_wave_stroke(0.1))), N)
    t = np.linspace(0.0, 1.0, 9)
    many = d.lines(t)
    one = np.stack([d.lines(np.array([x]))[0] for x in t])
    assert_allclose(many, one, atol=1e-12)
    assert isinstance(d.polar(t, N), PolarLines)
