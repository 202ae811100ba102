"""Matching a skeleton to a DLOA (paper §6), checked by evaluating the result with FK.

Every check re-evaluates the returned pose channels with the FK evaluator (which
follows Blender's rules) and measures the posed bones in the view, so the tests
see what Blender will show rather than the solver's own bookkeeping.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching.body_line import BodyLine, body_line_path
from space_time_sketch.stc_core.matching.fk import pose_heads_tails, pose_matrices, to_world
from space_time_sketch.stc_core.matching.matcher import MatchOptions, MatchResult, match_body_line
from space_time_sketch.stc_core.matching.rig import (
    INHERIT_SCALE_MODES,
    RestPose,
    make_chain_rest_pose,
    rest_pose_from_bones,
)
from space_time_sketch.stc_core.matching.view import CameraView, PlaneView

FRONT = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])  # looks along +Y
ANGLE_TOL_DEG = 0.5
LENGTH_TOL = 0.01
S_GRID = np.linspace(0.0, 1.0, 65)


# -- rigs, views and DLOAs -----------------------------------------------------------------


def creature() -> RestPose:
    """Hips pointing up, a tail from the hips' head (offset), spine -> chest -> head from the
    hips' tail, an arm on the chest (off any spine line)."""
    names = ["root", "hips", "tail.001", "tail.002", "spine", "chest", "head", "arm"]
    parents = [-1, 0, 1, 2, 1, 4, 5, 5]
    heads = [
        [0, 0, 0],
        [0, 0, 1.0],
        [0, 0.1, 0.95],
        [0, 0.4, 0.55],
        [0, 0, 1.5],
        [0, 0, 2.0],
        [0, 0, 2.6],
        [0.2, 0, 2.4],
    ]
    tails = [
        [0, 0.5, 0],
        [0, 0, 1.5],
        [0, 0.4, 0.55],
        [0, 0.7, 0.05],
        [0, 0, 2.0],
        [0, 0, 2.6],
        [0, 0, 3.0],
        [1.0, 0.1, 2.4],
    ]
    return rest_pose_from_bones(names, parents, heads, tails, rolls=[0, 0.3, 0, 1, 0, -0.5, 0, 0])


def vertical_chain(n: int = 5, **kwargs: object) -> RestPose:
    j = np.zeros((n + 1, 3))
    j[:, 2] = np.linspace(0.0, 2.0, n + 1)
    return make_chain_rest_pose(j, **kwargs)  # type: ignore[arg-type]


def offset_chain() -> RestPose:
    """Disconnected bones: each one starts a little off its parent's tail."""
    heads = np.array([[0, 0, 0], [0.15, 0, 1.1], [0.3, 0.1, 2.0], [0.2, -0.1, 3.1]])
    dirs = np.array([[0.1, 0, 1], [0.2, 0.1, 0.8], [-0.1, 0, 1], [0.0, 0.2, 0.9]])
    return rest_pose_from_bones(
        ["a", "b", "c", "d"], [-1, 0, 1, 2], heads, heads + dirs, rolls=[0.1, 0.5, -0.3, 2]
    )


def random_chain(seed: int, n: int = 6) -> RestPose:
    rng = np.random.default_rng(seed)
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1)[:, None]
    return make_chain_rest_pose(
        np.vstack([np.zeros(3), np.cumsum(dirs * rng.uniform(0.3, 1.0, (n, 1)), axis=0)]),
        rolls=rng.uniform(-3, 3, n),
    )


def world_matrix() -> np.ndarray:
    w = np.eye(4)
    c, s = np.cos(0.6), np.sin(0.6)
    w[:3, :3] = 1.7 * np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    w[:3, 3] = [2.0, -1.0, 0.5]
    return w


