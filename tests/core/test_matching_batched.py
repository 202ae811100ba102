"""The batched matcher against the one it replaced, compared live.

``reference_matcher._reference_match`` is the matcher as it was before the batched
rewrite (one pass along the chain per bone). Where its pose is exact — no shear,
i.e. no stretch, or a stretch that stays in the bones' plane of motion — the new one
must give the same channels within 1e-9. Where a stretched parent shears what its
child inherits, the old pose was not exact (X/Z axes not orthogonal, the roll an
approximation) and the two formulations differ; there the new one is checked
against what the matcher promises (directions, lengths, FK agreement).
"""

from __future__ import annotations

import numpy as np
import pytest
from reference_matcher import _reference_match
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.matcher import MatchOptions, MatchResult, match_body_line
from space_time_sketch.stc_core.matching.rig import (
    INHERIT_SCALE_MODES,
    RestPose,
    rest_pose_from_bones,
)
from space_time_sketch.stc_core.matching.view import PlaneView
from test_matching import (
    CASES,
    FRONT,
    S_GRID,
    arc_dloa,
    camera,
    creature,
    direction_errors,
    evaluate,
    rest_dloa,
    vertical_chain,
)

TOL = 1e-9


def assert_same(old: MatchResult, new: MatchResult) -> None:
    """Every channel and reported quantity of ``new`` equals ``old`` within TOL."""
    dots = np.abs(np.sum(old.rotations * new.rotations, axis=-1))
    np.testing.assert_allclose(dots, 1.0, atol=TOL)
    np.testing.assert_allclose(new.rotations, old.rotations, atol=TOL)  # same sign too
    for name in ("scales", "locations", "target_lengths", "lengths", "stretch", "line_pose"):
        np.testing.assert_allclose(getattr(new, name), getattr(old, name), atol=TOL, err_msg=name)
    # θ is an angle: compare on the circle.
    dtheta = np.angle(np.exp(1j * (new.theta - old.theta)))
    np.testing.assert_allclose(dtheta, 0.0, atol=TOL)
    np.testing.assert_array_equal(new.degenerate, old.degenerate)
    np.testing.assert_array_equal(new.s_values, old.s_values)
    assert new.root_placed == old.root_placed


def both(rest: RestPose, a: str, b: str, view, dloa, **kw) -> tuple[MatchResult, MatchResult]:
    line = body_line_path(rest, a, b)
    old = _reference_match(rest, line, view, dloa, S_GRID, **kw)
    new = match_body_line(rest, line, view, dloa, S_GRID, **kw)
    return old, new


def bent_camera_dloa(rest: RestPose, a: str, b: str, view, frames: int = 7) -> np.ndarray:
    """The projected rest line bent over time (as in test_matching.test_camera_views)."""
    base = rest_dloa(rest, body_line_path(rest, a, b), view, frames=frames)
    ang = 0.9 * np.linspace(0, 1, frames)[:, None] * S_GRID[None, :]
    rel = base - base[:, :1]
    c, s = np.cos(ang), np.sin(ang)
    return base[:, :1] + np.stack(
        [c * rel[..., 0] - s * rel[..., 1], s * rel[..., 0] + c * rel[..., 1]], axis=-1
    )


def twist_for(frames: int) -> np.ndarray:
    return np.outer(np.linspace(0, 1, frames), 1.5 * S_GRID)


# -- where the old pose is exact: equal within 1e-9 -----------------------------------------


@pytest.mark.parametrize("name", list(CASES))  # plane views, offsets, root mid-chain, world
@pytest.mark.parametrize("twist", [False, True])
@pytest.mark.parametrize("volume", [False, True])
def test_plane_views_without_stretch(name: str, twist: bool, volume: bool) -> None:
    rest, a, b, view, start, length = CASES[name]
    dloa = arc_dloa(9, np.array(start), length, heading=1.2, bend=2.0)
    opts = MatchOptions(stretch=False, volume=volume)
    assert_same(*both(rest, a, b, view, dloa, twist=twist_for(9) if twist else None, options=opts))


def test_plane_view_stretching_in_the_plane() -> None:
    """A stretch whose bones turn only about the view keeps the inherited shear in
    the drawing plane, where the old pose is exact."""
    rest, a, b, view, start, _ = CASES["in-plane chain"]
    dloa = arc_dloa(9, np.array(start), 2.8, heading=1.2, bend=2.0)
    old, new = both(rest, a, b, view, dloa)
    assert new.stretch.max() > 1.2
    assert_same(old, new)


@pytest.mark.parametrize("seed", range(12))
def test_random_rigs_and_views_without_stretch(seed: int) -> None:
    """Seeded random chains: connected or not, every inherit mode, oblique plane views
    and cameras, lines through a mid-chain root."""
    rng = np.random.default_rng(seed)
    n = 6
    heads = rng.normal(size=(n, 3))
    tails = heads + rng.normal(size=(n, 3)) * rng.uniform(0.3, 1.5, (n, 1))
    connected = rng.random(n) < 0.5
    connected[0] = False
    for i in range(1, n):
        if connected[i]:
            heads[i] = tails[i - 1]
            tails[i] = heads[i] + rng.normal(size=3)
    rest = rest_pose_from_bones(
        [f"b{i}" for i in range(n)],
        np.arange(n) - 1,
        heads,
        tails,
        rolls=rng.uniform(-3, 3, n),
        connected=connected,
        inherit_scale=tuple(rng.choice(INHERIT_SCALE_MODES, size=n)),
        inherit_rotation=rng.random(n) < 0.8,
    )
    if seed % 3 == 2:
        view = camera(seed % 2 == 0, eye=(6.0, -14.0, 3.0), target=(0.0, 0.0, 0.0))
    else:
        view = PlaneView(rng.normal(size=3), rng.normal(size=3), rng.normal(size=3))
    ends = ("b5", "b1") if seed % 2 else ("b0", "b4")
    line = body_line_path(rest, *ends)
    dloa = bent_camera_dloa(rest, *ends, view, frames=4)
    dloa += rng.normal(scale=0.02 * np.ptp(dloa), size=dloa.shape)
    opts = MatchOptions(stretch=False)
    tw = rng.normal(size=(4, S_GRID.size))
    old = _reference_match(rest, line, view, dloa, S_GRID, twist=tw, options=opts)
    new = match_body_line(rest, line, view, dloa, S_GRID, twist=tw, options=opts)
    assert_same(old, new)


