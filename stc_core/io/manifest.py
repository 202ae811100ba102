"""Shot manifests: one row per shot of a batch, read from ``.json`` or ``.csv``.

A manifest lists, for every shot, the stroke or shot file to convert and how:
``input, rig, armature, line, camera, frames, fps, mode, parameterisation, dynamics,
output`` (see
``docs/manifest.md`` and ``stc_core/data/stc-manifest-1.schema.json``). A
missing column or an empty cell takes its value from :class:`ShotDefaults`
(the command line). Everything is validated before anything runs: every error
is a :class:`~..errors.ManifestError` naming the file, the row and the column.

Relative paths in a manifest are relative to the manifest's folder, so a
manifest and its files can move together (e.g. onto a farm's shared storage).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Final

from ..dloa.classify import AUTO, MODES
from ..dloa.surface import PLAY_AS_DRAWN
from ..errors import ManifestError, ShotError, StrokeFileError
from ..shot.dynamics import DEFAULT_FALLOFF, DynamicsLayer
from ..strokes.stroke import PARAMETERISATIONS
from ._common import _kind, _read_bytes, parse_json_tree

FORMAT: Final = "stc-manifest"
VERSION: Final = 1
#: The columns of a manifest row, in the order the docs list them.
COLUMNS: Final = (
    "input",
    "rig",
    "armature",
    "line",
    "camera",
    "frames",
    "fps",
    "mode",
    "parameterisation",
    "dynamics",
    "output",
)
SUFFIXES: Final = (".json", ".csv")

#: A follow-through layer's numbers: (frequency Hz, damping ratio, falloff).
Dynamics = tuple[float, float, float]

ERR_MISSING_VALUE = "is missing"
ERR_UNKNOWN_COLUMN = "unknown column"
ERR_DUPLICATE_OUTPUT = "writes the same output as"


@dataclass(frozen=True)
class ShotDefaults:
    """Values for missing columns or empty cells (from the command line)."""

    rig: Path | None = None
    armature: str | None = None
    line: tuple[str, str] | None = None
    camera: str | None = None
    frames: tuple[int, int] | str | None = None
    fps: float | None = None
    mode: str = AUTO
    parameterisation: str | None = None
    dynamics: Dynamics | None = None
    output_dir: Path | None = None


@dataclass(frozen=True)
class ShotSpec:
    """One shot of a batch, complete: what to convert, onto which rig, into which file.

    ``index`` is the shot's 0-based position in the batch (``--shard I/N`` keeps
    the shots whose index mod N is I); ``row`` is its 1-based row in the manifest.
    ``frames`` is ``(start, end)`` or ``"drawn"`` (play as drawn);
    ``parameterisation`` None keeps the file's own; ``dynamics`` (frequency Hz,
    damping ratio, falloff) adds a follow-through layer on top of the primary
    line's stack (:func:`parse_dynamics`), None adds nothing.
    """

    index: int
    row: int
    input: Path
    rig: Path
    line: tuple[str, str]
    output: Path
    armature: str | None = None
    camera: str | None = None
    frames: tuple[int, int] | str | None = None
    fps: float | None = None
    mode: str = AUTO
    parameterisation: str | None = None
    dynamics: Dynamics | None = None


def parse_line(text: object, where: str = "--line") -> tuple[str, str]:
    """``"FROM_BONE:TO_BONE"`` (or a two-string list) -> ``(from, to)``.

    Examples
    --------
    >>> parse_line("tail.007:head")
    ('tail.007', 'head')
    """
    if isinstance(text, list) and len(text) == 2 and all(isinstance(x, str) and x for x in text):
        return text[0], text[1]
    if isinstance(text, str):
        a, sep, b = text.partition(":")
        if sep and a and b:
            return a, b
    raise ValueError(f"{where}: expected FROM_BONE:TO_BONE, got {text!r}")


def _integer(x: object) -> int:
    if isinstance(x, bool) or not isinstance(x, int | str):
        raise ValueError(x)
    return int(x)


def parse_frames(text: object, where: str = "--frames") -> tuple[int, int]:
    """``"START:END"`` (or a two-integer list) with START < END -> ``(start, end)``.

    Examples
    --------
    >>> parse_frames("1:48")
    (1, 48)
    """
    pair: list[object]
    if isinstance(text, str):
        a, sep, b = text.partition(":")
        pair = [a, b] if sep else []
    elif isinstance(text, list):
        pair = list(text)
    else:
        pair = []
    if len(pair) != 2:
        raise ValueError(f"{where}: expected START:END integers, got {text!r}")
    try:
        start, end = (_integer(x) for x in pair)
    except ValueError:
        raise ValueError(f"{where}: expected START:END integers, got {text!r}") from None
    if not start < end:
        raise ValueError(f"{where}: expected START:END with START < END, got {text!r}")
    return start, end


def parse_frame_range(text: object, where: str = "--frames") -> tuple[int, int] | str:
    """:func:`parse_frames`, or ``"drawn"``: play the shot as drawn (duration × fps).

    Examples
    --------
    >>> parse_frame_range("drawn"), parse_frame_range("1:48")
    ('drawn', (1, 48))
    """
    if text == PLAY_AS_DRAWN:
        return PLAY_AS_DRAWN
    if isinstance(text, str) and ":" not in text:
        raise ValueError(f"{where}: expected START:END integers or {PLAY_AS_DRAWN!r}, got {text!r}")
    return parse_frames(text, where)


def parse_parameterisation(value: object, where: str = "--parameterisation") -> str:
    """One of the stroke parameterisations (:data:`..strokes.stroke.PARAMETERISATIONS`)."""
    if not isinstance(value, str) or value not in PARAMETERISATIONS:
        choices = ", ".join(PARAMETERISATIONS)
        raise ValueError(f"{where}: unknown parameterisation {value!r} (choose from {choices})")
    return value


def parse_fps(value: object, where: str = "--fps") -> float:
    """A positive, finite frame rate (a number, or its text in a CSV cell)."""
    fps = math.nan
    if isinstance(value, str | int | float) and not isinstance(value, bool):
        with contextlib.suppress(ValueError):
            fps = float(value)
    if not (math.isfinite(fps) and fps > 0):
        raise ValueError(f"{where}: must be a positive number, got {value!r}")
    return fps


def parse_dynamics(value: object, where: str = "--dynamics") -> Dynamics:
    """``"FREQUENCY:DAMPING[:FALLOFF]"`` (or a list of 2 or 3 numbers) -> the three numbers.

    Checked as a :class:`~..shot.dynamics.DynamicsLayer` would check them:
    frequency in Hz > 0, damping ratio ≥ 0, falloff > 0 (default 1, uniform).

    Examples
    --------
    >>> parse_dynamics("1.5:0.2"), parse_dynamics("2:0.3:4")
    ((1.5, 0.2, 1.0), (2.0, 0.3, 4.0))
    >>> parse_dynamics("0:0.3")
    Traceback (most recent call last):
    ...
    ValueError: --dynamics: frequency must be a positive number of Hz (at most 1e+06), got 0.0
    """
    usage = f"{where}: expected FREQUENCY:DAMPING[:FALLOFF] numbers, got {value!r:.60}"
    parts: list[object]
    if isinstance(value, str):
        parts = list(value.split(":"))
    elif isinstance(value, list | tuple):
        parts = list(value)
    else:
        raise ValueError(usage)
    if len(parts) not in (2, 3):
        raise ValueError(usage)
    numbers: list[float] = []
    for x in parts:
        if isinstance(x, bool) or not isinstance(x, str | int | float):
            raise ValueError(usage)
        try:
            numbers.append(float(x))
        except ValueError:
            raise ValueError(usage) from None
    if len(numbers) == 2:
        numbers.append(DEFAULT_FALLOFF)
    if not all(math.isfinite(x) for x in numbers):
        raise ValueError(usage)
    try:
        layer = DynamicsLayer(frequency=numbers[0], damping=numbers[1], falloff=numbers[2])
    except ShotError as exc:
        raise ValueError(f"{where}: {str(exc).removeprefix('dynamics layer: ')}") from None
    return layer.frequency, layer.damping, layer.falloff


def parse_mode(value: object, where: str = "--mode") -> str:
    """One of the conversion modes (:data:`..dloa.classify.MODES`)."""
    if not isinstance(value, str) or value not in MODES:
        raise ValueError(f"{where}: unknown mode {value!r} (choose from {', '.join(MODES)})")
    return value


def _string(value: object, column: str) -> str:
    if not isinstance(value, str) or not value:
        raise ValueError(f"must be a non-empty string, not {_kind(value)}")
    return value


@dataclass(frozen=True)
class _Cells:
    """One row as read, before defaults: ``None`` where the column is missing or empty."""

    row: int
    values: Mapping[str, object]


def _rows_from_json(data: bytes, source: str) -> list[_Cells]:
    try:
        tree = parse_json_tree(data, source)
    except StrokeFileError as exc:
        raise ManifestError(source, None, None, exc.problem) from None
    if not isinstance(tree, dict):
        raise ManifestError(source, None, None, f"must be a JSON object, not {_kind(tree)}")
    unknown = sorted(set(tree) - {"format", "version", "shots"})
    if unknown:
        raise ManifestError(source, None, None, f"unknown key(s) {', '.join(unknown)}")
    if tree.get("format") != FORMAT:
        raise ManifestError(source, None, None, f"'format' must be {FORMAT!r}")
    if tree.get("version") != VERSION:
        raise ManifestError(source, None, None, f"'version' must be {VERSION}")
    shots = tree.get("shots")
    if not isinstance(shots, list) or not shots:
        raise ManifestError(source, None, None, "'shots' must be a non-empty array")
    rows = []
    for i, shot in enumerate(shots):
        if not isinstance(shot, dict):
            raise ManifestError(source, i + 1, None, f"must be an object, not {_kind(shot)}")
        for key in shot:
            if key not in COLUMNS:
                raise ManifestError(source, i + 1, key, ERR_UNKNOWN_COLUMN)
        rows.append(_Cells(i + 1, {k: v for k, v in shot.items() if v is not None}))
    return rows


def _rows_from_csv(data: bytes, source: str) -> list[_Cells]:
    try:
        text = data.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise ManifestError(source, None, None, f"not UTF-8 text (byte {exc.start})") from None
    reader = csv.reader(io.StringIO(text, newline=""))
    try:
        table = [r for r in reader if any(cell.strip() for cell in r)]
    except csv.Error as exc:
        raise ManifestError(source, None, None, f"invalid CSV: {exc}") from None
    if not table:
        raise ManifestError(source, None, None, "no header row")
    header = [h.strip() for h in table[0]]
    for h in header:
        if h not in COLUMNS:
            raise ManifestError(source, None, h, f"{ERR_UNKNOWN_COLUMN} in the header")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise ManifestError(source, None, dup, "appears twice in the header")
    if len(table) == 1:
        raise ManifestError(source, None, None, "no shots (only a header row)")
    rows = []
    for i, cells in enumerate(table[1:]):
        if len(cells) > len(header):
            raise ManifestError(
                source, i + 1, None, f"{len(cells)} cells for {len(header)} columns"
            )
        values = {h: c.strip() for h, c in zip(header, cells, strict=False) if c.strip()}
        rows.append(_Cells(i + 1, values))
    return rows


def read_manifest_rows(path: str | Path) -> tuple[str, list[_Cells]]:
    """Read a manifest's rows as given (no defaults yet); the first value is its name."""
    p = Path(path)
    source = str(p)
    suffix = p.suffix.lower()
    if suffix not in SUFFIXES:
        raise ManifestError(source, None, None, f"manifest must end in {' or '.join(SUFFIXES)}")
    try:
        data = _read_bytes(p, source)
    except StrokeFileError as exc:
        raise ManifestError(source, None, None, exc.problem) from None
    rows = _rows_from_json(data, source) if suffix == ".json" else _rows_from_csv(data, source)
    return source, rows


