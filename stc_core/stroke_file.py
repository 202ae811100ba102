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
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .errors import StrokeError, StrokeFileError
from .stroke import PARAMETERISATIONS, Parameterisation, Stroke

FORMAT_NAME: Final = "stc-stroke"
FORMAT_VERSION: Final = 1
#: Largest file any reader accepts, in bytes (64 MiB).
MAX_FILE_BYTES: Final = 64 * 1024 * 1024
#: Largest number of raw samples in one stroke.
MAX_POINTS_PER_STROKE: Final = 2_000_000
ROLES: Final[tuple[str, ...]] = ("stc", "key", "wave", "twist", "secondary")
SCHEMA_FILE: Final = "stc-stroke-1.schema.json"

TOP_KEYS: Final = frozenset(
    {"format", "version", "strokes", "plane", "camera", "fps", "name", "frame_range"}
)
STROKE_KEYS: Final = frozenset(
    {"points", "t", "pressure", "role", "time", "name", "parameterisation"}
)
PLANE_KEYS: Final = frozenset({"origin", "u", "v"})

ERR_UNKNOWN_KEYS = "unknown key(s)"
ERR_MISSING = "is required"
ERR_NOT_NUMBER = "must be a finite number"
ERR_PLACEMENT = "needs exactly one of 'plane' or 'camera'"
ERR_PARALLEL = "u and v are parallel"
ERR_ZERO = "is the zero vector"
ERR_ROLE = "unknown role"
ERR_KEY_TIME = "a 'key' stroke needs a 'time'"
ERR_TIME_RANGE = "must lie in [0, 1]"
ERR_TOO_BIG = "file is larger than the limit"
ERR_TOO_MANY = "more samples than the limit"
ERR_JSON = "invalid JSON"
ERR_SUFFIX = "unknown stroke file type"

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]


def package_data_path(*parts: str) -> Path:
    """Path of a file shipped in ``stc_core/data``.

    Examples
    --------
    >>> package_data_path("strokes", "keys.json").name
    'keys.json'
    >>> package_data_path(SCHEMA_FILE).is_file()
    True
    """
    return Path(__file__).resolve().parent.joinpath("data", *parts)


# -- data model -----------------------------------------------------------------
def _vec3(values: ArrayLike, where: str) -> Vec3:
    try:
        arr = np.asarray(values, dtype=np.float64).reshape(-1)
    except (TypeError, ValueError):
        raise StrokeFileError("Plane", where, "must be 3 finite numbers") from None
    if arr.shape != (3,) or not np.all(np.isfinite(arr)):
        raise StrokeFileError("Plane", where, "must be 3 finite numbers")
    return (float(arr[0]), float(arr[1]), float(arr[2]))


@dataclass(frozen=True)
class Plane:
    """A drawing plane in world space: ``(a, b) -> origin + a u + b v``.

    The plane is seen orthographically along :attr:`view_direction`
    ``= -(u × v)``. ``u`` and ``v`` need not be unit or orthogonal, but must be
    finite, non-zero and not parallel.

    Examples
    --------
    >>> p = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))   # Blender's front view
    >>> p.view_direction
    (0.0, 1.0, 0.0)
    >>> p.to_world([[2.0, 3.0]]).tolist()
    [[2.0, 0.0, 3.0]]
    """

    origin: Vec3
    u: Vec3
    v: Vec3

    def __post_init__(self) -> None:
        o, u, v = _vec3(self.origin, "origin"), _vec3(self.u, "u"), _vec3(self.v, "v")
        for name, vec in (("u", u), ("v", v)):
            if not any(vec):
                raise StrokeFileError("Plane", name, ERR_ZERO)
        nu, nv = math.hypot(*u), math.hypot(*v)
        cross = np.cross(u, v)
        # Relative test so that tiny-but-valid axes are accepted.
        if float(np.linalg.norm(cross)) <= 1e-9 * nu * nv:
            raise StrokeFileError("Plane", "u", ERR_PARALLEL)
        object.__setattr__(self, "origin", o)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "v", v)

    @property
    def normal(self) -> Vec3:
        """Unit ``u × v`` (points towards the viewer)."""
        n = np.cross(self.u, self.v)
        n = n / np.linalg.norm(n)
        return (float(n[0]), float(n[1]), float(n[2]))

    @property
    def view_direction(self) -> Vec3:
        """Unit direction the plane is looked at along, ``-normal``."""
        n = self.normal
        return (-n[0] + 0.0, -n[1] + 0.0, -n[2] + 0.0)

    def to_world(self, ab: ArrayLike) -> FloatArray:
        """World points of plane coordinates, shape ``(..., 2) -> (..., 3)``."""
        arr = np.asarray(ab, dtype=np.float64)
        if arr.ndim == 0 or arr.shape[-1] != 2:
            raise StrokeFileError(
                "Plane", "to_world", f"needs (..., 2) coordinates, got {arr.shape}"
            )
        o, u, v = (np.asarray(x) for x in (self.origin, self.u, self.v))
        return np.asarray(o + arr[..., :1] * u + arr[..., 1:] * v, dtype=np.float64)

    def to_json(self) -> dict[str, list[float]]:
        return {"origin": list(self.origin), "u": list(self.u), "v": list(self.v)}


#: Default placement of 2D formats (InkML, SVG): the world XZ plane seen from -Y,
#: i.e. Blender's front view.
DEFAULT_PLANE: Final = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))


