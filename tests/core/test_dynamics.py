"""The dynamics layer (follow-through, issue #18): a damped spring per segment angle.

Properties checked: the damped oscillator's analytic step response, the stiff and
overdamped limits, keys met exactly and C1 across them, follow-through visible
between keys, stiffer is closer, frame-rate independence, and lengths / root /
travel left to the layers below.
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from space_time_sketch.stc_core.dloa.surface import GridDloa
from space_time_sketch.stc_core.errors import DloaError, ShotError
from space_time_sketch.stc_core.shot.dynamics import (
    DynamicsLayer,
    oscillator_step,
    simulate_angles,
)
from space_time_sketch.stc_core.shot.keys import Keyframe, KeyLayer, SketchedKey
from space_time_sketch.stc_core.shot.model import KeyframedBase, LayeredDloa, Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.solve import BakeSettings
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

PLANE = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))
SIDE = Plane((0, 0, 0), (0, 1, 0), (0, 0, 1))
N_POINTS = 33
S_EVAL = np.linspace(0.0, 1.0, 65)
SECONDS = 4.0


def straight(n: int = N_POINTS) -> np.ndarray:
    return np.stack([np.linspace(0.0, 1.0, n), np.zeros(n)], axis=1)


def quarter_bend(n: int = N_POINTS) -> np.ndarray:
    """A quarter circle of length 1 (the same length as :func:`straight`)."""
    a = np.linspace(0.0, np.pi / 2.0, n)
    r = 2.0 / np.pi
    return np.stack([r * np.sin(a), r * (1.0 - np.cos(a))], axis=1)


def keyed_shot(layers: tuple = (), fps: float = 24.0) -> Shot:
    """The issue's shot: straight at t = 0, a quarter bend at 0.5, the same bend at 1; 4 s."""
    base = KeyframedBase(
        (
            Keyframe(Stroke(straight()), 0.0, "rest"),
            Keyframe(Stroke(quarter_bend()), 0.5, "bend"),
            Keyframe(Stroke(quarter_bend()), 1.0, "hold"),
        )
    )
    return Shot(base, layers, plane=PLANE, fps=fps, frame_range=(0, round(SECONDS * fps)))


def frame_lines(shot: Shot) -> tuple[np.ndarray, np.ndarray]:
    """(t, lines (F, 65, 2)) on every frame of the shot."""
    assert shot.frame_range is not None
    frames = np.arange(shot.frame_range[0], shot.frame_range[1] + 1)
    t = shot.t_of_frames(frames)
    return t, shot.evaluate().dloas["primary"].evaluate(S_EVAL, t)


