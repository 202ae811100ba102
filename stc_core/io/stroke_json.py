"""Stroke files: the versioned ``stc-stroke`` JSON format and the reader dispatch.

A stroke file holds one or more 2D strokes plus *where they were drawn*: either a
world-space :class:`Plane` or the name of a camera whose normalised frame the
points live in. The format is described in ``docs/stroke-format.md`` and by the
JSON Schema ``stc_core/data/stc-stroke-1.schema.json``; this module validates by
hand (no ``jsonschema`` in Blender) and is strict: unknown keys are errors.

Every malformed input raises :class:`~.errors.StrokeFileError` whose ``where``
is a path such as ``strokes[3].t[17]`` or ``plane.u``, and nothing else.

Writing keeps the collapsed samples of each :class:`~.stroke.Stroke` exactly:
a sample that stood for a run of ``m`` identical raw samples is written ``m``
times, the last copy at ``t + dwell`` so that the rest time survives reading
back (pressure of a run is written as its mean, so it reads back within
rounding).
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any, Final

import numpy as np

from .._typing import FloatArray
from ..errors import StrokeFileError
from ..strokes.record import (
    ERR_PLACEMENT,
    ERR_ROLE,
    ERR_TIME_RANGE,
    ERR_ZERO,
    Plane,
    StrokeFile,
    StrokeRecord,
    Vec3,
    make_stroke,
)
from ..strokes.roles import ROLES
from ..strokes.stroke import PARAMETERISATIONS, Stroke
from ._common import (
    ERR_MISSING,
    ERR_NOT_NUMBER,
    ERR_TOO_MANY,
    ERR_UNKNOWN_KEYS,
    MAX_POINTS_PER_STROKE,
    _kind,
    parse_json_tree,
)

FORMAT_NAME: Final = "stc-stroke"
FORMAT_VERSION: Final = 1
SCHEMA_FILE: Final = "stc-stroke-1.schema.json"

TOP_KEYS: Final = frozenset(
    {"format", "version", "strokes", "plane", "camera", "fps", "name", "frame_range"}
)
STROKE_KEYS: Final = frozenset(
    {"points", "t", "pressure", "role", "time", "name", "parameterisation"}
)
PLANE_KEYS: Final = frozenset({"origin", "u", "v"})


# -- reading JSON -----------------------------------------------------------------
class _Reader:
    """Hand validation of the parsed JSON tree; every failure names its path."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, where: str, problem: str) -> StrokeFileError:
        return StrokeFileError(self.source, where, problem)

    def obj(self, value: object, where: str, allowed: frozenset[str]) -> dict[str, Any]:
        if not isinstance(value, dict):
            raise self.fail(where, f"must be an object, got {_kind(value)}")
        unknown = sorted(set(value) - allowed)
        if unknown:
            raise self.fail(where, f"{ERR_UNKNOWN_KEYS} {', '.join(map(repr, unknown))}")
        return value

    def number(self, value: object, where: str) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.fail(where, f"{ERR_NOT_NUMBER}, got {_kind(value)}")
        try:
            f = float(value)
        except OverflowError:
            f = math.inf
        if not math.isfinite(f):
            raise self.fail(where, f"{ERR_NOT_NUMBER}, got {value!r:.40}")
        return f

    def integer(self, value: object, where: str) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.fail(where, f"must be an integer, got {_kind(value)}")
        return value

    def string(self, value: object, where: str) -> str:
        if not isinstance(value, str):
            raise self.fail(where, f"must be a string, got {_kind(value)}")
        return value

    def array(self, value: object, where: str) -> list[Any]:
        if not isinstance(value, list):
            raise self.fail(where, f"must be an array, got {_kind(value)}")
        return value

    def numbers(self, value: object, where: str) -> FloatArray:
        items = self.array(value, where)
        if len(items) > MAX_POINTS_PER_STROKE:
            raise self.fail(where, f"{ERR_TOO_MANY} ({len(items)} > {MAX_POINTS_PER_STROKE})")
        return np.array([self.number(x, f"{where}[{i}]") for i, x in enumerate(items)], dtype=float)

    def vec3(self, value: object, where: str) -> Vec3:
        items = self.array(value, where)
        if len(items) != 3:
            raise self.fail(where, f"must have 3 numbers, got {len(items)}")
        a, b, c = (self.number(x, f"{where}[{i}]") for i, x in enumerate(items))
        return (a, b, c)

    def points(self, value: object, where: str) -> FloatArray:
        items = self.array(value, where)
        if len(items) > MAX_POINTS_PER_STROKE:
            raise self.fail(where, f"{ERR_TOO_MANY} ({len(items)} > {MAX_POINTS_PER_STROKE})")
        out = np.empty((len(items), 2), dtype=np.float64)
        for i, p in enumerate(items):
            if not isinstance(p, list) or len(p) != 2:
                raise self.fail(f"{where}[{i}]", "must be an [x, y] pair")
            out[i, 0] = self.number(p[0], f"{where}[{i}][0]")
            out[i, 1] = self.number(p[1], f"{where}[{i}][1]")
        return out

    def plane(self, value: object) -> Plane:
        d = self.obj(value, "plane", PLANE_KEYS)
        vecs: dict[str, Vec3] = {}
        for key in ("origin", "u", "v"):
            if key not in d:
                raise self.fail(f"plane.{key}", ERR_MISSING)
            vecs[key] = self.vec3(d[key], f"plane.{key}")
        for key in ("u", "v"):
            if not any(vecs[key]):
                raise self.fail(f"plane.{key}", ERR_ZERO)
        try:
            return Plane(vecs["origin"], vecs["u"], vecs["v"])
        except StrokeFileError as exc:
            raise self.fail(f"plane.{exc.where}", exc.problem) from None

    def stroke(self, value: object, i: int) -> StrokeRecord:
        where = f"strokes[{i}]"
        d = self.obj(value, where, STROKE_KEYS)
        if "points" not in d:
            raise self.fail(f"{where}.points", ERR_MISSING)
        pts = self.points(d["points"], f"{where}.points")
        n = pts.shape[0]
        times = pressure = None
        if "t" in d:
            times = self.numbers(d["t"], f"{where}.t")
            if times.size != n:
                raise self.fail(f"{where}.t", f"has {times.size} values for {n} points")
            back = np.flatnonzero(np.diff(times) < 0)
            if back.size:
                j = int(back[0]) + 1
                raise self.fail(f"{where}.t[{j}]", f"times decrease ({times[j - 1]} -> {times[j]})")
        if "pressure" in d:
            pressure = self.numbers(d["pressure"], f"{where}.pressure")
            if pressure.size != n:
                raise self.fail(f"{where}.pressure", f"has {pressure.size} values for {n} points")
            neg = np.flatnonzero(pressure < 0)
            if neg.size:
                raise self.fail(f"{where}.pressure[{int(neg[0])}]", "must be >= 0")
        role = self.string(d.get("role", "stc"), f"{where}.role")
        if role not in ROLES:
            raise self.fail(f"{where}.role", f"{ERR_ROLE} {role!r}, expected one of {ROLES}")
        time: float | None = None
        if "time" in d:
            time = self.number(d["time"], f"{where}.time")
            if not 0.0 <= time <= 1.0:
                raise self.fail(f"{where}.time", f"{ERR_TIME_RANGE}, got {time}")
        name = self.string(d["name"], f"{where}.name") if "name" in d else None
        param = self.string(d.get("parameterisation", "uniform"), f"{where}.parameterisation")
        if param not in PARAMETERISATIONS:
            raise self.fail(
                f"{where}.parameterisation",
                f"unknown {param!r}, expected one of {PARAMETERISATIONS}",
            )
        stroke = make_stroke(pts, times, pressure, self.source, where)
        return StrokeRecord(stroke, role, time, name, param)

    def document(self, tree: object) -> StrokeFile:
        d = self.obj(tree, "", TOP_KEYS)
        if d.get("format") != FORMAT_NAME:
            raise self.fail("format", f"must be {FORMAT_NAME!r}, got {d.get('format')!r:.60}")
        if "version" not in d:
            raise self.fail("version", ERR_MISSING)
        version = self.integer(d["version"], "version")
        if version != FORMAT_VERSION:
            raise self.fail("version", f"unsupported version {version}, this reader reads 1")
        if "strokes" not in d:
            raise self.fail("strokes", ERR_MISSING)
        items = self.array(d["strokes"], "strokes")
        if not items:
            raise self.fail("strokes", "needs at least one stroke")
        records = tuple(self.stroke(s, i) for i, s in enumerate(items))
        if ("plane" in d) == ("camera" in d):
            raise self.fail("", ERR_PLACEMENT)
        plane = self.plane(d["plane"]) if "plane" in d else None
        camera = None
        if "camera" in d:
            camera = self.string(d["camera"], "camera")
            if not camera:
                raise self.fail("camera", "must not be empty")
        fps = None
        if "fps" in d:
            fps = self.number(d["fps"], "fps")
            if fps <= 0:
                raise self.fail("fps", f"must be positive, got {fps}")
        frame_range = None
        if "frame_range" in d:
            fr = self.array(d["frame_range"], "frame_range")
            if len(fr) != 2:
                raise self.fail("frame_range", f"must be [start, end], got {len(fr)} values")
            start = self.integer(fr[0], "frame_range[0]")
            end = self.integer(fr[1], "frame_range[1]")
            if not start < end:
                raise self.fail("frame_range", f"start must be < end, got [{start}, {end}]")
            frame_range = (start, end)
        name = self.string(d["name"], "name") if "name" in d else None
        return StrokeFile(records, plane, camera, fps, frame_range, name, self.source)


