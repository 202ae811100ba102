"""Path-following DLOA (paper §4.2, eq. 4-6 with the corrected window)."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.path import (
    DEFAULT_B,
    PathFollowingDloa,
    body_fraction,
    path_following,
    window,
)
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.strokes.stroke import Stroke

RNG = np.random.default_rng(4)


def _s_curve(n: int = 300, seed: int = 0) -> Stroke:
    """An S-curve drawn with strongly varying speed (slow at both ends and in the middle)."""
    r = np.random.default_rng(seed)
    tau = np.linspace(0, 1, n)
    u = tau - 0.06 * np.sin(4 * np.pi * tau)  # pen speed varies by 7x, never backwards
    pts = np.stack([6 * u, 0.8 * np.sin(2 * np.pi * u)], axis=-1)
    times = np.sort(tau * 3.0 + r.uniform(0, 1e-3, n))
    return Stroke(pts, times=times)


def _length(x: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(x, axis=-2), axis=-1).sum(-1)


@pytest.mark.parametrize("b", [0.1, 0.5, 1.0])
def test_window_covers_0_b_then_1_minus_b_1(b: float) -> None:
    assert_allclose(window([0, 1], [0, 0], b), [0, b], atol=1e-15)
    assert_allclose(window([0, 1], [1, 1], b), [1 - b, 1], atol=1e-15)
    s = np.linspace(0, 1, 11)[None, :]
    t = np.linspace(0, 1, 13)[:, None]
    w = window(s, t, b)
    assert w.min() >= 0
    assert w.max() <= 1 + 1e-15
    assert_allclose(w[:, -1] - w[:, 0], b, atol=1e-15)  # constant width b


@pytest.mark.parametrize("kind", ["uniform", "time", "arc_length"])
def test_line_lies_on_stroke_and_ends_match_window(kind: str) -> None:
    st = _s_curve()
    d = path_following(st, b=0.2, parameterisation=kind)
    c = st.curve(kind)
    x = d.evaluate(np.linspace(0, 1, 33), np.linspace(0, 1, 21))
    assert np.all(np.isfinite(x))
    assert_allclose(x[0, [0, -1]], c.evaluate([0.0, 0.2]), atol=1e-12)
    assert_allclose(x[-1, [0, -1]], c.evaluate([0.8, 1.0]), atol=1e-12)
    assert_allclose(x[-1, -1], st.points[-1], atol=1e-12)


def test_body_length_gives_b_by_eq6() -> None:
    st = _s_curve()
    d = path_following(st, body_length=1.2)
    assert d.b == pytest.approx(1.2 / st.length, rel=1e-12)
    assert body_fraction(1.5, 6.0) == pytest.approx(0.25)
    assert path_following(st).b == DEFAULT_B


def test_arc_length_keeps_length_constant() -> None:
    st = _s_curve()
    body = 1.5
    d = path_following(st, body_length=body, parameterisation="arc_length")
    x = d.evaluate(np.linspace(0, 1, 2001), np.linspace(0, 1, 97))
    ln = _length(x)
    # Chords of a fine s grid lose < 1e-4 relative on this curvature.
    assert_allclose(ln, body, rtol=2e-4)


def test_uniform_keeps_squash_and_stretch_from_drawing_speed() -> None:
    st = _s_curve()
    d = path_following(st, body_length=1.5, parameterisation="uniform")
    t = np.linspace(0, 1, 97)
    ln = _length(d.evaluate(np.linspace(0, 1, 2001), t))
    assert ln.max() / ln.min() > 1.5  # clearly varying
    # Where the pen was fast (large spacing) the line is long: compare with
    # the arc length the window covers, computed from the curve's control points directly.
    seg = np.hypot(*np.diff(d.curve.points, axis=0).T)
    n = st.n_points
    cum = np.concatenate([[0], np.cumsum(seg)])
    w0 = t * (1 - d.b)
    w1 = w0 + d.b
    expect = np.interp(w1 * (n - 1), np.arange(n), cum) - np.interp(w0 * (n - 1), np.arange(n), cum)
    assert_allclose(ln, expect, rtol=1e-3)


def test_sub_range_window() -> None:
    st = _s_curve()
    c = st.curve("arc_length")
    d = PathFollowingDloa(c, 0.5, start=0.2, end=0.6)
    assert_allclose(d.evaluate_at(0.0, 0.0), c.evaluate(0.2), atol=1e-12)
    assert_allclose(d.evaluate_at(1.0, 1.0), c.evaluate(0.6), atol=1e-12)
    assert_allclose(d.evaluate_at(1.0, 0.0), c.evaluate(0.4), atol=1e-12)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"b": 1.5}, r"b must be in \(0, 1\].*longer than the stroke"),
        ({"b": 0.0}, r"b must be in \(0, 1\]"),
        ({"b": -0.1}, r"b must be in \(0, 1\]"),
        ({"b": float("nan")}, r"b must be in \(0, 1\]"),
        ({"body_length": 100.0}, "longer than the stroke"),
        ({"body_length": 0.0}, "body_length must be a positive"),
        ({"body_length": 1.0, "b": 0.2}, "not both"),
    ],
)
def test_bad_window_width_is_an_error(kwargs, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match=match):
        path_following(_s_curve(), **kwargs)


def test_bad_sub_range_is_an_error() -> None:
    with pytest.raises(DloaError, match="start < end"):
        PathFollowingDloa(_s_curve().curve(), 0.3, start=0.5, end=0.5)
