"""A body line whose top bone's parent is posed by another line (paper §5.1, §7.1).

A wing chain hangs off a spine that turns and stretches from frame to frame.
Matched on top of the spine's posed matrices (``parent_pose``), the wing
evaluated by Blender's pose rules (:func:`.fk.pose_matrices`, spine channels and
wing channels together) follows the wing's own DLOA; given the parent's rest
pose explicitly, nothing changes.
"""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching import quaternion as quat
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.fk import pose_heads_tails, pose_matrices, to_world
from space_time_sketch.stc_core.matching.matcher import MatchOptions, MatchResult, match_body_line
from space_time_sketch.stc_core.matching.rig import (
    INHERIT_SCALE_MODES,
    RestPose,
    rest_pose_from_bones,
)
from space_time_sketch.stc_core.matching.view import PlaneView
from test_matching import S_GRID, arc_dloa, camera, dloa_at, signed_angle_deg, world_matrix

FRAMES = 9
SIDE = PlaneView([0.3, 0, 0], [0, 1, 0], [0, 0, 1])  # looks along -X, the wing's plane
SPINE = ("spine.000", "spine.002")
WING = ("wing", "wing_tip")
ANGLE_TOL_DEG = 1e-6  # the solve is closed form: directions are exact up to rounding
LENGTH_TOL = 1e-9
SAME_TOL = 1e-12


def winged(wing_mode: str = "FULL", tip_mode: str = "FULL", world: bool = False) -> RestPose:
    """A spine of three bones along +X and a two-bone wing off the middle one, along +Y."""
    names = ["spine.000", "spine.001", "spine.002", "wing", "wing_tip"]
    heads = [[0, 0, 1], [0.5, 0, 1], [1.0, 0, 1], [0.3 + 0.45, 0.05, 1.1], [0.75, 0.45, 1.15]]
    tails = [[0.5, 0, 1], [1.0, 0, 1], [1.5, 0, 1], [0.75, 0.45, 1.15], [0.75, 0.9, 1.1]]
    return rest_pose_from_bones(
        names,
        [-1, 0, 1, 1, 3],
        heads,
        tails,
        rolls=[0, 0.2, 0, 0.4, -0.3],
        inherit_scale=["FULL", "FULL", "FULL", wing_mode, tip_mode],
        world=world_matrix() if world else None,
    )


def spine_channels(rest: RestPose) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rotations, scales and locations (F, B, ...) turning and stretching the spine about
    every axis; the wing's channels at rest."""
    t = np.linspace(0.0, 1.0, FRAMES)
    rot = np.zeros((FRAMES, rest.n_bones, 4))
    rot[..., 0] = 1.0
    scl = np.ones((FRAMES, rest.n_bones, 3))
    loc = np.zeros((FRAMES, rest.n_bones, 3))
    for b, axis in ((0, [0.2, 1.0, 0.3]), (1, [1.0, 0.4, -0.5])):
        rot[:, b] = quat.from_axis_angle(np.asarray(axis) / np.linalg.norm(axis), 1.2 * t - 0.4)
        k = 1.0 + 0.4 * np.sin(3 * t + b)
        scl[:, b] = np.stack([1 / np.sqrt(k), k, 1 / np.sqrt(k)], axis=-1)
    loc[:, 0] = np.stack([0.3 * t, 0.1 * t, -0.2 * t], axis=-1)
    return rot, scl, loc


def wing_dloa() -> np.ndarray:
    """A wing flapping on its plane, in drawing coordinates, (F, S, 2)."""
    return arc_dloa(FRAMES, np.array([0.1, 1.1]), 0.9, heading=0.5, bend=2.0)


def solve_wing(
    rest: RestPose, view, dloa: np.ndarray, posed: bool, **opts: bool
) -> tuple[MatchResult, np.ndarray]:
    """The wing matched on the turning spine (or, ``posed=False``, on its rest pose) and
    the whole rig's evaluated pose matrices (F, B, 4, 4)."""
    rot, scl, loc = spine_channels(rest)
    parent = rest.index("spine.001")
    spine_pose = pose_matrices(rest, rot, scl, loc)
    line = body_line_path(rest, *WING)
    res = match_body_line(
        rest,
        line,
        view,
        dloa,
        S_GRID,
        options=MatchOptions(**opts),
        parent_pose=spine_pose[:, parent] if posed else None,
    )
    wing = list(line.bones)
    rot[:, wing], scl[:, wing] = res.rotations[:, wing], res.scales[:, wing]
    loc[:, wing] = res.locations[:, wing]
    return res, pose_matrices(rest, rot, scl, loc)


def image_errors(rest: RestPose, view, res: MatchResult, pose: np.ndarray, dloa: np.ndarray):
    """Per frame and wing bone: angle (degrees) between the bone's image and its DLOA
    segment, and the ratio of their lengths."""
    line = body_line_path(rest, *WING)
    h, t = pose_heads_tails(rest, pose)
    idx = list(line.bones)
    h2, t2 = view.project(to_world(rest, h[:, idx])), view.project(to_world(rest, t[:, idx]))
    bone = (t2 - h2) * line.directions[None, :, None]
    x = dloa_at(dloa, res.s_values)
    seg = x[:, 1:] - x[:, :-1]
    ratio = np.linalg.norm(bone, axis=-1) / np.linalg.norm(seg, axis=-1)
    return np.abs(signed_angle_deg(bone, seg)), ratio