def look_at(eye: np.ndarray, target: np.ndarray) -> np.ndarray:
    fwd = (target - eye) / np.linalg.norm(target - eye)
    x = np.cross(fwd, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    m = np.eye(4)
    m[:3, 0], m[:3, 1], m[:3, 2], m[:3, 3] = x, np.cross(x, fwd), -fwd, eye
    return m


def camera(perspective: bool, eye=(4.0, -9.0, 2.5), target=(0.0, 0.0, 1.5)) -> CameraView:
    cam = look_at(np.array(eye), np.array(target))
    if perspective:
        near, far, sx = 0.1, 100.0, 2.8
        proj = np.array(
            [
                [sx, 0, 0, 0],
                [0, sx * 16 / 9, 0, 0],
                [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
                [0, 0, -1, 0],
            ]
        )
    else:
        proj = np.diag([0.3, 0.3 * 16 / 9, -0.02, 1.0])
        proj[2, 3] = -1.0
    return CameraView(proj @ np.linalg.inv(cam), cam, perspective=perspective)


def arc_dloa(
    frames: int, start: np.ndarray, length: float, heading: float, bend: float
) -> np.ndarray:
    """(F, S, 2) arcs of the given length whose curvature grows from 0 to ``bend`` over time
    and whose heading wobbles."""
    t = np.linspace(0.0, 1.0, frames)[:, None]
    kappa = bend * t
    ang = heading + 0.3 * np.sin(6 * t) + kappa * S_GRID[None, :] * length
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1)
    step = length / (S_GRID.size - 1)
    pts = np.concatenate([np.zeros((frames, 1, 2)), np.cumsum(d[:, :-1] * step, axis=1)], axis=1)
    return pts + start


def rest_dloa(rest: RestPose, line: BodyLine, view, frames: int = 1) -> np.ndarray:
    """The projected rest body line as a DLOA (joints at their own s)."""
    s = line.s_values(rest, view)
    ends = view.project(to_world(rest, line.joints(rest)))
    pts = np.vstack([ends[:, 0], ends[-1:, 1]])
    keep = np.r_[True, np.diff(s) > 0]
    xy = np.stack([np.interp(S_GRID, s[keep], pts[keep, i]) for i in range(2)], axis=-1)
    return np.broadcast_to(xy, (frames, *xy.shape)).copy()


# -- measuring the result ----------------------------------------------------------------------


@dataclass
class Posed:
    heads: np.ndarray  # (F, B, 3) world
    tails: np.ndarray
    pose: np.ndarray  # (F, B, 4, 4) armature


def evaluate(rest: RestPose, res: MatchResult) -> Posed:
    pose = pose_matrices(rest, res.rotations, res.scales, res.locations)
    h, t = pose_heads_tails(rest, pose)
    return Posed(to_world(rest, h), to_world(rest, t), pose)


def dloa_at(dloa: np.ndarray, s: np.ndarray) -> np.ndarray:
    """The DLOA at parameters s, frame by frame with np.interp (independent of the solver)."""
    out = np.empty((dloa.shape[0], s.size, 2))
    for f in range(dloa.shape[0]):
        for i in range(2):
            out[f, :, i] = np.interp(s, S_GRID, dloa[f, :, i])
    return out


def signed_angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return np.degrees(np.arctan2(cross, np.sum(a * b, axis=-1)))


def direction_errors(rest, line, view, res, dloa, posed=None) -> np.ndarray:
    """Angle (degrees) between each line bone's projected direction along the path and the
    DLOA segment it covers, (F, K)."""
    posed = posed or evaluate(rest, res)
    idx = list(line.bones)
    h2, t2 = view.project(posed.heads[:, idx]), view.project(posed.tails[:, idx])
    bone_dir = (t2 - h2) * line.directions[None, :, None]
    x = dloa_at(dloa, res.s_values)
    return np.abs(signed_angle_deg(bone_dir, x[:, 1:] - x[:, :-1]))


def run(rest, a, b, view, dloa, **kw):
    line = body_line_path(rest, a, b)
    res = match_body_line(rest, line, view, dloa, S_GRID, **kw)
    return line, res


# -- cases ------------------------------------------------------------------------------------

CASES = {
    "in-plane chain": (vertical_chain(), "bone.000", "bone.004", FRONT, (0.0, 0.0), 2.0),
    "disconnected offsets": (offset_chain(), "a", "d", FRONT, (0.0, 0.0), 3.0),
    "through the root": (creature(), "tail.002", "head", FRONT, (0.5, 0.3), 2.9),
    "head down to the tail": (creature(), "head", "tail.002", FRONT, (0.0, 3.0), 2.9),
    "every orientation": (
        random_chain(3),
        "bone.000",
        "bone.005",
        PlaneView([0, 0, 0], [0.3, 0.9, 0.2], [-0.5, 0.1, 0.8]),
        (0.1, 0.2),
        2.5,
    ),
    "world matrix": (
        make_chain_rest_pose([*vertical_chain().heads.tolist(), [0, 0, 2.0]], world=world_matrix()),
        "bone.000",
        "bone.004",
        PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1]),
        (2.0, 0.5),
        3.0,
    ),
}
ORTHO_CASES = list(CASES)


