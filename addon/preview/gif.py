"""Animated GIF writer in numpy and the standard library (Blender ships no Pillow).

Colours are mapped to one fixed global palette of 6×7×6 = 252 RGB levels (green
gets the extra level because the eye is most sensitive to it) plus 4 greys used
only for pixels of exactly that grey (flat backgrounds), with 4×4 ordered
(Bayer) dithering by default. A fixed palette keeps every frame on the same
colours, so an animation does not flicker the way per-frame palettes can, and
the quantisation error is known in advance: at most one level step per channel
with dithering, half a step without (plus 0.5 for rounding the palette to bytes).

The pixel indices are compressed with GIF's variable-length LZW: codes start at
9 bits, grow to 12 as the string table fills, and a clear code resets the table
when it is full. Frame delays are in hundredths of a second; the rounding error
is carried from frame to frame so the animation keeps the requested rate on average.
"""

from __future__ import annotations

import struct
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import GifError

__all__ = [
    "EXTRA_GREYS",
    "LEVELS",
    "PALETTE",
    "GifError",
    "encode_gif",
    "frame_delays_cs",
    "quantize",
    "write_gif",
]

#: Number of levels per channel (R, G, B) of the fixed palette.
LEVELS: tuple[int, int, int] = (6, 7, 6)

#: Greys in the 4 spare entries, used for exactly matching pixels only: flat preview
#: backgrounds (0.93 grey is 237) stay clean instead of dithered between levels.
EXTRA_GREYS: tuple[int, int, int, int] = (237, 224, 192, 64)

ERR_NO_FRAMES = "no frames"
ERR_SHAPE = "must be an H×W×3 or H×W×4 array"
ERR_SIZE_MISMATCH = "size differs from frame 0"
ERR_TOO_LARGE = "width and height must be 1..65535"
ERR_NOT_FINITE = "non-finite value"
ERR_RANGE = "values outside 0..1 (float) or 0..255 (integer)"
ERR_DTYPE = "must hold numbers (float in 0..1 or integers in 0..255)"
ERR_FPS = "fps must be a finite number > 0"
ERR_LOOP = "loop must be None (play once) or an integer 0..65535 (0 = forever)"
ERR_BACKGROUND = "background must be three integers 0..255"

_MIN_CODE_SIZE = 8  # 256-entry palette
_MAX_CODE = 4096  # 12-bit codes
_BAYER4 = np.array([[0, 8, 2, 10], [12, 4, 14, 6], [3, 11, 1, 9], [15, 7, 13, 5]], dtype=np.float64)


def _palette() -> NDArray[np.uint8]:
    nr, ng, nb = LEVELS
    r, g, b = np.meshgrid(np.arange(nr), np.arange(ng), np.arange(nb), indexing="ij")
    rgb = np.stack(
        [r.ravel() * 255 / (nr - 1), g.ravel() * 255 / (ng - 1), b.ravel() * 255 / (nb - 1)], axis=1
    )
    pal = np.zeros((256, 3), dtype=np.uint8)  # GIF tables have 2**k entries
    pal[: rgb.shape[0]] = np.rint(rgb).astype(np.uint8)
    pal[rgb.shape[0] :] = np.array(EXTRA_GREYS, dtype=np.uint8)[:, None]
    return pal


#: The global colour table: index ``(r * 7 + g) * 6 + b`` for levels r, g, b; then
#: :data:`EXTRA_GREYS` at 252..255.
PALETTE: NDArray[np.uint8] = _palette()
PALETTE.setflags(write=False)


