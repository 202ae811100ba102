"""InkML reader: W3C Ink Markup Language ``<ink><trace>`` documents to a stroke file.

What is read
------------
* Every ``<trace>`` (also inside ``<traceGroup>``) becomes one stroke, in
  document order; traces with ``type="penUp"`` (hover) are skipped.
* The channels come from a ``<traceFormat>``: the one of the trace's
  ``contextRef`` context (a child ``<traceFormat>`` or its ``traceFormatRef``)
  if it has one, else the first ``<traceFormat>`` directly in ``<ink>`` or in a
  ``<context>`` directly in ``<ink>`` (formats inside ``<definitions>`` apply
  only where referenced), else the InkML default ``X Y``. ``X`` and ``Y`` are required; ``T``
  (time) and ``F`` (force, read as pressure) are optional; other channels and
  ``<intermittentChannels>`` values are read and ignored.
* Points are separated by ``,``; the values of a point by whitespace. Values
  may carry the InkML qualifiers ``!`` (explicit value), ``'`` (first
  difference) and ``"`` (second difference); a qualifier stays in force for that
  channel until the next one, as the InkML grammar says. ``*`` and ``?`` and
  boolean values are refused.
* ``T`` units: ``units="s"`` is seconds; ``units="ms"`` *or no units* is
  milliseconds (the common tablet exports); anything else is refused.
* InkML ``y`` grows downwards; the reader returns ``-y`` so that strokes are
  upright in a y-up plane.

InkML strokes are 2D: the caller places them with ``plane=`` or ``camera=``;
by default they lie on :data:`~.stroke_file.DEFAULT_PLANE` (the world XZ plane
seen from -Y, Blender's front view).

Hardening: documents with a ``DOCTYPE`` or ``ENTITY`` declaration are refused
before parsing (this rules out entity-expansion and external-entity attacks);
the file size is limited to :data:`~.stroke_file.MAX_FILE_BYTES`.
"""

from __future__ import annotations

import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Final

import numpy as np

from .._typing import FloatArray
from ..errors import StrokeFileError
from ..strokes.record import Plane, StrokeFile, records_from_arrays, resolve_placement
from ._common import (
    _XML_NS,
    ERR_TOO_MANY,
    MAX_POINTS_PER_STROKE,
    _local,
    _read_bytes,
    parse_xml_safely,
)

ERR_NOT_INKML = "root element is not <ink>"
ERR_NO_TRACES = "no pen-down <trace> elements"
ERR_VALUE_COUNT = "wrong number of values"
ERR_BAD_VALUE = "not a number"
ERR_NO_XY = "traceFormat needs X and Y channels"
ERR_T_UNITS = "unsupported T units"
ERR_FIRST_DIFF = "a difference qualifier needs a previous value"
_VALUE_RE: Final = re.compile(
    r"""\s*(?P<q>[!'"]?)\s*(?P<num>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?)""", re.ASCII
)


class _Channels:
    """Indices of the channels this reader uses within a point."""

    def __init__(self, names: list[str], t_scale: float, n_optional: int) -> None:
        self.names = names
        self.t_scale = t_scale
        self.n_optional = n_optional


def _channels(fmt: ET.Element | None, source: str, where: str) -> _Channels:
    if fmt is None:
        return _Channels(["X", "Y"], 1e-3, 0)
    names: list[str] = []
    t_scale = 1e-3
    n_optional = 0
    for child in fmt:
        tag = _local(child.tag)
        if tag == "channel":
            name = child.get("name", "")
            names.append(name)
            if name == "T":
                units = (child.get("units") or "ms").strip()
                if units == "s":
                    t_scale = 1.0
                elif units != "ms":
                    raise StrokeFileError(source, where, f"{ERR_T_UNITS} {units!r} (use ms or s)")
        elif tag == "intermittentChannels":
            n_optional += sum(1 for c in child if _local(c.tag) == "channel")
    if "X" not in names or "Y" not in names:
        raise StrokeFileError(source, where, f"{ERR_NO_XY}, got {names}")
    return _Channels(names, t_scale, n_optional)


