"""Shot or stroke file -> DLOA -> per-frame pose: the whole solve, with no Blender.

This is what the converter, the Python API and the UI call. A plain stroke file
becomes a :class:`.shot.Shot` (its STC or keys as the base, key and wave strokes
as layers); the shot is evaluated into one DLOA (plus twist) per body line
(paper §4–5); each bound body line of the rig is matched to its DLOA on the
shot's frames (§6).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._typing import FloatArray
from .dloa.classify import AUTO, MODE_SPECS, MODES, Classification
from .dloa.surface import Dloa, frames_to_t
from .errors import DloaError, MatchError
from .io.readers import read_stroke_file
from .io.shot_json import read_shot_file
from .matching.body_line import BodyLine, body_line_path
from .matching.fk import to_world
from .matching.matcher import MatchOptions, MatchResult, match_body_line
from .matching.rig import RestPose
from .matching.view import View
from .shot.build import build_shot, keyframe_by_keys
from .shot.common import PRIMARY
from .shot.keys import KeyLayer
from .shot.model import EvaluatedShot, Shot, StcBase
from .shot.twist import ZERO_TWIST, TwistLayer
from .shot.wave import WaveLayer
from .strokes.record import StrokeFile, StrokeRecord

#: Samples of the DLOA along s per bone of the body line (at least 65 in all).
SAMPLES_PER_BONE = 8


@dataclass(frozen=True)
class BakeSettings:
    """How to turn strokes into motion.

    ``frames`` is the first and last frame (inclusive); ``mode`` overrides the
    automatic classification; ``stretch``/``volume`` control squash and stretch.
    """

    frames: tuple[int, int]
    mode: str = AUTO
    stretch: bool = True
    volume: bool = True

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise DloaError(f"unknown mode {self.mode!r} (choose from {', '.join(MODES)})")
        start, end = self.frames
        if int(start) != start or int(end) != end or not start < end:
            raise DloaError(f"frames must be two integers START < END, got {self.frames}")


@dataclass(frozen=True, eq=False)
class Solution:
    """One body line solved: its DLOA, the evidence for it and the keyed pose."""

    line_name: str
    kind: str
    classification: Classification | None
    dloa: Dloa
    body_line: BodyLine
    frames: FloatArray
    t: FloatArray
    s_grid: FloatArray
    dloa_points: FloatArray
    twist: FloatArray
    bone_names: tuple[str, ...]
    rotations: FloatArray
    scales: FloatArray
    locations: FloatArray
    line_root_world: FloatArray
    match: MatchResult = field(repr=False)


def frame_grid(settings: BakeSettings, n_bones: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(frames, normalised t, s grid) for a body line of *n_bones* bones."""
    start, end = settings.frames
    frames = np.arange(int(start), int(end) + 1, dtype=np.float64)
    t = frames_to_t(frames, start, end)
    s_grid = np.linspace(0.0, 1.0, max(65, SAMPLES_PER_BONE * n_bones + 1))
    return frames, t, s_grid


def projected_body_length(rest: RestPose, line: BodyLine, view: View) -> float:
    """Length of the body line's rest pose in drawing units (numerator of eq. 6)."""
    ends = to_world(rest, line.joints(rest))
    ends2d = view.project(ends)
    return float(np.linalg.norm(ends2d[:, 1] - ends2d[:, 0], axis=-1).sum())


def drawn_body_length(rest: RestPose, body_line: tuple[str, str], view: View) -> float:
    """:func:`projected_body_length` of the body line *body_line*, refused when it is ~0.

    Raises
    ------
    MatchError
        The line has no length in the view (eq. 6 would divide by ~0).
    """
    line = body_line_path(rest, *body_line)
    length = projected_body_length(rest, line, view)
    # Drawing units differ from the rig's (camera frames span 0..1): only refuse ~0.
    if not length > 1e-9 * float(rest.lengths[list(line.bones)].sum()):
        # Otherwise eq. 6 divides by ~0 and the error would not say which line is at fault.
        raise MatchError(
            f"body line {body_line[0]}:{body_line[1]}: it has no length in the view "
            "(its bones have zero length or point along the view direction)"
        )
    return length


