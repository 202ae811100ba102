"""The FK evaluator on hand-computed cases of Blender's pose rules."""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching import quaternion as quat
from space_time_sketch.stc_core.matching.fk import pose_heads_tails, pose_matrices, to_world
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose, rest_pose_from_bones

RNG = np.random.default_rng(11)


def _two_bones(mode: str = "FULL", inherit_rotation: bool = True, child_dir=(0, 1, 0)):
    """Parent along +Y from the origin (length 1), child from the parent's tail."""
    tail = np.array([0.0, 1.0, 0.0]) + np.asarray(child_dir, dtype=float)
    return rest_pose_from_bones(
        ["parent", "child"],
        [-1, 0],
        [[0, 0, 0], [0, 1, 0]],
        [[0, 1, 0], tail],
        inherit_scale=("FULL", mode),
        inherit_rotation=[True, inherit_rotation],
    )


def _pose(rp, rot=None, scale=None, loc=None, frames: int = 1):
    b = rp.n_bones
    q = quat.identity((frames, b)) if rot is None else np.asarray(rot, dtype=float)
    s = np.ones((frames, b, 3)) if scale is None else np.asarray(scale, dtype=float)
    return pose_matrices(rp, q, s, loc)


def _axis_lengths(m: np.ndarray) -> np.ndarray:
    return np.linalg.norm(m[:3, :3], axis=0)


def test_rest_channels_give_the_rest_matrices() -> None:
    heads = RNG.normal(size=(6, 3))
    rp = rest_pose_from_bones(
        [f"b{i}" for i in range(6)], [-1, 0, 1, 0, 3, 3], heads, heads + RNG.normal(size=(6, 3))
    )
    pose = _pose(rp, frames=2)
    np.testing.assert_allclose(pose, np.broadcast_to(rp.matrices, pose.shape), atol=1e-12)
    h, t = pose_heads_tails(rp, pose)
    np.testing.assert_allclose(h[0], rp.heads, atol=1e-12)
    np.testing.assert_allclose(t[0], rp.tails, atol=1e-12)


def test_root_pose_is_rest_matrix_times_basis() -> None:
    rp = make_chain_rest_pose([[1, 2, 3], [1, 2, 5]])  # along +Z, length 2
    q = quat.from_axis_angle([1.0, 0, 0], 0.4)
    loc = np.array([0.5, -1.0, 2.0])
    s = np.array([2.0, 3.0, 4.0])
    pose = _pose(rp, q[None, None], s[None, None], loc[None, None])[0, 0]
    basis = np.eye(4)
    basis[:3, :3] = quat.to_matrix(q) * s
    basis[:3, 3] = loc
    np.testing.assert_allclose(pose, rp.matrices[0] @ basis, atol=1e-12)


def test_bent_chain_tail_positions() -> None:
    # Root along +Y, rotated 90° about Z: the whole chain points along -X.
    rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 3, 0]])
    q = quat.identity((1, 2))
    q[0, 0] = quat.from_axis_angle([0, 0, 1.0], np.pi / 2)
    q[0, 1] = quat.from_axis_angle([1.0, 0, 0], np.pi / 2)  # child bends toward +Z
    h, t = pose_heads_tails(rp, _pose(rp, q))
    np.testing.assert_allclose(h[0], [[0, 0, 0], [-1, 0, 0]], atol=1e-12)
    np.testing.assert_allclose(t[0], [[-1, 0, 0], [-1, 0, 2]], atol=1e-12)


def test_unnormalised_quaternions_are_normalised() -> None:
    rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    q = np.tile(quat.from_axis_angle([0.3, 0.1, 1.0], 0.8), (1, 2, 1))
    np.testing.assert_allclose(_pose(rp, 3.0 * q), _pose(rp, q), atol=1e-12)


def test_full_scale_moves_connected_child_to_the_scaled_tail() -> None:
    rp = _two_bones("FULL")
    s = np.ones((1, 2, 3))
    s[0, 0] = [1.0, 2.0, 1.0]
    pose = _pose(rp, scale=s)[0]
    h, t = pose_heads_tails(rp, pose[None])
    np.testing.assert_allclose(h[0, 1], [0, 2, 0], atol=1e-12)
    np.testing.assert_allclose(t[0, 1], [0, 4, 0], atol=1e-12)  # the child inherits the 2× too
    np.testing.assert_allclose(_axis_lengths(pose[1]), [1, 2, 1], atol=1e-12)


@pytest.mark.parametrize("mode", ["NONE", "NONE_LEGACY"])
def test_no_scale_inheritance_keeps_unit_axes_but_follows_the_tail(mode: str) -> None:
    rp = _two_bones(mode)
    s = np.ones((1, 2, 3))
    s[0, 0] = [3.0, 2.0, 0.5]
    pose = _pose(rp, scale=s)[0]
    np.testing.assert_allclose(_axis_lengths(pose[1]), [1, 1, 1], atol=1e-12)
    np.testing.assert_allclose(pose[1][:3, 3], [0, 2, 0], atol=1e-12)


def test_hinge_keeps_rest_orientation_but_follows_the_parent_tail() -> None:
    rp = _two_bones("FULL", inherit_rotation=False)
    q = quat.identity((1, 2))
    q[0, 0] = quat.from_axis_angle([0, 0, 1.0], np.pi / 2)
    pose = _pose(rp, q)[0]
    np.testing.assert_allclose(pose[1][:3, :3], rp.matrices[1][:3, :3], atol=1e-12)
    np.testing.assert_allclose(pose[1][:3, 3], [-1, 0, 0], atol=1e-12)