@pytest.mark.parametrize("name", ORTHO_CASES)
@pytest.mark.parametrize("twist", [False, True])
def test_directions_lengths_and_root_in_plane_views(name: str, twist: bool) -> None:
    rest, a, b, view, start, length = CASES[name]
    dloa = arc_dloa(9, np.array(start), length, heading=1.2, bend=2.0)
    gamma = np.outer(np.linspace(0, 1, 9), 1.5 * S_GRID) if twist else None
    line, res = run(rest, a, b, view, dloa, twist=gamma)
    assert not res.degenerate.any()
    posed = evaluate(rest, res)
    assert direction_errors(rest, line, view, res, dloa, posed).max() < ANGLE_TOL_DEG
    # Squash & stretch: Blender-evaluated lengths are the targets, and (orthographic
    # view) the projected lengths are the DLOA's segment lengths.
    idx = list(line.bones)
    lengths = np.linalg.norm(posed.tails[:, idx] - posed.heads[:, idx], axis=-1)
    scale = float(np.cbrt(abs(np.linalg.det(rest.world[:3, :3]))))
    np.testing.assert_allclose(lengths, res.target_lengths * scale, rtol=LENGTH_TOL)
    proj = view.project(posed.tails[:, idx]) - view.project(posed.heads[:, idx])
    x = dloa_at(dloa, res.s_values)
    seg = np.linalg.norm(x[:, 1:] - x[:, :-1], axis=-1)
    np.testing.assert_allclose(np.linalg.norm(proj, axis=-1), seg, rtol=LENGTH_TOL)
    # The root of the line touches the DLOA.
    assert res.root_placed
    k = line.top
    head_2d = view.project(posed.heads[:, line.top_bone])
    np.testing.assert_allclose(head_2d, x[:, line.head_s_index(k)], atol=1e-9)


