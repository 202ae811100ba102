"""Headless preview pictures: rendered frames with 3D polylines drawn over them in numpy.

:func:`render_frames` renders frames of a scene through a camera and returns
them as float RGBA arrays, row 0 at the **top**, display-referred sRGB values in
0..1 (the "Standard" view transform is used while rendering so colours are not
tone-mapped). Polylines given as *overlays* are projected with the camera
(:func:`.view_io.camera_view`, the project's one projection helper) and drawn as
thick, anti-aliased lines on top. :func:`write_contact_sheet` tiles images into
one PNG written by Blender; :func:`write_gif` writes an animated GIF with
:mod:`stc_core.gif`.

Engine choice (measured headless on Mesa llvmpipe, bpy 5.0.1, 2 cores, 320×240):
Workbench takes ≈ 0.18–0.20 s a frame after a one-off ≈ 2.5 s start-up, Cycles CPU
(4 samples, no denoising) ≈ 0.10–0.15 s. Workbench is the default: it needs no
lights or world (studio lighting), and it is noise-free and deterministic, so two
renders of one pose are identical. ``engine="CYCLES"`` is available; a
temporary grey world lights the scene when it has none.

Every render setting that is changed is put back afterwards (engine, size,
file path and format, colour management, camera, world, frame, the
``hide_render`` of Grease Pencil objects), and the temp
files and image data-blocks used to read pixels back are removed, also on errors.
"""

from __future__ import annotations

import math
import numbers
import shutil
import tempfile
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any, NamedTuple

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...stc_core._typing import FloatArray
from ..bridge.view_io import camera_view
from ..errors import PreviewError
from . import gif

__all__ = [
    "ENGINES",
    "HIDDEN_TYPES",
    "Overlay",
    "PreviewError",
    "draw_polyline",
    "render_frames",
    "write_contact_sheet",
    "write_gif",
]


#: Render engines :func:`render_frames` accepts.
ENGINES: tuple[str, ...] = ("BLENDER_WORKBENCH", "CYCLES")
#: Object types :func:`render_frames` hides by default: Grease Pencil v3 (and legacy 4.x GP).
HIDDEN_TYPES: tuple[str, ...] = ("GREASEPENCIL", "GPENCIL")


class Overlay(NamedTuple):
    """A 3D polyline drawn over a rendered frame.

    ``points`` (N, 3) in world space; ``rgba`` display colour in 0..1 (alpha blends);
    ``width`` in pixels. A plain ``(points, rgba, width)`` tuple works the same.
    """

    points: ArrayLike
    rgba: tuple[float, float, float, float]
    width: float = 2.0


# -- settings that are changed and restored ---------------------------------------------------
class _Settings:
    """Remembers each attribute's first value before changing it; restores in reverse."""

    def __init__(self) -> None:
        self._saved: list[tuple[Any, str, Any]] = []

    def set(self, owner: Any, attr: str, value: Any) -> None:
        if getattr(owner, attr) == value:
            return
        self._saved.append((owner, attr, getattr(owner, attr)))
        setattr(owner, attr, value)

    def restore(self) -> None:
        errors = []
        while self._saved:
            owner, attr, value = self._saved.pop()
            try:
                setattr(owner, attr, value)
            except (AttributeError, TypeError, ValueError) as exc:  # keep restoring the rest
                errors.append(f"{attr}: {exc}")
        if errors:
            raise PreviewError("could not restore render settings: " + "; ".join(errors))


