"""One suffix → reader table for stroke files."""

from __future__ import annotations

from pathlib import Path

from ..errors import StrokeFileError
from ..strokes.record import Plane, StrokeFile
from ._common import _read_bytes
from .stroke_json import loads_stroke_json

ERR_SUFFIX = "unknown stroke file type"


def read_stroke_file(
    path: str | Path, *, plane: Plane | None = None, camera: str | None = None
) -> StrokeFile:
    """Read a stroke file, choosing the reader by suffix (``.json``, ``.inkml``, ``.svg``).

    ``plane`` / ``camera`` place the 2D strokes of InkML and SVG files (default:
    :data:`DEFAULT_PLANE`); a JSON file carries its own placement, so giving
    one for it is an error.

    Examples
    --------
    >>> sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    >>> [r.time for r in sf.strokes]
    [0.0, 0.5, 1.0]
    """
    p = Path(path)
    source = str(p)
    suffix = p.suffix.lower()
    if suffix == ".json":
        if plane is not None or camera is not None:
            raise StrokeFileError(source, "", "a .json stroke file carries its own placement")
        return loads_stroke_json(_read_bytes(p, source), source)
    if suffix == ".inkml":
        from .inkml import loads_inkml

        return loads_inkml(_read_bytes(p, source), source, plane=plane, camera=camera)
    if suffix == ".svg":
        from .svg import loads_svg

        return loads_svg(_read_bytes(p, source), source, plane=plane, camera=camera)
    raise StrokeFileError(source, "", f"{ERR_SUFFIX} {p.suffix!r} (expected .json, .inkml, .svg)")