def prepare_shot(shot: Shot, body_length: float, mode: str = AUTO) -> Shot:
    """The shot with the body's length (eq. 6) and a mode override applied to its base.

    A mode that does not use the STC (``keys``) turns a shot whose base is an
    STC into one keyframed by its over-sketched keys
    (:func:`~.shot.build.keyframe_by_keys`); any other override replaces the
    STC's mode.
    """
    if mode not in MODES:
        raise DloaError(f"unknown mode {mode!r} (choose from {', '.join(MODES)})")
    base = shot.base
    if isinstance(base, StcBase):
        if not MODE_SPECS[mode].from_stc:
            return keyframe_by_keys(shot)
        if base.b is None and base.body_length is None:
            base = dataclasses.replace(base, body_length=body_length)
        if mode != AUTO:
            base = dataclasses.replace(base, mode=mode)
        return dataclasses.replace(shot, base=base)
    if MODE_SPECS[mode].from_stc and mode != AUTO:
        raise DloaError(f"mode {mode!r} needs a space-time curve; this shot has only key lines")
    return shot


def evaluate_shot(shot: Shot) -> EvaluatedShot:
    """Every body line's DLOA and twist. A shot with no refinement is its base DLOA as is."""
    if not shot.layers and not shot.secondaries:
        dloa, cls = shot.base_dloa()
        return EvaluatedShot({PRIMARY: dloa}, {PRIMARY: ZERO_TWIST}, {PRIMARY: shot.plane}, cls)
    return shot.evaluate()


#: A pose scale within this of 1 is the rest scale: a length change of one part in a
#: million is invisible (and near float32 key precision), so it gets no compensation key.
COMPENSATION_TOLERANCE = 1e-6


def keyed_bones(rest: RestPose, line: BodyLine, result: MatchResult) -> tuple[str, ...]:
    """The bones that need keys: the body line's, plus the children it must compensate.

    A bone off the line is keyed only when the matcher gave it a pose scale
    other than 1 (beyond :data:`COMPENSATION_TOLERANCE`), i.e. when it would
    otherwise carry over a stretched parent's length (§6, squash and stretch).
    A child's scale can undo the stretch along its own axes but not the shear a
    non-uniformly scaled parent passes to a child at an angle, so bones further
    down can need compensation too; the others stay unkeyed. Off the line the
    matcher leaves rotations at identity and locations at zero: such bones are
    keyed on scale only (see :func:`...keys.fitting.every_frame_channels`).

    Examples
    --------
    >>> from .matching.rig import make_chain_rest_pose
    >>> from .matching.body_line import body_line_path
    >>> from .matching.view import PlaneView
    >>> rp = make_chain_rest_pose([[0, 0, 0], [1, 0, 0], [2, 0, 0], [3, 0, 0]])
    >>> line = body_line_path(rp, rp.names[0], rp.names[1])
    >>> s = np.linspace(0.0, 1.0, 65)
    >>> pts = np.broadcast_to(np.c_[3.0 * s, 0.0 * s], (2, 65, 2))  # twice the rest length
    >>> view = PlaneView(origin=[0, 0, 0], u=[1, 0, 0], v=[0, 0, 1])
    >>> res = match_body_line(rp, line, view, pts, s, np.zeros((2, 65)), MatchOptions())
    >>> keyed_bones(rp, line, res) == (rp.names[0], rp.names[1], rp.names[2])
    True
    """
    off = np.ones(rest.n_bones, dtype=bool)
    off[list(line.bones)] = False
    moved = np.any(np.abs(result.scales - 1.0) > COMPENSATION_TOLERANCE, axis=(0, 2))
    keep = ~off | (off & moved)
    return tuple(name for i, name in enumerate(rest.names) if keep[i])


def match_line(
    evaluated: EvaluatedShot,
    name: str,
    rest: RestPose,
    body_line: tuple[str, str],
    view: View,
    settings: BakeSettings,
) -> Solution:
    """Match one body line of a rig to line *name* of an evaluated shot, every frame."""
    if name not in evaluated.dloas:
        raise DloaError(f"the shot has no line {name!r} (it has {sorted(evaluated.dloas)})")
    line = body_line_path(rest, *body_line)
    frames, t, s_grid = frame_grid(settings, line.n_bones)
    dloa = evaluated.dloas[name]
    points = dloa.evaluate(s_grid, t)
    twist = evaluated.twist[name].evaluate(s_grid, t)
    result = match_body_line(
        rest,
        line,
        view,
        points,
        s_grid,
        twist,
        MatchOptions(stretch=settings.stretch, volume=settings.volume),
    )
    keyed = keyed_bones(rest, line, result)
    idx = np.asarray([rest.index(n) for n in keyed])
    cls = evaluated.classification if name == PRIMARY else None
    kind = cls.kind if cls is not None else "keys"
    return Solution(
        line_name=name,
        kind=kind,
        classification=cls,
        dloa=dloa,
        body_line=line,
        frames=frames,
        t=t,
        s_grid=s_grid,
        dloa_points=points,
        twist=twist,
        bone_names=keyed,
        rotations=np.asarray(result.rotations[:, idx], dtype=np.float64),
        scales=np.asarray(result.scales[:, idx], dtype=np.float64),
        locations=np.asarray(result.locations[:, idx], dtype=np.float64),
        line_root_world=line.plane_point(rest),
        match=result,
    )


