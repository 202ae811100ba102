"""Pen jitter and drawing speed (stc_core/strokes/stroke.py), measured through the matcher.

A path stroke drawn at 60 or 120 Hz, 150 or 300 px/s, with 1 px = 0.01 drawing units,
drives a four-bone chain of 150 px (or a 50 px body). The frame-to-frame change of every
bone's length scale (l_i(t) / rest length, paper §6) is what a viewer sees as
squash-and-stretch noise.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.matching.rig import RestPose, make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.solve import BakeSettings, solve_shot
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import SPEED_NOISE, SPEED_WINDOW, Stroke

FRONT = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
FRONT_PLANE = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))
PX = 0.01
HZ = 120.0


def _chain() -> RestPose:
    j = np.zeros((5, 3))
    j[:, 2] = np.linspace(0.0, 1.5, 5)
    return make_chain_rest_pose(j)


def _drawn(
    speeds: tuple[float, float], seconds: float, hz: float = HZ
) -> tuple[np.ndarray, np.ndarray]:
    """A gentle wave drawn at speeds[0] for the first half of the time, speeds[1] after."""
    t = np.arange(int(seconds * hz) + 1) / hz
    v = np.where(t < 0.5 * seconds, speeds[0], speeds[1])
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / hz)])
    return np.stack([s, 0.4 * np.sin(2 * np.pi * s / 4.0)], -1), t


def _length_scales(
    pts: np.ndarray, t: np.ndarray, frames: int, body_length: float | None = None
) -> np.ndarray:
    """Per-frame, per-bone length scale of the chain matched to the stroke's path DLOA."""
    rig = _chain()
    base = StcBase(Stroke(pts, times=t), mode="path", body_length=body_length)
    (sol,) = solve_shot(
        Shot(base, plane=FRONT_PLANE),
        rig,
        (rig.names[0], rig.names[-1]),
        FRONT,
        BakeSettings(frames=(1, frames)),
    )
    return np.asarray(sol.match.lengths / rig.lengths[None, :])


def _max_step(scales: np.ndarray) -> float:
    return float(np.max(np.abs(np.diff(scales, axis=0))))


# (pen speed px/s, sampling Hz, frames, body length, seconds). The first is a 120 Hz tablet
# at 300 px/s; the second the set-up as read from its figures: a 50 px body whose
# clean stroke changes a bone's scale by 0.005 a frame, drawn at 150 px/s; then a 60 Hz
# mouse, and a slow 4 s stroke under the whole 150 px chain.
# The fixed 6-period window missed the bound on the second and the fourth (4.0x and 5.0x):
# the pen moves little between samples against its jitter, so the window widens with the
# stroke's measured jitter (stroke.py, SPEED_NOISE).
SETUPS = [
    (300.0, 120.0, 48, None, 2.0),
    (150.0, 120.0, 48, 0.5, 2.0),
    (150.0, 60.0, 48, 0.5, 2.0),
    (150.0, 120.0, 96, None, 4.0),
]


@pytest.mark.parametrize(("px_per_s", "hz", "frames", "body", "seconds"), SETUPS)
def test_jitter_of_2px_does_not_make_bones_flicker(
    px_per_s: float, hz: float, frames: int, body: float | None, seconds: float
) -> None:
    """2 px of random jitter per sample: every bone's frame-to-frame scale change within 3×
    that of the clean stroke (the issue's bound)."""
    speed = px_per_s * PX
    pts, t = _drawn((speed, speed), seconds, hz)
    clean = _max_step(_length_scales(pts, t, frames, body))
    rng = np.random.default_rng(0)
    for _ in range(5):
        noisy = pts + rng.normal(scale=2 * PX, size=pts.shape)
        jittered = _max_step(_length_scales(noisy, t, frames, body))
        assert jittered <= 3.0 * clean, (jittered, clean)


@pytest.mark.parametrize("jitter_px", [0.0, 2.0])
def test_a_real_change_of_pen_speed_still_stretches(jitter_px: float) -> None:
    """Drawn at 1, then 3 units/s: the body is 3x as long in the fast half (within 5 %),
    with or without 2 px of jitter."""
    pts, t = _drawn((1.0, 3.0), 6.0)
    pts = pts + np.random.default_rng(2).normal(scale=jitter_px * PX, size=pts.shape)
    scales = _length_scales(pts, t, 144, body_length=0.5).mean(axis=1)
    slow, fast = scales[20:52].mean(), scales[92:124].mean()
    assert fast / slow == pytest.approx(3.0, rel=0.05)


def test_filter_keeps_ends_and_uniform_motion_and_ignores_untimed_strokes() -> None:
    t = np.linspace(0.0, 1.0, 121)
    line = np.stack([3 * t, -2 * t + 1], -1)
    assert_allclose(Stroke(line, times=t).filtered_points(), line, atol=1e-12)
    rng = np.random.default_rng(1)
    noisy = line + rng.normal(scale=0.01, size=line.shape)
    f = Stroke(noisy, times=t).filtered_points()
    assert_allclose(f[[0, -1]], noisy[[0, -1]], atol=0)
    # Averaging over ~2·SPEED_WINDOW·HZ samples: the residual is a fraction of the jitter.
    assert np.std(f[10:-10] - line[10:-10]) < 0.4 * 0.01
    assert_allclose(Stroke(noisy).filtered_points(), noisy, atol=0)  # untimed: as sampled
    s = Stroke(noisy, times=t)
    assert_allclose(s.curve(window=None).points, s.points, atol=0)
    assert_allclose(s.curve().points, s.filtered_points(SPEED_WINDOW), atol=0)


@pytest.mark.parametrize(("px_per_s", "hz"), [(150.0, 120.0), (300.0, 120.0), (150.0, 60.0)])
def test_jitter_alone_moves_the_estimated_speed_by_about_speed_noise(
    px_per_s: float, hz: float
) -> None:
    """A straight 4 s line at a steady speed with 2 px jitter: the speed read off the
    filtered samples varies by about SPEED_NOISE (relative std, mean of 5 draws, middle
    60 % of the stroke; within 1.5x). The fixed 6-period window gave 3.9 %, 2.1 % and 2.1 %."""
    t = np.arange(int(4 * hz) + 1) / hz
    v = px_per_s * PX
    line = np.stack([v * t, np.zeros_like(t)], -1)
    rng = np.random.default_rng(3)
    errs = []
    for _ in range(5):
        f = Stroke(line + rng.normal(scale=2 * PX, size=line.shape), times=t).filtered_points()
        speed = np.hypot(*np.diff(f, axis=0).T) * hz
        n = speed.size
        errs.append(np.std(speed[n // 5 : -n // 5]) / v)
    assert float(np.mean(errs)) < 1.5 * SPEED_NOISE, errs