def _resolve_row(
    cells: _Cells, index: int, source: str, base: Path, defaults: ShotDefaults
) -> ShotSpec:
    v = cells.values

    def fail(column: str, problem: str) -> ManifestError:
        return ManifestError(source, cells.row, column, problem)

    def get(column: str, parse: object) -> object:
        if column not in v:
            return None
        try:
            return parse(v[column], column)  # type: ignore[operator]
        except ValueError as exc:
            msg = str(exc)
            raise fail(
                column, msg.split(": ", 1)[1] if msg.startswith(f"{column}: ") else msg
            ) from None

    def path(column: str) -> Path | None:
        text = get(column, _string)
        return None if text is None else base / str(text)

    src = path("input")
    if src is None:
        raise fail("input", ERR_MISSING_VALUE)
    rig = path("rig") or defaults.rig
    if rig is None:
        raise fail("rig", f"{ERR_MISSING_VALUE}, and no --rig was given")
    line = get("line", parse_line) or defaults.line
    if line is None:
        raise fail("line", f"{ERR_MISSING_VALUE}, and no --line was given")
    out = path("output")
    if out is None:
        if defaults.output_dir is None:
            raise fail("output", f"{ERR_MISSING_VALUE}, and no --output-dir was given")
        out = defaults.output_dir / f"{src.stem}.blend"
    if out.suffix.lower() != ".blend":
        raise fail("output", f"{out}: must end in .blend")
    fps = get("fps", parse_fps)
    return ShotSpec(
        index=index,
        row=cells.row,
        input=src,
        rig=rig,
        line=line,  # type: ignore[arg-type]
        output=out,
        armature=get("armature", _string) or defaults.armature,  # type: ignore[arg-type]
        camera=get("camera", _string) or defaults.camera,  # type: ignore[arg-type]
        frames=get("frames", parse_frame_range) or defaults.frames,  # type: ignore[arg-type]
        fps=float(fps) if fps is not None else defaults.fps,  # type: ignore[arg-type]
        mode=get("mode", parse_mode) or defaults.mode,  # type: ignore[arg-type]
        parameterisation=get("parameterisation", parse_parameterisation)  # type: ignore[arg-type]
        or defaults.parameterisation,
        dynamics=get("dynamics", parse_dynamics) or defaults.dynamics,  # type: ignore[arg-type]
    )