@contextmanager
def _render_setup(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    size: tuple[int, int],
    engine: str,
    samples: int,
    hide_types: tuple[str, ...],
    antialias: str | None,
) -> Iterator[Path]:
    """Scene set up to render *size* PNGs through *camera*; yields a temp dir."""
    s = _Settings()
    r = scene.render
    frame, subframe = scene.frame_current, scene.frame_subframe
    temp_world = None
    had_result = any(im.type == "RENDER_RESULT" for im in bpy.data.images)
    tmp = Path(tempfile.mkdtemp(prefix="stc-preview-"))
    try:
        s.set(r, "engine", engine)
        s.set(r, "resolution_x", size[0])
        s.set(r, "resolution_y", size[1])
        s.set(r, "resolution_percentage", 100)
        s.set(r, "use_border", False)
        s.set(r, "film_transparent", True)  # we composite over the background ourselves
        s.set(r, "use_stamp", False)
        s.set(r, "use_compositing", False)
        s.set(r, "use_sequencer", False)
        s.set(r, "use_motion_blur", False)
        s.set(r, "filepath", str(tmp / "frame.png"))
        im = r.image_settings
        if hasattr(im, "media_type"):  # 5.x: still images vs movies
            s.set(im, "media_type", "IMAGE")
        s.set(im, "file_format", "PNG")
        s.set(im, "color_mode", "RGBA")
        s.set(im, "color_depth", "8")
        s.set(im, "compression", 0)  # fastest write; the file is read once and deleted
        vs = scene.view_settings
        s.set(vs, "view_transform", "Standard")
        s.set(vs, "look", "None")
        s.set(vs, "exposure", 0.0)
        s.set(vs, "gamma", 1.0)
        s.set(scene, "camera", camera)
        for ob in scene.objects:
            if ob.type in hide_types:
                s.set(ob, "hide_render", True)
        if engine == "BLENDER_WORKBENCH" and antialias is not None:
            s.set(scene.display, "render_aa", antialias)
        if engine == "CYCLES":
            c = scene.cycles
            s.set(c, "device", "CPU")
            s.set(c, "samples", samples)
            s.set(c, "use_denoising", False)
            s.set(c, "use_adaptive_sampling", False)
            if scene.world is None:
                temp_world = bpy.data.worlds.new("STC Preview World")
                temp_world.color = (1.0, 1.0, 1.0)
                s.set(scene, "world", temp_world)
        yield tmp
    finally:
        try:
            s.restore()
        finally:
            if temp_world is not None:
                bpy.data.worlds.remove(temp_world)
            if not had_result:  # the render made one; drop it so nothing new is left
                for im in [im for im in bpy.data.images if im.type == "RENDER_RESULT"]:
                    bpy.data.images.remove(im)
            scene.frame_set(frame, subframe=subframe)
            shutil.rmtree(tmp, ignore_errors=True)


def _read_png(path: Path) -> NDArray[np.float32]:
    """Pixels of a PNG as (H, W, 4) float32, row 0 at the top; the image block is removed."""
    img = bpy.data.images.load(str(path), check_existing=False)
    try:
        w, h = img.size
        buf = np.empty(w * h * 4, dtype=np.float32)
        img.pixels.foreach_get(buf)
    finally:
        bpy.data.images.remove(img)
    return buf.reshape(h, w, 4)[::-1].copy()  # Blender stores rows bottom-up


