"""Preview pictures: renders of the posed dragon, overlays where lines project, sheet and GIF."""

from __future__ import annotations

import math
import tempfile
from pathlib import Path

import bpy
import numpy as np
import pytest
from bpy_extras.object_utils import world_to_camera_view
from mathutils import Vector
from space_time_sketch.addon.batch import demo_rig
from space_time_sketch.addon.errors import PreviewError
from space_time_sketch.addon.preview import render as preview
from space_time_sketch.addon.preview.gif import LEVELS

W, H = 64, 48
BG = (0.93, 0.93, 0.93)
RED = (1.0, 0.0, 0.0, 1.0)


@pytest.fixture
def dragon_scene(
    empty_scene: bpy.types.Scene,
) -> tuple[bpy.types.Scene, bpy.types.Object]:
    rig = demo_rig.build_dragon(empty_scene)
    empty_scene.render.resolution_x, empty_scene.render.resolution_y = W, H
    cam = demo_rig.demo_camera(empty_scene, rig)
    demo_rig.write_wave_action(rig, np.arange(1, 25), amplitude=0.4)
    return empty_scene, cam


def _settings(scene: bpy.types.Scene) -> dict[str, object]:
    r = scene.render
    return {
        "engine": r.engine,
        "res": (r.resolution_x, r.resolution_y, r.resolution_percentage),
        "filepath": r.filepath,
        "format": (r.image_settings.file_format, r.image_settings.color_mode),
        "transparent": r.film_transparent,
        "view": (scene.view_settings.view_transform, scene.view_settings.look),
        "camera": scene.camera,
        "world": scene.world,
        "frame": scene.frame_current,
        "samples": scene.cycles.samples,
        "aa": scene.display.render_aa,
        "hidden": [ob.hide_render for ob in scene.objects],
    }


def _stray_temp_dirs() -> set[str]:
    return {p.name for p in Path(tempfile.gettempdir()).glob("stc-preview-*")}


def _data_counts() -> dict[str, int]:
    return {k: len(getattr(bpy.data, k)) for k in ("images", "worlds", "cameras", "objects")}


@pytest.mark.parametrize("engine", preview.ENGINES)
def test_render_frames_size_range_and_nothing_left_behind(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object], engine: str
) -> None:
    scene, cam = dragon_scene
    scene.render.resolution_x, scene.render.resolution_y = 1920, 1080
    scene.frame_set(5)
    before, counts, temps = _settings(scene), _data_counts(), _stray_temp_dirs()
    images = preview.render_frames(scene, cam, [1, 7], size=(W, H), engine=engine, background=BG)
    assert _settings(scene) == before
    assert _data_counts() == counts
    assert _stray_temp_dirs() == temps
    assert len(images) == 2
    for img in images:
        assert img.shape == (H, W, 4)
        assert img.dtype == np.float32
        assert img.min() >= 0.0
        assert img.max() <= 1.0
        np.testing.assert_array_equal(img[..., 3], 1.0)
        # The corner is background, and the dragon covers a real part of the frame.
        np.testing.assert_allclose(img[0, 0, :3], BG, atol=1e-6)
        body = np.any(np.abs(img[..., :3] - BG) > 0.05, axis=2)
        assert 0.05 < body.mean() < 0.8