def test_hinge_with_full_scale_takes_the_parent_axis_lengths() -> None:
    rp = _two_bones("FULL", inherit_rotation=False)
    q = quat.identity((1, 2))
    q[0, 0] = quat.from_axis_angle([0, 0, 1.0], 0.3)
    s = np.ones((1, 2, 3))
    s[0, 0] = [1.5, 2.0, 0.5]
    pose = _pose(rp, q, s)[0]
    # Rest orientation of the parent (identity) rescaled by the parent's axis lengths.
    np.testing.assert_allclose(pose[1][:3, :3], np.diag([1.5, 2.0, 0.5]), atol=1e-12)


def test_aligned_puts_parent_scale_on_the_childs_own_axes() -> None:
    # Child rotated 90° about Z relative to the parent (points along -X).
    rp = _two_bones("ALIGNED", child_dir=(-1, 0, 0))
    s = np.ones((1, 2, 3))
    s[0, 0] = [2.0, 1.0, 1.0]
    pose_aligned = _pose(rp, scale=s)[0]
    # ALIGNED: the parent's X scale (2) lands on the child's X axis.
    np.testing.assert_allclose(_axis_lengths(pose_aligned[1]), [2, 1, 1], atol=1e-12)
    rp_full = _two_bones("FULL", child_dir=(-1, 0, 0))
    pose_full = _pose(rp_full, scale=s)[0]
    # FULL: the parent's X scale stretches the child's Y (which lies along parent -X).
    np.testing.assert_allclose(_axis_lengths(pose_full[1]), [1, 2, 1], atol=1e-12)


def test_average_uses_the_cube_root_of_the_parent_volume() -> None:
    rp = _two_bones("AVERAGE", child_dir=(1, 0, 0))
    s = np.ones((1, 2, 3))
    s[0, 0] = [8.0, 1.0, 1.0]
    pose = _pose(rp, scale=s)[0]
    np.testing.assert_allclose(_axis_lengths(pose[1]), [2, 2, 2], atol=1e-12)
    r = pose[1][:3, :3] / 2.0
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)


def test_fix_shear_removes_shear_and_keeps_volume() -> None:
    child_dir = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)  # 45° from the parent's Y
    s = np.ones((1, 2, 3))
    s[0, 0] = [3.0, 1.0, 1.0]
    full = _pose(_two_bones("FULL", child_dir=child_dir), scale=s)[0][1][:3, :3]
    fixed = _pose(_two_bones("FIX_SHEAR", child_dir=child_dir), scale=s)[0][1][:3, :3]
    gram_full = full.T @ full
    assert abs(gram_full[0, 1]) > 0.5  # FULL is visibly sheared here
    gram = fixed.T @ fixed
    np.testing.assert_allclose(gram - np.diag(np.diag(gram)), 0.0, atol=1e-9)
    assert np.linalg.det(fixed) == pytest.approx(np.linalg.det(full), rel=1e-9)
    # The Y axis keeps its direction (orthogonalisation is around Y).
    np.testing.assert_allclose(
        fixed[:, 1] / np.linalg.norm(fixed[:, 1]), full[:, 1] / np.linalg.norm(full[:, 1])
    )


def test_connected_bones_ignore_location_disconnected_use_it() -> None:
    rp = rest_pose_from_bones(
        ["a", "b", "c"],
        [-1, 0, 0],
        [[0, 0, 0], [0, 1, 0], [1, 0, 0]],
        [[0, 1, 0], [0, 2, 0], [1, 1, 0]],
    )
    assert rp.connected.tolist() == [False, True, False]
    loc = np.zeros((1, 3, 3))
    loc[0, 1] = [5.0, 5.0, 5.0]
    loc[0, 2] = [0.0, 0.5, 0.0]
    h, _ = pose_heads_tails(rp, _pose(rp, loc=loc))
    np.testing.assert_allclose(h[0, 1], [0, 1, 0], atol=1e-12)
    np.testing.assert_allclose(h[0, 2], [1, 0.5, 0], atol=1e-12)


def test_frames_are_independent() -> None:
    rp = make_chain_rest_pose(RNG.normal(size=(5, 3)))
    q = quat.normalize(RNG.normal(size=(3, 4, 4)))
    s = RNG.uniform(0.5, 2.0, size=(3, 4, 3))
    together = _pose(rp, q, s, frames=3)
    for f in range(3):
        alone = _pose(rp, q[f : f + 1], s[f : f + 1])
        np.testing.assert_allclose(together[f], alone[0], atol=1e-12)


def test_to_world_applies_the_object_matrix() -> None:
    w = np.eye(4)
    w[:3, 3] = [1, 2, 3]
    w[:3, :3] *= 2.0
    rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0]], world=w)
    np.testing.assert_allclose(to_world(rp, rp.tails), [[1, 4, 3]])


@pytest.mark.parametrize(
    ("rot", "scale", "message"),
    [
        (np.ones((1, 3, 4)), None, "rotations: expected shape"),
        (np.ones((2, 4)), None, "rotations: expected shape"),
        (np.full((1, 2, 4), np.nan), None, "rotations: non-finite"),
        (np.ones((1, 2, 4)), np.ones((1, 2, 2)), "scales: expected shape"),
    ],
)
def test_bad_channels_raise(rot: np.ndarray, scale, message: str) -> None:
    rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    with pytest.raises(MatchError, match=message):
        pose_matrices(rp, rot, scale)