def loads_stroke_json(data: str | bytes, source: str = "<string>") -> StrokeFile:
    """Parse and validate an ``stc-stroke`` JSON document.

    Raises
    ------
    StrokeFileError
        For any malformed input; invalid JSON names the line and column.

    Examples
    --------
    >>> sf = loads_stroke_json('{"format": "stc-stroke", "version": 1, "camera": "Camera",'
    ...                        ' "strokes": [{"points": [[0, 0], [1, 0.5]]}]}')
    >>> sf.camera, sf.strokes[0].role, sf.strokes[0].stroke.n_points
    ('Camera', 'stc', 2)
    """
    return _Reader(source).document(parse_json_tree(data, source))


# -- writing ----------------------------------------------------------------------
def _raw_samples(stroke: Stroke) -> tuple[FloatArray, FloatArray | None, FloatArray | None]:
    """Expand collapsed samples back into runs that re-collapse to the same stroke."""
    m = stroke.multiplicity
    idx = np.repeat(np.arange(m.size), m)
    pts = stroke.points[idx]
    pressure = None if stroke.pressure is None else stroke.pressure[idx]
    times = None
    if stroke.times is not None:
        t = stroke.times
        d = stroke.dwell
        # dwell = fl(t_last - t); fl(t + dwell) gives t_last back (checked over
        # random times in the round-trip tests), so dwell reads back exactly.
        end = t + d
        end = np.maximum(end, t)
        times = t[idx].copy()
        last = np.cumsum(m) - 1
        times[last] = end
    return pts, times, pressure


