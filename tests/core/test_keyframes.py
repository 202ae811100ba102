"""Keyframed lines of action (paper §4.1): polar form, Hermite/Catmull-Rom, eq. 1-3."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.keyframed import KeyframedDloa
from space_time_sketch.stc_core.dloa.polar import (
    PolarLines,
    align_turns,
    blend_polar,
    hermite_catmull_rom,
    polar_decompose,
    polar_integrate,
    resample_line,
    smoothstep,
    unwrap,
)
from space_time_sketch.stc_core.errors import DloaError

RNG = np.random.default_rng(2015)


def _rot(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])


def _wiggle(n: int, seed: int) -> np.ndarray:
    """A smooth random open curve with n points."""
    r = np.random.default_rng(seed)
    u = np.linspace(0, 1, n)
    c = r.normal(size=(3, 2))
    return np.stack(
        [
            u * 2 + c[0, 0] * np.sin(3 * u + c[1, 0]),
            c[0, 1] * np.sin(4 * u + c[1, 1]) + u * c[2, 1],
        ],
        axis=-1,
    )


def _dist_to_polyline(p: np.ndarray, poly: np.ndarray) -> np.ndarray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(np.einsum("pkd,kd->pk", p[:, None] - a, ab) / np.einsum("kd,kd->k", ab, ab), 0, 1)
    proj = a + t[..., None] * ab
    return np.min(np.linalg.norm(p[:, None] - proj, axis=-1), axis=1)


# -- polar form ---------------------------------------------------------------
def test_polar_round_trip_batched() -> None:
    pts = RNG.normal(size=(3, 4, 12, 2))
    theta, lengths, root = polar_decompose(pts)
    assert theta.shape == (3, 4, 11)
    assert_allclose(polar_integrate(theta, lengths, root), pts, atol=1e-12)


def test_angles_unwrapped_along_s() -> None:
    # A spiral turning 3 times: consecutive angles never jump by 2π.
    a = np.linspace(0, 6 * np.pi, 200)
    pts = np.stack([np.cos(a), np.sin(a)], axis=-1)
    theta, _, _ = polar_decompose(pts)
    assert np.max(np.abs(np.diff(theta))) < 0.2
    # Chord angles of a circle are the mid-angles + π/2: 3 full turns minus one step.
    assert theta[-1] - theta[0] == pytest.approx(6 * np.pi - (a[1] - a[0]), abs=1e-9)


def test_zero_length_segments_add_no_turn() -> None:
    pts = np.array([[0, 0], [0, 0], [1, 1], [1, 1], [1, 1], [2, 1]], dtype=float)
    theta, lengths, root = polar_decompose(pts)
    assert_allclose(theta, [np.pi / 4, np.pi / 4, np.pi / 4, np.pi / 4, 0.0], atol=1e-15)
    assert_allclose(polar_integrate(theta, lengths, root), pts, atol=1e-15)


def test_unwrap_matches_numpy() -> None:
    theta = np.cumsum(RNG.uniform(-3.0, 3.0, size=(7, 50)), axis=-1)
    wrapped = np.angle(np.exp(1j * theta))
    assert_allclose(unwrap(wrapped), np.unwrap(wrapped, axis=-1), atol=1e-12)
    assert_allclose(unwrap(wrapped) - unwrap(wrapped)[..., :1], theta - theta[..., :1], atol=1e-9)


def test_jitter_reversal_changes_only_its_own_segment() -> None:
    # A straight line with one jitter step that points (almost) backwards,
    # once just above and once just below the exact reversal.
    x = np.linspace(0, 1, 30)
    base = np.stack([x, np.zeros_like(x)], -1)
    angles = []
    for eps in (1e-3, -1e-3):
        p = base.copy()
        p[15] = p[14] + 0.01 * np.array([-1.0, eps])  # the reversed step
        th, ln, root = polar_decompose(p)
        assert_allclose(polar_integrate(th, ln, root), p, atol=1e-12)
        angles.append(th)
    others = np.delete(np.arange(29), [14])
    assert_allclose(angles[0][others], angles[1][others], atol=1e-2)
    assert abs(angles[0][14] - angles[1][14]) == pytest.approx(2 * np.pi, abs=0.01)


@pytest.mark.parametrize("k", [-3, -1, 1, 4])
def test_align_turns_removes_whole_turns_between_keys(k: int) -> None:
    base = RNG.uniform(-1, 1, 10)
    keys = np.stack([base, base + 2 * np.pi * k + 0.3, base + 2 * np.pi * (k - 2) + 0.6])
    aligned = align_turns(keys)
    assert_allclose(aligned[0], base, atol=1e-12)
    assert_allclose(aligned[1], base + 0.3, atol=1e-12)
    assert_allclose(aligned[2], base + 0.6, atol=1e-12)


@pytest.mark.parametrize(("n_in", "n_out"), [(2, 5), (7, 7), (40, 9)])
def test_resample_line_even_arc_length(n_in: int, n_out: int) -> None:
    poly = _wiggle(n_in, seed=n_in) if n_in > 2 else np.array([[0.0, 0.0], [3.0, 4.0]])
    out = resample_line(poly, n_out)
    assert out.shape == (n_out, 2)
    assert_allclose(out[[0, -1]], poly[[0, -1]], atol=1e-12)
    assert np.max(_dist_to_polyline(out, poly)) < 1e-9
    # Evenly spaced along the polyline: arc-length position of each output point.
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    cum = np.concatenate([[0], np.cumsum(seg)])
    pos = []
    for p in out:
        d = _dist_to_polyline(np.repeat(p[None], 1, 0), poly)[0]
        assert d < 1e-9
        k = int(
            np.argmin(
                [_dist_to_polyline(p[None], poly[i : i + 2])[0] for i in range(len(poly) - 1)]
            )
        )
        pos.append(cum[k] + np.linalg.norm(p - poly[k]))
    assert_allclose(pos, np.linspace(0, cum[-1], n_out), rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize(
    ("points", "n", "match"),
    [
        ([[0, 0]], 4, "N >= 2"),
        ([[1, 1], [1, 1]], 4, "zero length"),
        ([[0, 0], [1, 1]], 1, "n_points"),
        ([[0, 0], [np.nan, 1]], 3, "non-finite"),
    ],
)
def test_resample_line_rejects_bad_input(points, n, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match=match):
        resample_line(points, n)


# -- Hermite / Catmull-Rom ------------------------------------------------------
def test_hermite_through_keys_and_reproduces_linear() -> None:
    times = np.array([0.0, 0.1, 0.45, 0.5, 1.0])
    values = RNG.normal(size=(5, 3, 2))
    assert_allclose(hermite_catmull_rom(times, values, times), values, atol=1e-12)
    lin = 2.0 + 3.0 * times
    t = np.linspace(-0.2, 1.2, 57)
    assert_allclose(hermite_catmull_rom(times, lin, t), 2 + 3 * np.clip(t, 0, 1), atol=1e-12)


def test_hermite_two_keys_is_linear_and_one_key_constant() -> None:
    t = np.linspace(0, 1, 11)
    assert_allclose(hermite_catmull_rom([0.0, 1.0], [2.0, 4.0], t), 2 + 2 * t, atol=1e-12)
    assert_allclose(hermite_catmull_rom([0.3], [[1.0, 2.0]], t), np.tile([1.0, 2.0], (11, 1)))


def test_hermite_derivative_matches_central_differences_and_is_continuous() -> None:
    times = np.array([0.0, 0.3, 0.35, 0.8, 1.0])
    values = RNG.normal(size=(5, 4))
    h = 1e-6
    t = np.linspace(0.01, 0.99, 31)
    num = hermite_catmull_rom(times, values, t + h) - hermite_catmull_rom(times, values, t - h)
    num /= 2 * h
    assert_allclose(hermite_catmull_rom(times, values, t, derivative=True), num, atol=1e-5)
    left = hermite_catmull_rom(times, values, times[1:-1] - 1e-12, derivative=True)
    right = hermite_catmull_rom(times, values, times[1:-1] + 1e-12, derivative=True)
    assert_allclose(left, right, atol=1e-6)


@pytest.mark.parametrize(
    ("times", "values", "match"),
    [
        ([0.0, 0.0], [1.0, 2.0], "strictly increasing"),
        ([1.0, 0.0], [1.0, 2.0], "strictly increasing"),
        ([0.0, 1.0], [1.0, 2.0, 3.0], "keys on axis 0"),
        ([0.0, np.inf], [1.0, 2.0], "non-finite"),
    ],
)
def test_hermite_rejects_bad_keys(times, values, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match=match):
        hermite_catmull_rom(times, values, [0.5])


def test_smoothstep_is_c1_weight() -> None:
    x = np.linspace(0, 1, 101)
    w = smoothstep(x)
    assert w[0] == 0
    assert w[-1] == 1
    assert np.all(np.diff(w) >= 0)
    h = 1e-7
    assert abs(smoothstep(h)[()] / h) < 1e-5
    assert abs((1 - smoothstep(1 - h)[()]) / h) < 1e-5


# -- keyframed DLOA -------------------------------------------------------------
def _keys_general(m: int, n: int) -> tuple[np.ndarray, list[np.ndarray]]:
    times = np.sort(np.concatenate([[0.0, 1.0], RNG.uniform(0.1, 0.9, m - 2)]))
    lines = [
        (_rot(RNG.uniform(-3, 3)) @ _wiggle(n, seed=100 + i).T).T + RNG.normal(size=2)
        for i in range(m)
    ]
    return times, lines


@pytest.mark.parametrize(("m", "n"), [(2, 8), (3, 17), (5, 33)])
def test_keyframed_passes_exactly_through_keys(m: int, n: int) -> None:
    times, lines = _keys_general(m, n)
    d = KeyframedDloa(times, lines)
    got = d.evaluate(np.linspace(0, 1, n), times)
    assert_allclose(got, np.stack(lines), atol=1e-12)


def test_keys_with_different_sample_counts_are_resampled() -> None:
    lines = [_wiggle(5, 1), _wiggle(23, 2), _wiggle(11, 3)]
    d = KeyframedDloa([0.0, 0.4, 1.0], lines)
    assert d.s_grid.size == 23
    for tk, key in zip([0.0, 0.4, 1.0], lines, strict=True):
        x = d.evaluate(d.s_grid, [tk])[0]
        assert np.max(_dist_to_polyline(x, key)) < 1e-9
        assert_allclose(x, resample_line(key, 23), atol=1e-12)
    d2 = KeyframedDloa([0.0, 1.0], [_wiggle(5, 1), _wiggle(5, 2)], n_points=9)
    assert d2.s_grid.size == 9


def test_local_length_preserved() -> None:
    n = 12
    a = _wiggle(n, 5)
    th, ln, root = polar_decompose(a)
    # Second key: new angles everywhere; lengths changed on the odd segments only.
    th2 = th + RNG.uniform(-2, 2, th.size)
    ln2 = ln.copy()
    ln2[1::2] *= RNG.uniform(0.3, 3.0, ln2[1::2].size)
    b = polar_integrate(th2, ln2, root + np.array([1.0, -2.0]))
    d = KeyframedDloa([0.0, 1.0], [a, b])
    x = d.evaluate(d.s_grid, np.linspace(0, 1, 101))
    seg = np.linalg.norm(np.diff(x, axis=1), axis=-1)
    assert_allclose(seg[:, 0::2], np.broadcast_to(ln[0::2], seg[:, 0::2].shape), rtol=1e-9)
    # The changed ones do change, monotonically between the key lengths.
    assert np.all(seg[:, 1::2].min(0) >= np.minimum(ln, ln2)[1::2] * (1 - 1e-9))
    assert np.all(seg[:, 1::2].max(0) <= np.maximum(ln, ln2)[1::2] * (1 + 1e-9))


def test_cartesian_interpolation_would_not_preserve_length() -> None:
    # Guard for the previous test: the property is not trivial for these keys.
    a = np.array([[0.0, 0.0], [1.0, 0.0]])
    b = np.array([[0.0, 0.0], [np.cos(3.0), np.sin(3.0)]])
    d = KeyframedDloa([0.0, 1.0], [a, b])
    mid_polar = np.linalg.norm(np.diff(d.line(0.5, 2), axis=0))
    mid_cart = np.linalg.norm(np.diff(0.5 * (a + b), axis=0))
    assert mid_polar == pytest.approx(1.0, rel=1e-9)
    assert mid_cart < 0.2


@pytest.mark.parametrize("m", [3, 5])
def test_c1_in_t_at_interior_keys(m: int) -> None:
    times, lines = _keys_general(m, 16)
    d = KeyframedDloa(times, lines)
    h = 1e-7
    s = np.linspace(0, 1, 16)
    for tk in times[1:-1]:
        x = d.evaluate(s, [tk - h, tk, tk + h])
        left = (x[1] - x[0]) / h
        right = (x[2] - x[1]) / h
        speed = np.max(np.abs(right))
        assert speed > 1e-2  # the motion is not trivially at rest
        # One-sided differences agree up to O(h |x''|) + rounding: relative 1e-3.
        assert np.max(np.abs(right - left)) < 1e-3 * speed


@pytest.mark.parametrize("angles", [[0.0, 0.7], [0.3, 2.0, -1.0], [0.0, 3.5, 6.0, 9.0]])
def test_rotated_keys_interpolate_rigidly(angles: list[float]) -> None:
    shape = _wiggle(20, 9)
    lines = [(_rot(a) @ shape.T).T + RNG.normal(size=2) for a in angles]
    times = np.linspace(0, 1, len(angles))
    d = KeyframedDloa(times, lines)
    x = d.evaluate(d.s_grid, np.linspace(0, 1, 77))
    ref = np.linalg.norm(shape[:, None] - shape[None], axis=-1)
    got = np.linalg.norm(x[:, :, None] - x[:, None, :], axis=-1)
    assert_allclose(got, np.broadcast_to(ref, got.shape), atol=1e-9 * np.ptp(shape))
    # Rotation, not reflection: signed area of consecutive triples keeps its sign.
    cross = lambda p: np.cross(p[..., 1:-1, :] - p[..., :-2, :], p[..., 2:, :] - p[..., 1:-1, :])  # noqa: E731
    assert_allclose(cross(x), np.broadcast_to(cross(shape), cross(x).shape), atol=1e-9)


def test_polar_view_matches_psi_and_generic() -> None:
    times, lines = _keys_general(3, 10)
    d = KeyframedDloa(times, lines)
    t = np.linspace(0, 1, 50)
    p = d.polar(t, 9)
    assert_allclose(p.points(), d.evaluate(d.s_grid, t), atol=1e-12)
    p4 = d.polar(t, 4)
    assert p4.theta.shape == (50, 4)
    assert_allclose(p4.points(), d.evaluate(np.linspace(0, 1, 5), t), atol=1e-12)


@pytest.mark.parametrize(
    ("times", "lines", "match"),
    [
        ([0.0, 1.0], [[[0, 0], [1, 0]]], "as many key lines"),
        ([0.5, 0.5], [[[0, 0], [1, 0]], [[0, 0], [1, 0]]], "strictly increasing"),
        ([0.0, 1.0], [[[0, 0], [1, 0]], [[1, 1], [1, 1]]], "zero length"),
        ([0.0, 1.0], [[[0, 0], [1, 0]], [[1, 1]]], "N >= 2"),
        ([0.0, 1.0], [[[0, 0], [1, 0]], [[1, 1], [np.nan, 0]]], "non-finite"),
    ],
)
def test_keyframed_rejects_bad_input(times, lines, match) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(DloaError, match=match):
        KeyframedDloa(times, lines)


def test_blend_polar_endpoints_and_turn_choice() -> None:
    f, n = 5, 3
    a = PolarLines(RNG.normal(size=(f, n)), RNG.uniform(1, 2, (f, n)), RNG.normal(size=(f, 2)))
    b = PolarLines(a.theta + 4 * np.pi + 0.2, RNG.uniform(1, 2, (f, n)), RNG.normal(size=(f, 2)))
    w = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    out = blend_polar(a, b, w)
    assert_allclose(out.theta[0], a.theta[0], atol=1e-12)
    assert_allclose(out.theta[-1], a.theta[-1] + 0.2, atol=1e-12)  # whole turns removed
    assert_allclose(out.lengths[[0, -1]], [a.lengths[0], b.lengths[-1]], atol=1e-12)
    assert_allclose(out.root[2], 0.5 * (a.root[2] + b.root[2]), atol=1e-12)
    with pytest.raises(DloaError, match="weight needs"):
        blend_polar(a, b, [0.5])