def frame_delays_cs(n_frames: int, fps: float) -> NDArray[np.int64]:
    """Per-frame delays in hundredths of a second whose running sum tracks ``i * 100 / fps``.

    Parameters
    ----------
    n_frames : int
        Number of frames.
    fps : float
        Frames per second, > 0.

    Returns
    -------
    numpy.ndarray
        ``n_frames`` integer delays, each ``floor`` or ``ceil`` of ``100 / fps`` (at least 1).

    Examples
    --------
    >>> frame_delays_cs(6, 24).tolist()
    [4, 4, 4, 5, 4, 4]
    >>> int(frame_delays_cs(24, 24).sum())
    100
    """
    try:
        rate = float(fps)
    except (TypeError, ValueError):
        raise GifError(f"{ERR_FPS}, got {fps!r}") from None
    if isinstance(fps, bool) or not (np.isfinite(rate) and rate > 0):
        raise GifError(f"{ERR_FPS}, got {fps!r}")
    ends = np.rint(np.arange(1, n_frames + 1) * (100.0 / rate)).astype(np.int64)
    delays = np.diff(ends, prepend=0)
    return np.maximum(delays, 1)


def _to_uint8_rgb(
    frame: ArrayLike, index: int, background: NDArray[np.float64]
) -> NDArray[np.uint8]:
    where = f"frame {index}"
    arr = np.asarray(frame)
    if arr.ndim != 3 or arr.shape[2] not in (3, 4):
        raise GifError(f"{where}: {ERR_SHAPE}, got shape {arr.shape}")
    if arr.dtype.kind == "f":
        if not np.all(np.isfinite(arr)):
            raise GifError(f"{where}: {ERR_NOT_FINITE}")
        if arr.size and (arr.min() < -1e-6 or arr.max() > 1 + 1e-6):
            raise GifError(f"{where}: {ERR_RANGE}")
        f: NDArray[np.float64] = np.clip(arr.astype(np.float64), 0.0, 1.0) * 255.0
    elif arr.dtype.kind in "ui":
        if arr.size and (arr.min() < 0 or arr.max() > 255):
            raise GifError(f"{where}: {ERR_RANGE}")
        f = arr.astype(np.float64)
    else:
        raise GifError(f"{where}: {ERR_DTYPE}, got dtype {arr.dtype}")
    if f.shape[2] == 4:
        # Straight (not premultiplied) alpha: composite over the background colour.
        alpha: NDArray[np.float64] = f[..., 3:4] / 255.0
        f = f[..., :3] * alpha + background * (1.0 - alpha)
    out: NDArray[np.uint8] = np.rint(f).astype(np.uint8)
    return out


