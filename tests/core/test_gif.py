"""The GIF writer: files decoded by an independent decoder written here match the input.

The decoder below follows the GIF89a specification (blocks, sub-blocks, LSB-first
variable-width LZW with clear codes) and shares no code with ``stc_core.gif``.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from space_time_sketch.addon.errors import GifError
from space_time_sketch.addon.preview.gif import (
    EXTRA_GREYS,
    LEVELS,
    encode_gif,
    frame_delays_cs,
    write_gif,
)

# One palette step per channel, in 0..255 units.
STEP = np.array([255.0 / (n - 1) for n in LEVELS])


@dataclass
class Decoded:
    width: int
    height: int
    palette: NDArray[np.uint8]
    frames: list[NDArray[np.uint8]] = field(default_factory=list)  # RGB, row 0 at the top
    delays: list[int] = field(default_factory=list)
    loop: int | None = None


def _lzw_decode(data: bytes, min_size: int, n_pixels: int) -> list[int]:
    clear, eoi = 1 << min_size, (1 << min_size) + 1
    bitpos, nbits = 0, len(data) * 8
    value = int.from_bytes(data, "little")
    size = min_size + 1
    table: list[list[int]] = [[i] for i in range(clear)] + [[], []]
    prev: list[int] | None = None
    out: list[int] = []
    while bitpos + size <= nbits:
        code = (value >> bitpos) & ((1 << size) - 1)
        bitpos += size
        if code == clear:
            table = table[: eoi + 1]
            size = min_size + 1
            prev = None
            continue
        if code == eoi:
            break
        if code < len(table):
            entry = table[code]
            if prev is not None and len(table) < 4096:
                table.append([*prev, entry[0]])
        elif code == len(table) and prev is not None:
            entry = [*prev, prev[0]]
            table.append(entry)
        else:
            raise AssertionError(f"bad LZW code {code} (table {len(table)})")
        out.extend(entry)
        prev = entry
        if len(table) == (1 << size) and size < 12:
            size += 1
    assert len(out) == n_pixels, (len(out), n_pixels)
    return out


def decode_gif(data: bytes) -> Decoded:
    assert data[:6] == b"GIF89a"
    w, h, packed, _bg, _aspect = struct.unpack("<HHBBB", data[6:13])
    pos = 13
    assert packed & 0x80, "expected a global colour table"
    n_colours = 2 ** ((packed & 7) + 1)
    palette = np.frombuffer(data[pos : pos + 3 * n_colours], np.uint8).reshape(-1, 3)
    pos += 3 * n_colours
    dec = Decoded(w, h, palette)

    def sub_blocks(p: int) -> tuple[bytes, int]:
        chunks = []
        while data[p] != 0:
            n = data[p]
            chunks.append(data[p + 1 : p + 1 + n])
            p += 1 + n
        return b"".join(chunks), p + 1

    pending_delay: int | None = None
    while True:
        tag = data[pos]
        if tag == 0x3B:
            assert pos == len(data) - 1, "data after the trailer"
            return dec
        if tag == 0x21:
            label = data[pos + 1]
            body, pos = sub_blocks(pos + 2)
            if label == 0xF9:
                pending_delay = struct.unpack("<H", body[1:3])[0]
            elif label == 0xFF and body[:11] == b"NETSCAPE2.0":
                dec.loop = struct.unpack("<H", body[12:14])[0]
            continue
        assert tag == 0x2C, f"unexpected block 0x{tag:02x} at {pos}"
        left, top, fw, fh, fpacked = struct.unpack("<HHHHB", data[pos + 1 : pos + 10])
        assert left + fw <= w and top + fh <= h, "frame outside the logical screen"
        pos += 10
        pal = palette
        if fpacked & 0x80:
            n = 2 ** ((fpacked & 7) + 1)
            pal = np.frombuffer(data[pos : pos + 3 * n], np.uint8).reshape(-1, 3)
            pos += 3 * n
        min_size = data[pos]
        lzw, pos = sub_blocks(pos + 1)
        idx = np.array(_lzw_decode(lzw, min_size, fw * fh), dtype=np.int64).reshape(fh, fw)
        # Disposal "leave in place": each frame is drawn over the previous picture.
        canvas = dec.frames[-1].copy() if dec.frames else np.zeros((h, w, 3), np.uint8)
        canvas[top : top + fh, left : left + fw] = pal[idx]
        dec.frames.append(canvas)
        assert pending_delay is not None, "frame without a graphic control extension"
        dec.delays.append(pending_delay)
        pending_delay = None


def _palette_colours(rng: np.random.Generator, shape: tuple[int, ...]) -> NDArray[np.uint8]:
    """Random colours that are exactly palette entries (levels spread evenly over 0..255)."""
    levels = [rng.integers(0, n, size=shape) for n in LEVELS]
    rgb = [np.rint(lv * 255.0 / (n - 1)) for lv, n in zip(levels, LEVELS, strict=True)]
    return np.stack(rgb, axis=-1).astype(np.uint8)


@pytest.mark.parametrize(
    ("width", "height", "n_frames", "fps"),
    [(1, 1, 1, 24.0), (3, 2, 2, 10.0), (64, 48, 5, 24.0), (17, 5, 7, 30.0), (300, 1, 3, 12.5)],
)
def test_sizes_frames_delays(width: int, height: int, n_frames: int, fps: float) -> None:
    rng = np.random.default_rng(width * 1000 + height)
    frames = [rng.random((height, width, 3)) for _ in range(n_frames)]
    data = encode_gif(frames, fps)
    assert data.startswith(b"GIF89a")
    assert data.endswith(b";")
    dec = decode_gif(data)
    assert (dec.width, dec.height) == (width, height)
    assert len(dec.frames) == n_frames
    assert all(f.shape == (height, width, 3) for f in dec.frames)
    ideal = 100.0 / fps
    assert all(math.floor(ideal) <= d <= math.ceil(ideal) for d in dec.delays)
    assert abs(sum(dec.delays) - n_frames * ideal) <= 0.5 + 1e-9
    assert dec.loop == 0


@pytest.mark.parametrize(("dither", "bound"), [(False, STEP / 2 + 0.5), (True, STEP + 0.5)])
def test_colours_within_quantisation_error(dither: bool, bound: NDArray[np.float64]) -> None:
    rng = np.random.default_rng(7)
    frames = [rng.integers(0, 256, size=(40, 56, 3), dtype=np.uint8) for _ in range(3)]
    dec = decode_gif(encode_gif(frames, 8, dither=dither))
    for got, want in zip(dec.frames, frames, strict=True):
        err = np.abs(got.astype(np.float64) - want.astype(np.float64))
        assert np.all(err <= bound + 1e-9), err.max(axis=(0, 1))


@pytest.mark.parametrize("value", [0.1, 0.33, 0.5, 0.77, 0.93])
def test_dithering_keeps_the_mean_of_flat_areas(value: float) -> None:
    # 16 thresholds per 4×4 tile: the tile mean is within 1/32 step of the input (+ rounding).
    frame = np.full((32, 32, 3), value)
    dec = decode_gif(encode_gif([frame], 10, dither=True))
    mean = dec.frames[0].reshape(-1, 3).mean(axis=0)
    assert np.all(np.abs(mean - value * 255.0) <= STEP / 32 + 1.0)


@pytest.mark.parametrize("grey", EXTRA_GREYS)
def test_flat_backgrounds_in_the_extra_greys_are_exact(grey: int) -> None:
    frame = np.full((12, 16, 3), grey, dtype=np.uint8)
    frame[4:8, 4:8] = (200, 30, 90)  # something else, dithered as usual
    dec = decode_gif(encode_gif([frame], 10, dither=True))
    got = dec.frames[0].astype(np.int64)
    np.testing.assert_array_equal(got[:4], grey)
    assert np.all(np.abs(got[4:8, 4:8] - [200, 30, 90]) <= STEP + 0.5)


@pytest.mark.parametrize(
    ("label", "shape"),
    [
        ("noise fills the 12-bit table many times", (256, 256)),
        ("one colour, long runs", (200, 300)),
    ],
)
def test_lzw_round_trip_is_exact_on_palette_colours(label: str, shape: tuple[int, int]) -> None:
    rng = np.random.default_rng(3)
    if label.startswith("noise"):
        frame = _palette_colours(rng, shape)
    else:
        frame = np.broadcast_to(_palette_colours(rng, (1, 1)), (*shape, 3)).copy()
    for dither in (False, True):
        dec = decode_gif(encode_gif([frame, frame[::-1]], 24, dither=dither))
        np.testing.assert_array_equal(dec.frames[0], frame)
        np.testing.assert_array_equal(dec.frames[1], frame[::-1])


@pytest.mark.parametrize(("loop", "expected"), [(0, 0), (3, 3), (65535, 65535), (None, None)])
def test_loop_block(loop: int | None, expected: int | None) -> None:
    dec = decode_gif(encode_gif([np.zeros((2, 2, 3))], 10, loop=loop))
    assert dec.loop == expected


def test_alpha_is_composited_over_the_background() -> None:
    frame = np.zeros((4, 8, 4))
    frame[..., 0] = 1.0  # red
    frame[:, :4, 3] = 0.0  # left half transparent
    frame[:, 4:, 3] = 1.0
    dec = decode_gif(encode_gif([frame], 10, background=(0, 0, 255), dither=False))
    np.testing.assert_array_equal(dec.frames[0][:, :4], np.broadcast_to([0, 0, 255], (4, 4, 3)))
    np.testing.assert_array_equal(dec.frames[0][:, 4:], np.broadcast_to([255, 0, 0], (4, 4, 3)))


@pytest.mark.parametrize("dither", [False, True])
def test_cropped_frames_decode_to_the_same_pictures(dither: bool) -> None:
    rng = np.random.default_rng(5)
    base = rng.random((48, 64, 3)) * 0.2 + 0.4
    frames = [base.copy() for _ in range(6)]
    for i, f in enumerate(frames[1:4], start=1):
        f[10 + i : 20 + i, 5 * i : 5 * i + 8] = (1.0, 0.0, 0.0)  # a small moving square
    frames[4] = frames[3].copy()  # unchanged frame
    frames[5][0, 0] = (0.0, 0.0, 1.0)  # one pixel in a corner
    cropped = encode_gif(frames, 10, dither=dither, crop=True)
    full = encode_gif(frames, 10, dither=dither, crop=False)
    a, b = decode_gif(cropped), decode_gif(full)
    assert len(a.frames) == len(b.frames) == 6
    for fa, fb in zip(a.frames, b.frames, strict=True):
        np.testing.assert_array_equal(fa, fb)
    assert len(cropped) < 0.5 * len(full)


def test_write_gif_writes_the_encoded_bytes(tmp_path: Path) -> None:
    frames = [np.full((6, 5, 3), v, dtype=np.uint8) for v in (0, 128, 255)]
    path = write_gif(tmp_path / "a.gif", frames, 12)
    assert path.read_bytes() == encode_gif(frames, 12)


def test_frame_delays_track_the_rate() -> None:
    for fps in (24.0, 30.0, 12.5, 60.0, 7.0):
        d = frame_delays_cs(200, fps)
        running = np.cumsum(d)
        ideal = np.arange(1, 201) * 100.0 / fps
        assert np.all(np.abs(running - ideal) <= 0.5 + 1e-9), fps


@pytest.mark.parametrize(
    ("frames", "kwargs", "match"),
    [
        ([], {}, "no frames"),
        ([np.zeros((4, 4))], {}, "H×W×3"),
        ([np.zeros((4, 4, 2))], {}, "H×W×3"),
        ([np.zeros((4, 4, 3)), np.zeros((4, 5, 3))], {}, "frame 1: size differs"),
        ([np.full((2, 2, 3), np.nan)], {}, "frame 0: non-finite"),
        ([np.full((2, 2, 3), 1.5)], {}, "outside 0..1"),
        ([np.full((2, 2, 3), 300)], {}, "outside 0..1"),
        ([np.zeros((2, 2, 3), dtype=bool)], {}, "must hold numbers"),
        ([np.zeros((0, 2, 3))], {}, "1..65535"),
        ([np.zeros((2, 2, 3))], {"fps": 0}, "fps"),
        ([np.zeros((2, 2, 3))], {"fps": float("nan")}, "fps"),
        ([np.zeros((2, 2, 3))], {"fps": "fast"}, "fps"),
        ([np.zeros((2, 2, 3))], {"loop": -1}, "loop"),
        ([np.zeros((2, 2, 3))], {"loop": 70000}, "loop"),
        ([np.zeros((2, 2, 3))], {"loop": True}, "loop"),
        ([np.zeros((2, 2, 3))], {"background": (0, 0, 256)}, "background"),
    ],
)
def test_bad_input_raises_gif_error(
    frames: list[object], kwargs: dict[str, object], match: str
) -> None:
    args: dict[str, object] = {"fps": 10, **kwargs}
    with pytest.raises(GifError, match=match):
        encode_gif(frames, **args)  # type: ignore[arg-type]
