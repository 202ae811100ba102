"""Shot files: the versioned ``stc-shot`` JSON format (``docs/shot-format.md``).

A shot file holds every stroke of a :class:`~.shot.Shot` in one ``strokes``
array (the same stroke objects as ``stc-stroke`` v1, with their roles), the
placement (``plane`` or ``camera``), ``fps``, ``frame_range`` and, referring to
the strokes by index, the base, the layer stack, the secondary lines (each
with its own ``plane``) and the body-line ``bindings``. Each stroke is used
exactly once, with the role its use requires.

Reading is strict and total: every malformed input raises
:class:`~.errors.StrokeFileError` ``(source, where, problem)``, nothing else.
A plain ``stc-stroke`` v1 document is read too, as a shot with just a base
(:func:`~.shot.build.build_shot`), so stroke-only files keep working.
Writing then reading gives an equal shot (floats are written with ``repr``).
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any, Final, TypeVar

from ..errors import StcError, StrokeFileError
from ..shot.build import build_shot
from ..shot.common import PRIMARY
from ..shot.keys import Keyframe
from ..shot.layer import LAYER_KINDS, Layer
from ..shot.model import DEFAULT_SEGMENTS, MODES, Base, KeyframedBase, Shot, StcBase
from ..shot.secondary import SecondaryLine
from ..strokes.record import StrokeFile, StrokeRecord
from ._common import _read_bytes, parse_json_tree
from .stroke_json import FORMAT_NAME as STROKE_FORMAT
from .stroke_json import _Reader, dumps_stroke_json

FORMAT_NAME: Final = "stc-shot"
FORMAT_VERSION: Final = 1
SCHEMA_FILE: Final = "stc-shot-1.schema.json"
MAX_SEGMENTS: Final = 4096

TOP_KEYS: Final = frozenset(
    {
        "format",
        "version",
        "name",
        "plane",
        "camera",
        "fps",
        "frame_range",
        "n_segments",
        "strokes",
        "base",
        "layers",
        "secondaries",
        "bindings",
    }
)
#: Fields shared with stc-stroke v1, validated by the stroke reader.
STROKE_FILE_KEYS: Final = frozenset(
    {"format", "version", "name", "plane", "camera", "fps", "frame_range", "strokes"}
)
BASE_KEYS: Final = frozenset({"stroke", "mode", "b", "body_length", "keys"})
#: Fields of each layer type, from the layer-kind registry.
LAYER_KEYS: Final = {kind: cls.fields for kind, cls in LAYER_KINDS.items()}
SECONDARY_KEYS: Final = frozenset({"name", "parent", "plane", "period", "snap", "keys"})

ERR_UNUSED = "is not used by the base, a layer or a secondary line"
ERR_FORMAT = f"must be {FORMAT_NAME!r} (or {STROKE_FORMAT!r})"

T = TypeVar("T")


class _ShotReader(_Reader):
    """Validation of an stc-shot tree; strokes are read by the stc-stroke reader."""

    def __init__(self, source: str) -> None:
        super().__init__(source)
        self.records: tuple[StrokeRecord, ...] = ()
        self.used: dict[int, str] = {}

    def build(self, where: str, make: Callable[[], T]) -> T:
        """Run a model constructor, turning its errors into a StrokeFileError at ``where``."""
        try:
            return make()
        except StcError as exc:
            raise self.fail(where, str(exc)) from None

    def ref(self, value: object, where: str, role: str) -> StrokeRecord:
        i = self.integer(value, where)
        n = len(self.records)
        if not 0 <= i < n:
            raise self.fail(where, f"no stroke {i} (the file has {n})")
        if i in self.used:
            raise self.fail(where, f"stroke {i} is already used by {self.used[i]}")
        rec = self.records[i]
        if rec.role != role:
            raise self.fail(where, f"stroke {i} has role {rec.role!r}, expected {role!r}")
        self.used[i] = where
        return rec

    def opt_number(self, d: dict[str, Any], key: str, where: str) -> float | None:
        return self.number(d[key], f"{where}.{key}") if key in d else None

    def name(self, d: dict[str, Any], key: str, where: str, default: str) -> str:
        value = self.string(d.get(key, default), f"{where}.{key}")
        if not value:
            raise self.fail(f"{where}.{key}", "must not be empty")
        return value

    def keyframe(self, rec: StrokeRecord, time: float, where: str) -> Keyframe:
        return self.build(where, lambda: Keyframe(rec.stroke, time, rec.name))

    def timed(self, rec: StrokeRecord, where: str) -> float:
        if rec.time is None:
            raise self.fail(where, "the stroke needs a 'time'")
        return rec.time

    # -- parts ------------------------------------------------------------------------
    def base(self, value: object) -> Base:
        d = self.obj(value, "base", BASE_KEYS)
        if ("stroke" in d) == ("keys" in d):
            raise self.fail("base", "needs exactly one of 'stroke' (an STC) or 'keys'")
        if "keys" in d:
            extra = sorted(set(d) - {"keys"})
            if extra:
                raise self.fail("base", f"a keyframed base takes no {', '.join(extra)}")
            items = self.array(d["keys"], "base.keys")
            keys = []
            for i, item in enumerate(items):
                w = f"base.keys[{i}]"
                rec = self.ref(item, w, "key")
                time = self.timed(rec, w)
                keys.append(self.keyframe(rec, time, w))
            return self.build("base.keys", lambda: KeyframedBase(tuple(keys)))
        rec = self.ref(d["stroke"], "base.stroke", "stc")
        mode = self.string(d.get("mode", "auto"), "base.mode")
        if mode not in MODES:
            raise self.fail("base.mode", f"unknown mode {mode!r}, expected one of {MODES}")
        b = self.opt_number(d, "b", "base")
        body = self.opt_number(d, "body_length", "base")
        return self.build(
            "base",
            lambda: StcBase(rec.stroke, mode, b, body, rec.parameterisation, rec.name),
        )

    def layer(self, value: object, i: int) -> Layer:
        where = f"layers[{i}]"
        if not isinstance(value, dict):
            raise self.fail(where, "must be an object")
        kind = self.string(value.get("type"), f"{where}.type")
        if kind not in LAYER_KEYS:
            raise self.fail(f"{where}.type", f"unknown layer type {kind!r:.40}")
        d = self.obj(value, where, LAYER_KEYS[kind])
        line = self.name(d, "body_line", where, PRIMARY)
        return LAYER_KINDS[kind].from_json(d, where, line, self)

    def secondary(self, value: object, i: int) -> SecondaryLine:
        where = f"secondaries[{i}]"
        d = self.obj(value, where, SECONDARY_KEYS)
        for key in ("name", "plane", "keys"):
            if key not in d:
                raise self.fail(f"{where}.{key}", "is required")
        name = self.name(d, "name", where, "")
        parent = self.name(d, "parent", where, PRIMARY)
        try:
            plane = self.plane(d["plane"])
        except StrokeFileError as exc:
            raise self.fail(f"{where}.{exc.where}", exc.problem) from None
        period = self.opt_number(d, "period", where)
        snap = d.get("snap", True)
        if not isinstance(snap, bool):
            raise self.fail(f"{where}.snap", "must be true or false")
        keys = []
        for j, item in enumerate(self.array(d["keys"], f"{where}.keys")):
            w = f"{where}.keys[{j}]"
            rec = self.ref(item, w, "secondary")
            time = self.timed(rec, w)
            keys.append(self.keyframe(rec, time, w))
        return self.build(
            where, lambda: SecondaryLine(name, tuple(keys), plane, parent, period, snap)
        )

    def bindings(self, value: object) -> dict[str, tuple[str, str]]:
        if not isinstance(value, dict):
            raise self.fail("bindings", "must be an object")
        out: dict[str, tuple[str, str]] = {}
        for line, bones in value.items():
            where = f"bindings.{line}"
            items = self.array(bones, where)
            if len(items) != 2:
                raise self.fail(where, "must be [from_bone, to_bone]")
            a = self.string(items[0], f"{where}[0]")
            b = self.string(items[1], f"{where}[1]")
            if not a or not b:
                raise self.fail(where, "bone names must not be empty")
            out[line] = (a, b)
        return out

    def shot(self, tree: dict[str, Any]) -> Shot:
        d = self.obj(tree, "", TOP_KEYS)
        if "base" not in d:
            raise self.fail("base", "is required")
        # The fields stc-stroke v1 shares are validated by its own reader.
        shared = {k: v for k, v in d.items() if k in STROKE_FILE_KEYS}
        shared["format"] = STROKE_FORMAT
        sf = self.document(shared)
        self.records = sf.strokes
        n_segments = DEFAULT_SEGMENTS
        if "n_segments" in d:
            n_segments = self.integer(d["n_segments"], "n_segments")
            if not 1 <= n_segments <= MAX_SEGMENTS:
                raise self.fail("n_segments", f"must be in [1, {MAX_SEGMENTS}], got {n_segments}")
        base = self.base(d["base"])
        layers = tuple(
            self.layer(x, i) for i, x in enumerate(self.array(d.get("layers", []), "layers"))
        )
        secondaries = tuple(
            self.secondary(x, i)
            for i, x in enumerate(self.array(d.get("secondaries", []), "secondaries"))
        )
        bindings = self.bindings(d.get("bindings", {}))
        for i in range(len(self.records)):
            if i not in self.used:
                raise self.fail(f"strokes[{i}]", ERR_UNUSED)
        return self.build(
            "",
            lambda: Shot(
                base,
                layers,
                secondaries,
                sf.plane,
                sf.camera,
                sf.fps,
                sf.frame_range,
                bindings,
                n_segments,
                sf.name,
            ),
        )


def loads_shot_json(data: str | bytes, source: str = "<string>") -> Shot:
    """Parse and validate an ``stc-shot`` (or plain ``stc-stroke``) JSON document.

    Raises
    ------
    StrokeFileError
        For any malformed input.

    Examples
    --------
    >>> shot = loads_shot_json('{"format": "stc-stroke", "version": 1, "camera": "Camera",'
    ...                        ' "strokes": [{"points": [[0, 0], [1, 0.5]]}]}')
    >>> type(shot.base).__name__, shot.layers
    ('StcBase', ())
    """
    tree = parse_json_tree(data, source)
    reader = _ShotReader(source)
    if not isinstance(tree, dict):
        raise reader.fail("", "must be an object")
    fmt = tree.get("format")
    if fmt == STROKE_FORMAT:
        sf = reader.document(tree)
        return reader.build("", lambda: build_shot(sf))
    if fmt != FORMAT_NAME:
        raise reader.fail("format", f"{ERR_FORMAT}, got {fmt!r:.60}")
    if "version" not in tree:
        raise reader.fail("version", "is required")
    version = reader.integer(tree["version"], "version")
    if version != FORMAT_VERSION:
        raise reader.fail("version", f"unsupported version {version}, this reader reads 1")
    return reader.shot(tree)


def read_shot_file(path: str | Path) -> Shot:
    """Read a ``.json`` shot (or stroke) file."""
    p = Path(path)
    return loads_shot_json(_read_bytes(p, str(p)), str(p))


# -- writing ---------------------------------------------------------------------------------
class _Writer:
    def __init__(self) -> None:
        self.records: list[StrokeRecord] = []

    def add(self, rec: StrokeRecord) -> int:
        self.records.append(rec)
        return len(self.records) - 1

    def base(self, base: Base) -> dict[str, Any]:
        if isinstance(base, StcBase):
            out: dict[str, Any] = {
                "stroke": self.add(
                    StrokeRecord(base.stroke, "stc", None, base.name, base.parameterisation)
                ),
                "mode": base.mode,
            }
            if base.b is not None:
                out["b"] = base.b
            if base.body_length is not None:
                out["body_length"] = base.body_length
            return out
        return {
            "keys": [self.add(StrokeRecord(k.stroke, "key", k.time, k.name)) for k in base.keys]
        }

    def secondary(self, sec: SecondaryLine) -> dict[str, Any]:
        out: dict[str, Any] = {"name": sec.name, "parent": sec.parent, "plane": sec.plane.to_json()}
        if sec.period is not None:
            out["period"] = sec.period
        out["snap"] = sec.snap
        out["keys"] = [
            self.add(StrokeRecord(k.stroke, "secondary", k.time, k.name)) for k in sec.keys
        ]
        return out


def dumps_shot_json(shot: Shot) -> str:
    """The ``stc-shot`` JSON text of a shot (one stroke per line, floats exact).

    Examples
    --------
    >>> from ..strokes.stroke import Stroke
    >>> shot = Shot(StcBase(Stroke([[0, 0], [1, 0]]), b=0.5), camera="Camera")
    >>> loads_shot_json(dumps_shot_json(shot)) == shot
    True
    """
    w = _Writer()
    base = w.base(shot.base)
    layers = [x.to_json(w.add) for x in shot.layers]
    secondaries = [w.secondary(s) for s in shot.secondaries]
    # The stroke writer keeps collapsed samples and rest times exact.
    stroke_text = dumps_stroke_json(StrokeFile(tuple(w.records), camera="-"))
    strokes = json.loads(stroke_text)["strokes"]
    head: dict[str, Any] = {"format": FORMAT_NAME, "version": FORMAT_VERSION}
    if shot.name is not None:
        head["name"] = shot.name
    if shot.plane is not None:
        head["plane"] = shot.plane.to_json()
    if shot.camera is not None:
        head["camera"] = shot.camera
    if shot.fps is not None:
        head["fps"] = float(shot.fps)
    if shot.frame_range is not None:
        head["frame_range"] = [int(shot.frame_range[0]), int(shot.frame_range[1])]
    head["n_segments"] = shot.n_segments
    head["base"] = base
    head["layers"] = layers
    head["secondaries"] = secondaries
    head["bindings"] = {k: list(v) for k, v in shot.bindings.items()}
    lines = []
    for k, v in head.items():
        if k in ("layers", "secondaries") and v:
            items = ",\n".join(f"    {json.dumps(x)}" for x in v)
            lines.append(f"  {json.dumps(k)}: [\n{items}\n  ],")
        else:
            lines.append(f"  {json.dumps(k)}: {json.dumps(v)},")
    lines.append('  "strokes": [')
    lines.append(",\n".join(f"    {json.dumps(s)}" for s in strokes))
    lines.append("  ]")
    return "{\n" + "\n".join(lines) + "\n}\n"


def write_shot_file(shot: Shot, path: str | Path) -> None:
    """Write ``shot`` as ``stc-shot`` JSON (suffix ``.json``)."""
    p = Path(path)
    if p.suffix.lower() != ".json":
        raise StrokeFileError(str(p), "", "shot files are written as .json only")
    try:
        p.write_text(dumps_shot_json(shot), encoding="utf-8")
    except OSError as exc:
        raise StrokeFileError(str(p), "", f"cannot write ({exc.strerror or exc})") from None