def quantize(rgb: ArrayLike, dither: bool = True) -> NDArray[np.uint8]:
    """Map ``(..., H, W, 3)`` uint8 colours to indices into :data:`PALETTE`.

    Parameters
    ----------
    rgb : array_like
        uint8 colours; leading axes (frames) are allowed.
    dither : bool
        4×4 ordered dithering (error < one level step per channel, average error small
        over flat areas) or plain rounding to the nearest level (error <= half a step).

    Returns
    -------
    numpy.ndarray
        uint8 palette indices of shape ``(..., H, W)``.

    Examples
    --------
    >>> px = np.array([[[255, 0, 0], [0, 0, 0]]], dtype=np.uint8)
    >>> PALETTE[quantize(px)].tolist()
    [[[255, 0, 0], [0, 0, 0]]]
    """
    c = np.asarray(rgb, dtype=np.float64)
    if c.ndim < 3 or c.shape[-1] != 3:
        raise GifError(f"colours must be an (..., H, W, 3) array, got shape {c.shape}")
    h, w = c.shape[-3], c.shape[-2]
    if dither:
        t = (np.tile(_BAYER4, (h // 4 + 1, w // 4 + 1))[:h, :w] + 0.5) / 16.0
    else:
        t = np.full((h, w), 0.5)
    levels = np.asarray(LEVELS, dtype=np.float64)
    x = c / 255.0 * (levels - 1.0)
    q = np.floor(x + t[..., None])
    q = np.clip(q, 0, levels - 1).astype(np.int64)
    idx: NDArray[np.uint8] = ((q[..., 0] * LEVELS[1] + q[..., 1]) * LEVELS[2] + q[..., 2]).astype(
        np.uint8
    )
    # Exact greys -> their spare entries (one table look-up, no per-grey pass).
    lut = np.full(256, -1, dtype=np.int64)
    lut[list(EXTRA_GREYS)] = np.arange(len(EXTRA_GREYS)) + LEVELS[0] * LEVELS[1] * LEVELS[2]
    r, g, b = c[..., 0], c[..., 1], c[..., 2]
    grey_idx = lut[np.clip(r, 0, 255).astype(np.int64)]
    hit = (r == g) & (g == b) & (grey_idx >= 0) & (r == np.rint(r))
    idx[hit] = grey_idx[hit].astype(np.uint8)
    return idx


def _lzw_codes(pixels: list[int]) -> tuple[list[int], list[int]]:
    """GIF LZW: the code stream and the bit width each code is written with."""
    clear = 1 << _MIN_CODE_SIZE
    eoi = clear + 1
    size = _MIN_CODE_SIZE + 1
    next_code = eoi + 1
    table: dict[int, int] = {}
    codes = [clear]
    widths = [size]
    it = iter(pixels)
    w = next(it)
    for k in it:
        # Key of "string w followed by byte k": codes < 4096 and bytes < 256 never collide.
        key = (w << 8) | k
        c = table.get(key)
        if c is not None:
            w = c
            continue
        codes.append(w)
        widths.append(size)
        if next_code < _MAX_CODE:
            table[key] = next_code
            next_code += 1
            # The decoder adds its entries one code later, so widen one code after the
            # table reaches 2**size entries.
            if next_code > (1 << size) and size < 12:
                size += 1
        else:
            codes.append(clear)
            widths.append(size)
            table.clear()
            next_code = eoi + 1
            size = _MIN_CODE_SIZE + 1
        w = k
    codes += [w, eoi]
    widths += [size, size]
    return codes, widths


def _pack_bits(codes: list[int], widths: list[int]) -> bytes:
    """Concatenate codes least-significant bit first, as GIF requires (vectorised)."""
    c = np.asarray(codes, dtype=np.uint32)
    wd = np.asarray(widths, dtype=np.uint32)
    j = np.arange(12, dtype=np.uint32)
    bits = ((c[:, None] >> j) & 1).astype(np.uint8)
    flat = bits[j[None, :] < wd[:, None]]  # row-major: each code's bits, low to high
    return np.packbits(flat, bitorder="little").tobytes()


def _changed_boxes(indices: NDArray[np.uint8]) -> list[tuple[int, int, int, int]]:
    """Per frame, the (left, top, width, height) box of pixels that differ from the frame before.

    Frame 0 is whole. A frame equal to the one before gets a 1×1 box (GIF has no empty frame).
    """
    n, h, w = indices.shape
    boxes = [(0, 0, w, h)]
    if n > 1:
        diff = indices[1:] != indices[:-1]  # (n-1, H, W), all frames at once
        rows, cols = diff.any(axis=2), diff.any(axis=1)
        for r, c in zip(rows, cols, strict=True):
            if not r.any():
                boxes.append((0, 0, 1, 1))
                continue
            ys, xs = np.flatnonzero(r), np.flatnonzero(c)
            boxes.append((int(xs[0]), int(ys[0]), int(xs[-1] - xs[0] + 1), int(ys[-1] - ys[0] + 1)))
    return boxes


def _sub_blocks(data: bytes) -> bytes:
    parts = [bytes([len(data[i : i + 255])]) + data[i : i + 255] for i in range(0, len(data), 255)]
    return b"".join(parts) + b"\x00"


def encode_gif(
    frames: Sequence[ArrayLike],
    fps: float,
    loop: int | None = 0,
    *,
    dither: bool = True,
    background: tuple[int, int, int] = (255, 255, 255),
    crop: bool = True,
) -> bytes:
    """Encode frames as an animated GIF89a.

    Parameters
    ----------
    frames : sequence of array_like
        Images of shape ``(H, W, 3)`` or ``(H, W, 4)``, row 0 at the top, all the same
        size; float in 0..1 or integers in 0..255. Alpha is composited over *background*
        (GIF transparency is 1 bit, too coarse for anti-aliased edges).
    fps : float
        Frames per second; delays are whole hundredths of a second (see
        :func:`frame_delays_cs`). Many viewers slow delays under 2 cs down to 10 cs.
    loop : int or None
        Repeat count in the NETSCAPE2.0 block (0 = forever); None writes no loop block
        (the animation plays once).
    dither : bool
        Ordered dithering (see :func:`quantize`).
    background : tuple of int
        RGB under transparent pixels.
    crop : bool
        Store each frame after the first only inside the box of pixels that changed
        (frames are drawn over the previous one): smaller files, faster encoding when
        the background stands still. Ordered dithering depends only on the pixel
        position, so unchanged colours give unchanged indices.

    Returns
    -------
    bytes
        The file contents, starting with ``b"GIF89a"`` and ending with ``b";"``.

    Examples
    --------
    >>> data = encode_gif([np.zeros((2, 3, 3)), np.ones((2, 3, 3))], fps=10)
    >>> data[:6], data[-1:], struct.unpack("<HH", data[6:10])
    (b'GIF89a', b';', (3, 2))
    """
    if len(frames) == 0:
        raise GifError(ERR_NO_FRAMES)
    if loop is not None and (
        isinstance(loop, bool) or not isinstance(loop, int) or not 0 <= loop <= 0xFFFF
    ):
        raise GifError(f"{ERR_LOOP}, got {loop!r}")
    bg = np.asarray(background)
    if bg.shape != (3,) or bg.dtype.kind not in "ui" or bg.min() < 0 or bg.max() > 255:
        raise GifError(f"{ERR_BACKGROUND}, got {background!r}")
    delays = frame_delays_cs(len(frames), fps)
    bgf = bg.astype(np.float64)
    rgb = [_to_uint8_rgb(f, i, bgf) for i, f in enumerate(frames)]
    h, w = rgb[0].shape[:2]
    if not (1 <= h <= 0xFFFF and 1 <= w <= 0xFFFF):
        raise GifError(f"frame 0: {ERR_TOO_LARGE}, got {w}×{h}")
    for i, f in enumerate(rgb):
        if f.shape[:2] != (h, w):
            raise GifError(f"frame {i}: {ERR_SIZE_MISMATCH} ({f.shape[1]}×{f.shape[0]} vs {w}×{h})")
    indices = quantize(np.stack(rgb), dither=dither)  # all frames at once

    out = [b"GIF89a", struct.pack("<HHBBB", w, h, 0xF7, 0, 0), PALETTE.tobytes()]
    # 0xF7: global colour table present, 8-bit colour resolution, 2**(7+1) entries.
    if loop is not None:
        out.append(b"\x21\xff\x0bNETSCAPE2.0\x03\x01" + struct.pack("<H", loop) + b"\x00")
    boxes = _changed_boxes(indices) if crop else [(0, 0, w, h)] * len(indices)
    for idx, delay, (x0, y0, bw, bh) in zip(indices, delays.tolist(), boxes, strict=True):
        # Graphic control: disposal 1 (leave in place, later frames draw over it), opaque.
        out.append(b"\x21\xf9\x04\x04" + struct.pack("<H", delay) + b"\x00\x00")
        out.append(b"\x2c" + struct.pack("<HHHHB", x0, y0, bw, bh, 0))
        codes, widths = _lzw_codes(idx[y0 : y0 + bh, x0 : x0 + bw].ravel().tolist())
        out.append(bytes([_MIN_CODE_SIZE]) + _sub_blocks(_pack_bits(codes, widths)))
    out.append(b";")
    return b"".join(out)


def write_gif(
    path: str | Path,
    frames: Sequence[ArrayLike],
    fps: float,
    loop: int | None = 0,
    *,
    dither: bool = True,
    background: tuple[int, int, int] = (255, 255, 255),
    crop: bool = True,
) -> Path:
    """Encode *frames* with :func:`encode_gif` and write them to *path*; returns the path."""
    data = encode_gif(frames, fps, loop, dither=dither, background=background, crop=crop)
    p = Path(path)
    p.write_bytes(data)
    return p