def _json_floats(values: FloatArray) -> str:
    return "[" + ", ".join(repr(float(x)) for x in values) + "]"


def dumps_stroke_json(sf: StrokeFile) -> str:
    """The ``stc-stroke`` JSON text of a :class:`StrokeFile` (floats via ``repr``, exact).

    Examples
    --------
    >>> from ._common import package_data_path
    >>> from .readers import read_stroke_file
    >>> sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    >>> loads_stroke_json(dumps_stroke_json(sf)) == sf
    True
    """
    lines = ["{", f'  "format": {json.dumps(FORMAT_NAME)},', f'  "version": {FORMAT_VERSION},']
    if sf.name is not None:
        lines.append(f'  "name": {json.dumps(sf.name)},')
    if sf.plane is not None:
        lines.append(f'  "plane": {json.dumps(sf.plane.to_json())},')
    if sf.camera is not None:
        lines.append(f'  "camera": {json.dumps(sf.camera)},')
    if sf.fps is not None:
        lines.append(f'  "fps": {float(sf.fps)!r},')
    if sf.frame_range is not None:
        lines.append(f'  "frame_range": [{int(sf.frame_range[0])}, {int(sf.frame_range[1])}],')
    lines.append('  "strokes": [')
    blocks = []
    for rec in sf.strokes:
        pts, times, pressure = _raw_samples(rec.stroke)
        fields = []
        if rec.name is not None:
            fields.append(f'"name": {json.dumps(rec.name)}')
        fields.append(f'"role": {json.dumps(rec.role)}')
        if rec.time is not None:
            fields.append(f'"time": {float(rec.time)!r}')
        if rec.parameterisation != "uniform":
            fields.append(f'"parameterisation": {json.dumps(rec.parameterisation)}')
        fields.append(
            '"points": [' + ", ".join(f"[{float(x)!r}, {float(y)!r}]" for x, y in pts) + "]"
        )
        if times is not None:
            fields.append(f'"t": {_json_floats(times)}')
        if pressure is not None:
            fields.append(f'"pressure": {_json_floats(pressure)}')
        blocks.append("    {\n      " + ",\n      ".join(fields) + "\n    }")
    lines.append(",\n".join(blocks))
    lines.append("  ]")
    lines.append("}")
    return "\n".join(lines) + "\n"


def write_stroke_file(sf: StrokeFile, path: str | Path) -> None:
    """Write ``sf`` as ``stc-stroke`` JSON (the only format written; suffix must be ``.json``)."""
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise StrokeFileError(str(p), "", "stroke files are written as .json only")
    text = dumps_stroke_json(sf)
    try:
        p.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise StrokeFileError(str(p), "", f"cannot write ({exc.strerror or exc})") from None