@pytest.mark.parametrize("perspective", [False, True])
@pytest.mark.parametrize("twist", [False, True])
@pytest.mark.parametrize(("a", "b"), [("tail.002", "head"), ("head", "tail.002"), ("hips", "arm")])
def test_camera_views_without_stretch(perspective: bool, twist: bool, a: str, b: str) -> None:
    rest = creature()
    view = camera(perspective)
    dloa = bent_camera_dloa(rest, a, b, view)
    opts = MatchOptions(stretch=False)
    assert_same(*both(rest, a, b, view, dloa, twist=twist_for(7) if twist else None, options=opts))


@pytest.mark.parametrize("mode", INHERIT_SCALE_MODES)
@pytest.mark.parametrize("inherit_rotation", [True, False])
@pytest.mark.parametrize(("stretch", "volume"), [(False, True), (True, False), (True, True)])
def test_every_inherit_mode(mode: str, inherit_rotation: bool, stretch: bool, volume: bool) -> None:
    n = 5
    rest = vertical_chain(
        n,
        inherit_scale=("FULL",) + (mode,) * (n - 1),
        inherit_rotation=[True] + [inherit_rotation] * (n - 1),
    )
    dloa = arc_dloa(6, np.zeros(2), 3.0, heading=0.4, bend=2.5)
    opts = MatchOptions(stretch=stretch, volume=volume)
    old, new = both(rest, "bone.000", "bone.004", FRONT, dloa, options=opts)
    assert_same(old, new)
    if stretch:
        assert new.stretch.max() > 1.2  # the case really stretches


@pytest.mark.parametrize("mode", INHERIT_SCALE_MODES)
@pytest.mark.parametrize("perspective", [False, True])
def test_camera_views_every_inherit_mode_without_stretch(mode: str, perspective: bool) -> None:
    rest = vertical_chain(5, inherit_scale=("FULL",) + (mode,) * 4)
    view = camera(perspective, target=(0.0, 0.0, 1.0))
    dloa = bent_camera_dloa(rest, "bone.000", "bone.004", view, frames=5)
    opts = MatchOptions(stretch=False)
    assert_same(*both(rest, "bone.000", "bone.004", view, dloa, twist=twist_for(5), options=opts))


def test_degenerate_bones_match_too() -> None:
    """A bone along the view and a collapsed DLOA keep their rest rotations alike."""
    rest = rest_pose_from_bones(
        ["a", "b", "c"],
        [-1, 0, 1],
        [[0, 0, 0], [0, 0, 1], [0, 1, 1]],
        [[0, 0, 1], [0, 1, 1], [0, 1, 2]],  # b points along the view (+Y)
    )
    dloa = arc_dloa(3, np.zeros(2), 2.5, heading=0.5, bend=1.0)
    dloa[:, 20:30] = dloa[:, 20:21]  # a collapsed stretch of the DLOA
    old, new = both(
        rest, "a", "c", FRONT, dloa, twist=twist_for(3), options=MatchOptions(stretch=False)
    )
    assert new.degenerate.any()
    assert_same(old, new)
    # A wholly collapsed DLOA: every bone keeps its rest rotation and shrinks alike.
    chain = vertical_chain(3)
    collapsed = np.zeros((2, S_GRID.size, 2))
    old, new = both(chain, "bone.000", "bone.002", FRONT, collapsed, twist=twist_for(2))
    assert new.degenerate.all()
    assert_same(old, new)


# -- where a stretched parent shears its child: the promises still hold ----------------------


@pytest.mark.parametrize("name", list(CASES))
@pytest.mark.parametrize("volume", [False, True])
def test_sheared_cases_keep_directions_lengths_and_fk(name: str, volume: bool) -> None:
    rest, a, b, view, start, length = CASES[name]
    dloa = arc_dloa(9, np.array(start), length, heading=1.2, bend=2.0)
    opts = MatchOptions(volume=volume)
    old, new = both(rest, a, b, view, dloa, twist=twist_for(9), options=opts)
    line = body_line_path(rest, a, b)
    posed = evaluate(rest, new)
    idx = list(line.bones)
    assert direction_errors(rest, line, view, new, dloa, posed).max() < 1e-6
    np.testing.assert_allclose(posed.pose[:, idx], new.line_pose, atol=1e-9)
    cols = np.linalg.norm(posed.pose[:, idx, :3, :3], axis=-2)
    k = new.stretch
    np.testing.assert_allclose(cols[..., 1], k, rtol=1e-9)
    cross = 1 / np.sqrt(k) if volume else np.ones_like(k)
    np.testing.assert_allclose(cols[..., 0], cross, rtol=1e-9)
    np.testing.assert_allclose(cols[..., 2], cross, rtol=1e-9)
    # The same targets and degenerate bones as before; only the roll and depth differ.
    np.testing.assert_array_equal(new.degenerate, old.degenerate)
    np.testing.assert_allclose(new.locations, old.locations, atol=TOL)
