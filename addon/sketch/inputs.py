"""What a sketched shot hands the solver: its strokes as a StrokeFile, its secondary lines.

The main strokes (space-time curve, key lines, waves, cans) become one
:class:`~stc_core.strokes.record.StrokeFile` in the shot's view; each
secondary line with keys becomes a :class:`~stc_core.shot.secondary.SecondaryLine`
on its own plane. A body line whose Follow-through box is on gets a
:class:`~stc_core.shot.dynamics.DynamicsLayer` on top of its layers
(:func:`dynamics_layers`). A stroke not adopted yet (:class:`NewStroke`) can be added
as if it were, to try it before anything changes.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Collection, Mapping
from dataclasses import dataclass

import bpy

from ...stc_core.errors import ShotError
from ...stc_core.matching.view import View
from ...stc_core.shot.build import StrokeParams
from ...stc_core.shot.common import PRIMARY
from ...stc_core.shot.dynamics import DynamicsLayer
from ...stc_core.shot.keys import Keyframe
from ...stc_core.shot.retime import TimeCurve, retime_stroke
from ...stc_core.shot.secondary import SecondaryLine
from ...stc_core.strokes.record import Plane, StrokeFile, StrokeRecord
from ...stc_core.strokes.roles import ROLE_SPECS, TIMED_ROLES
from ...stc_core.strokes.stroke import Parameterisation, Stroke
from ..bridge import view_io
from ..errors import SketchError
from .canvas import shot_strokes
from .properties import STC_FollowThrough, STC_Shot, STC_StrokeRef
from .timing import time_curve

__all__ = [
    "NEW_STROKE",
    "NewStroke",
    "SecondaryTarget",
    "dynamics_layers",
    "secondary_lines",
    "shot_stroke_file",
    "skipped_text",
    "stroke_name",
    "stroke_params",
]

#: Record name of the stroke being tried (see :class:`NewStroke`).
NEW_STROKE = "new stroke"


@dataclass(frozen=True, eq=False)
class NewStroke:
    """A stroke not adopted yet, to try before changing anything (see :func:`shot_stroke_file`)."""

    role: str
    stroke: Stroke
    frame: int
    line: str = ""


@dataclass(frozen=True, eq=False)
class SecondaryTarget:
    """A secondary line ready to solve: the stc_core line and the bones it drives."""

    line: SecondaryLine
    armature: bpy.types.Object | None
    bones: tuple[str, str]
    view: View


def record_name(ref: STC_StrokeRef) -> str:
    """Name of a stroke reference's record in the shot's StrokeFile."""
    return f"stroke {ref.uid}"


def stroke_params(shot: STC_Shot) -> dict[str, StrokeParams]:
    """The refinement parameters kept on each stroke reference, by record name."""
    out = {record_name(r): StrokeParams(r.angle, r.cycles, r.width) for r in shot.strokes}
    out[NEW_STROKE] = StrokeParams()
    return out


def _dynamics(shot: STC_Shot, body_line: str, box: STC_FollowThrough) -> DynamicsLayer:
    try:
        return DynamicsLayer(
            body_line,
            float(box.frequency),
            float(box.damping),
            float(box.falloff),
            bool(box.pin_keys),
            str(box.anchor).lower(),
        )
    except ShotError as exc:
        line = "the main line" if body_line == PRIMARY else body_line
        raise SketchError(f"{shot.name}: Follow-through of {line}: {exc}") from exc


def dynamics_layers(shot: STC_Shot, secondaries: Collection[str]) -> tuple[DynamicsLayer, ...]:
    """The dynamics layers of the body lines whose Follow-through box is on.

    The main line's, then each secondary line's in *secondaries* (those solved:
    a line with no keys yet has no DLOA to follow). Goes on top of the shot's
    layers. A value the core refuses is a :class:`SketchError` naming the shot and the line.
    """
    out = [_dynamics(shot, PRIMARY, shot.follow_through)] if shot.follow_through.enabled else []
    out.extend(
        _dynamics(shot, sec.name, sec.follow_through)
        for sec in shot.secondaries
        if sec.follow_through.enabled and sec.name in secondaries
    )
    return tuple(out)


def key_time(shot: STC_Shot, frame: int) -> float:
    """Normalised time of *frame* in the shot; a frame outside it is refused."""
    start, end = shot.frame_start, shot.frame_end
    if not start < end:
        raise SketchError(f"{shot.name}: start frame {start} must be before end frame {end}")
    if not start <= frame <= end:
        raise SketchError(
            f"{shot.name}: a stroke at frame {frame} is outside the shot ({start}-{end})"
        )
    return (frame - start) / (end - start)


def stroke_name(shot: STC_Shot, ref: STC_StrokeRef) -> str:
    """A stroke of the shot in the animator's words: what it is, its order, its frame.

    E.g. ``"the space-time curve"``, ``"key line 2 at frame 20"``, ``"wave 1"``,
    ``"key 1 of Shot 1 Secondary 1 at frame 12"``: never its id or the sketch's layer.
    """
    if ref.role == "stc":
        return "the space-time curve"
    same = [r for r in shot.strokes if r.role == ref.role and r.line == ref.line]
    n = next((i for i, r in enumerate(same, 1) if r.uid == ref.uid), len(same) + 1)
    spec = ROLE_SPECS.get(ref.role)
    what = spec.label.lower() if spec is not None else ref.role
    what = f"key {n} of {ref.line}" if ref.role == "secondary" else f"{what} {n}"
    return f"{what} at frame {ref.frame}" if ref.role in TIMED_ROLES else what


def skipped_text(shot: STC_Shot, skipped: Mapping[int, str]) -> str:
    """What was left out of a solve, in the animator's words: which strokes and why."""
    return "; ".join(
        f"skipped {stroke_name(shot, ref)} ({skipped[ref.uid]})"
        for ref in shot.strokes
        if ref.uid in skipped
    )