def solve_shot(
    shot: Shot,
    rest: RestPose,
    body_line: tuple[str, str],
    view: View,
    settings: BakeSettings,
    secondary_views: Mapping[str, View] | None = None,
) -> list[Solution]:
    """Solve a shot for one rig: the primary line on *body_line*, then bound secondaries.

    Secondary lines are matched on their own planes (``secondary_views``, by
    line name) to the bones ``shot.bindings`` gives them; a secondary line
    without a binding or a view is left out.
    """
    length = drawn_body_length(rest, body_line, view)
    prepared = prepare_shot(shot, length, settings.mode)
    evaluated = evaluate_shot(prepared)
    out = [match_line(evaluated, PRIMARY, rest, body_line, view, settings)]
    for sec in prepared.secondaries:
        bones = prepared.bindings.get(sec.name)
        sec_view = (secondary_views or {}).get(sec.name)
        if bones is not None and sec_view is not None:
            out.append(match_line(evaluated, sec.name, rest, bones, sec_view, settings))
    return out


def solve_stroke_file(
    sf: StrokeFile,
    rest: RestPose,
    body_line: tuple[str, str],
    view: View,
    settings: BakeSettings,
) -> Solution:
    """Solve a plain stroke file (its STC or keys, key and wave strokes as layers)."""
    return solve_shot(build_shot(sf), rest, body_line, view, settings)[0]


def merge_solutions(
    solutions: Sequence[Solution],
) -> tuple[list[str], FloatArray, FloatArray, FloatArray, FloatArray]:
    """One key set (names, frames, rotations, scales, locations) from several lines of a rig.

    A bone that two lines both move takes the later line's channels.
    """
    if not solutions:
        raise DloaError("nothing to merge: no solution")
    names: list[str] = []
    cols: dict[str, tuple[FloatArray, FloatArray, FloatArray]] = {}
    for sol in solutions:
        for b, name in enumerate(sol.bone_names):
            if name not in cols:
                names.append(name)
            cols[name] = (sol.rotations[:, b], sol.scales[:, b], sol.locations[:, b])
    rot = np.stack([cols[n][0] for n in names], axis=1)
    scl = np.stack([cols[n][1] for n in names], axis=1)
    loc = np.stack([cols[n][2] for n in names], axis=1)
    return names, solutions[0].frames, rot, scl, loc


def load_shot(path: str | Path) -> Shot:
    """A shot from a file: ``.json`` (``stc-shot`` or ``stc-stroke``), ``.inkml`` or ``.svg``."""
    p = Path(path)
    if p.suffix.lower() == ".json":
        return read_shot_file(p)
    return build_shot(read_stroke_file(p))


def display_strokes(shot: Shot, source: str = "<shot>") -> StrokeFile:
    """The strokes drawn in the shot's main view (STC, keys, waves, cans), to show them."""
    records: list[StrokeRecord] = []
    base = shot.base
    if isinstance(base, StcBase):
        records.append(StrokeRecord(base.stroke, "stc", None, base.name))
    else:
        records += [StrokeRecord(k.stroke, "key", k.time, k.name) for k in base.keys]
    for layer in shot.layers:
        if layer.body_line != PRIMARY:
            continue
        if isinstance(layer, KeyLayer):
            records += [StrokeRecord(k.stroke, "key", k.time, k.name) for k in layer.keys]
        elif isinstance(layer, WaveLayer):
            records.append(StrokeRecord(layer.stroke, "wave", None, layer.name))
        elif isinstance(layer, TwistLayer):
            records += [
                StrokeRecord(c.stroke, "twist", c.t, None)
                for c in layer.cans
                if c.stroke is not None and c.t is not None
            ]
    return StrokeFile(
        tuple(records),
        plane=shot.plane,
        camera=shot.camera,
        fps=shot.fps,
        frame_range=shot.frame_range,
        name=shot.name,
        source=source,
    )