@pytest.mark.parametrize("perspective", [True, False])
def test_camera_views(perspective: bool) -> None:
    rest = creature()
    view = camera(perspective)
    base = rest_dloa(rest, body_line_path(rest, "tail.002", "head"), view, frames=7)
    # Bend the projected rest line over time: rotate each point about the start by an
    # angle growing along the line.
    t = np.linspace(0, 1, 7)[:, None]
    ang = 0.9 * t * S_GRID[None, :]
    rel = base - base[:, :1]
    c, s = np.cos(ang), np.sin(ang)
    dloa = base[:, :1] + np.stack(
        [c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1
    )
    line, res = run(rest, "tail.002", "head", view, dloa)
    assert not res.degenerate.any()
    posed = evaluate(rest, res)
    assert direction_errors(rest, line, view, res, dloa, posed).max() < ANGLE_TOL_DEG
    idx = list(line.bones)
    lengths = np.linalg.norm(posed.tails[:, idx] - posed.heads[:, idx], axis=-1)
    np.testing.assert_allclose(lengths, res.target_lengths, rtol=LENGTH_TOL)
    x = dloa_at(dloa, res.s_values)
    np.testing.assert_allclose(
        view.project(posed.heads[:, line.top_bone]), x[:, line.head_s_index(line.top)], atol=1e-9
    )


@pytest.mark.parametrize("mode", INHERIT_SCALE_MODES)
@pytest.mark.parametrize("inherit_rotation", [True, False])
def test_every_inherit_mode(mode: str, inherit_rotation: bool) -> None:
    n = 5
    rest = vertical_chain(
        n,
        inherit_scale=("FULL",) + (mode,) * (n - 1),
        inherit_rotation=[True] + [inherit_rotation] * (n - 1),
    )
    dloa = arc_dloa(6, np.zeros(2), 3.0, heading=0.4, bend=2.5)
    line, res = run(rest, "bone.000", "bone.004", FRONT, dloa)
    assert res.stretch.max() > 1.2
    posed = evaluate(rest, res)
    assert direction_errors(rest, line, FRONT, res, dloa, posed).max() < ANGLE_TOL_DEG
    idx = list(line.bones)
    lengths = np.linalg.norm(posed.tails[:, idx] - posed.heads[:, idx], axis=-1)
    np.testing.assert_allclose(lengths, res.target_lengths, rtol=LENGTH_TOL)
    # The solver's own idea of the pose is what FK evaluates from its channels.
    np.testing.assert_allclose(posed.pose[:, idx], res.line_pose, atol=1e-9)


@pytest.mark.parametrize("volume", [True, False])
def test_volume_preservation_scales_the_cross_axes(volume: bool) -> None:
    rest = vertical_chain(4)
    dloa = arc_dloa(5, np.zeros(2), 3.2, heading=1.0, bend=1.0)
    line, res = run(rest, "bone.000", "bone.003", FRONT, dloa, options=MatchOptions(volume=volume))
    posed = evaluate(rest, res)
    cols = np.linalg.norm(posed.pose[:, list(line.bones), :3, :3], axis=-2)
    k = res.stretch
    assert np.abs(k - 1).max() > 0.3  # the case really stretches
    np.testing.assert_allclose(cols[..., 1], k, rtol=1e-9)
    cross = 1 / np.sqrt(k) if volume else np.ones_like(k)
    np.testing.assert_allclose(cols[..., 0], cross, rtol=1e-9)
    np.testing.assert_allclose(cols[..., 2], cross, rtol=1e-9)


def test_without_stretch_lengths_stay() -> None:
    rest = vertical_chain(4)
    dloa = arc_dloa(5, np.zeros(2), 4.0, heading=1.0, bend=1.0)
    line, res = run(rest, "bone.000", "bone.003", FRONT, dloa, options=MatchOptions(stretch=False))
    posed = evaluate(rest, res)
    idx = list(line.bones)
    lengths = np.linalg.norm(posed.tails[:, idx] - posed.heads[:, idx], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(rest.lengths[idx], lengths.shape))
    assert direction_errors(rest, line, FRONT, res, dloa, posed).max() < ANGLE_TOL_DEG


def test_stretch_limits_clamp() -> None:
    rest = vertical_chain(4)
    dloa = arc_dloa(3, np.zeros(2), 20.0, heading=1.0, bend=0.5)
    opts = MatchOptions(max_stretch=2.0)
    line, res = run(rest, "bone.000", "bone.003", FRONT, dloa, options=opts)
    np.testing.assert_allclose(res.stretch, 2.0)
    posed = evaluate(rest, res)
    idx = list(line.bones)
    lengths = np.linalg.norm(posed.tails[:, idx] - posed.heads[:, idx], axis=-1)
    np.testing.assert_allclose(lengths, np.broadcast_to(2.0 * rest.lengths[idx], lengths.shape))


def test_children_off_the_line_keep_their_length() -> None:
    rest = creature()
    dloa = arc_dloa(6, np.zeros(2), 4.5, heading=1.4, bend=1.5)  # stretches the spine
    _, res = run(rest, "hips", "head", FRONT, dloa)
    assert res.stretch.max() > 1.3
    posed = evaluate(rest, res)
    arm = rest.index("arm")
    cols = np.linalg.norm(posed.pose[:, arm, :3, :3], axis=-2)
    np.testing.assert_allclose(cols, 1.0, rtol=1e-9)  # parent's stretch divided out
    np.testing.assert_allclose(
        np.linalg.norm(posed.tails[:, arm] - posed.heads[:, arm], axis=-1), rest.lengths[arm]
    )
    # Every bone's evaluated length is the one the result reports.
    np.testing.assert_allclose(np.linalg.norm(posed.tails - posed.heads, axis=-1), res.lengths)


def test_twist_on_a_matched_straight_line_is_a_local_y_rotation() -> None:
    rest = vertical_chain(4)
    line = body_line_path(rest, "bone.000", "bone.003")
    dloa = rest_dloa(rest, line, FRONT, frames=3)
    gamma = np.outer([0.0, 1.0, -2.0], S_GRID**2)  # γ(s, t)
    res = match_body_line(rest, line, FRONT, dloa, S_GRID, twist=gamma)
    s = res.s_values
    for f in range(3):
        g_tail = np.interp(s[1:], S_GRID, gamma[f])  # twist at each bone's tail
        d_gamma = np.diff(np.r_[0.0, g_tail])
        want = np.stack(
            [np.cos(d_gamma / 2), 0 * d_gamma, np.sin(d_gamma / 2), 0 * d_gamma], axis=-1
        )
        got = res.rotations[f, list(line.bones)]
        np.testing.assert_allclose(np.abs(np.sum(got * want, axis=-1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(res.locations, 0.0, atol=1e-12)


@pytest.mark.parametrize(
    ("a", "b", "tangent_z"), [("bone.000", "bone.003", 1.0), ("bone.003", "bone.000", -1.0)]
)
def test_constant_twist_turns_the_line_rigidly_about_the_stroke(
    a: str, b: str, tangent_z: float
) -> None:
    rest = vertical_chain(4)  # bones along +Z, rest X axis = +X
    line = body_line_path(rest, a, b)
    dloa = rest_dloa(rest, line, FRONT, frames=1)
    gamma = np.full((1, S_GRID.size), 0.7)
    res = match_body_line(rest, line, FRONT, dloa, S_GRID, twist=gamma)
    x_axes = evaluate(rest, res).pose[0, :, :3, 0]
    # +X turned by 0.7 about the stroke direction (+Z or -Z).
    want = np.array([np.cos(0.7), tangent_z * np.sin(0.7), 0.0])
    np.testing.assert_allclose(x_axes, np.broadcast_to(want, x_axes.shape), atol=1e-9)


def test_quaternion_signs_are_continuous_while_the_line_spins() -> None:
    rest = vertical_chain(3)
    frames = 120
    ang = np.linspace(0.0, 6 * np.pi, frames)[:, None]  # three full turns
    r = 2.0 * S_GRID[None, :]
    dloa = np.stack([r * np.cos(ang + 0.5 * r), r * np.sin(ang + 0.5 * r)], axis=-1)
    twist = np.broadcast_to(np.linspace(0, 8 * np.pi, frames)[:, None] * S_GRID, dloa.shape[:2])
    line, res = run(rest, "bone.000", "bone.002", FRONT, dloa, twist=twist)
    dots = np.sum(res.rotations[1:] * res.rotations[:-1], axis=-1)
    assert dots.min() > 0.0
    assert direction_errors(rest, line, FRONT, res, dloa).max() < ANGLE_TOL_DEG


def test_each_frame_starts_from_the_rest_pose() -> None:
    rest = offset_chain()
    dloa = arc_dloa(8, np.zeros(2), 3.0, heading=1.0, bend=3.0)
    line = body_line_path(rest, "a", "d")
    together = match_body_line(rest, line, FRONT, dloa, S_GRID)
    for f in (0, 5, 7):
        alone = match_body_line(rest, line, FRONT, dloa[f : f + 1], S_GRID)
        dots = np.abs(np.sum(alone.rotations[0] * together.rotations[f], axis=-1))
        np.testing.assert_allclose(dots, 1.0, atol=1e-12)
        np.testing.assert_allclose(alone.scales[0], together.scales[f], atol=1e-12)


def test_connected_top_bone_cannot_be_placed_but_directions_match() -> None:
    rest = vertical_chain(5)
    dloa = arc_dloa(4, np.array([3.0, 1.0]), 1.6, heading=0.3, bend=1.0)  # away from the rig
    line, res = run(rest, "bone.001", "bone.004", FRONT, dloa)
    assert not res.root_placed
    np.testing.assert_allclose(res.locations, 0.0)
    assert direction_errors(rest, line, FRONT, res, dloa).max() < ANGLE_TOL_DEG


def test_root_far_from_the_line_is_moved_onto_it() -> None:
    rest = offset_chain()
    dloa = arc_dloa(4, np.array([-5.0, 4.0]), 3.0, heading=-0.5, bend=1.0)
    line, res = run(rest, "a", "d", FRONT, dloa)
    posed = evaluate(rest, res)
    np.testing.assert_allclose(FRONT.project(posed.heads[:, 0]), dloa[:, 0], atol=1e-9)
    assert direction_errors(rest, line, FRONT, res, dloa, posed).max() < ANGLE_TOL_DEG


def test_bone_along_the_view_keeps_its_rest_rotation() -> None:
    rest = rest_pose_from_bones(
        ["a", "b", "c"],
        [-1, 0, 1],
        [[0, 0, 0], [0, 0, 1], [0, 1, 1]],
        [[0, 0, 1], [0, 1, 1], [0, 1, 2]],  # b points along the view (+Y)
    )
    dloa = arc_dloa(3, np.zeros(2), 2.5, heading=0.5, bend=1.0)
    line, res = run(rest, "a", "c", FRONT, dloa)
    assert res.degenerate[:, 1].all() and not res.degenerate[:, [0, 2]].any()
    np.testing.assert_allclose(np.abs(res.rotations[:, 1, 0]), 1.0, atol=1e-12)  # identity
    np.testing.assert_allclose(res.stretch[:, 1], 1.0)
    err = direction_errors(rest, line, FRONT, res, dloa)
    assert err[:, [0, 2]].max() < ANGLE_TOL_DEG


def test_collapsed_dloa_gives_finite_clamped_pose() -> None:
    rest = vertical_chain(3)
    dloa = np.zeros((2, S_GRID.size, 2))
    _, res = run(rest, "bone.000", "bone.002", FRONT, dloa)
    assert res.degenerate.all()
    assert np.isfinite(evaluate(rest, res).pose).all()
    np.testing.assert_allclose(res.stretch, MatchOptions().min_stretch)


def test_zero_length_bone_gives_finite_pose() -> None:
    rest = rest_pose_from_bones(
        ["a", "b", "c"],
        [-1, 0, 1],
        [[0, 0, 0], [0, 0, 1], [0, 0, 1]],
        [[0, 0, 1], [0, 0, 1], [0, 0, 2]],
    )
    dloa = arc_dloa(3, np.zeros(2), 2.0, heading=0.5, bend=1.0)
    line, res = run(rest, "a", "c", FRONT, dloa)
    assert res.degenerate[:, 1].all()
    assert np.isfinite(evaluate(rest, res).pose).all()
    err = direction_errors(rest, line, FRONT, res, dloa)
    assert err[:, [0, 2]].max() < ANGLE_TOL_DEG


def test_line_of_another_rig_is_rejected() -> None:
    line = body_line_path(creature(), "hips", "head")
    dloa = arc_dloa(2, np.zeros(2), 2.0, heading=0.5, bend=1.0)
    with pytest.raises(MatchError, match="does not belong to this rig"):
        match_body_line(vertical_chain(), line, FRONT, dloa, S_GRID)


@pytest.mark.parametrize(
    ("points", "grid", "twist", "message"),
    [
        (np.zeros((2, 65)), S_GRID, None, "dloa_points must be"),
        (np.zeros((2, 65, 2)), S_GRID[:-1], None, "s_grid must have S = 65"),
        (np.zeros((2, 65, 2)), S_GRID[::-1], None, "strictly increasing"),
        (np.zeros((2, 65, 2)), S_GRID * 0.5, None, r"cover \[0, 1\]"),
        (np.full((2, 65, 2), np.nan), S_GRID, None, "frame 0: non-finite"),
        (np.zeros((2, 65, 2)), S_GRID, np.zeros((2, 3)), "twist must have shape"),
        (np.zeros((2, 65, 2)), S_GRID, np.full((2, 65), np.inf), "twist: non-finite"),
        (np.zeros((0, 65, 2)), S_GRID, None, "F >= 1"),
    ],
)
def test_bad_input(points, grid, twist, message: str) -> None:
    rest = vertical_chain(3)
    line = body_line_path(rest, "bone.000", "bone.002")
    with pytest.raises(MatchError, match=message):
        match_body_line(rest, line, FRONT, points, grid, twist=twist)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"min_stretch": 0.0}, "min_stretch"),
        ({"max_stretch": 0.5}, "max_stretch"),
        ({"parallel_tolerance": 1.0}, "parallel_tolerance"),
    ],
)
def test_bad_options(kwargs: dict[str, float], message: str) -> None:
    with pytest.raises(MatchError, match=message):
        MatchOptions(**kwargs)  # type: ignore[arg-type]