def check_unique_outputs(shots: Sequence[ShotSpec], source: str) -> None:
    """Two shots writing one file would overwrite each other: refuse the batch."""
    seen: dict[Path, ShotSpec] = {}
    for s in shots:
        key = Path(s.output).absolute()
        if key in seen:
            other = seen[key]
            raise ManifestError(
                source, s.row, "output", f"{s.output}: {ERR_DUPLICATE_OUTPUT} row {other.row}"
            )
        seen[key] = s


def read_manifest(path: str | Path, defaults: ShotDefaults | None = None) -> list[ShotSpec]:
    """Read and validate a manifest: every shot complete, with *defaults* filled in.

    Parameters
    ----------
    path : str or Path
        A ``.json`` (``{"format": "stc-manifest", "version": 1, "shots": [...]}``)
        or ``.csv`` (a header row naming columns, then one row per shot) file.
    defaults : ShotDefaults, optional
        Values for missing columns and empty cells; ``output_dir`` names the
        output of a row without ``output`` (``<input stem>.blend``).

    Returns
    -------
    list of ShotSpec
        In the manifest's order; ``index`` counts from 0.

    Raises
    ------
    ManifestError
        On the first problem, naming the file, the row (1-based) and the column.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> _ = (d / "shots.csv").write_text("input,rig,line\\na.json,rig.blend,root:head\\n")
    >>> [s.output.name for s in read_manifest(d / "shots.csv", ShotDefaults(output_dir=d))]
    ['a.blend']
    >>> try:
    ...     read_manifest(d / "shots.csv")
    ... except ManifestError as exc:
    ...     print(exc.row, exc.column)
    1 output
    """
    defaults = defaults or ShotDefaults()
    source, rows = read_manifest_rows(path)
    base = Path(path).parent
    shots = [_resolve_row(cells, i, source, base, defaults) for i, cells in enumerate(rows)]
    check_unique_outputs(shots, source)
    return shots


def parse_shard(text: str) -> tuple[int, int]:
    """``"I/N"`` with ``0 <= I < N`` -> ``(I, N)``.

    Examples
    --------
    >>> parse_shard("2/3")
    (2, 3)
    """
    a, sep, b = text.partition("/")
    try:
        i, n = int(a), int(b)
    except ValueError:
        i, n = -1, 0
    if not sep or n < 1 or not 0 <= i < n:
        raise ValueError(f"--shard: expected I/N with 0 <= I < N, got {text!r}")
    return i, n


def select_shard(shots: Sequence[ShotSpec], shard: tuple[int, int] | None) -> list[ShotSpec]:
    """The shots of shard ``(I, N)``: those whose index mod N is I (all for ``None``)."""
    if shard is None:
        return list(shots)
    i, n = shard
    return [s for s in shots if s.index % n == i]