def test_different_poses_give_different_images(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, cam = dragon_scene
    a1, b, a2 = preview.render_frames(scene, cam, [1, 7, 1], size=(W, H))
    changed = np.any(np.abs(a1 - b) > 0.05, axis=2)
    assert changed.sum() > 50
    # Workbench is deterministic: the same pose renders the same pixels.
    np.testing.assert_allclose(a1, a2, atol=1.5 / 255)


def test_transparent_film_keeps_alpha(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, cam = dragon_scene
    (img,) = preview.render_frames(scene, cam, [1], size=(W, H), background=None)
    assert img[0, 0, 3] == 0.0
    # Workbench on 4.5 tops out at 254/255 inside the body; 5.x reaches 255.
    assert (img[..., 3] >= 0.99).mean() > 0.05


def _projected_px(scene: bpy.types.Scene, cam: bpy.types.Object, p: np.ndarray) -> np.ndarray:
    """Pixel (x, row-from-top) of a world point, pixel centres at integers, independently."""
    scene.render.resolution_x, scene.render.resolution_y = W, H
    scene.render.resolution_percentage = 100
    uv = world_to_camera_view(scene, cam, Vector(p))
    return np.array([uv.x * W - 0.5, (1.0 - uv.y) * H - 0.5])


def _distance_to_segment(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    cols, rows = np.meshgrid(np.arange(W), np.arange(H))
    p = np.stack([cols, rows], axis=-1).astype(np.float64)
    d = b - a
    t = np.clip(((p - a) @ d) / (d @ d), 0.0, 1.0)
    return np.linalg.norm(p - (a + t[..., None] * d), axis=-1)


LINES = [
    ("horizontal", (-1.5, 0.0, 0.4), (2.0, 0.0, 0.4), 3.0),
    ("diagonal", (-1.0, 0.0, 0.0), (1.8, 0.0, 1.9), 2.0),
    ("thick steep", (0.3, 0.0, 0.1), (0.6, 0.0, 1.8), 5.0),
]


@pytest.mark.parametrize(("label", "p0", "p1", "width"), LINES, ids=[x[0] for x in LINES])
def test_overlay_changes_pixels_exactly_where_the_line_projects(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
    label: str,
    p0: tuple[float, float, float],
    p1: tuple[float, float, float],
    width: float,
) -> None:
    scene, cam = dragon_scene
    line = np.array([p0, p1])
    plain, drawn = preview.render_frames(
        scene, cam, [3, 3], size=(W, H), overlays=[[], [(line, RED, width)]]
    )
    dist = _distance_to_segment(
        _projected_px(scene, cam, line[0]), _projected_px(scene, cam, line[1])
    )
    changed = np.any(np.abs(drawn - plain) > 1e-6, axis=2)
    r = width / 2.0
    assert changed.any()
    assert dist[changed].max() <= r + 0.5 + 1e-6  # nothing drawn off the line
    solid = dist <= r - 0.5  # pixels the line covers fully are exactly its colour
    assert solid.sum() > 10
    np.testing.assert_allclose(drawn[solid], np.broadcast_to(RED, (solid.sum(), 4)), atol=1e-6)
    untouched = dist > r + 0.5
    np.testing.assert_array_equal(drawn[untouched], plain[untouched])


def test_overlay_alpha_blends_and_overlays_stack_in_order(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, cam = dragon_scene
    line = np.array([[-1.5, 0.0, 0.4], [2.0, 0.0, 0.4]])
    blue = (0.0, 0.0, 1.0, 1.0)
    half = (1.0, 0.0, 0.0, 0.5)
    (img,) = preview.render_frames(
        scene, cam, [1], size=(W, H), overlays=[[(line, blue, 3.0), (line, half, 3.0)]]
    )
    dist = _distance_to_segment(
        _projected_px(scene, cam, line[0]), _projected_px(scene, cam, line[1])
    )
    solid = dist <= 1.0
    np.testing.assert_allclose(
        img[solid][:, :3], np.broadcast_to((0.5, 0.0, 0.5), (solid.sum(), 3))
    )


def test_overlay_behind_a_perspective_camera_is_not_drawn(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, cam = dragon_scene
    cam.data.type = "PERSP"
    eye_y = cam.matrix_world.translation.y
    behind = np.array([[-1.0, eye_y - 1.0, 0.5], [1.0, eye_y - 2.0, 1.0]])
    plain, drawn = preview.render_frames(
        scene, cam, [1, 1], size=(W, H), overlays=[[], [(behind, RED, 3.0)]]
    )
    np.testing.assert_array_equal(plain, drawn)


def _load(path: Path) -> np.ndarray:
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = img.size
        buf = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(buf)
        return buf.reshape(h, w, 4)[::-1]
    finally:
        bpy.data.images.remove(img)


def _tiles(n: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        img = np.ones((H, W, 4))
        img[..., :3] = rng.random(3) * 0.8  # flat, distinct colours
        out.append(img)
    return out


@pytest.mark.parametrize(("n", "columns", "gap"), [(5, 3, 4), (4, None, 2), (3, 5, 0), (1, 1, 1)])
def test_contact_sheet_grid(
    empty_scene: bpy.types.Scene, tmp_path: Path, n: int, columns: int | None, gap: int
) -> None:
    tiles = _tiles(n)
    n_images = len(bpy.data.images)
    path = preview.write_contact_sheet(
        tiles, tmp_path / "sheet.png", columns, labels=False, gap=gap
    )
    assert len(bpy.data.images) == n_images
    sheet = _load(path)
    cols = min(columns if columns is not None else math.ceil(math.sqrt(n)), n)
    rows = math.ceil(n / cols)
    assert sheet.shape == (rows * H + (rows + 1) * gap, cols * W + (cols + 1) * gap, 4)
    for k, tile in enumerate(tiles):
        r, c = divmod(k, cols)
        y0, x0 = gap + r * (H + gap), gap + c * (W + gap)
        np.testing.assert_allclose(sheet[y0 : y0 + H, x0 : x0 + W], tile, atol=0.5 / 255 + 1e-6)
    if gap:
        np.testing.assert_array_equal(sheet[:gap], 1.0)  # white margin


def test_contact_sheet_labels_only_touch_the_corner(
    empty_scene: bpy.types.Scene, tmp_path: Path
) -> None:
    tiles = _tiles(2, seed=4)
    plain = _load(preview.write_contact_sheet(tiles, tmp_path / "a.png", 2, labels=False))
    text = _load(preview.write_contact_sheet(tiles, tmp_path / "b.png", 2, labels=["12", "B"]))
    diff = np.any(np.abs(plain - text) > 1e-6, axis=2)
    assert diff.any()
    ys = np.nonzero(diff)[0]
    assert ys.max() < 4 + 12  # label box: a few pixels at the top of each tile
    ink = np.all(text[..., :3] == 0.0, axis=2)
    assert ink[diff].any()


def test_gif_is_written_and_read_back_by_blender(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object], tmp_path: Path
) -> None:
    scene, cam = dragon_scene
    images = preview.render_frames(scene, cam, [1, 5, 9, 13], size=(W, H))
    path = preview.write_gif(images, tmp_path / "anim.gif", fps=12)
    data = path.read_bytes()
    assert data.startswith(b"GIF89a")
    assert data.endswith(b";")
    # Blender's own (ffmpeg) decoder is an independent reader.
    gif = bpy.data.images.load(str(path), check_existing=False)
    try:
        assert gif.source == "MOVIE"
        assert tuple(gif.size) == (W, H)
        assert gif.frame_duration == 4
        buf = np.empty(W * H * 4, dtype=np.float32)
        gif.pixels.foreach_get(buf)
    finally:
        bpy.data.images.remove(gif)
    first = buf.reshape(H, W, 4)[::-1, :, :3]
    step = np.array([1.0 / (n - 1) for n in LEVELS])  # dithering error is under one step
    assert np.all(np.abs(first - images[0][..., :3]) <= step + 1.0 / 255)
    assert np.ptp(first.reshape(-1, 3), axis=0).max() > 0.2  # not a blank frame


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"frames": []}, "no frames"),
        ({"frames": [1.5]}, "integers"),
        ({"frames": ["one"]}, "integers"),
        ({"size": (0, 10)}, "size"),
        ({"size": (64,)}, "size"),
        ({"engine": "BLENDER_EEVEE"}, "engine"),
        ({"overlays": [[], []]}, "2 lists given for 1 frames"),
        ({"overlays": [[(np.zeros((2, 3)), (1, 0, 0), 2.0)]]}, "colour"),
        ({"overlays": [[(np.zeros((2, 3)), RED, 0.0)]]}, "width"),
        ({"overlays": [[(np.zeros((2, 3)), RED, np.float32("nan"))]]}, "width"),
        ({"overlays": [[(np.zeros((2, 3)),)]]}, "expected"),
        ({"overlays": [[(np.zeros((2, 2)), RED, 2.0)]]}, "points must be"),
        ({"overlays": [[(np.full((2, 3), np.nan), RED, 2.0)]]}, "NaN"),
        ({"background": (2.0, 0.0, 0.0)}, "background"),
        ({"samples": 0}, "samples"),
        ({"antialias": "4"}, "antialias"),
    ],
)
def test_render_frames_bad_input(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object], kwargs: dict, match: str
) -> None:
    scene, cam = dragon_scene
    before, counts = _settings(scene), _data_counts()
    args = {"frames": [1], "size": (W, H), **kwargs}
    with pytest.raises(PreviewError, match=match):
        preview.render_frames(scene, cam, **args)
    assert _settings(scene) == before
    assert _data_counts() == counts