def _stroke_of(strokes: dict[int, Stroke], shot: STC_Shot, ref: STC_StrokeRef) -> Stroke:
    stroke = strokes.get(ref.uid)
    if stroke is None:
        raise SketchError(f"{shot.name}: {stroke_name(shot, ref)} was deleted from the drawing")
    # Named as the animator knows it, for any error the solve raises about it.
    return dataclasses.replace(stroke, label=f"{shot.name}, {stroke_name(shot, ref)}")


def _retimed(stroke: Stroke, curve: TimeCurve | None) -> Stroke:
    """The space-time curve with its sample times passed through the shot's time curve."""
    if stroke.times is None or curve is None or curve.plays_as_drawn:
        return stroke
    points, times = retime_stroke(stroke.points, stroke.times, curve)
    return Stroke(points, times=times, label=stroke.label)


def _record(stroke: Stroke, role: str, time: float | None, name: str) -> StrokeRecord:
    # A wave's shape, not its drawing speed, matters (the wave layer's own default).
    param: Parameterisation = "arc_length" if role == "wave" else "uniform"
    return StrokeRecord(stroke, role=role, time=time, name=name, parameterisation=param)


def shot_stroke_file(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    extra: NewStroke | None = None,
    strokes: dict[int, Stroke] | None = None,
    skipped: Mapping[int, str] | None = None,
) -> StrokeFile:
    """The shot's main strokes as a :class:`StrokeFile` (what ``stc_core`` solves).

    *extra* is a stroke not adopted yet, added as if it were (a new space-time
    curve replaces the old one). Secondary keys are not in it: see
    :func:`secondary_lines`. Strokes whose uid is in *skipped* (unreadable,
    see :func:`.canvas.shot_strokes`) are left out.
    """
    skipped = {} if skipped is None else skipped
    strokes = shot_strokes(scene, shot) if strokes is None else strokes
    # The animator's time curve (an F-curve), read at every frame before the solve.
    curve = time_curve(shot)
    records: list[StrokeRecord] = []
    for ref in shot.strokes:
        if (
            ref.role == "secondary"
            or (extra is not None and extra.role == "stc" and ref.role == "stc")
            or ref.uid in skipped
        ):
            continue
        time = key_time(shot, ref.frame) if ref.role in TIMED_ROLES else None
        stroke = _stroke_of(strokes, shot, ref)
        if ref.role == "stc":
            stroke = _retimed(stroke, curve)
        records.append(_record(stroke, ref.role, time, record_name(ref)))
    if extra is not None and extra.role != "secondary":
        time = key_time(shot, extra.frame) if extra.role in TIMED_ROLES else None
        stroke = _retimed(extra.stroke, curve) if extra.role == "stc" else extra.stroke
        records.append(_record(stroke, extra.role, time, NEW_STROKE))
    if not records:
        if skipped:
            left_out = skipped_text(shot, skipped)
            raise SketchError(f"{shot.name}: no stroke could be read; {left_out}")
        raise SketchError(f"{shot.name}: no strokes yet: draw the space-time curve first")
    fps = scene.render.fps / scene.render.fps_base
    common = {"fps": fps, "frame_range": (shot.frame_start, shot.frame_end), "name": shot.name}
    source = f"shot {shot.name!r}"
    if shot.view == "CAMERA":
        if shot.camera is None:
            raise SketchError(f"{shot.name}: its camera is missing")
        return StrokeFile(tuple(records), camera=shot.camera.name, source=source, **common)
    plane = Plane(tuple(shot.plane_origin), tuple(shot.plane_u), tuple(shot.plane_v))
    return StrokeFile(tuple(records), plane=plane, source=source, **common)


def secondary_lines(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    extra: NewStroke | None = None,
    strokes: dict[int, Stroke] | None = None,
    skipped: Mapping[int, str] | None = None,
) -> list[SecondaryTarget]:
    """The shot's secondary lines that have keys, each with the bones and view it is solved in.

    Strokes whose uid is in *skipped* are left out.
    """
    skipped = {} if skipped is None else skipped
    strokes = shot_strokes(scene, shot) if strokes is None else strokes
    out: list[SecondaryTarget] = []
    for sec in shot.secondaries:
        keyed = [
            (key_time(shot, r.frame), _stroke_of(strokes, shot, r), record_name(r))
            for r in shot.strokes
            if r.role == "secondary" and r.line == sec.name and r.uid not in skipped
        ]
        if extra is not None and extra.role == "secondary" and extra.line == sec.name:
            keyed.append((key_time(shot, extra.frame), extra.stroke, NEW_STROKE))
        if not keyed:
            continue
        keyed.sort(key=lambda k: k[0])
        plane = Plane(tuple(sec.plane_origin), tuple(sec.plane_u), tuple(sec.plane_v))
        line = SecondaryLine(
            sec.name,
            tuple(Keyframe(s, t, n) for t, s, n in keyed),
            plane,
            # A camera shot's main line is lifted to the body's depth when solved.
            snap=bool(sec.snap),
        )
        out.append(
            SecondaryTarget(
                line,
                sec.armature,
                (sec.from_bone, sec.to_bone),
                view_io.plane_view(sec.plane_origin, sec.plane_u, sec.plane_v),
            )
        )
    return out
