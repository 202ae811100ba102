"""Pictures of the real 3D viewport (``GPUOffScreen.draw_view3d`` plus the overlay): the overlay
draws where the DLOA projects, and leaves the rest of the view as the 3D view drew it."""

from __future__ import annotations

from pathlib import Path

import bpy
import numpy as np
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.preview.viewport import viewport_picture, write_png
from space_time_sketch.addon.sketch import overlay
from test_ui_support import stc_shot

W, H = 240, 180  # the aspect of the 320×240 render of scene_with_rig
#: A pixel counts as changed by the overlay past this colour difference (any channel).
CHANGED = 0.05


def _pixels(points01: np.ndarray) -> np.ndarray:
    """Camera-frame coordinates ([0, 1] from bottom-left) to (row, col), row 0 at the bottom."""
    col = np.clip((points01[:, 0] * W).astype(int), 0, W - 1)
    row = np.clip((points01[:, 1] * H).astype(int), 0, H - 1)
    return np.c_[row, col]


def _near(mask: np.ndarray, rc: np.ndarray, r: int) -> np.ndarray:
    out = np.zeros(len(rc), dtype=bool)
    for k, (i, j) in enumerate(rc):
        out[k] = mask[max(0, i - r) : i + r + 1, max(0, j - r) : j + r + 1].any()
    return out


def test_viewport_picture_shows_the_overlay_where_the_dloa_is(
    empty_scene: bpy.types.Scene, registered: None, tmp_path: Path
) -> None:
    scene = empty_scene
    _arm, cam, _shot = stc_shot(scene)
    frame = 20
    with_overlay = viewport_picture(scene, cam, (W, H), frame=frame)
    without = viewport_picture(scene, cam, (W, H), frame=frame, with_overlay=False)
    assert with_overlay.shape == (H, W, 4)
    # The 3D view itself is drawn: not one flat colour.
    assert float(np.ptp(without[..., :3])) > 0.1
    changed = np.abs(with_overlay - without)[..., :3].max(axis=2) > CHANGED

    view = view_io.camera_view(scene, cam, bpy.context.evaluated_depsgraph_get())
    shapes = overlay.overlay_shapes(scene, frame)
    dloa = np.concatenate([s.coords for s in shapes if s.what == "dloa"])
    at = _pixels(view.project(dloa.astype(np.float64)))
    assert _near(changed, at, 2).mean() >= 0.9
    # Far from every overlay shape the picture is the 3D view's own.
    drawn = np.concatenate([s.coords for s in shapes])
    mask = np.zeros((H, W), dtype=bool)
    for i, j in _pixels(view.project(drawn.astype(np.float64))):
        mask[max(0, i - 6) : i + 7, max(0, j - 6) : j + 7] = True
    assert not changed[~mask].any()
    # The overlay moves with the frame: the DLOA elsewhere lights other pixels.
    later = viewport_picture(scene, cam, (W, H), frame=40)
    assert np.abs(later - with_overlay).max() > CHANGED
    out = write_png(with_overlay, tmp_path / "view.png")
    assert out.stat().st_size > 0