# -- random rigs never give NaN -------------------------------------------------------------


@st.composite
def random_problem(draw: st.DrawFn):
    n = draw(st.integers(1, 7))
    seed = draw(st.integers(0, 2**31 - 1))
    rng = np.random.default_rng(seed)
    heads = rng.normal(size=(n, 3))
    tails = heads + rng.normal(size=(n, 3)) * rng.uniform(0.05, 2.0, (n, 1))
    connected = rng.random(n) < 0.5
    connected[0] = False
    for i in range(1, n):
        if connected[i]:
            heads[i] = tails[i - 1]
            tails[i] = heads[i] + rng.normal(size=3)
    modes = tuple(rng.choice(INHERIT_SCALE_MODES, size=n))
    rest = rest_pose_from_bones(
        [f"b{i}" for i in range(n)],
        np.arange(n) - 1,
        heads,
        tails,
        rolls=rng.uniform(-3, 3, n),
        connected=connected,
        inherit_scale=modes,
        inherit_rotation=rng.random(n) < 0.8,
    )
    u, v = rng.normal(size=3), rng.normal(size=3)
    view = PlaneView(rng.normal(size=3), u, v)
    frames = draw(st.integers(1, 4))
    samples = draw(st.integers(2, 12))
    pts = rng.normal(size=(frames, samples, 2))
    if samples > 2 and draw(st.booleans()):
        pts[:, 1] = pts[:, 0]  # a collapsed segment
    grid = np.linspace(0, 1, samples)
    twist = rng.normal(size=(frames, samples)) if draw(st.booleans()) else None
    ends = sorted(rng.choice(n, size=2))
    ends = ends[::-1] if draw(st.booleans()) else ends
    opts = MatchOptions(stretch=draw(st.booleans()), volume=draw(st.booleans()))
    return rest, f"b{ends[0]}", f"b{ends[1]}", view, pts, grid, twist, opts


