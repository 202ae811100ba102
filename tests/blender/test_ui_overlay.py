"""The viewport overlay: shapes where the DLOA is, and pixels drawn there in an offscreen buffer.

The ``gpu`` module refuses to work in background mode until one Workbench or EEVEE
render has run; an 8×8 Workbench render is done once per module.
"""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import cache, overlay
from test_ui_support import ctx, draw_into_shot, new_shot_on_rig, stc_shot

W, H = 160, 120  # same aspect as the 320×240 render of scene_with_rig


def _shot(scene: bpy.types.Scene) -> tuple[Any, Any, Any]:
    return stc_shot(scene)


def test_no_shot_draws_nothing_and_does_not_fail(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    assert overlay.overlay_shapes(empty_scene) == []
    assert overlay.draw_overlay(empty_scene) == 0
    overlay._draw_callback()  # what the viewport calls


@pytest.mark.parametrize(
    ("frame", "ghosts", "step", "n_ghosts"),
    [
        (24, 2, 3, 4),  # mid-shot: two each side
        (1, 2, 3, 2),  # first frame: only the later side
        (48, 1, 5, 1),  # last frame
        (24, 0, 3, 0),
    ],
)
def test_shapes_follow_the_dloa_at_the_frame(
    empty_scene: bpy.types.Scene,
    registered: None,
    frame: int,
    ghosts: int,
    step: int,
    n_ghosts: int,
) -> None:
    _arm, _cam, shot = _shot(empty_scene)
    st = empty_scene.stc
    st.ghosts, st.ghost_step = ghosts, step
    entry = cache.cached(empty_scene, shot)
    assert entry is not None
    sol = entry.solutions[0]
    shapes = overlay.overlay_shapes(empty_scene, frame=frame)
    kinds = [s.what for s in shapes]
    assert kinds.count("dloa") == 1 and kinds.count("stc") == 1
    assert kinds.count("ghost") == n_ghosts
    dloa = next(s for s in shapes if s.what == "dloa")
    # Seen through the shot's camera, the drawn line is the DLOA at that frame.
    np.testing.assert_allclose(
        entry.view.project(dloa.coords.astype(float)),
        sol.dloa_points[frame - shot.frame_start],
        atol=1e-4,
    )
    stc = next(s for s in shapes if s.what == "stc")
    np.testing.assert_allclose(
        entry.view.project(stc.coords.astype(float)), entry.stc.points, atol=1e-4
    )
    st.show_overlay = False
    assert overlay.overlay_shapes(empty_scene, frame=frame) == []


@pytest.fixture(scope="module")
def gpu_ready(tmp_path_factory: pytest.TempPathFactory) -> None:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    cam = bpy.data.objects.new("C", bpy.data.cameras.new("C"))
    scene.collection.objects.link(cam)
    scene.camera = cam
    scene.render.engine = "BLENDER_WORKBENCH"
    scene.render.resolution_x = scene.render.resolution_y = 8
    scene.render.filepath = str(Path(tmp_path_factory.mktemp("gpu")) / "warmup.png")
    bpy.ops.render.render(write_still=True)


def _render_overlay(scene: bpy.types.Scene, cam: Any, frame: int) -> np.ndarray:
    import gpu

    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = cam.matrix_world.inverted()
    proj = cam.calc_matrix_camera(depsgraph, x=W, y=H)
    off = gpu.types.GPUOffScreen(W, H)
    try:
        with off.bind():
            fb = gpu.state.active_framebuffer_get()
            fb.clear(color=(0.0, 0.0, 0.0, 0.0))
            n = overlay.draw_overlay(scene, view, proj, (W, H), frame=frame)
            buf = fb.read_color(0, 0, W, H, 4, 0, "FLOAT")
    finally:
        off.free()
    assert n > 0
    buf.dimensions = W * H * 4
    return np.array(buf, dtype=np.float32).reshape(H, W, 4)


def _pixels(points01: np.ndarray) -> np.ndarray:
    """Camera-frame coordinates ([0, 1] from bottom-left) to (row, col) pixel indices."""
    col = np.clip((points01[:, 0] * W).astype(int), 0, W - 1)
    row = np.clip((points01[:, 1] * H).astype(int), 0, H - 1)
    return np.c_[row, col]


def _near(mask: np.ndarray, rc: np.ndarray, r: int) -> np.ndarray:
    """For each (row, col): is any pixel of *mask* within *r* pixels?"""
    out = np.zeros(len(rc), dtype=bool)
    for k, (i, j) in enumerate(rc):
        out[k] = mask[max(0, i - r) : i + r + 1, max(0, j - r) : j + r + 1].any()
    return out


def test_overlay_pixels_light_up_where_the_dloa_projects(
    gpu_ready: None, empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, cam, shot = _shot(scene)
    scene.stc.ghosts = 0
    sol = cache.cached(scene, shot).solutions[0]
    stc_pts = cache.cached(scene, shot).stc.points

    images = {f: _render_overlay(scene, cam, f) for f in (5, 40)}
    for f, img in images.items():
        lit = img[..., 3] > 0.05
        dloa_rc = _pixels(sol.dloa_points[f - shot.frame_start])
        # Every DLOA sample has drawn pixels within 2 px.
        assert _near(lit, dloa_rc, 2).mean() > 0.95, f
        # And what is drawn is the DLOA or the curve (with its marks), nothing else.
        expected = np.zeros_like(lit)
        for pts in (sol.dloa_points[f - shot.frame_start], stc_pts):
            dense = np.concatenate([np.linspace(a, b, 8) for a, b in itertools.pairwise(pts)])
            rc = _pixels(dense)
            for di in range(-6, 7):
                for dj in range(-6, 7):
                    rows = np.clip(rc[:, 0] + di, 0, H - 1)
                    expected[rows, np.clip(rc[:, 1] + dj, 0, W - 1)] = True
        assert lit.any()
        assert (lit & ~expected).sum() <= 0.02 * lit.sum(), f
    # The line of action moves with the frame: the pictures differ.
    assert np.abs(images[5][..., 3] - images[40][..., 3]).sum() > 10.0


@pytest.mark.parametrize(
    ("name", "kind", "mark"), [("roll", "roll", "loop"), ("bounce", "bounce", "singular")]
)
def test_curve_marks_are_the_classifier_evidence(
    empty_scene: bpy.types.Scene, registered: None, name: str, kind: str, mark: str
) -> None:
    from space_time_sketch.stc_core.io._common import package_data_path
    from space_time_sketch.stc_core.io.readers import read_stroke_file

    scene = empty_scene
    _arm, _cam, shot = new_shot_on_rig(scene, "PLANE")  # faces the camera: the front (X-Z) plane
    stroke = read_stroke_file(package_data_path("strokes", f"{name}.json")).strokes[0].stroke
    draw_into_shot(scene, shot, stroke.points, stroke.times)
    with ctx(scene):
        assert bpy.ops.stc.use_last_stroke(role="stc") == {"FINISHED"}
    assert shot.kind == kind
    entry = cache.cached(scene, shot)
    cls = entry.solutions[0].classification
    expected = np.array(
        [p.point for p in cls.loops]
        if mark == "loop"
        else [p.position for p in cls.singular_points]
    )
    assert len(expected) > 0
    shapes = [s for s in overlay.overlay_shapes(scene) if s.what == mark]
    assert len(shapes) == 1 and shapes[0].kind == "points"
    np.testing.assert_allclose(
        entry.view.project(shapes[0].coords.astype(float)), expected, atol=1e-4
    )
