"""Keys from solved poses: only the bones that need them, and sparse Bézier keys that
keep the posed motion within 0.5 % of the body length of the every-frame keys.

The motion comes from the whole core solve (a hand-drawn-like path stroke matched to a
rig with branches off the line) and is re-posed with the FK evaluator that follows
Blender's rules, so the checks measure what Blender shows.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from scipy.interpolate import CubicHermiteSpline
from space_time_sketch.stc_core.errors import KeyFitError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.keys.fitting import (
    bezier_channel,
    evaluate_channel,
    every_frame_channels,
    fit_keys,
    motion_error,
    pose_from_channels,
    sparse_channels,
    thin_channels,
)
from space_time_sketch.stc_core.matching.controls import ControlLine
from space_time_sketch.stc_core.matching.rig import RestPose, rest_pose_from_bones
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.solve import (
    BakeSettings,
    Solution,
    key_channels,
    load_shot,
    scale_only_bones,
    solve_shot,
    solve_stroke_file,
)
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE, StrokeFile, StrokeRecord
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = PlaneView(DEFAULT_PLANE.origin, DEFAULT_PLANE.u, DEFAULT_PLANE.v)
FRACTION = 0.005


def dragonish() -> RestPose:
    """A 6-bone spine along +X with a two-bone leg and a one-bone wing off it."""
    names = ["root", "s0", "s1", "s2", "s3", "s4", "s5", "leg", "shin", "wing"]
    parents = [-1, 0, 1, 2, 3, 4, 5, 3, 7, 4]
    heads = [[0, 0, 0]] + [[x, 0, 1.0] for x in np.arange(6) * 0.5]
    heads += [[1.0, 0.05, 1.0], [1.1, 0.1, 0.5], [1.5, 0.0, 1.0]]
    tails = [[0, 0.3, 0]] + [[x + 0.5, 0, 1.0] for x in np.arange(6) * 0.5]
    tails += [[1.1, 0.1, 0.5], [1.0, 0.1, 0.0], [1.9, 0.3, 1.4]]
    return rest_pose_from_bones(names, parents, heads, tails)


def path_stroke(seed: int = 0, tremor: float = 2e-4) -> Stroke:
    rng = np.random.default_rng(seed)
    n = 300
    u = np.linspace(0.0, 1.0, n)
    w = u + 0.06 * np.sin(2 * np.pi * u)
    pts = np.c_[12.0 * w, 1.0 + 1.2 * np.sin(2.5 * np.pi * w)]
    pts += rng.normal(0.0, 12.0 * tremor, (n, 2))
    t = np.cumsum(np.r_[0.0, rng.uniform(0.006, 0.012, n - 1)])
    return Stroke(pts, times=t)


def solved(stretch: bool = True, seed: int = 0) -> tuple[RestPose, Solution]:
    rest = dragonish()
    sf = StrokeFile((StrokeRecord(path_stroke(seed)),), plane=DEFAULT_PLANE, source="test")
    settings = BakeSettings(frames=(1, 120), mode="path", stretch=stretch)
    return rest, solve_stroke_file(sf, rest, ("s0", "s5"), FRONT, settings)


def line_names(rest: RestPose, sol: Solution) -> list[str]:
    return [rest.names[i] for i in sol.body_line.bones]


# -- which bones get keys --------------------------------------------------------------------


def test_keyed_bones_are_the_line_and_its_compensated_children() -> None:
    rest, sol = solved()
    line = line_names(rest, sol)
    extra = [n for n in sol.bone_names if n not in line]
    # The leg, its shin (sheared by the leg's compensation) and the wing hang off
    # stretched spine bones; the rig's root above the line is never keyed.
    assert set(extra) == {"leg", "shin", "wing"}
    assert "root" not in sol.bone_names
    for n in extra:
        b = sol.bone_names.index(n)
        assert np.max(np.abs(sol.scales[:, b] - 1.0)) > 1e-6, n


def test_rigid_bones_key_only_the_line() -> None:
    rest, sol = solved(stretch=False)
    assert list(sol.bone_names) == sorted(line_names(rest, sol), key=rest.index)


def test_compensated_children_are_keyed_on_scale_only() -> None:
    rest, sol = solved()
    line = set(line_names(rest, sol))
    scale_only = [n for n in sol.bone_names if n not in line]
    chans = every_frame_channels(
        sol.bone_names, sol.frames, sol.rotations, sol.scales, sol.locations, scale_only=scale_only
    )
    props = {(c.bone, c.prop) for c in chans}
    for n in scale_only:
        assert {p for b, p in props if b == n} == {"scale"}
    for n in line:
        assert (n, "rotation_quaternion") in props and (n, "scale") in props
    assert all(c.n_keys == sol.frames.shape[0] for c in chans)


def test_scale_only_bones_are_the_compensated_children() -> None:
    rest, sol = solved()
    line = set(line_names(rest, sol))
    children = [n for n in sol.bone_names if n not in line]
    assert children and list(scale_only_bones([sol])) == children


def test_controls_of_a_control_line_are_keyed_in_full() -> None:
    # The controls are off the deformation line the solution was matched on, yet
    # they carry the evaluated solve's rotations: none of them is scale-only.
    _, sol = solved()
    children = scale_only_bones([sol])
    controls = ("leg", "wing")
    ctl = dataclasses.replace(
        sol,
        bone_names=controls,
        rotations=sol.rotations[:, :2],
        scales=sol.scales[:, :2],
        locations=sol.locations[:, :2],
        control_line=ControlLine(("leg", "wing"), controls, sol.body_line, None),
    )
    assert scale_only_bones([ctl]) == ()
    # A bone some line keys in full is keyed in full in the merged keys.
    assert set(scale_only_bones([sol, ctl])) == set(children) - set(controls)
    assert set(children) - set(controls)


# -- fitting ---------------------------------------------------------------------------------


def test_bezier_keys_evaluate_as_the_hermite_spline() -> None:
    rng = np.random.default_rng(3)
    x = np.cumsum(rng.uniform(1.0, 9.0, 8))
    y = rng.normal(size=8)
    m = rng.normal(size=8)
    ch = bezier_channel("b", "scale", 0, x, y, m)
    at = np.linspace(x[0], x[-1], 400)
    np.testing.assert_allclose(
        evaluate_channel(ch, at), CubicHermiteSpline(x, y, m)(at), atol=1e-12
    )
    # The two handles of a key are collinear with it: one slope, ALIGNED in Blender.
    assert ch.handle_left is not None and ch.handle_right is not None
    left = (ch.co[:, 1] - ch.handle_left[:, 1]) / (ch.co[:, 0] - ch.handle_left[:, 0])
    right = (ch.handle_right[:, 1] - ch.co[:, 1]) / (ch.handle_right[:, 0] - ch.co[:, 0])
    np.testing.assert_allclose(left, m, atol=1e-12)
    np.testing.assert_allclose(right, m, atol=1e-12)


def test_fit_keys_stays_within_each_tolerance() -> None:
    rng = np.random.default_rng(4)
    f = np.arange(1.0, 201.0)
    vals = np.stack([np.sin(f / 17.0), np.cos(f / 5.0) + rng.normal(0, 1e-3, 200), f / 200])
    tol = np.array([1e-4, 5e-3, 1e-9])
    fit = fit_keys(f, vals, tol)
    for c in range(3):
        ch = bezier_channel("b", "scale", c, f[fit.indices], fit.values[c], fit.slopes[c])
        assert np.max(np.abs(evaluate_channel(ch, f) - vals[c])) <= tol[c] * (1 + 1e-9)
    assert fit.indices[0] == 0 and fit.indices[-1] == 199
    assert len(fit.indices) < 60


def test_zero_tolerance_reproduces_every_sample() -> None:
    rng = np.random.default_rng(5)
    f = np.arange(0.0, 40.0)
    vals = rng.normal(size=(2, 40))
    fit = fit_keys(f, vals, [0.0, 0.0])
    assert fit.indices.tolist() == list(range(40))
    np.testing.assert_allclose(fit.values, vals, atol=1e-9)


@pytest.mark.parametrize(
    ("frames", "values", "tol", "message"),
    [
        (np.arange(5.0), np.zeros((2, 4)), [0.1, 0.1], "expected frames"),
        (np.arange(5.0), np.zeros((2, 5)), [0.1], "expected frames"),
        (np.arange(5.0), np.zeros((1, 5)), [-1.0], "tolerances must be >= 0"),
    ],
)
def test_fit_keys_bad_input(frames: object, values: object, tol: object, message: str) -> None:
    with pytest.raises(KeyFitError, match=message):
        fit_keys(frames, values, tol)  # type: ignore[arg-type]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sparse_keys_pose_within_half_a_percent_of_body_length(seed: int) -> None:
    rest, sol = solved(seed=seed)
    line = line_names(rest, sol)
    scale_only = [n for n in sol.bone_names if n not in line]
    body = float(rest.lengths[list(sol.body_line.bones)].sum())
    args = (sol.bone_names, sol.frames, sol.rotations, sol.scales, sol.locations)
    dense = every_frame_channels(*args, scale_only=scale_only)
    sparse = sparse_channels(
        rest, *args, body_length=body, fraction=FRACTION, scale_only=scale_only
    )
    assert [(c.bone, c.prop, c.index) for c in sparse] == [(c.bone, c.prop, c.index) for c in dense]
    assert all(c.is_bezier for c in sparse)
    assert motion_error(rest, dense, sparse, sol.frames) <= FRACTION * body
    n_dense = sum(c.n_keys for c in dense)
    n_sparse = sum(c.n_keys for c in sparse)
    assert n_sparse * 1.5 <= n_dense, (n_sparse, n_dense)
    # Rotation channels stay sign-continuous: neighbouring frames' quaternions agree.
    rot, _, _ = pose_from_channels(rest, sparse, sol.frames)
    idx = [rest.index(n) for n in line]
    dots = np.einsum("fbc,fbc->fb", rot[1:, idx], rot[:-1, idx])
    norms = np.linalg.norm(rot[1:, idx], axis=-1) * np.linalg.norm(rot[:-1, idx], axis=-1)
    assert np.all(dots / norms > 0.99)


def test_thinned_channels_keep_the_group_error_with_fewer_keys() -> None:
    # A wave and a channel that barely moves share keys in fit_keys; alone, the
    # still one needs far fewer, and the group's error stays within 1 on every frame.
    f = np.arange(0.0, 120.0)
    y = np.stack([np.sin(2 * np.pi * f / 10.0), 0.002 * np.sin(2 * np.pi * f / 10.0) + 1e-4 * f])
    tol = 1e-3

    def err(fit: np.ndarray, at: np.ndarray) -> np.ndarray:
        return np.asarray(np.max(np.abs(fit - y[:, at]), axis=0) / tol)

    shared = fit_keys(f, y, [0.0, 0.0], error=err, prune=True)
    thinned = thin_channels(f, y, shared, err)
    assert len(thinned) == 2
    curves = np.stack(
        [
            evaluate_channel(
                bezier_channel("b", "scale", 0, f[k.indices], k.values[0], k.slopes[0]), f
            )
            for k in thinned
        ]
    )
    assert np.max(err(curves, np.arange(f.shape[0]))) <= 1.0 + 1e-9
    for k in thinned:
        assert set(k.indices.tolist()) <= set(shared.indices.tolist())
        assert k.indices[0] == 0 and k.indices[-1] == f.shape[0] - 1
    assert thinned[0].indices.shape[0] <= shared.indices.shape[0]
    assert 2 * thinned[1].indices.shape[0] <= shared.indices.shape[0], (
        thinned[1].indices.shape[0],
        shared.indices.shape[0],
    )


def test_sparse_channels_key_each_channel_where_it_needs_it() -> None:
    # The channels of a key group no longer all carry the group's keys: a
    # quaternion's w moves little on a planar path and needs fewer keys than x, y, z.
    rest, sol = solved()
    line = line_names(rest, sol)
    scale_only = [n for n in sol.bone_names if n not in line]
    body = float(rest.lengths[list(sol.body_line.bones)].sum())
    args = (sol.bone_names, sol.frames, sol.rotations, sol.scales, sol.locations)
    dense = every_frame_channels(*args, scale_only=scale_only)
    sparse = sparse_channels(
        rest, *args, body_length=body, fraction=FRACTION, scale_only=scale_only
    )
    assert motion_error(rest, dense, sparse, sol.frames) <= FRACTION * body
    groups: dict[tuple[str, str], list[int]] = {}
    for c in sparse:
        groups.setdefault((c.bone, c.prop), []).append(c.n_keys)
    uneven = [g for g, n in groups.items() if len(n) > 1 and min(n) < max(n)]
    assert len(uneven) >= len(groups) // 2, groups


def test_sparse_keys_bad_input() -> None:
    rest, sol = solved()
    args = (sol.bone_names, sol.frames, sol.rotations, sol.scales, sol.locations)
    with pytest.raises(KeyFitError, match="body length must be a positive number"):
        sparse_channels(rest, *args, body_length=0.0)
    with pytest.raises(KeyFitError, match="fraction must be a positive number"):
        sparse_channels(rest, *args, body_length=1.0, fraction=float("nan"))
    names = ("nope", *sol.bone_names[1:])
    with pytest.raises(KeyFitError, match="no bone named 'nope'"):
        sparse_channels(rest, names, *args[1:], body_length=1.0)
    with pytest.raises(KeyFitError, match="rotations must have shape"):
        sparse_channels(rest, sol.bone_names, sol.frames, sol.rotations[:, :1], body_length=1.0)


# -- squash and stretch: the lamp's hops ------------------------------------------------------

#: The demo lamp's joints (``addon/batch/demo_rig.py``), base to shade.
LAMP_JOINTS = [
    (0.0, 0.0, 0.04),
    (0.0, 0.0, 0.12),
    (0.14, 0.0, 0.5),
    (-0.02, 0.0, 0.86),
    (0.2, 0.0, 0.96),
]
#: The issue's goal for sparse keys on the demo shots.
GOAL_RATIO = 5.0


def test_stretched_chain_keeps_few_keys_within_the_bound() -> None:
    # The lamp's hops stretch its arm to 3x and squash its base: a child's wanted
    # pose under a parent fitted slightly off in scale has some shear, and the
    # lever of a rotation error grows with the stretch, frame by frame.
    names = ["base", "arm", "arm.001", "head"]
    rest = rest_pose_from_bones(
        names, [-1, 0, 1, 2], LAMP_JOINTS[:-1], LAMP_JOINTS[1:], connected=[0, 1, 1, 1]
    )
    shot = load_shot(package_data_path("strokes", "hops.json"))
    assert shot.plane is not None and shot.frame_range is not None
    p = shot.plane
    view = PlaneView(np.asarray(p.origin), np.asarray(p.u), np.asarray(p.v))
    sols = solve_shot(shot, rest, ("base", "head"), view, BakeSettings(frames=shot.frame_range))
    assert float(np.max(sols[0].scales)) > 2.5  # the shot does stretch
    dense = key_channels(rest, sols, "every-frame")
    sparse = key_channels(rest, sols, "sparse")
    body = float(rest.lengths[list(sols[0].body_line.bones)].sum())
    assert motion_error(rest, dense, sparse, sols[0].frames) <= FRACTION * body
    ratio = sum(c.n_keys for c in dense) / sum(c.n_keys for c in sparse)
    assert ratio >= GOAL_RATIO, ratio


# -- fitting cost: pruning tries every key at once -------------------------------------------


def test_pruning_judges_all_keys_in_a_few_batched_error_calls() -> None:
    # A smooth curve keyed on every third frame: most keys can go. Pruning must try
    # the drops in batches (one error call for all keys whose window changed), not
    # one call per key, and still keep every frame within the tolerance.
    f = np.arange(1.0, 241.0)
    vals = np.stack([np.sin(f / 23.0), np.cos(f / 31.0)])
    tol = np.array([2e-4, 2e-4])
    calls: list[int] = []

    def error(fit: np.ndarray, at: np.ndarray) -> np.ndarray:
        calls.append(at.shape[0])
        return np.max(np.abs(fit - vals[:, at]), axis=0) / tol[0]

    start = np.arange(0, 240, 3)
    fit = fit_keys(f, vals, tol, start, error=error, prune=True)
    n_start = np.union1d(start, [239]).shape[0]
    assert len(fit.indices) * 3 < n_start, (len(fit.indices), n_start)
    # The add phase needs one call (the start keys already fit); each pruning round one.
    assert len(calls) <= 12, len(calls)
    for c in range(2):
        ch = bezier_channel("b", "scale", c, f[fit.indices], fit.values[c], fit.slopes[c])
        assert np.max(np.abs(evaluate_channel(ch, f) - vals[c])) <= tol[c] * (1 + 1e-9)


def test_drop_tests_refit_each_window_by_least_squares() -> None:
    # The batched drop test of key p refits keys p - 1 and p + 1 (p's window ends
    # held) on the window's frames: the same solution as a plain least-squares
    # solve of that window, for inner keys and those next to the ends.
    from space_time_sketch.stc_core.keys.fitting import (  # lazy: private helpers under test
        _drop_tests,
        _hermite_basis,
        _solve_fit,
    )

    rng = np.random.default_rng(11)
    x = np.arange(0.0, 90.0)
    y = np.stack([np.sin(x / 9.0), np.cos(x / 7.0) + rng.normal(0, 1e-3, 90)])
    knots = np.array([0, 7, 15, 22, 36, 41, 55, 63, 77, 89])
    seg, w = _hermite_basis(x, knots)
    coef = _solve_fit(seg, w, y, knots.shape[0], np.gradient(y, x, axis=1)[:, knots])
    test = np.arange(1, knots.shape[0] - 1)
    _, refit = _drop_tests(x, y, knots, coef, test, lambda fit, at: np.zeros(at.shape[0]))
    for t, p in enumerate(test):
        a, b = max(p - 2, 0), min(p + 2, knots.shape[0] - 1)
        local = np.r_[knots[a:p], knots[p + 1 : b + 1]]
        lo, hi = int(local[0]), int(local[-1])
        s, wl = _hermite_basis(x[lo : hi + 1], local - lo)
        design = np.zeros((hi - lo + 1, 2 * local.shape[0]))
        np.add.at(design, (np.arange(hi - lo + 1)[:, None], 2 * s[:, None] + np.arange(4)), wl)
        held = np.r_[coef[2 * a : 2 * a + 2], coef[2 * b : 2 * b + 2]]
        rhs = y[:, lo : hi + 1].T - design[:, [0, 1, -2, -1]] @ held
        want = np.linalg.lstsq(design[:, 2:-2], rhs, rcond=None)[0]
        got = np.r_[refit[t, 0:2]] if p - 1 > a else np.empty((0, 2))
        if p + 1 < b:
            got = np.r_[got, refit[t, 2:4]]
        np.testing.assert_allclose(got, want, rtol=1e-6, atol=1e-9)


@pytest.mark.parametrize("seed", [21, 22, 23])
def test_batched_drop_tests_equal_one_at_a_time(seed: int) -> None:
    # All candidate drops are tested in one pass (windows stacked, one error call):
    # each key's verdict and refit must be what testing that key alone gives, on
    # random channels judged by a whole-group (non-separable) error.
    from space_time_sketch.stc_core.keys.fitting import (  # lazy: private helpers under test
        _drop_tests,
        _hermite_basis,
        _solve_fit,
    )

    rng = np.random.default_rng(seed)
    n = 160
    x = np.cumsum(rng.uniform(0.5, 1.5, n))  # uneven frame spacing
    y = np.cumsum(rng.normal(0.0, 0.05, (3, n)), axis=1) + np.sin(x / 11.0)
    knots = np.unique(np.r_[0, rng.choice(np.arange(1, n - 1), 30, replace=False), n - 1])
    seg, w = _hermite_basis(x, knots)
    coef = _solve_fit(seg, w, y, knots.shape[0], np.gradient(y, x, axis=1)[:, knots])
    calls: list[int] = []
    tol = [1.0]

    def group_error(fit: np.ndarray, at: np.ndarray) -> np.ndarray:
        calls.append(at.shape[0])
        d = fit - y[:, at]
        return np.sqrt(np.sum(d * d, axis=0)) * (1.0 + 0.01 * x[at]) / tol[0]

    test = np.arange(1, knots.shape[0] - 1)
    # The loosest tolerance at which some drops fail: some pass, some fail (a real check).
    for tol[0] in (0.5, 0.2, 0.1, 0.05, 0.02, 0.01):
        calls.clear()
        ok, refit = _drop_tests(x, y, knots, coef, test, group_error)
        if not ok.all():
            break
    assert len(calls) == 1  # one error call judges every window
    assert 0 < int(ok.sum()) < test.shape[0], (tol[0], int(ok.sum()))
    for t, p in enumerate(test):
        ok_1, refit_1 = _drop_tests(x, y, knots, coef, np.array([p]), group_error)
        assert bool(ok_1[0]) == bool(ok[t]), f"key {p}: batched {ok[t]}, alone {ok_1[0]}"
        np.testing.assert_allclose(refit[t], refit_1[0], rtol=1e-12, atol=1e-14)


def test_small_spd_solve_matches_lapack() -> None:
    from space_time_sketch.stc_core.keys.fitting import _solve_small_spd  # lazy: private

    rng = np.random.default_rng(12)
    m = rng.normal(size=(50, 4, 6))
    a = m @ np.swapaxes(m, 1, 2) + 1e-3 * np.eye(4)
    rhs = rng.normal(size=(50, 4, 3))
    np.testing.assert_allclose(_solve_small_spd(a, rhs), np.linalg.solve(a, rhs), rtol=1e-8)