@pytest.mark.parametrize("world", [False, True])
@pytest.mark.parametrize("place_root", [False, True])
def test_wing_on_a_turning_spine_follows_its_dloa(world: bool, place_root: bool) -> None:
    rest = winged(world=world)
    dloa = wing_dloa()
    res, pose = solve_wing(rest, SIDE, dloa, True, place_root=place_root)
    angle, ratio = image_errors(rest, SIDE, res, pose, dloa)
    assert angle.max() < ANGLE_TOL_DEG
    assert np.abs(ratio - 1.0).max() < LENGTH_TOL
    wing, parent = rest.index("wing"), rest.index("spine.001")
    head = pose[:, wing, :3, 3]
    if place_root:  # the root is on the DLOA, as for a line the hierarchy does not carry
        start = SIDE.unproject_to_plane(dloa[:, 0], to_world(rest, rest.heads[wing]))
        assert np.abs(to_world(rest, head) - start).max() < 1e-9
    else:  # carried: the root stays at its rest place in the posed parent's frame
        carried = pose[:, parent] @ np.linalg.inv(rest.matrices[parent]) @ rest.matrices[wing]
        assert np.abs(head - carried[:, :3, 3]).max() < 1e-12
    # Solved on the spine's rest pose instead, the evaluated wing turns with the spine.
    res_rest, pose_rest = solve_wing(rest, SIDE, dloa, False, place_root=place_root)
    assert image_errors(rest, SIDE, res_rest, pose_rest, dloa)[0].max() > 5.0


@pytest.mark.parametrize("wing_mode", INHERIT_SCALE_MODES)
@pytest.mark.parametrize("tip_mode", ["FULL", "ALIGNED"])
def test_every_inherit_mode_of_the_wing(wing_mode: str, tip_mode: str) -> None:
    """What the wing inherits from the posed spine follows Blender's parent transform."""
    rest = winged(wing_mode, tip_mode)
    dloa = wing_dloa()
    res, pose = solve_wing(rest, SIDE, dloa, True, place_root=False)
    angle, ratio = image_errors(rest, SIDE, res, pose, dloa)
    assert angle.max() < ANGLE_TOL_DEG, wing_mode
    assert np.abs(ratio - 1.0).max() < LENGTH_TOL, wing_mode


@pytest.mark.parametrize("perspective", [False, True])
def test_camera_views(perspective: bool) -> None:
    """Seen through a camera (each bone turning about the ray through its own head when
    in perspective), the wing's image directions follow its DLOA."""
    rest = winged()
    view = camera(perspective, eye=(9.0, 3.0, 2.0), target=(0.7, 0.4, 1.1))
    rot, scl, loc = spine_channels(rest)
    wing_head = to_world(rest, pose_matrices(rest, rot, scl, loc)[:, rest.index("wing"), :3, 3])
    # A DLOA starting at the wing root's image (where the spine carries it) in the frame.
    start = view.project(wing_head)
    dloa = arc_dloa(FRAMES, np.zeros(2), 0.12, heading=0.8, bend=2.0) + start[:, None, :]
    res, pose = solve_wing(rest, view, dloa, True, place_root=False, stretch=False)
    angle, _ = image_errors(rest, view, res, pose, dloa)
    assert angle.max() < ANGLE_TOL_DEG


@pytest.mark.parametrize("perspective", [False, True])
@pytest.mark.parametrize("stretch", [False, True])
def test_the_parent_rest_pose_given_explicitly_changes_nothing(
    perspective: bool, stretch: bool
) -> None:
    rest = winged("ALIGNED") if perspective else winged()
    view = camera(perspective, eye=(9.0, 3.0, 2.0), target=(0.7, 0.4, 1.1)) if perspective else SIDE
    dloa = wing_dloa()
    if perspective:
        dloa = 0.1 * dloa
    line = body_line_path(rest, *WING)
    opts = MatchOptions(stretch=stretch)
    parent = np.broadcast_to(rest.matrices[rest.index("spine.001")], (FRAMES, 4, 4))
    at_rest = match_body_line(rest, line, view, dloa, S_GRID, options=opts)
    given = match_body_line(rest, line, view, dloa, S_GRID, options=opts, parent_pose=parent)
    for name in ("rotations", "scales", "locations", "target_lengths", "theta", "line_pose"):
        np.testing.assert_allclose(
            getattr(given, name), getattr(at_rest, name), rtol=0, atol=SAME_TOL, err_msg=name
        )
    assert np.array_equal(given.degenerate, at_rest.degenerate)


@pytest.mark.parametrize(
    ("line", "pose", "message"),
    [
        (SPINE, np.tile(np.eye(4), (FRAMES, 1, 1)), "bone 'spine.000' has no parent"),
        (WING, np.eye(4), r"parent_pose of bone 'wing' \(parent 'spine.001'\).*shape"),
        (WING, np.full((FRAMES, 4, 4), np.nan), "'wing'.*frame 0: non-finite"),
        (WING, np.zeros((FRAMES, 4, 4)), "'wing'.*singular"),
        (WING, [["a"]], "'wing'.*not numbers"),
    ],
)
def test_bad_parent_pose(line: tuple[str, str], pose: object, message: str) -> None:
    rest = winged()
    with pytest.raises(MatchError, match=message):
        match_body_line(
            rest, body_line_path(rest, *line), SIDE, wing_dloa(), S_GRID, parent_pose=pose
        )