@settings(
    max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.too_slow]
)
@given(random_problem())
def test_random_chains_never_give_nan(problem) -> None:
    rest, a, b, view, pts, grid, twist, opts = problem
    line = body_line_path(rest, a, b)
    refusal = None
    try:
        res = match_body_line(rest, line, view, pts, grid, twist=twist, options=opts)
    except MatchError as exc:
        refusal = str(exc)
    if refusal is not None:  # a line seen end-on is the one refusal allowed
        assert "projects to a point" in refusal
        return
    for arr in (res.rotations, res.scales, res.locations, res.target_lengths, res.line_pose):
        assert np.isfinite(arr).all()
    np.testing.assert_allclose(np.linalg.norm(res.rotations, axis=-1), 1.0, atol=1e-9)
    assert np.isfinite(evaluate(rest, res).pose).all()
    assert (res.stretch >= opts.min_stretch - 1e-12).all()
    assert (res.stretch <= opts.max_stretch + 1e-12).all()
    posed = evaluate(rest, res)
    # FK of the returned channels reproduces the solver's own line poses, and every
    # bone (on the line or hanging off it) has the length the result reports.
    np.testing.assert_allclose(posed.pose[:, list(line.bones)], res.line_pose, atol=1e-8)
    np.testing.assert_allclose(
        np.linalg.norm(posed.tails - posed.heads, axis=-1), res.lengths, rtol=1e-6, atol=1e-9
    )