# -- drawing --------------------------------------------------------------------------------
def _clip_segments(
    a: FloatArray, b: FloatArray, lo: FloatArray, hi: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Liang–Barsky: segments a->b clipped to the box [lo, hi]; outside ones are dropped."""
    d = b - a
    inside = (a >= lo) & (a <= hi)
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (lo - a) / d
        tb = (hi - a) / d
    moving = d != 0
    t_enter = np.where(moving, np.minimum(ta, tb), np.where(inside, -np.inf, np.inf))
    t_leave = np.where(moving, np.maximum(ta, tb), np.where(inside, np.inf, -np.inf))
    t0 = np.maximum(t_enter.max(axis=1), 0.0)
    t1 = np.minimum(t_leave.min(axis=1), 1.0)
    keep = t0 <= t1
    return a[keep] + t0[keep, None] * d[keep], a[keep] + t1[keep, None] * d[keep]


def _line_coverage(shape: tuple[int, int], px: FloatArray, width: float) -> FloatArray:
    """Coverage in 0..1 of a polyline of *width* pixels through (N, 2) pixel points (x, row).

    Each segment is a capsule (round caps, so joins are round); a pixel's coverage is
    ``clip(r + 0.5 - d, 0, 1)`` with d the distance from its centre to the segment,
    maximised over segments so overlaps do not darken twice. Candidate pixels are
    gathered around samples at most half a pixel apart along each segment (no
    per-segment Python loop). NaN points break the line.
    """
    h, w = shape
    cov = np.zeros(h * w, dtype=np.float64)
    r = width / 2.0
    reach = math.ceil(r + 1.25)  # per axis: r + 0.5 coverage + 0.25 sample gap + 0.5 rounding
    a, b = px[:-1], px[1:]
    ok = np.all(np.isfinite(a) & np.isfinite(b), axis=1)
    a, b = a[ok], b[ok]
    if len(a) == 0:
        return cov.reshape(h, w)
    margin = np.array([reach, reach], dtype=np.float64)
    a, b = _clip_segments(a, b, -margin, np.array([w - 1, h - 1], dtype=np.float64) + margin)
    if len(a) == 0:
        return cov.reshape(h, w)
    n = np.ceil(np.linalg.norm(b - a, axis=1) / 0.5).astype(np.int64) + 1
    seg = np.repeat(np.arange(len(a)), n)
    start = np.cumsum(n) - n
    t = (np.arange(seg.size) - start[seg]) / np.maximum(n[seg] - 1, 1)
    samples = a[seg] + t[:, None] * (b[seg] - a[seg])  # (S, 2)
    off = np.arange(-reach, reach + 1)
    ox, oy = np.meshgrid(off, off)
    base = np.rint(samples).astype(np.int64)
    ix = base[:, 0:1] + ox.ravel()  # (S, K) candidate pixels around each sample
    iy = base[:, 1:2] + oy.ravel()
    # Exact distance to the sample's own segment (not to the sample): straight edges.
    sa, sd = a[seg], b[seg] - a[seg]
    rx, ry = ix - sa[:, 0:1], iy - sa[:, 1:2]
    dd = np.maximum(np.sum(sd * sd, axis=1, keepdims=True), 1e-12)
    tp = np.clip((rx * sd[:, 0:1] + ry * sd[:, 1:2]) / dd, 0.0, 1.0)
    dist = np.hypot(rx - tp * sd[:, 0:1], ry - tp * sd[:, 1:2])
    c = np.clip(r + 0.5 - dist, 0.0, 1.0)
    valid = (ix >= 0) & (ix < w) & (iy >= 0) & (iy < h) & (c > 0)
    np.maximum.at(cov, iy[valid] * w + ix[valid], c[valid])
    return cov.reshape(h, w)


def _is_positive_number(x: Any) -> bool:
    return (
        isinstance(x, numbers.Real)
        and not isinstance(x, bool)
        and math.isfinite(float(x))
        and float(x) > 0
    )


def _check_rgba(rgba: Any, where: str) -> FloatArray:
    col = np.asarray(rgba, dtype=np.float64)
    if col.shape != (4,) or not np.all(np.isfinite(col)) or col.min() < 0 or col.max() > 1:
        raise PreviewError(f"{where}: colour must be 4 numbers in 0..1 (RGBA), got {rgba!r}")
    return col


def draw_polyline(
    image: NDArray[np.floating[Any]], px: ArrayLike, rgba: ArrayLike, width: float
) -> None:
    """Draw a polyline into *image* (H, W, 4) float RGBA in place, straight-alpha "over".

    Parameters
    ----------
    image : ndarray
        (H, W, 4), row 0 at the top, values 0..1.
    px : array_like
        (N, 2) pixel coordinates ``(x, row)`` of the points; pixel ``(i, j)``'s centre
        is at ``(i, j)``. NaN rows break the line.
    rgba : array_like
        Colour and opacity, 0..1.
    width : float
        Line width in pixels (> 0).

    Examples
    --------
    >>> img = np.zeros((5, 9, 4)); img[..., 3] = 1.0
    >>> draw_polyline(img, [[1.0, 2.0], [7.0, 2.0]], (1, 0, 0, 1), 1.0)
    >>> img[2, 1:8, 0].tolist(), float(img[0, :, 0].max())
    ([1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0], 0.0)
    """
    col = _check_rgba(rgba, "overlay")
    if not _is_positive_number(width):
        raise PreviewError(f"overlay: width must be a number > 0 pixels, got {width!r}")
    p = np.asarray(px, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 2:
        raise PreviewError(f"overlay: pixel points must be (N, 2), got shape {p.shape}")
    if image.ndim != 3 or image.shape[2] != 4:
        raise PreviewError(f"image must be (H, W, 4), got shape {image.shape}")
    cov = _line_coverage((image.shape[0], image.shape[1]), p, float(width))
    sa = (col[3] * cov)[..., None]  # source alpha per pixel
    da = image[..., 3:4]
    out_a = sa + da * (1.0 - sa)
    rgb = col[:3] * sa + image[..., :3] * da * (1.0 - sa)
    with np.errstate(divide="ignore", invalid="ignore"):
        image[..., :3] = np.where(out_a > 0, rgb / out_a, image[..., :3])
    image[..., 3:4] = out_a


def _overlay_pixels(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    points: ArrayLike,
    size: tuple[int, int],
    where: str,
) -> FloatArray:
    """World points -> (N, 2) pixel (x, row) coordinates; points behind the camera are NaN."""
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 2:
        raise PreviewError(f"{where}: points must be an (N, 3) array with N >= 2, got {pts.shape}")
    if not np.all(np.isfinite(pts)):
        raise PreviewError(f"{where}: points contain NaN or infinity")
    if scene == bpy.context.scene:
        depsgraph = bpy.context.evaluated_depsgraph_get()
    else:
        depsgraph = scene.view_layers[0].depsgraph
    view = camera_view(scene, camera, depsgraph)
    front = np.ones(len(pts), dtype=bool)
    if view.eye is not None:  # perspective: keep points in front of the eye plane
        front = (pts - view.eye) @ view.forward > 1e-6
    out = np.full((len(pts), 2), np.nan)
    if front.any():
        uv = view.project(pts[front])
        w, h = size
        out[front] = np.c_[uv[:, 0] * w - 0.5, (1.0 - uv[:, 1]) * h - 0.5]
    return out


# -- rendering ------------------------------------------------------------------------------
def _check_size(size: Any) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in size)
        ok = all(float(v) == int(v) for v in size)
    except (TypeError, ValueError):
        ok = False
    if not ok or not (4 <= w <= 16384 and 4 <= h <= 16384):
        raise PreviewError(f"size must be two integers 4..16384 (width, height), got {size!r}")
    return w, h


def _check_overlays(overlays: Any, n_frames: int) -> list[list[tuple[Any, FloatArray, float]]]:
    if overlays is None:
        return [[] for _ in range(n_frames)]
    overlays = list(overlays)
    if len(overlays) != n_frames:
        raise PreviewError(f"overlays: {len(overlays)} lists given for {n_frames} frames")
    out = []
    for i, per_frame in enumerate(overlays):
        items = []
        for j, item in enumerate(per_frame):
            where = f"overlay {j} of frame {i}"
            try:
                points, rgba, width = item
            except (TypeError, ValueError):
                raise PreviewError(f"{where}: expected (points, rgba, width)") from None
            if not _is_positive_number(width):
                raise PreviewError(f"{where}: width must be a number > 0 pixels, got {width!r}")
            items.append((points, _check_rgba(rgba, where), float(width)))
        out.append(items)
    return out


def render_frames(
    scene: bpy.types.Scene,
    camera: bpy.types.Object,
    frames: Sequence[int],
    size: tuple[int, int] = (320, 240),
    overlays: Sequence[Sequence[Overlay | tuple[ArrayLike, Any, float]]] | None = None,
    *,
    engine: str = "BLENDER_WORKBENCH",
    background: tuple[float, float, float] | None = (0.93, 0.93, 0.93),
    samples: int = 4,
    hide_types: Sequence[str] = HIDDEN_TYPES,
    antialias: str | None = "5",
) -> list[NDArray[np.float32]]:
    """Render *frames* of *scene* through *camera*, with polylines drawn on top.

    Parameters
    ----------
    scene : bpy.types.Scene
        Rendered as is (objects, materials, display shading); only the settings listed
        in the module docs are changed, and put back.
    camera : bpy.types.Object
        A perspective or orthographic camera (need not be the scene camera).
    frames : sequence of int
        Frame numbers; ``scene.frame_set(f)`` poses the scene for each.
    size : (int, int)
        Width and height in pixels.
    overlays : sequence of sequences of Overlay, optional
        One list per frame of ``(points (N, 3), rgba, width_px)``, drawn in order.
    engine : str
        ``"BLENDER_WORKBENCH"`` (default) or ``"CYCLES"`` (CPU, *samples*, no denoising).
    background : (float, float, float) or None
        Display colour under the render (the result is opaque); None keeps the
        rendered alpha (transparent film).
    samples : int
        Cycles samples per pixel.
    hide_types : sequence of str
        Object types left out of the render (``hide_render`` while rendering). By
        default Grease Pencil: drawing it makes a headless Workbench frame ~7× slower
        (1.5 s instead of 0.2 s at 320×240 on llvmpipe), and previews draw strokes as
        overlays instead.
    antialias : str or None
        Workbench anti-aliasing samples (``scene.display.render_aa``: ``"OFF"``,
        ``"FXAA"``, ``"5"``, ``"8"``, ``"11"``, ``"16"``, ``"32"``); None keeps the
        scene's. Measured at 320×240 on llvmpipe: OFF 0.04 s, 5 0.12 s, 8 0.18 s a frame.

    Returns
    -------
    list of ndarray
        One (H, W, 4) float32 RGBA image per frame, row 0 at the top, values 0..1.
    """
    if getattr(camera, "type", None) != "CAMERA":
        raise PreviewError(f"{getattr(camera, 'name', camera)!r} is not a camera object")
    if engine not in ENGINES:
        raise PreviewError(f"engine must be one of {ENGINES}, got {engine!r}")
    w, h = _check_size(size)
    frame_list = list(frames)
    if not frame_list:
        raise PreviewError("no frames to render")
    for f in frame_list:
        if not (isinstance(f, numbers.Real) and not isinstance(f, bool) and float(f).is_integer()):
            raise PreviewError(f"frame numbers must be integers, got {f!r}")
    per_frame = _check_overlays(overlays, len(frame_list))
    bg = None
    if background is not None:
        bg = np.asarray(background, dtype=np.float64)
        if bg.shape != (3,) or not np.all((bg >= 0) & (bg <= 1)):
            raise PreviewError(f"background must be 3 numbers in 0..1, got {background!r}")
    if not (isinstance(samples, int) and samples >= 1):
        raise PreviewError(f"samples must be an integer >= 1, got {samples!r}")

    images: list[NDArray[np.float32]] = []
    aa_items = {"OFF", "FXAA", "5", "8", "11", "16", "32"}
    if antialias is not None and antialias not in aa_items:
        raise PreviewError(
            f"antialias must be one of {sorted(aa_items)} or None, got {antialias!r}"
        )
    setup = _render_setup(scene, camera, (w, h), engine, samples, tuple(hide_types), antialias)
    with setup as tmp:
        for i, (f, items) in enumerate(zip(frame_list, per_frame, strict=True)):
            scene.frame_set(int(f))
            path = tmp / f"frame_{i:05d}.png"
            scene.render.filepath = str(path)
            try:
                bpy.ops.render.render(write_still=True, scene=scene.name)
            except RuntimeError as exc:  # Blender reports render failures this way
                raise PreviewError(f"frame {f}: {engine} render failed: {exc}") from None
            img = _read_png(path).astype(np.float64)
            path.unlink()
            if img.shape[:2] != (h, w):
                raise PreviewError(
                    f"frame {f}: rendered {img.shape[1]}×{img.shape[0]}, not {w}×{h}"
                )
            if bg is not None:
                a = img[..., 3:4]
                img[..., :3] = img[..., :3] * a + bg * (1.0 - a)
                img[..., 3] = 1.0
            for j, (points, rgba, width) in enumerate(items):
                px = _overlay_pixels(scene, camera, points, (w, h), f"overlay {j} of frame {f}")
                draw_polyline(img, px, rgba, width)
            images.append(img.astype(np.float32))
    return images


# -- contact sheet and GIF --------------------------------------------------------------------
# A 3×5 pixel font: each glyph is 5 rows of 3 bits, '#' = ink.
_FONT_ROWS: dict[str, str] = {
    "0": "### #.# #.# #.# ###", "1": ".#. ##. .#. .#. ###", "2": "### ..# ### #.. ###",
    "3": "### ..# .## ..# ###", "4": "#.# #.# ### ..# ..#", "5": "### #.. ### ..# ###",
    "6": "### #.. ### #.# ###", "7": "### ..# .#. .#. .#.", "8": "### #.# ### #.# ###",
    "9": "### #.# ### ..# ###", "A": ".#. #.# ### #.# #.#", "B": "##. #.# ##. #.# ##.",
    "C": "### #.. #.. #.. ###", "D": "##. #.# #.# #.# ##.", "E": "### #.. ##. #.. ###",
    "F": "### #.. ##. #.. #..", "G": "### #.. #.# #.# ###", "H": "#.# #.# ### #.# #.#",
    "I": "### .#. .#. .#. ###", "J": "..# ..# ..# #.# ###", "K": "#.# #.# ##. #.# #.#",
    "L": "#.. #.. #.. #.. ###", "M": "#.# ### ### #.# #.#", "N": "##. #.# #.# #.# #.#",
    "O": "### #.# #.# #.# ###", "P": "### #.# ### #.. #..", "Q": "### #.# #.# ### ..#",
    "R": "##. #.# ##. #.# #.#", "S": "### #.. ### ..# ###", "T": "### .#. .#. .#. .#.",
    "U": "#.# #.# #.# #.# ###", "V": "#.# #.# #.# #.# .#.", "W": "#.# #.# ### ### #.#",
    "X": "#.# #.# .#. #.# #.#", "Y": "#.# #.# .#. .#. .#.", "Z": "### ..# .#. #.. ###",
    " ": "... ... ... ... ...", ".": "... ... ... ... .#.", "-": "... ... ### ... ...",
    ":": "... .#. ... .#. ...", "/": "..# ..# .#. #.. #..", "_": "... ... ... ... ###",
    "?": "### ..# .## ... .#.",
}  # fmt: skip
_FONT: dict[str, NDArray[np.bool_]] = {
    k: np.array([[c == "#" for c in row] for row in v.split()], dtype=bool)
    for k, v in _FONT_ROWS.items()
}


def _text_mask(text: str, scale: int) -> NDArray[np.bool_]:
    """Ink mask of *text* in the 3×5 font (lower case shown as upper case, unknown as '?')."""
    glyphs = [_FONT.get(ch.upper(), _FONT["?"]) for ch in text]
    gap = np.zeros((5, 1), dtype=bool)
    parts = [p for g in glyphs for p in (g, gap)][:-1] if glyphs else [np.zeros((5, 0), bool)]
    mask = np.concatenate(parts, axis=1)
    return np.kron(mask, np.ones((scale, scale), dtype=bool)).astype(bool)


def _as_rgba_stack(images: Sequence[ArrayLike], what: str) -> NDArray[np.float64]:
    if len(images) == 0:
        raise PreviewError(f"{what}: no images")
    arrs: list[NDArray[np.float64]] = []
    for i, im in enumerate(images):
        a = np.asarray(im, dtype=np.float64)
        if a.ndim != 3 or a.shape[2] not in (3, 4):
            raise PreviewError(f"{what}: image {i} must be (H, W, 3|4), got shape {a.shape}")
        if arrs and a.shape[:2] != arrs[0].shape[:2]:
            h0, w0 = arrs[0].shape[:2]
            raise PreviewError(
                f"{what}: image {i} is {a.shape[1]}×{a.shape[0]}, image 0 is {w0}×{h0}"
            )
        if not np.all(np.isfinite(a)) or a.min() < 0 or a.max() > 1:
            raise PreviewError(f"{what}: image {i} has values outside 0..1 or NaN")
        if a.shape[2] == 3:
            a = np.concatenate([a, np.ones((*a.shape[:2], 1))], axis=2)
        arrs.append(a)
    return np.stack(arrs)


def contact_sheet(
    images: Sequence[ArrayLike],
    columns: int | None = None,
    labels: bool | Sequence[str] = True,
    *,
    gap: int = 4,
    background: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0),
) -> NDArray[np.float64]:
    """Tile images into one (H, W, 4) array, row 0 at the top (see :func:`write_contact_sheet`).

    Examples
    --------
    >>> sheet = contact_sheet([np.zeros((10, 20, 4))] * 5, columns=2, labels=False, gap=1)
    >>> sheet.shape
    (34, 43, 4)
    """
    stack = _as_rgba_stack(images, "contact sheet")
    n, h, w = stack.shape[:3]
    cols = math.ceil(math.sqrt(n)) if columns is None else columns
    if isinstance(cols, bool) or not isinstance(cols, int) or cols < 1:
        raise PreviewError(f"contact sheet: columns must be an integer >= 1, got {columns!r}")
    if isinstance(gap, bool) or not isinstance(gap, int) or gap < 0:
        raise PreviewError(f"contact sheet: gap must be an integer >= 0, got {gap!r}")
    cols = min(cols, n)
    rows = math.ceil(n / cols)
    if labels is True:
        texts: list[str] | None = [str(i) for i in range(n)]
    elif labels is False:
        texts = None
    else:
        texts = [str(t) for t in labels]
        if len(texts) != n:
            raise PreviewError(f"contact sheet: {len(texts)} labels for {n} images")
    bg = _check_rgba(background, "contact sheet background")
    sheet = np.empty((rows * h + (rows + 1) * gap, cols * w + (cols + 1) * gap, 4))
    sheet[:] = bg
    scale = max(1, min(h, w) // 60)
    for k in range(n):
        tile = stack[k].copy()
        if texts is not None and texts[k]:
            mask = _text_mask(texts[k], scale)[: h - 2 * scale, : w - 2 * scale]
            mh, mw = mask.shape
            box = tile[: mh + 2 * scale, : mw + 2 * scale]
            box[..., :3] = box[..., :3] * 0.3 + 0.7  # light box so dark ink reads on anything
            box[..., 3] = 1.0
            tile[scale : scale + mh, scale : scale + mw][mask] = (0.0, 0.0, 0.0, 1.0)
        r, c = divmod(k, cols)
        y0, x0 = gap + r * (h + gap), gap + c * (w + gap)
        sheet[y0 : y0 + h, x0 : x0 + w] = tile
    return sheet


def _write_png(pixels: NDArray[np.float64], path: Path) -> None:
    """Save (H, W, 4) float RGBA (row 0 at the top) as an 8-bit PNG through a temp image block."""
    h, w = pixels.shape[:2]
    img = bpy.data.images.new("STC Preview Sheet", w, h, alpha=True)
    try:
        img.pixels.foreach_set(np.ascontiguousarray(pixels[::-1], dtype=np.float32).ravel())
        img.filepath_raw = str(path)
        img.file_format = "PNG"
        img.save()
    finally:
        bpy.data.images.remove(img)


def _check_out_path(path: str | Path, suffix: str) -> Path:
    p = Path(path)
    if p.suffix.lower() != suffix:
        raise PreviewError(f"{p}: expected a {suffix} file name")
    if not p.parent.is_dir():
        raise PreviewError(f"{p}: folder {p.parent} does not exist")
    return p


def write_contact_sheet(
    images: Sequence[ArrayLike],
    path_png: str | Path,
    columns: int | None = None,
    labels: bool | Sequence[str] = True,
    *,
    gap: int = 4,
) -> Path:
    """Write *images* as a grid in one PNG; returns the path.

    Parameters
    ----------
    images : sequence of array_like
        Same-size (H, W, 3|4) float images in 0..1, row 0 at the top (e.g. from
        :func:`render_frames`).
    path_png : str or Path
        Output ``.png``; its folder must exist.
    columns : int, optional
        Tiles per row (default ``ceil(sqrt(n))``); rows follow.
    labels : bool or sequence of str
        True: each tile's index in the top-left corner; or one text per image
        (digits, letters, `` .-:/_``); False: none.
    gap : int
        Pixels between and around tiles (white).

    Returns
    -------
    Path
        A PNG of ``columns * W + (columns + 1) * gap`` by ``rows * H + (rows + 1) * gap`` pixels.
    """
    p = _check_out_path(path_png, ".png")
    _write_png(contact_sheet(images, columns, labels, gap=gap), p)
    return p


def write_gif(
    images: Sequence[ArrayLike], path_gif: str | Path, fps: float, *, loop: int | None = 0
) -> Path:
    """Write *images* (same-size float RGBA/RGB in 0..1, row 0 at the top) as an animated GIF.

    Alpha is composited over white; see :func:`stc_core.gif.encode_gif` for the palette,
    dithering and frame delays.
    """
    p = _check_out_path(path_gif, ".gif")
    stack = _as_rgba_stack(images, "GIF")
    try:
        return gif.write_gif(p, list(stack), fps, loop)
    except gif.GifError as exc:
        raise PreviewError(f"{p}: {exc}") from None
