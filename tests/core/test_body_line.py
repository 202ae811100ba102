"""Body-line paths through the bone tree and their DLOA parameters."""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.rig import RestPose, rest_pose_from_bones
from space_time_sketch.stc_core.matching.view import PlaneView

FRONT = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])  # looks along +Y


def creature() -> RestPose:
    """hips (up) with a tail hanging from its head and a spine/neck/head from its tail,
    an arm on the chest, and a separate prop bone (second tree)."""
    names = ["hips", "tail.001", "tail.002", "spine", "chest", "head", "arm", "prop"]
    parents = [-1, 0, 1, 0, 3, 4, 4, -1]
    heads = [
        [0, 0, 1.0],
        [0, 0.0, 1.0],
        [0, 0.5, 0.6],
        [0, 0, 1.5],
        [0, 0, 2.0],
        [0, 0, 2.6],
        [0.2, 0, 2.4],
        [3, 0, 0],
    ]
    tails = [
        [0, 0, 1.5],
        [0, 0.5, 0.6],
        [0, 1.0, 0.0],
        [0, 0, 2.0],
        [0, 0, 2.6],
        [0, 0, 3.0],
        [1.0, 0, 2.4],
        [3, 0, 1],
    ]
    return rest_pose_from_bones(names, parents, heads, tails)


@pytest.mark.parametrize(
    ("a", "b", "names", "dirs", "top"),
    [
        (
            "tail.002",
            "head",
            ("tail.002", "tail.001", "hips", "spine", "chest", "head"),
            [-1, -1, 1, 1, 1, 1],
            "hips",
        ),
        (
            "head",
            "tail.002",
            ("head", "chest", "spine", "hips", "tail.001", "tail.002"),
            [-1, -1, -1, -1, 1, 1],
            "hips",
        ),
        ("hips", "head", ("hips", "spine", "chest", "head"), [1, 1, 1, 1], "hips"),
        ("head", "spine", ("head", "chest", "spine"), [-1, -1, -1], "spine"),
        ("arm", "head", ("arm", "chest", "head"), [-1, 1, 1], "chest"),
        ("chest", "chest", ("chest",), [1], "chest"),
    ],
)
def test_paths(a: str, b: str, names: tuple[str, ...], dirs: list[int], top: str) -> None:
    line = body_line_path(creature(), a, b)
    assert line.names == names
    assert line.directions.tolist() == dirs
    assert line.names[line.top] == top
    assert line.top_bone == creature().index(top)


def test_path_joints_follow_the_line() -> None:
    rp = creature()
    line = body_line_path(rp, "tail.002", "head")
    j = line.joints(rp)
    # Consecutive bones meet where the path says, except where there is an offset
    # (the tail hangs from the hips' head, not from its tail).
    np.testing.assert_allclose(j[0, 1], j[1, 0])
    np.testing.assert_allclose(j[1, 1], j[2, 0])  # tail.001 head = hips head
    np.testing.assert_allclose(j[2, 1], j[3, 0])
    np.testing.assert_allclose(j[0, 0], rp.tails[rp.index("tail.002")])


@pytest.mark.parametrize(
    ("a", "b", "message"),
    [
        ("tail.002", "nose", "no bone 'nose'"),
        ("wing", "head", "no bone 'wing'"),
        ("prop", "head", "'prop' and 'head' are not connected"),
    ],
)
def test_bad_paths(a: str, b: str, message: str) -> None:
    with pytest.raises(MatchError, match=message):
        body_line_path(creature(), a, b)


def test_s_values_are_cumulative_projected_lengths() -> None:
    rp = creature()
    line = body_line_path(rp, "tail.002", "head")
    s = line.s_values(rp, FRONT)
    # Seen from the front (along +Y) the tail bones project to their Z extent only.
    projected = np.array([0.6, 0.4, 0.5, 0.5, 0.6, 0.4])
    np.testing.assert_allclose(s, np.r_[0.0, np.cumsum(projected)] / projected.sum(), atol=1e-12)
    np.testing.assert_allclose(line.projected_lengths(rp, FRONT), projected, atol=1e-12)


def test_bone_along_the_view_takes_no_dloa_length() -> None:
    rp = rest_pose_from_bones(
        ["a", "b", "c"],
        [-1, 0, 1],
        [[0, 0, 0], [0, 0, 1], [0, 2, 1]],
        [[0, 0, 1], [0, 2, 1], [0, 2, 2]],
    )
    s = body_line_path(rp, "a", "c").s_values(rp, FRONT)
    np.testing.assert_allclose(s, [0.0, 0.5, 0.5, 1.0], atol=1e-12)


def test_line_parallel_to_the_view_is_rejected() -> None:
    rp = rest_pose_from_bones(["a", "b"], [-1, 0], [[0, 0, 0], [0, 1, 0]], [[0, 1, 0], [0, 2, 0]])
    with pytest.raises(MatchError, match="a -> b: projects to a point"):
        body_line_path(rp, "a", "b").s_values(rp, FRONT)
