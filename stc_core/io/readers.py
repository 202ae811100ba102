"""One suffix → reader table for stroke files.

A reader takes the file's bytes, its name (for messages) and an optional
placement for formats that carry none; adding a format is one module plus one
line in :data:`READERS`.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from pathlib import Path
from types import MappingProxyType
from typing import Final

from ..errors import StrokeFileError
from ..strokes.record import Plane, StrokeFile
from ._common import _read_bytes
from .inkml import loads_inkml
from .stroke_json import loads_stroke_json
from .svg import loads_svg

ERR_SUFFIX = "unknown stroke file type"

Reader = Callable[..., StrokeFile]
"""``reader(data, source, *, plane, camera) -> StrokeFile``."""


def _read_json(
    data: bytes, source: str, *, plane: Plane | None = None, camera: str | None = None
) -> StrokeFile:
    if plane is not None or camera is not None:
        raise StrokeFileError(source, "", "a .json stroke file carries its own placement")
    return loads_stroke_json(data, source)


READERS: Final[Mapping[str, Reader]] = MappingProxyType(
    {".json": _read_json, ".inkml": loads_inkml, ".svg": loads_svg}
)
"""Stroke file suffix (lower case) → reader."""


def read_stroke_file(
    path: str | Path, *, plane: Plane | None = None, camera: str | None = None
) -> StrokeFile:
    """Read a stroke file, choosing the reader by suffix (``.json``, ``.inkml``, ``.svg``).

    ``plane`` / ``camera`` place the 2D strokes of InkML and SVG files (default:
    :data:`DEFAULT_PLANE`); a JSON file carries its own placement, so giving
    one for it is an error.

    Examples
    --------
    >>> from ._common import package_data_path
    >>> sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    >>> [r.time for r in sf.strokes]
    [0.0, 0.5, 1.0]
    """
    p = Path(path)
    source = str(p)
    reader = READERS.get(p.suffix.lower())
    if reader is None:
        expected = ", ".join(READERS)
        raise StrokeFileError(source, "", f"{ERR_SUFFIX} {p.suffix!r} (expected {expected})")
    return reader(_read_bytes(p, source), source, plane=plane, camera=camera)