def test_render_frames_needs_a_camera(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, _ = dragon_scene
    rig = next(ob for ob in scene.objects if ob.type == "ARMATURE")
    with pytest.raises(PreviewError, match="not a camera"):
        preview.render_frames(scene, rig, [1], size=(W, H))


@pytest.mark.parametrize(
    ("images", "name", "match"),
    [
        ([], "a.png", "no images"),
        ([np.zeros((4, 4, 4)), np.zeros((4, 5, 4))], "a.png", "image 1 is 5×4"),
        ([np.full((4, 4, 3), 2.0)], "a.png", "outside 0..1"),
        ([np.zeros((4, 4))], "a.png", "H, W, 3|4"),
        ([np.zeros((4, 4, 3))], "a.jpg", "expected a .png"),
        ([np.zeros((4, 4, 3))], "missing/a.png", "does not exist"),
    ],
)
def test_contact_sheet_bad_input(
    empty_scene: bpy.types.Scene, tmp_path: Path, images: list, name: str, match: str
) -> None:
    with pytest.raises(PreviewError, match=match):
        preview.write_contact_sheet(images, tmp_path / name)


def test_gif_bad_fps(empty_scene: bpy.types.Scene, tmp_path: Path) -> None:
    with pytest.raises(PreviewError, match="fps"):
        preview.write_gif([np.zeros((4, 4, 3))], tmp_path / "a.gif", fps=0)


def test_render_contact_sheet_demo(empty_scene: bpy.types.Scene, tmp_path: Path) -> None:
    path = tmp_path / "demo.png"
    rig = demo_rig.render_contact_sheet_demo(empty_scene, str(path), n_frames=4, size=(32, 24))
    assert rig.type == "ARMATURE"
    sheet = _load(path)
    assert sheet.shape == (24 + 2 * 4, 4 * 32 + 5 * 4, 4)


def _add_gp_stroke(scene: bpy.types.Scene, points: np.ndarray) -> bpy.types.Object:
    from space_time_sketch.addon.bridge import compat

    gpd = compat.gp_data_collection().new("Sketch")
    ob = bpy.data.objects.new("Sketch", gpd)
    scene.collection.objects.link(ob)
    mat = bpy.data.materials.new("Ink")
    bpy.data.materials.create_gpencil_data(mat)
    gpd.materials.append(mat)
    drawing = gpd.layers.new("STC", set_active=True).frames.new(scene.frame_current).drawing
    drawing.add_strokes([len(points)])
    attrs = drawing.attributes
    attrs["position"].data.foreach_set("vector", points.astype(np.float32).ravel())
    radius = attrs.get("radius") or attrs.new("radius", "FLOAT", "POINT")
    radius.data.foreach_set("value", np.full(len(points), 0.2, dtype=np.float32))
    drawing.tag_positions_changed()
    return ob


def test_grease_pencil_is_left_out_of_the_render_by_default(
    dragon_scene: tuple[bpy.types.Scene, bpy.types.Object],
) -> None:
    scene, cam = dragon_scene
    (plain,) = preview.render_frames(scene, cam, [1], size=(W, H))
    gp = _add_gp_stroke(scene, np.array([[-1.5, -0.5, 0.4], [2.0, -0.5, 0.4]]))
    (hidden,) = preview.render_frames(scene, cam, [1], size=(W, H))
    assert not gp.hide_render
    np.testing.assert_allclose(hidden, plain, atol=1.5 / 255)
    (shown,) = preview.render_frames(scene, cam, [1], size=(W, H), hide_types=())
    assert np.any(np.abs(shown - plain) > 0.1)