def max_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest point distance between two line sets, per frame."""
    return np.asarray(np.linalg.norm(a - b, axis=-1).max(axis=-1))


def largest_step(lines: np.ndarray) -> float:
    return float(max_distance(lines[1:], lines[:-1]).max())


class StepDloa(GridDloa):
    """A straight line of length 1 that turns by ``angle`` about its root at t0, then holds."""

    def __init__(self, t0: float, angle: float) -> None:
        self.t0, self.angle = t0, angle
        self.s_grid = np.linspace(0.0, 1.0, N_POINTS)

    def lines(self, t: np.ndarray) -> np.ndarray:
        a = np.where(np.asarray(t) >= self.t0, self.angle, 0.0)
        d = np.stack([np.cos(a), np.sin(a)], axis=-1)  # (F, 2)
        return np.asarray(self.s_grid[None, :, None] * d[:, None, :])


# -- the spring --------------------------------------------------------------------------------
@pytest.mark.parametrize("damping", [0.0, 0.3, 1.0, 2.5])
def test_oscillator_step_matches_the_matrix_exponential(damping: float) -> None:
    scipy_linalg = pytest.importorskip("scipy.linalg")
    omega = np.array([0.5, 2.0 * np.pi, 40.0])
    h = 0.01
    got = oscillator_step(omega, damping, h)
    for w, m in zip(omega, got, strict=True):
        a = np.array([[0.0, 1.0], [-w * w, -2.0 * damping * w]])
        np.testing.assert_allclose(m, scipy_linalg.expm(a * h), rtol=1e-10, atol=1e-12)


def test_oscillator_step_has_no_overflow_at_extreme_stiffness() -> None:
    m = oscillator_step(np.array([1e7, 1e7]), 3.0, 0.01)
    assert np.all(np.isfinite(m))
    np.testing.assert_allclose(m, 0.0, atol=1e-12)  # fully settled within the step


@pytest.mark.parametrize(
    ("frequency", "damping", "falloff"), [(1.0, 0.1, 1.0), (2.0, 0.3, 1.0), (2.0, 0.5, 2.0)]
)
def test_step_response_matches_the_damped_oscillator(
    frequency: float, damping: float, falloff: float
) -> None:
    """Overshoot, decay and period of the tip angle after a step (pin_keys off), within 2 %."""
    step, t0, seconds = 0.5, 0.1, 10.0
    layer = DynamicsLayer(frequency=frequency, damping=damping, falloff=falloff, pin_keys=False)
    n = 16
    dloa = LayeredDloa(StepDloa(t0, step), (layer,), n, duration=seconds)
    t = np.linspace(t0, 1.0, 90001)
    tip = dloa.psi(t).theta[:, -1]
    # The tip segment's own natural frequency (its mid-point s = 1 - 1/2n).
    f_tip = frequency * falloff ** -(1.0 - 0.5 / n)
    wd = 2.0 * np.pi * f_tip * math.sqrt(1.0 - damping**2)
    err = tip - step
    peaks = [
        i
        for i in range(1, t.size - 1)
        if abs(err[i]) >= abs(err[i - 1]) and abs(err[i]) > abs(err[i + 1])
    ]
    peaks = [i for i in peaks if abs(err[i]) > 1e-3 * step][:3]
    assert len(peaks) >= 2
    zeta_term = math.exp(-math.pi * damping / math.sqrt(1.0 - damping**2))
    first = abs(err[peaks[0]]) / step
    assert first == pytest.approx(zeta_term, rel=0.02)  # overshoot
    assert abs(err[peaks[1]]) / abs(err[peaks[0]]) == pytest.approx(zeta_term, rel=0.02)  # decay
    half_period = (t[peaks[1]] - t[peaks[0]]) * seconds
    assert half_period == pytest.approx(math.pi / wd, rel=0.02)
    # And the whole response: the analytic one within 2 % of the step, for the step seen
    # within one simulation step (1/60 s) of t0 (the layer samples the line below).
    tau = (t - t0) * seconds
    sigma = damping * 2.0 * np.pi * f_tip

    def analytic(delay: float) -> np.ndarray:
        x = np.maximum(tau - delay, 0.0)
        return step * (1.0 - np.exp(-sigma * x) * (np.cos(wd * x) + sigma / wd * np.sin(wd * x)))

    best = min(np.max(np.abs(tip - analytic(d))) for d in np.linspace(-1 / 60, 1 / 60, 81))
    assert best <= 0.02 * step


@pytest.mark.parametrize("damping", [1.0, 1.5, 4.0])
def test_critically_damped_and_beyond_never_overshoot(damping: float) -> None:
    step = 0.8
    layer = DynamicsLayer(frequency=2.0, damping=damping, falloff=3.0, pin_keys=False)
    dloa = LayeredDloa(StepDloa(0.2, step), (layer,), 8, duration=5.0)
    theta = dloa.psi(np.linspace(0.0, 1.0, 20001)).theta
    assert theta.max() <= step + 1e-9
    assert theta.min() >= -1e-9
    assert np.all(np.diff(theta, axis=0) >= -1e-9)  # monotone approach
    assert theta[-1].min() > 0.5 * step  # and it does move


def test_the_spring_tracks_a_ramp_with_its_steady_lag() -> None:
    ramp = np.linspace(0.0, 2.0, 2001)[:, None] * np.ones((1, 3))  # 2 rad/s over 1 s
    omega = np.array([50.0, 100.0, 200.0])
    theta, rate = simulate_angles(ramp, 0.0005, omega, 0.7)
    np.testing.assert_allclose(ramp[-1] - theta[-1], 2.0 * 0.7 / omega * 2.0, rtol=1e-6)
    np.testing.assert_allclose(rate[-1], 2.0, rtol=1e-6)


# -- limits ----------------------------------------------------------------------------------------
def test_infinite_frequency_is_the_line_below() -> None:
    _, below = frame_lines(keyed_shot())
    _, rigid = frame_lines(keyed_shot((DynamicsLayer(frequency=math.inf),)))
    np.testing.assert_array_equal(rigid, below)


@pytest.mark.parametrize("pin", [True, False])
def test_a_stiff_spring_reproduces_the_line_below(pin: bool) -> None:
    _, below = frame_lines(keyed_shot())
    _, stiff = frame_lines(keyed_shot((DynamicsLayer(frequency=1e6, damping=0.3, pin_keys=pin),)))
    assert max_distance(stiff, below).max() <= 1e-6  # body length 1


# -- keys are met --------------------------------------------------------------------------------
def _kink(dloa, t_key: float, h: float) -> float:
    """Largest jump between the one-sided time derivatives of the line at t_key."""
    x = dloa.evaluate(S_EVAL, np.array([t_key - h, t_key, t_key + h]))
    return float(np.abs((x[2] - x[1]) / h - (x[1] - x[0]) / h).max())


def test_pinned_line_meets_every_base_key_and_is_c1_across_it() -> None:
    shot = keyed_shot((DynamicsLayer(frequency=1.0, damping=0.2),))
    dloa = shot.evaluate().dloas["primary"]
    below = keyed_shot().evaluate().dloas["primary"]
    keys = np.array([0.0, 0.5, 1.0])
    assert max_distance(dloa.evaluate(S_EVAL, keys), below.evaluate(S_EVAL, keys)).max() <= 1e-6
    # C1 at the inner key: one-sided slopes agree, their gap shrinking with h as a curve's does.
    coarse, fine = _kink(dloa, 0.5, 1e-4), _kink(dloa, 0.5, 1e-5)
    assert fine <= 1e-3 and fine <= 0.2 * coarse + 1e-9
    # Unpinned, the key is missed: the test would see a correction that did nothing.
    free = keyed_shot((DynamicsLayer(frequency=1.0, damping=0.2, pin_keys=False),))
    missed = max_distance(
        free.evaluate().dloas["primary"].evaluate(S_EVAL, keys[1:]),
        below.evaluate(S_EVAL, keys[1:]),
    )
    assert missed.min() > 1e-3


def test_the_line_meets_a_key_with_the_free_simulations_angular_velocity() -> None:
    shot = keyed_shot((DynamicsLayer(frequency=1.0, damping=0.2),))
    dloa = shot.evaluate().dloas["primary"]
    follow = dloa.anchors[0]
    h = 1e-6
    t = np.array([0.5 - h, 0.5 + h])
    rate = (follow.angles(t)[1] - follow.angles(t)[0]) / (2 * h)
    free = (follow.free_theta(t)[1] - follow.free_theta(t)[0]) / (2 * h)
    np.testing.assert_allclose(rate, free, atol=1e-5)
    assert np.abs(free).max() > 0.1  # it swings through the key, not stopping there


def test_over_sketched_keys_below_are_met_on_a_path_base() -> None:
    stc = Stroke(np.stack([np.linspace(0, 4, 81), 0.3 * np.sin(np.linspace(0, 6, 81))], axis=1))
    key_stroke = Stroke(
        np.stack([np.linspace(1.5, 2.5, 17), 0.4 * np.linspace(0, 1, 17) ** 2], axis=1)
    )
    keys = KeyLayer((SketchedKey(key_stroke, 0.4),))
    base = StcBase(stc, mode="path", b=0.25)
    plain = Shot(base, (keys,), plane=PLANE, fps=24.0, frame_range=(1, 97))
    dyn = Shot(
        base,
        (keys, DynamicsLayer(frequency=1.5, damping=0.25)),
        plane=PLANE,
        fps=24.0,
        frame_range=(1, 97),
    )
    at = np.array([0.4])
    a = dyn.evaluate().dloas["primary"].evaluate(S_EVAL, at)
    b = plain.evaluate().dloas["primary"].evaluate(S_EVAL, at)
    length = float(np.linalg.norm(np.diff(b[0], axis=0), axis=1).sum())
    assert max_distance(a, b).max() <= 1e-6 * length
    t = np.linspace(0.0, 1.0, 97)
    away = max_distance(
        dyn.evaluate().dloas["primary"].evaluate(S_EVAL, t),
        plain.evaluate().dloas["primary"].evaluate(S_EVAL, t),
    )
    assert away.max() > 0.01 * length  # between keys it does lag


def test_looped_secondary_keys_are_pinned_at_every_repeat() -> None:
    keys = (
        Keyframe(Stroke(straight()), 0.1, "up"),
        Keyframe(Stroke(quarter_bend()), 0.3, "down"),
    )
    sec = SecondaryLine("wing", keys, SIDE, period=0.4, snap=False)
    base = StcBase(Stroke(straight(9) * 4.0), mode="path", b=0.25)
    layers = (DynamicsLayer("wing", frequency=1.0, damping=0.2),)
    shot = Shot(base, layers, (sec,), plane=PLANE, fps=24.0, frame_range=(0, 96))
    plain = Shot(base, (), (sec,), plane=PLANE, fps=24.0, frame_range=(0, 96))
    repeats = np.array([0.1, 0.3, 0.5, 0.7, 0.9])
    got = shot.evaluate().dloas["wing"].evaluate(S_EVAL, repeats)
    want = plain.evaluate().dloas["wing"].evaluate(S_EVAL, repeats)
    assert max_distance(got, want).max() <= 1e-6
    # The primary line has no dynamics layer: it is untouched.
    t = np.linspace(0, 1, 33)
    np.testing.assert_array_equal(
        shot.evaluate().dloas["primary"].evaluate(S_EVAL, t),
        plain.evaluate().dloas["primary"].evaluate(S_EVAL, t),
    )


# -- follow-through shows, stiffer is closer --------------------------------------------------
def test_follow_through_shows_between_the_keys() -> None:
    _, below = frame_lines(keyed_shot())
    _, dyn = frame_lines(keyed_shot((DynamicsLayer(frequency=1.0, damping=0.2, falloff=1.0),)))
    assert max_distance(dyn, below).max() >= 0.05  # 5 % of body length 1
    assert largest_step(dyn) <= 3.0 * largest_step(below)


def test_stiffer_is_closer() -> None:
    _, below = frame_lines(keyed_shot())
    gaps = [
        max_distance(
            frame_lines(keyed_shot((DynamicsLayer(frequency=f, damping=0.2),)))[1], below
        ).max()
        for f in (1.0, 2.0, 4.0, 8.0)
    ]
    assert all(b < a for a, b in itertools.pairwise(gaps)), gaps


def test_a_falloff_above_one_loosens_the_tip() -> None:
    shot = keyed_shot((DynamicsLayer(frequency=2.0, damping=0.2, falloff=4.0, pin_keys=False),))
    below = keyed_shot().evaluate().dloas["primary"]
    t = np.linspace(0.0, 1.0, 97)
    lag = np.abs(shot.evaluate().dloas["primary"].psi(t).theta - below.psi(t).theta).max(axis=0)
    assert lag[-1] > 3.0 * lag[0]
    assert np.all(np.diff(lag) >= -1e-12)  # looser all the way to the tip


@pytest.mark.parametrize("pin", [True, False])
def test_a_tip_anchor_keeps_the_far_end_on_the_line_below(pin: bool) -> None:
    """anchor="tip": the s = 1 end stays on the line below, the root swings, the falloff
    runs from the tip (so a line drawn tail to head whips its tail)."""
    layer = DynamicsLayer(frequency=2.0, damping=0.2, falloff=4.0, pin_keys=pin, anchor="tip")
    shot = keyed_shot((layer,))
    below = keyed_shot().evaluate().dloas["primary"]
    t = np.linspace(0.0, 1.0, 97)
    got = shot.evaluate().dloas["primary"].evaluate(S_EVAL, t)
    want = below.evaluate(S_EVAL, t)
    np.testing.assert_allclose(got[:, -1], want[:, -1], atol=1e-12)
    assert np.linalg.norm(got[:, 0] - want[:, 0], axis=-1).max() > 0.01
    # Every segment turned alike by a step: the loose end, slowest to settle, is now s = 0.
    step = LayeredDloa(StepDloa(0.2, 0.5), (layer,), 16, duration=SECONDS)
    tt = np.linspace(0.0, 1.0, 4001)
    lag = np.abs(step.psi(tt).theta - step.base.polar(tt, 16).theta).sum(axis=0)
    assert lag[0] > 2.0 * lag[-1]
    assert np.all(np.diff(lag) <= 1e-9)
    np.testing.assert_allclose(
        layer.segment_frequencies(4), DynamicsLayer(falloff=4.0).segment_frequencies(4)[::-1]
    )
    if pin:  # keys still met
        keys = np.array([0.0, 0.5, 1.0])
        assert (
            max_distance(
                shot.evaluate().dloas["primary"].evaluate(S_EVAL, keys),
                below.evaluate(S_EVAL, keys),
            ).max()
            <= 1e-6
        )


def test_the_same_motion_at_24_and_60_fps() -> None:
    layer = DynamicsLayer(frequency=1.0, damping=0.2)
    t24, l24 = frame_lines(keyed_shot((layer,), fps=24.0))
    t60, l60 = frame_lines(keyed_shot((layer,), fps=60.0))
    # Common times: every 2nd frame at 24 fps is every 5th at 60 fps.
    np.testing.assert_allclose(t24[::2], t60[::5])
    assert max_distance(l24[::2], l60[::5]).max() <= 0.01


# -- what is not simulated ----------------------------------------------------------------------
def test_lengths_root_and_travel_come_from_the_line_below() -> None:
    stc = Stroke(np.stack([np.linspace(0, 4, 81), np.abs(np.linspace(-2, 2, 81))], axis=1))
    base = StcBase(stc, mode="path", b=0.3)
    wave = WaveLayer(Stroke([[0, 0], [1, 0.3], [2, 0], [3, -0.3], [4, 0]]))
    dyn = Shot(
        base,
        (wave, DynamicsLayer(frequency=1.0, damping=0.1)),
        plane=PLANE,
        fps=24.0,
        frame_range=(1, 49),
    )
    below = Shot(base, (wave,), plane=PLANE, fps=24.0, frame_range=(1, 49))
    t = np.linspace(0.0, 1.0, 49)
    p_dyn = dyn.evaluate().dloas["primary"].psi(t)
    p_below = below.evaluate().dloas["primary"].psi(t)
    np.testing.assert_array_equal(p_dyn.lengths, p_below.lengths)
    np.testing.assert_array_equal(p_dyn.root, p_below.root)
    assert np.abs(p_dyn.theta - p_below.theta).max() > 0.05  # the shape does lag the sharp turn


# -- inputs ---------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"frequency": 0.0}, "frequency"),
        ({"frequency": -1.0}, "frequency"),
        ({"frequency": float("nan")}, "frequency"),
        ({"frequency": "2"}, "frequency"),
        ({"frequency": 2e6}, "frequency"),
        ({"damping": -0.1}, "damping"),
        ({"damping": float("inf")}, "damping"),
        ({"falloff": 0.0}, "falloff"),
        ({"pin_keys": "yes"}, "pin_keys"),
        ({"anchor": "middle"}, "anchor"),
        ({"body_line": ""}, "body line"),
    ],
)
def test_bad_parameters_are_refused_by_name(kwargs: dict, message: str) -> None:
    with pytest.raises(ShotError, match=message):
        DynamicsLayer(**kwargs)


def test_a_shot_without_a_duration_is_refused() -> None:
    base = KeyframedBase((Keyframe(Stroke(straight()), 0.0), Keyframe(Stroke(quarter_bend()), 1.0)))
    shot = Shot(base, (DynamicsLayer(),), plane=PLANE)  # no fps, no frame range
    with pytest.raises(ShotError, match="duration"):
        shot.evaluate()
    # Given by the caller (the scene's fps), it evaluates.
    assert np.isfinite(shot.evaluate(duration=2.0).lines(np.linspace(0, 1, 5))["primary"]).all()


def test_bake_settings_give_the_duration_in_seconds() -> None:
    assert BakeSettings(frames=(1, 97), fps=24.0).duration() == pytest.approx(4.0)
    assert BakeSettings(frames=(1, 97)).duration(48.0) == pytest.approx(2.0)
    assert BakeSettings(frames=(1, 97)).duration() is None
    with pytest.raises(DloaError, match="fps"):
        BakeSettings(frames=(1, 97), fps=0.0)


def test_an_infinite_frequency_is_not_written_to_a_file() -> None:
    with pytest.raises(ShotError, match="infinite"):
        DynamicsLayer(frequency=math.inf).to_json(lambda rec: 0)
