"""Retiming: the time curve maps shot time to stroke time; retimed samples invert it."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core.errors import StcError
from space_time_sketch.stc_core.shot.retime import (
    PRESET_HANDLES,
    RETIME_PRESETS,
    TimeCurve,
    retime_samples,
    retime_stroke,
    stroke_time,
)

TIMES = np.concatenate([[0.0], np.cumsum(np.linspace(0.004, 0.02, 99))]) + 2.0


@pytest.mark.parametrize("preset", RETIME_PRESETS)
def test_curves_run_from_start_to_end_and_increase(preset: str) -> None:
    s = np.linspace(0.0, 1.0, 1001)
    r = stroke_time(s, preset)
    assert r[0] == 0.0 and r[-1] == 1.0
    assert np.all(np.diff(r) > 0)


@pytest.mark.parametrize("preset", RETIME_PRESETS)
def test_retimed_samples_are_shown_at_their_stroke_time(preset: str) -> None:
    out = retime_samples(TIMES, preset)
    span = TIMES[-1] - TIMES[0]
    assert out[0] == TIMES[0] and out[-1] == pytest.approx(TIMES[-1], abs=1e-12)
    assert np.all(np.diff(out) >= 0)
    # The frame at the sample's new shot time shows its original stroke time.
    shown = stroke_time((out - TIMES[0]) / span, preset)
    np.testing.assert_allclose(shown, (TIMES - TIMES[0]) / span, atol=1e-6)


def test_ease_in_starts_slow_and_ease_out_ends_slow() -> None:
    t = np.linspace(0.0, 1.0, 101)
    ease_in, ease_out = retime_samples(t, "ease_in"), retime_samples(t, "ease_out")
    # Slow start: the first tenth of the drawing takes more than a quarter of the shot.
    assert ease_in[10] > 0.25 and ease_out[10] < 0.1
    # Slow end: the last tenth takes more than a quarter of the shot.
    assert 1.0 - ease_out[90] > 0.25 and 1.0 - ease_in[90] < 0.1
    np.testing.assert_array_equal(retime_samples(t, "linear"), t)


@given(st.sampled_from(RETIME_PRESETS), st.floats(0.0, 1.0))
@settings(max_examples=80)
def test_stroke_time_stays_in_the_unit_interval(preset: str, s: float) -> None:
    r = float(stroke_time(s, preset))
    assert 0.0 <= r <= 1.0


def test_unknown_preset_is_named() -> None:
    with pytest.raises(StcError, match="unknown time curve 'bounce'"):
        retime_samples(TIMES, "bounce")
    with pytest.raises(StcError, match="choose from linear"):
        stroke_time(0.5, "bounce")


@pytest.mark.parametrize("preset", RETIME_PRESETS)
def test_retimed_stroke_shows_at_each_shot_time_the_point_drawn_at_its_stroke_time(
    preset: str,
) -> None:
    rng = np.random.default_rng(1)
    pts = np.cumsum(rng.normal(size=(len(TIMES), 2)), axis=0)
    out, t = retime_stroke(pts, TIMES, preset)
    assert out.shape == pts.shape and t[0] == TIMES[0] and t[-1] == pytest.approx(TIMES[-1])
    np.testing.assert_allclose(np.diff(t), np.diff(t)[0], rtol=1e-9)
    s = (t - TIMES[0]) / (TIMES[-1] - TIMES[0])
    drawn_at = TIMES[0] + (TIMES[-1] - TIMES[0]) * stroke_time(s, preset)
    want = np.column_stack([np.interp(drawn_at, TIMES, pts[:, k]) for k in range(2)])
    np.testing.assert_allclose(out, want, atol=1e-12)
    np.testing.assert_allclose(out[[0, -1]], pts[[0, -1]], atol=1e-12)


def test_retimed_stroke_refuses_mismatched_times() -> None:
    with pytest.raises(StcError, match="do not match"):
        retime_stroke(np.zeros((3, 2)), np.arange(4.0), "ease_in")


# -- the animator's time curve, sampled at the shot's frames ---------------------------
FRAMES = np.arange(1.0, 49.0)


def _bezier(h1: float, h2: float, s: np.ndarray) -> np.ndarray:
    """One cubic Bézier segment from 0 to 1 with handles h1, h2 (x evenly spaced)."""
    return 3 * s * (1 - s) ** 2 * h1 + 3 * s**2 * (1 - s) * h2 + s**3


@pytest.mark.parametrize("preset", RETIME_PRESETS)
def test_preset_handles_draw_the_preset_exactly(preset: str) -> None:
    s = np.linspace(0.0, 1.0, 201)
    np.testing.assert_allclose(
        _bezier(*PRESET_HANDLES[preset], s), stroke_time(s, preset), atol=1e-12
    )


@pytest.mark.parametrize("preset", RETIME_PRESETS)
def test_a_sampled_preset_retimes_as_the_preset(preset: str) -> None:
    pts = np.c_[np.linspace(0.0, 1.0, 120), np.sin(np.linspace(0.0, 3.0, 120))]
    t = np.cumsum(np.r_[0.0, np.full(119, 1 / 120)])
    want_p, want_t = retime_stroke(pts, t, preset)
    got_p, got_t = retime_stroke(pts, t, TimeCurve.preset(preset, FRAMES))
    np.testing.assert_allclose(got_t, want_t, atol=1e-12)
    # Linear between frames: within the preset's curvature over one frame (1/47)².
    np.testing.assert_allclose(got_p, want_p, atol=2e-3)


@pytest.mark.parametrize(
    ("times", "match"),
    [
        (np.r_[np.linspace(0, 0.6, 24), np.linspace(0.5, 1, 24)], "goes back .* frame 24 .* 25"),
        (np.r_[np.linspace(0, 1.2, 48)], r"reaches stroke time 1\.\d+ at frame"),
        (np.r_[np.linspace(-0.1, 1, 48)], "reaches stroke time -0.1 at frame 1"),
        (np.r_[np.full(47, 0.5), np.nan], "no value at frame 48"),
    ],
)
def test_a_bad_time_curve_is_refused_naming_the_frame(times: np.ndarray, match: str) -> None:
    with pytest.raises(StcError, match=match):
        TimeCurve(FRAMES, times)


def test_a_time_curve_needs_increasing_frames() -> None:
    with pytest.raises(StcError, match="two or more increasing frames"):
        TimeCurve([1.0], [0.0])
    with pytest.raises(StcError, match="two or more increasing frames"):
        TimeCurve([1.0, 1.0], [0.0, 1.0])