@dataclass(frozen=True)
class StrokeRecord:
    """A stroke with its role in the animation.

    ``time`` is the normalised animation time in [0, 1] (required for role
    ``"key"``). ``parameterisation`` is how the stroke should be parameterised
    by default: ``"uniform"`` (the paper's default) or ``"arc_length"`` for
    strokes without timing such as SVG paths.
    """

    stroke: Stroke
    role: str = "stc"
    time: float | None = None
    name: str | None = None
    parameterisation: Parameterisation = "uniform"

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise StrokeFileError(self.stroke.label, "role", f"{ERR_ROLE} {self.role!r}")
        if self.parameterisation not in PARAMETERISATIONS:
            raise StrokeFileError(
                self.stroke.label, "parameterisation", f"unknown {self.parameterisation!r}"
            )
        if self.time is None:
            if self.role == "key":
                raise StrokeFileError(self.stroke.label, "time", ERR_KEY_TIME)
        elif not (math.isfinite(self.time) and 0.0 <= self.time <= 1.0):
            raise StrokeFileError(self.stroke.label, "time", f"{ERR_TIME_RANGE}, got {self.time}")


@dataclass(frozen=True)
class StrokeFile:
    """The content of one stroke file. Exactly one of ``plane`` and ``camera`` is set."""

    strokes: tuple[StrokeRecord, ...]
    plane: Plane | None = None
    camera: str | None = None
    fps: float | None = None
    frame_range: tuple[int, int] | None = None
    name: str | None = None
    source: str = field(default="<memory>", compare=False)

    def __post_init__(self) -> None:
        if not self.strokes:
            raise StrokeFileError(self.source, "strokes", "needs at least one stroke")
        if (self.plane is None) == (self.camera is None):
            raise StrokeFileError(self.source, "", ERR_PLACEMENT)
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise StrokeFileError(self.source, "fps", "must be positive")
        if self.frame_range is not None and not self.frame_range[0] < self.frame_range[1]:
            raise StrokeFileError(self.source, "frame_range", "start must be < end")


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
        elif role == "key":
            raise self.fail(f"{where}.time", ERR_KEY_TIME)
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


def make_stroke(
    points: FloatArray,
    times: FloatArray | None,
    pressure: FloatArray | None,
    source: str,
    where: str,
) -> Stroke:
    """Build a :class:`Stroke`, turning its :class:`StrokeError` into a :class:`StrokeFileError`."""
    if points.shape[0] > MAX_POINTS_PER_STROKE:
        raise StrokeFileError(
            source, where, f"{ERR_TOO_MANY} ({points.shape[0]} > {MAX_POINTS_PER_STROKE})"
        )
    label = f"{source}: {where}"
    try:
        return Stroke(points, times, pressure, label=label)
    except StrokeError as exc:
        msg = str(exc)
        msg = msg[len(label) + 2 :] if msg.startswith(label + ": ") else msg
        raise StrokeFileError(source, where, msg) from None


def _kind(value: object) -> str:
    return {dict: "an object", list: "an array", str: "a string", bool: "a boolean"}.get(
        type(value), "null" if value is None else type(value).__name__
    )


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed")


def _unique_keys(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in pairs:
        if k in out:
            raise ValueError(f"duplicate key {k!r}")
        out[k] = v
    return out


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



def parse_json_tree(data: str | bytes, source: str = "<string>") -> object:
    """JSON text -> tree by the readers' rules: size limit, UTF-8, no NaN, unique keys.

    Every failure is a :class:`~.errors.StrokeFileError` naming *source* (and the
    line and column for malformed JSON). Shared by the stroke and shot readers.
    """
    if len(data) > MAX_FILE_BYTES:
        raise StrokeFileError(source, "", f"{ERR_TOO_BIG} ({len(data)} > {MAX_FILE_BYTES} bytes)")
    if isinstance(data, bytes | bytearray):
        try:
            text = bytes(data).decode("utf-8-sig")
        except UnicodeDecodeError as exc:
            raise StrokeFileError(source, "", f"not UTF-8 text (byte {exc.start})") from None
    else:
        text = data
    try:
        tree = json.loads(text, parse_constant=_reject_constant, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as exc:
        raise StrokeFileError(
            source, f"line {exc.lineno} column {exc.colno}", f"{ERR_JSON}: {exc.msg}"
        ) from None
    except RecursionError:
        raise StrokeFileError(source, "", f"{ERR_JSON}: nested too deeply") from None
    except ValueError as exc:  # NaN/Infinity, duplicate keys, oversized integers
        raise StrokeFileError(source, "", f"{ERR_JSON}: {exc}") from None
    return tree


def _read_bytes(path: Path, source: str) -> bytes:
    try:
        with path.open("rb") as fh:
            data = fh.read(MAX_FILE_BYTES + 1)
    except (OSError, ValueError) as exc:  # ValueError: NUL in the path
        raise StrokeFileError(
            source, "", f"cannot read ({getattr(exc, 'strerror', None) or exc})"
        ) from None
    if len(data) > MAX_FILE_BYTES:
        raise StrokeFileError(source, "", f"{ERR_TOO_BIG} ({MAX_FILE_BYTES} bytes)")
    return data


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


def resolve_placement(
    source: str, plane: Plane | None, camera: str | None
) -> tuple[Plane | None, str | None]:
    """Placement for a 2D format: the given one, else :data:`DEFAULT_PLANE`."""
    if plane is not None and camera is not None:
        raise StrokeFileError(source, "", ERR_PLACEMENT)
    if plane is None and camera is None:
        return DEFAULT_PLANE, None
    return plane, camera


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


def records_from_arrays(
    strokes: Sequence[tuple[str, FloatArray, FloatArray | None, FloatArray | None]],
    source: str,
    parameterisation: Parameterisation = "uniform",
) -> tuple[StrokeRecord, ...]:
    """Role-``stc`` records for 2D formats from ``(where, points, times, pressure)``."""
    return tuple(
        StrokeRecord(
            make_stroke(p, t, f, source, where), name=where, parameterisation=parameterisation
        )
        for where, p, t, f in strokes
    )
