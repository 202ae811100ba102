"""Camera shots are analysed in isotropic screen space, whatever the frame's aspect.

Strokes drawn in a camera are stored in normalised frame coordinates (0..1 on
both axes); the paper works in screen space, so lengths, angles and the window
width b (eq. 6) must not depend on the frame's shape.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import CameraView
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import KeyframedBase, Shot, StcBase
from space_time_sketch.stc_core.solve import BakeSettings, Solution, solve_shot
from space_time_sketch.stc_core.strokes.stroke import Stroke

# Camera at y = -10 looking along +Y: its x is world X, its y world Z (Blender's front view).
CAM = np.array([[1.0, 0, 0, 0], [0, 0, -1, -10], [0, 1, 0, 0], [0, 0, 0, 1]])
ASPECTS = {"16:9": 16 / 9, "9:16": 9 / 16, "4:3": 4 / 3, "1:1": 1.0}
FIT = 4.0  # world size of the frame's larger side (Blender's ortho_scale, sensor fit AUTO)
# A vertical chain 1.2 long.
RIG = make_chain_rest_pose([[0.0, 0.0, z] for z in np.linspace(-0.6, 0.6, 5)])
LINE = ("bone.000", "bone.003")


def _ortho(aspect: float) -> tuple[CameraView, float, float]:
    """An orthographic camera whose frame is ``aspect`` wide per unit of height."""
    w, h = (FIT, FIT / aspect) if aspect >= 1 else (FIT * aspect, FIT)
    proj = np.array(
        [[2 / w, 0, 0, 0], [0, 2 / h, 0, 0], [0, 0, -2 / 99.9, -100.1 / 99.9], [0, 0, 0, 1]]
    )
    return CameraView(proj @ np.linalg.inv(CAM), CAM, perspective=False), w, h


def _in_frame(world_xz: np.ndarray, w: float, h: float) -> np.ndarray:
    """World (x, z) on the camera's plane -> normalised frame coordinates."""
    return world_xz / [w, h] + 0.5


def _joints(sol: Solution, rest_lengths: np.ndarray) -> np.ndarray:
    """World joints (F, K+1, 3) of the matched line."""
    pose = sol.match.line_pose
    heads = pose[:, :, :3, 3]
    last = sol.match.line_bones[-1]
    tail = heads[:, -1] + pose[:, -1, :3, 1] * rest_lengths[last]
    return np.concatenate([heads, tail[:, None]], axis=1)


def test_camera_view_reads_the_frame_aspect_from_its_projection() -> None:
    for aspect in ASPECTS.values():
        view, w, h = _ortho(aspect)
        assert view.aspect == pytest.approx(w / h, rel=1e-12)
        sv = view.screen_view()
        p = np.array([[0.3, 0.0, -0.2], [1.1, 0.0, 0.5]])
        assert_allclose(sv.project(p), view.project(p) * [w / h, 1.0], rtol=1e-12)
        assert_allclose(sv.unproject_to_plane(sv.project(p), [0, 0, 0]), p, atol=1e-12)


@pytest.mark.parametrize("name", ["16:9", "9:16", "4:3"])
def test_vertical_chain_on_a_horizontal_path_keeps_its_length(name: str) -> None:
    """A path at constant arc-length speed has a window of constant length: no stretch."""
    view, w, h = _ortho(ASPECTS[name])
    x = np.linspace(-0.9 * w / 2, 0.9 * w / 2, 200)
    stc = Stroke(_in_frame(np.stack([x, 0 * x], -1), w, h))
    shot = Shot(StcBase(stc, "path", parameterisation="arc_length"), camera="Cam")
    sol = solve_shot(shot, RIG, LINE, view, BakeSettings(frames=(1, 25)))[0]
    assert_allclose(sol.match.stretch, 1.0, atol=1e-3)


@pytest.mark.parametrize("name", ["16:9", "9:16"])
def test_horizontal_key_blends_into_vertical_at_45_degrees(name: str) -> None:
    """Polar interpolation of two keys of the same screen length: the mid line is at 45°."""
    view, w, h = _ortho(ASPECTS[name])
    ell = 0.3 * min(w, h)
    flat = Stroke(_in_frame(np.array([[0.0, 0.0], [ell / 2, 0.0], [ell, 0.0]]), w, h))
    up = Stroke(_in_frame(np.array([[0.0, 0.0], [0.0, ell / 2], [0.0, ell]]), w, h))
    shot = Shot(KeyframedBase((Keyframe(flat, 0.0), Keyframe(up, 1.0))), camera="Cam")
    sol = solve_shot(shot, RIG, LINE, view, BakeSettings(frames=(1, 3)))[0]
    j = _joints(sol, RIG.lengths)[1]  # t = 0.5
    chord = j[-1] - j[0]
    angle = np.degrees(np.arctan2(chord[2], chord[0]))
    length = np.linalg.norm(np.diff(j, axis=0), axis=1).sum()
    assert angle == pytest.approx(45.0, abs=0.1)
    assert length == pytest.approx(ell, rel=1e-3)


def _drawing() -> tuple[np.ndarray, np.ndarray]:
    """A timed wavy path in world (x, z) on the camera plane, inside every frame."""
    u = np.linspace(0.0, 1.0, 240)
    pts = np.stack([-0.9 + 1.8 * u, 0.5 * np.sin(3 * np.pi * u) * (1 - 0.4 * u)], -1)
    return pts, 2.0 * u**1.3  # slowing down: uniform parameterisation stretches


def test_the_same_drawing_in_any_frame_gives_the_same_screen_space_dloa() -> None:
    """16:9, 9:16, 4:3, 1:1: same DLOA up to scale (lengths 0.1 %, angles 0.1°), same motion."""
    world, times = _drawing()
    s = np.linspace(0.0, 1.0, 65)
    t = np.linspace(0.0, 1.0, 31)
    lines: dict[str, np.ndarray] = {}
    motion: dict[str, np.ndarray] = {}
    for name, aspect in ASPECTS.items():
        view, w, h = _ortho(aspect)
        stc = Stroke(_in_frame(world, w, h), times=times)
        sol = solve_shot(Shot(StcBase(stc), camera="Cam"), RIG, LINE, view, BakeSettings((1, 31)))[
            0
        ]
        assert sol.kind == "path"
        pts = sol.dloa.evaluate(s, t)  # screen space: frame height 1
        lines[name] = (pts - pts[:1, :1]) * h  # up to scale (and where the frame starts)
        motion[name] = _joints(sol, RIG.lengths)
        # dloa_points are in the frame the strokes were drawn in.
        screen = sol.dloa.evaluate(sol.s_grid, sol.t)
        assert_allclose(sol.dloa_points * [aspect, 1.0], screen, atol=1e-12)
    ref = lines["1:1"]
    ref_seg = np.diff(ref, axis=1)
    for name, pts in lines.items():
        seg = np.diff(pts, axis=1)
        assert_allclose(np.linalg.norm(seg, axis=-1), np.linalg.norm(ref_seg, axis=-1), rtol=1e-3)
        turn = np.arctan2(np.cross(ref_seg, seg), np.einsum("fsi,fsi->fs", ref_seg, seg))
        assert np.degrees(np.abs(turn)).max() < 0.1, name
        assert_allclose(motion[name], motion["1:1"], atol=1e-3 * 1.2)