def _parse_trace(text: str, ch: _Channels, source: str, where: str) -> FloatArray:
    """Values of one trace as a (points, channels) array, differences resolved."""
    n = len(ch.names)
    chunks = text.split(",")
    if chunks and not chunks[-1].strip():
        chunks.pop()  # tolerate a trailing comma
    if len(chunks) > MAX_POINTS_PER_STROKE:
        raise StrokeFileError(source, where, f"{ERR_TOO_MANY} ({MAX_POINTS_PER_STROKE})")
    out = np.empty((len(chunks), n), dtype=np.float64)
    mode = ["!"] * n
    value = [0.0] * n
    velocity = [0.0] * n
    for j, chunk in enumerate(chunks):
        pos = 0
        vals: list[tuple[str, float]] = []
        while pos < len(chunk):
            if not chunk[pos:].strip():
                break
            m = _VALUE_RE.match(chunk, pos)
            if m is None:
                bad = chunk[pos:].strip()[:20]
                raise StrokeFileError(source, f"{where}.point[{j}]", f"{ERR_BAD_VALUE}: {bad!r}")
            vals.append((m["q"], float(m["num"])))
            pos = m.end()
        if not n <= len(vals) <= n + ch.n_optional:
            raise StrokeFileError(
                source,
                f"{where}.point[{j}]",
                f"{ERR_VALUE_COUNT}: {len(vals)} for channels {ch.names}",
            )
        # Differences are sequential along the trace: decode point by point.
        for k in range(n):
            q, x = vals[k]
            if q:
                if q != "!" and j == 0:
                    raise StrokeFileError(source, f"{where}.point[{j}]", ERR_FIRST_DIFF)
                mode[k] = q
            if j == 0 or mode[k] == "!":
                new = x
                velocity[k] = 0.0 if j == 0 else new - value[k]
            elif mode[k] == "'":
                velocity[k] = x
                new = value[k] + x
            else:  # second difference: x is the change of velocity
                velocity[k] = velocity[k] + x
                new = value[k] + velocity[k]
            value[k] = new
            out[j, k] = new
    if not np.all(np.isfinite(out)):
        j = int(np.flatnonzero(~np.isfinite(out).all(axis=1))[0])
        raise StrokeFileError(source, f"{where}.point[{j}]", "non-finite value")
    return out


def _format_of_context(ctx: ET.Element, formats: dict[str, ET.Element]) -> ET.Element | None:
    for c in ctx:
        if _local(c.tag) == "traceFormat":
            return c
    return formats.get((ctx.get("traceFormatRef") or "").lstrip("#"))


def loads_inkml(
    data: bytes | str,
    source: str = "<string>",
    *,
    plane: Plane | None = None,
    camera: str | None = None,
) -> StrokeFile:
    """Read an InkML document (bytes or text) into a :class:`StrokeFile`.

    Raises
    ------
    StrokeFileError
        For any malformed or refused document; ``where`` is ``trace[k].point[j]``.

    Examples
    --------
    >>> sf = loads_inkml('<ink xmlns="http://www.w3.org/2003/InkML">'
    ...                  '<trace>0 0, 10 0, 10 5</trace></ink>')
    >>> sf.strokes[0].stroke.points.tolist()
    [[0.0, 0.0], [10.0, 0.0], [10.0, -5.0]]
    >>> sf.plane.view_direction
    (0.0, 1.0, 0.0)
    """
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    root = parse_xml_safely(raw, source)
    if _local(root.tag) != "ink":
        raise StrokeFileError(source, "", f"{ERR_NOT_INKML} (got <{_local(root.tag)}>)")
    plane, camera = resolve_placement(source, plane, camera)

    formats: dict[str, ET.Element] = {}
    contexts: dict[str, ET.Element] = {}
    for el in root.iter():
        tag = _local(el.tag)
        xid = el.get(f"{_XML_NS}id") or el.get("id")
        if xid and tag == "traceFormat":
            formats[xid] = el
        elif xid and tag == "context":
            contexts[xid] = el
    # The default format: the first <traceFormat> that is not only a definition
    # (directly in <ink> or in a <context> there); else InkML's default X Y.
    default_format: ET.Element | None = None
    for child in root:
        tag = _local(child.tag)
        if tag == "traceFormat":
            default_format = child
        elif tag == "context":
            default_format = _format_of_context(child, formats)
        if default_format is not None:
            break

    def format_of(trace: ET.Element) -> ET.Element | None:
        ctx = contexts.get((trace.get("contextRef") or "").lstrip("#"))
        found = None if ctx is None else _format_of_context(ctx, formats)
        return found if found is not None else default_format

    arrays: list[tuple[str, FloatArray, FloatArray | None, FloatArray | None]] = []
    k = -1
    for trace in root.iter():
        if _local(trace.tag) != "trace":
            continue
        k += 1
        if trace.get("type", "penDown") == "penUp":
            continue
        where = f"trace[{k}]"
        ch = _channels(format_of(trace), source, where)
        values = _parse_trace(trace.text or "", ch, source, where)
        xi, yi = ch.names.index("X"), ch.names.index("Y")
        pts = np.stack([values[:, xi], 0.0 - values[:, yi]], axis=1)  # y down -> up
        times = values[:, ch.names.index("T")] * ch.t_scale if "T" in ch.names else None
        force = values[:, ch.names.index("F")] if "F" in ch.names else None
        arrays.append((where, pts, times, force))
    if not arrays:
        raise StrokeFileError(source, "", ERR_NO_TRACES)
    records = records_from_arrays(arrays, source)
    return StrokeFile(records, plane=plane, camera=camera, source=source)


def read_inkml(
    path: str | Path, *, plane: Plane | None = None, camera: str | None = None
) -> StrokeFile:
    """Read an ``.inkml`` file; see :func:`loads_inkml`."""
    p = Path(path)
    return loads_inkml(_read_bytes(p, str(p)), str(p), plane=plane, camera=camera)
