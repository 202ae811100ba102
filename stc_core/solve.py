"""Shot or stroke file -> DLOA -> per-frame pose: the whole solve, with no Blender.

This is what the converter, the Python API and the UI call. A plain stroke file
becomes a :class:`.shot.Shot` (its STC or keys as the base, key and wave strokes
as layers); the shot is evaluated into one DLOA (plus twist) per body line
(paper §4–5); each bound body line of the rig is matched to its DLOA on the
shot's frames (§6).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ._typing import FloatArray, IntArray
from .dloa.classify import AUTO, MODE_SPECS, MODES, Classification
from .dloa.surface import PLAY_AS_DRAWN, Dloa, drawn_frame_range, frames_to_t
from .errors import DloaError, MatchError
from .io.readers import read_stroke_file
from .io.shot_json import read_shot_file
from .keys.fitting import Channel, every_frame_channels, sparse_channels
from .matching.body_line import BodyLine, body_line_path
from .matching.controls import ControlLine
from .matching.evaluated import (
    EvaluatedSolution,
    EvaluatedSolveOptions,
    Evaluator,
    solve_evaluated,
)
from .matching.fk import pose_matrices, to_world
from .matching.matcher import MatchOptions, MatchResult, match_body_line
from .matching.rig import RestPose
from .matching.view import CameraView, View
from .shot.build import build_shot, keyframe_by_keys
from .shot.common import PRIMARY
from .shot.keys import KeyLayer
from .shot.model import EvaluatedShot, Lift, Shot, StcBase, scaled_stroke
from .shot.twist import ZERO_TWIST, TwistLayer
from .shot.wave import WaveLayer
from .strokes.record import StrokeFile, StrokeRecord
from .strokes.stroke import PARAMETERISATIONS, Parameterisation

#: Samples of the DLOA along s per bone of the body line (at least 65 in all).
SAMPLES_PER_BONE = 8


@dataclass(frozen=True)
class BakeSettings:
    """How to turn strokes into motion.

    ``frames`` is the first and last frame (inclusive); ``mode`` overrides the
    automatic classification; ``stretch``/``volume`` control squash and stretch.
    ``parameterisation`` (one of :data:`.strokes.stroke.PARAMETERISATIONS`)
    overrides how the base STC is parameterised (§4): ``uniform`` turns the
    drawing speed into squash and stretch, ``arc_length`` is the paper's "no
    stretch", ``time`` follows the pen's timing; None keeps the shot's own.
    ``fps`` is the scene's frame rate: a dynamics layer simulates in seconds
    (None: the shot's own fps).
    """

    frames: tuple[int, int]
    mode: str = AUTO
    stretch: bool = True
    volume: bool = True
    parameterisation: Parameterisation | None = None
    fps: float | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise DloaError(f"unknown mode {self.mode!r} (choose from {', '.join(MODES)})")
        if self.parameterisation is not None and self.parameterisation not in PARAMETERISATIONS:
            raise DloaError(
                f"unknown parameterisation {self.parameterisation!r} "
                f"(choose from {', '.join(PARAMETERISATIONS)})"
            )
        start, end = self.frames
        if int(start) != start or int(end) != end or not start < end:
            raise DloaError(f"frames must be two integers START < END, got {self.frames}")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise DloaError(f"fps must be a positive number, got {self.fps}")

    def duration(self, shot_fps: float | None = None) -> float | None:
        """Seconds from the first frame to the last at ``fps`` (else ``shot_fps``)."""
        fps = self.fps if self.fps is not None else shot_fps
        if fps is None:
            return None
        return float(self.frames[1] - self.frames[0]) / float(fps)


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
    #: The line pose when it is not the matcher's own (matched frame by frame); None:
    #: ``match.line_pose``, assembled only when read (keying never reads it).
    _line_pose: FloatArray | None = field(default=None, repr=False)
    #: On a rig with controls: the picked line and how the evaluated pose was solved.
    control_line: ControlLine | None = field(default=None, repr=False)
    evaluated: EvaluatedSolution | None = field(default=None, repr=False)

    @property
    def line_pose(self) -> FloatArray:
        """Armature-space matrices of the body line's bones as matched, (F, K, 4, 4)."""
        return self._line_pose if self._line_pose is not None else self.match.line_pose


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


def drawn_duration(shot: Shot) -> float:
    """Seconds the shot's space-time curve took to draw, for playing it as drawn.

    Raises
    ------
    DloaError
        The shot has no STC (a keyframed base) or its STC has no sample times.
    """
    base = shot.base
    name = shot.name or "shot"
    if not isinstance(base, StcBase):
        raise DloaError(f"{name}: play as drawn needs a space-time curve; this shot has only keys")
    duration = base.stroke.duration
    if duration is None:
        raise DloaError(f"{name}: play as drawn: the space-time curve has no sample times")
    return duration


def shot_frames(
    shot: Shot,
    frames: tuple[int, int] | str | None,
    fallback: tuple[int, int],
    fps: float,
) -> tuple[int, int]:
    """The frame range to solve: explicit, ``"drawn"``, else the shot's, else *fallback*.

    ``frames="drawn"`` ("play as drawn") starts where the shot's own range (else
    *fallback*) starts and lasts the curve's duration × *fps*
    (:func:`.dloa.surface.drawn_frame_range`).
    """
    if frames == PLAY_AS_DRAWN:
        start = (shot.frame_range or fallback)[0]
        return drawn_frame_range(drawn_duration(shot), fps, start)
    if isinstance(frames, str):
        raise DloaError(f"frames: expected (START, END) or {PLAY_AS_DRAWN!r}, got {frames!r}")
    if frames is not None:
        return (int(frames[0]), int(frames[1]))
    return shot.frame_range or fallback


def prepare_shot(
    shot: Shot,
    body_length: float,
    mode: str = AUTO,
    parameterisation: Parameterisation | None = None,
) -> Shot:
    """The shot with the body's length (eq. 6), a mode and a parameterisation applied to its base.

    A *parameterisation* replaces the base STC's (a keyframed base has no curve
    to parameterise and is left as it is).

    A mode that does not use the STC (``keys``) turns a shot whose base is an
    STC into one keyframed by its over-sketched keys
    (:func:`~.shot.build.keyframe_by_keys`); any other override replaces the
    STC's mode. Keys with no time are placed on the STC (:meth:`.Shot.placed`)
    with the body's window.
    """
    if mode not in MODES:
        raise DloaError(f"unknown mode {mode!r} (choose from {', '.join(MODES)})")
    base = shot.base
    if isinstance(base, StcBase):
        if base.b is None and base.body_length is None:
            base = dataclasses.replace(base, body_length=body_length)
        if parameterisation is not None:
            base.stroke.parameters(parameterisation)  # "time" needs sample times: fail here
            base = dataclasses.replace(base, parameterisation=parameterisation)
        if not MODE_SPECS[mode].from_stc:
            # Untimed keys are placed with the body's window before the STC is dropped.
            return keyframe_by_keys(dataclasses.replace(shot, base=base))
        if mode != AUTO:
            base = dataclasses.replace(base, mode=mode)
        return dataclasses.replace(shot, base=base).placed()
    if MODE_SPECS[mode].from_stc and mode != AUTO:
        raise DloaError(f"mode {mode!r} needs a space-time curve; this shot has only key lines")
    return shot


def evaluate_shot(
    shot: Shot, lift: Lift | None = None, duration: float | None = None
) -> EvaluatedShot:
    """Every body line's DLOA and twist. A shot with no refinement is its base DLOA as is.

    ``lift`` and ``duration`` are :meth:`.Shot.evaluate`'s (main-view lines to
    3D, for snapping; seconds, for a dynamics layer).
    """
    if not shot.layers and not shot.secondaries:
        dloa, cls = shot.base_dloa()
        return EvaluatedShot({PRIMARY: dloa}, {PRIMARY: ZERO_TWIST}, {PRIMARY: shot.plane}, cls)
    return shot.evaluate(lift, duration)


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


@dataclass(frozen=True, eq=False)
class MovingFrames:
    """What moves during a shot, per frame of ``BakeSettings.frames``.

    ``worlds`` (F, 4, 4): the armature object's evaluated ``matrix_world``
    (parents, constraints and animation included). ``views``: the view per
    frame (an animated camera's projection at that frame), or None to keep the
    view the strokes were drawn in.
    """

    worlds: FloatArray | None = None
    views: tuple[View, ...] | None = None

    def at(self, rest: RestPose, view: View, f: int) -> tuple[RestPose, View]:
        """The rest pose (with frame *f*'s world) and the view of frame *f*."""
        r = rest if self.worlds is None else dataclasses.replace(rest, world=self.worlds[f])
        return r, view if self.views is None else self.views[f]


def _concat_last(parts: Sequence[MatchResult], name: str) -> tuple[FloatArray, ...]:
    arrays = [getattr(p, name, ()) for p in parts]
    if not all(arrays):
        return ()
    return tuple(np.concatenate([a[i] for a in arrays], axis=-1) for i in range(len(arrays[0])))


def _match_per_frame(
    rest: RestPose,
    line: BodyLine,
    view: View,
    points: FloatArray,
    s_grid: FloatArray,
    twist: FloatArray,
    options: MatchOptions,
    moving: MovingFrames,
    parent_pose: FloatArray | None = None,
) -> tuple[MatchResult, FloatArray]:
    """Match frame by frame with each frame's world and view (matching has no memory)."""
    parts: list[MatchResult] = []
    for f in range(points.shape[0]):
        r, v = moving.at(rest, view, f)
        pp = None if parent_pose is None else parent_pose[f : f + 1]
        parts.append(
            match_body_line(r, line, v, points[f : f + 1], s_grid, twist[f : f + 1], options, pp)
        )
    rot = np.concatenate([p.rotations for p in parts])
    # Sign continuity across frames, as the matcher keeps it within one call.
    flip = np.cumprod(np.where(np.sum(rot[1:] * rot[:-1], axis=-1) < 0.0, -1.0, 1.0), axis=0)
    rot[1:] *= flip[..., None]
    first = parts[0]
    result = dataclasses.replace(
        first,
        rotations=rot,
        scales=np.concatenate([p.scales for p in parts]),
        locations=np.concatenate([p.locations for p in parts]),
        target_lengths=np.concatenate([p.target_lengths for p in parts]),
        lengths=np.concatenate([p.lengths for p in parts]),
        stretch=np.concatenate([p.stretch for p in parts]),
        theta=np.concatenate([p.theta for p in parts]),
        degenerate=np.concatenate([p.degenerate for p in parts]),
        # Same layout as the matcher's own (frames last), so ``line_pose`` still holds.
        _line_pose3=_concat_last(parts, "_line_pose3"),
        _line_heads=_concat_last(parts, "_line_heads"),
    )
    return result, np.concatenate([p.line_pose for p in parts])


def _keyed_columns(channels: FloatArray, idx: IntArray) -> FloatArray:
    """The keyed bones' columns of (F, B, C) *channels*: the (read-only) array itself
    when every bone is keyed in rig order, not a copy of it."""
    if idx.shape[0] == channels.shape[1] and np.array_equal(idx, np.arange(idx.shape[0])):
        return channels
    return np.asarray(channels[:, idx], dtype=np.float64)


def match_line(
    evaluated: EvaluatedShot,
    name: str,
    rest: RestPose,
    body_line: tuple[str, str],
    view: View,
    settings: BakeSettings,
    place_root: bool = True,
    moving: MovingFrames | None = None,
    parent_pose: FloatArray | None = None,
) -> Solution:
    """Match one body line of a rig to line *name* of an evaluated shot, every frame.

    ``place_root`` moves the line's top bone onto the DLOA through its pose
    location; it is off for a line the hierarchy already carries. With
    *moving*, each frame is matched with that frame's armature world matrix
    and view. ``parent_pose`` (F, 4, 4) is the top bone's parent's posed matrix
    per frame when other lines pose it (see
    :func:`.matching.matcher.match_body_line`); None: at rest.
    """
    if name not in evaluated.dloas:
        raise DloaError(f"the shot has no line {name!r} (it has {sorted(evaluated.dloas)})")
    line = body_line_path(rest, *body_line)
    frames, t, s_grid = frame_grid(settings, line.n_bones)
    dloa = evaluated.dloas[name]
    points = dloa.evaluate(s_grid, t)
    twist = evaluated.twist[name].evaluate(s_grid, t)
    options = MatchOptions(stretch=settings.stretch, volume=settings.volume, place_root=place_root)
    if moving is None or (moving.worlds is None and moving.views is None):
        result = match_body_line(rest, line, view, points, s_grid, twist, options, parent_pose)
        line_pose: FloatArray | None = None
    else:
        n = frames.shape[0]
        if (moving.worlds is not None and len(moving.worlds) != n) or (
            moving.views is not None and len(moving.views) != n
        ):
            raise MatchError(f"moving frames: expected {n} frames of worlds and views")
        result, line_pose = _match_per_frame(
            rest, line, view, points, s_grid, twist, options, moving, parent_pose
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
        rotations=_keyed_columns(result.rotations, idx),
        scales=_keyed_columns(result.scales, idx),
        locations=_keyed_columns(result.locations, idx),
        line_root_world=line.plane_point(rest),
        match=result,
        _line_pose=line_pose,
    )


def solve_shot(
    shot: Shot,
    rest: RestPose,
    body_line: tuple[str, str],
    view: View,
    settings: BakeSettings,
    secondary_views: Mapping[str, View] | None = None,
    moving: MovingFrames | None = None,
) -> list[Solution]:
    """Solve a shot for one rig: the primary line on *body_line*, then bound secondaries.

    A shot drawn in a camera's frame is analysed, interpolated and matched in
    the camera's isotropic screen space (:meth:`.CameraView.screen_view`): its
    strokes are scaled by the frame's aspect first, so lengths, angles, the
    window width b (eq. 6) and the classifier's turn thresholds are those seen
    on screen. The primary solution's ``dloa_points`` are mapped back to the
    normalised frame; its ``dloa`` stays in screen space.

    Secondary lines are matched on their own planes (``secondary_views``, by
    line name) to the bones ``shot.bindings`` gives them; a secondary line
    without a binding or a view is left out. The root of a secondary line is
    placed on its (snapped) DLOA only when the hierarchy does not already carry
    it (:func:`carried_by_hierarchy`): a wing parented to the spine follows the
    spine as Blender evaluates the pose, and moving its root too would count
    the spine's motion twice. Such a line is matched on top of its parent's posed
    matrices on each frame (:func:`posed_rig` of the lines solved before it), so
    the evaluated wing follows its own DLOA while the spine turns. *moving* gives
    per-frame world matrices of the armature and views of the primary line (a
    moving camera, in screen space as the drawing view); the body length (eq. 6)
    is measured in the view as given.
    """
    # A camera's normalised frame is not isotropic: work in its screen space.
    view, scale = screen_space(view)
    shot = shot.scaled_drawing(scale)
    line = body_line_path(rest, *body_line)
    length = drawn_body_length(rest, body_line, view)
    prepared = prepare_shot(shot, length, settings.mode, settings.parameterisation)
    # Over-sketched keys are met exactly on the frame nearest their time.
    prepared = prepared.with_keys_on_frames(frame_grid(settings, 1)[1])
    root = line.plane_point(rest)
    main_view = view
    if prepared.camera is not None:
        # The main line, drawn through a camera, lies on the plane through the body's
        # root facing it (where the matcher puts it): secondary lines snap to it there.
        prepared.check_camera_snapping(main_view.forward)
    evaluated = evaluate_shot(
        prepared,
        lambda lines: main_view.unproject_to_plane(lines, root),
        settings.duration(prepared.fps),
    )
    if moving is not None and moving.views is not None:
        # A moving camera's views are read in the same screen space as the drawing.
        moving = MovingFrames(moving.worlds, tuple(screen_space(v)[0] for v in moving.views))
    primary = match_line(evaluated, PRIMARY, rest, body_line, view, settings, moving=moving)
    # Shown in the frame it was drawn in.
    # (Isotropic views: no copy of the (F, S, 2) samples.)
    shown = primary.dloa_points if np.all(scale == 1.0) else primary.dloa_points / scale
    out = [dataclasses.replace(primary, dloa_points=shown)]
    moved = {rest.index(n) for n in out[0].bone_names}
    planes_only = None if moving is None else MovingFrames(worlds=moving.worlds)
    for sec in prepared.secondaries:
        bones = prepared.bindings.get(sec.name)
        sec_view = (secondary_views or {}).get(sec.name)
        if bones is not None and sec_view is not None:
            top = body_line_path(rest, *bones).top_bone
            carried = carried_by_hierarchy(rest, top, moved)
            # Blender puts the chain on top of its posed parent: match it there.
            parent_pose = posed_rig(rest, out)[:, int(rest.parents[top])] if carried else None
            sol = match_line(
                evaluated,
                sec.name,
                rest,
                bones,
                sec_view,
                settings,
                not carried,
                moving=planes_only,
                parent_pose=parent_pose,
            )
            out.append(sol)
            moved |= {rest.index(n) for n in sol.bone_names}
    return out


def screen_space(view: View) -> tuple[View, FloatArray]:
    """The view strokes are analysed in, and the scale (sx, sy) from drawing coordinates to it.

    A camera's normalised frame becomes its isotropic screen space
    (:meth:`.CameraView.screen_view`); other views are isotropic already.
    """
    if isinstance(view, CameraView):
        screen = view.screen_view()
        return screen, screen.scale
    return view, np.ones(2)


def scaled_stroke_file(sf: StrokeFile, scale: FloatArray) -> StrokeFile:
    """The stroke file with every stroke's points scaled by (sx, sy) (see :func:`screen_space`)."""
    k = np.asarray(scale, dtype=np.float64)
    if np.all(k == 1.0):
        return sf
    records = tuple(dataclasses.replace(r, stroke=scaled_stroke(r.stroke, k)) for r in sf.strokes)
    return dataclasses.replace(sf, strokes=records)


def carried_by_hierarchy(rest: RestPose, bone: int, moved: set[int]) -> bool:
    """Whether an ancestor of *bone* is among the *moved* bones (posed by other lines).

    Examples
    --------
    >>> from .matching.rig import make_chain_rest_pose
    >>> rp = make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 0, 2]])
    >>> carried_by_hierarchy(rp, 1, {0}), carried_by_hierarchy(rp, 0, {1})
    (True, False)
    """
    p = int(rest.parents[bone])
    while p >= 0:
        if p in moved:
            return True
        p = int(rest.parents[p])
    return False


def solve_controls(
    sol: Solution,
    rest: RestPose,
    control_line: ControlLine,
    evaluate: Evaluator,
    settings: BakeSettings,
    base: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]],
) -> Solution:
    """Turn a solution matched on the deformation line into keys on its controls.

    *sol* is the primary line matched on ``control_line.deform_line``; the
    controls are solved so that the pose *evaluate* returns (Blender's, with
    every constraint and driver) equals the matched one on every frame (see
    :mod:`.matching.evaluated`); *evaluate* takes the line's controls and
    helpers in ``control_line`` order. *base* gives the channels (rotation, scale,
    location) each control had before; what the solve does not set keeps them.
    """
    if sol.line_pose.shape[0] != sol.frames.shape[0]:
        raise MatchError("solve_controls: the solution has no matched line pose")
    line = control_line.deform_line
    place = control_line.placement is not None and sol.match.root_placed
    lengths = rest.lengths[np.asarray(line.bones)]
    controls, helpers = control_line.controls, control_line.helpers
    es = solve_evaluated(
        evaluate,
        sol.line_pose,
        len(controls),
        lengths,
        line.top,
        EvaluatedSolveOptions(stretch=settings.stretch, place=place),
        len(helpers),
    )
    n_frames = sol.frames.shape[0]
    used = [h for h, u in zip(helpers, es.used, strict=True) if u]
    names = [*controls, *used]
    placement = control_line.placement if place else None
    if placement is not None and placement not in names:
        names.append(placement)
    rot = np.empty((n_frames, len(names), 4))
    scl = np.empty((n_frames, len(names), 3))
    loc = np.empty((n_frames, len(names), 3))
    for j, name in enumerate(names):
        r0, s0, l0 = base[name]
        rot[:, j], scl[:, j], loc[:, j] = r0, s0, l0
    r = len(controls)
    rot[:, :r] = es.rotations
    scl[:, :r] = es.scales
    for h, name in enumerate(helpers):
        if name in used:
            loc[:, names.index(name)] += es.helper_locations[:, h]
    if placement is not None:
        loc[:, names.index(placement)] += es.location
    return dataclasses.replace(
        sol,
        bone_names=tuple(names),
        rotations=rot,
        scales=scl,
        locations=loc,
        control_line=control_line,
        evaluated=es,
    )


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
    one = solutions[0]
    if len(solutions) == 1 and len(set(one.bone_names)) == len(one.bone_names):
        # Nothing to merge: stacking the columns again would only copy them.
        return list(one.bone_names), one.frames, one.rotations, one.scales, one.locations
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


def posed_rig(rest: RestPose, solutions: Sequence[Solution]) -> FloatArray:
    """Armature-space pose matrices (F, B, 4, 4) of every bone under the merged channels
    of *solutions* (:func:`merge_solutions`), as Blender evaluates them
    (:func:`.matching.fk.pose_matrices`); bones no line keys keep their rest channels.

    Examples
    --------
    >>> from .matching.rig import make_chain_rest_pose
    >>> from .matching.view import PlaneView
    >>> from .strokes.record import Plane
    >>> from .strokes.stroke import Stroke
    >>> rp = make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 0, 2]])
    >>> key = StrokeRecord(Stroke([[0, 0], [1, 1], [2, 2]]), "key", 0.0, None)
    >>> front = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    >>> sf = StrokeFile((key,), plane=Plane((0, 0, 0), (1, 0, 0), (0, 0, 1)))
    >>> line = (rp.names[0], rp.names[1])
    >>> sol = solve_stroke_file(sf, rp, line, front, BakeSettings(frames=(1, 3)))
    >>> pose = posed_rig(rp, [sol])
    >>> pose.shape, np.round(pose[0, 1, :3, 1], 6).tolist()  # Y along the line, stretched √2
    ((3, 2, 4, 4), [1.0, 0.0, 1.0])
    """
    names, frames, rot, scl, loc = merge_solutions(solutions)
    f = frames.shape[0]
    rotations = np.zeros((f, rest.n_bones, 4))
    rotations[..., 0] = 1.0
    scales = np.ones((f, rest.n_bones, 3))
    locations = np.zeros((f, rest.n_bones, 3))
    idx = [rest.index(n) for n in names]
    rotations[:, idx], scales[:, idx], locations[:, idx] = rot, scl, loc
    return pose_matrices(rest, rotations, scales, locations)


def scale_only_bones(solutions: Sequence[Solution]) -> tuple[str, ...]:
    """The keyed bones of :func:`merge_solutions` that get scale keys alone.

    A line matched on the rig's own bones keys its body-line bones in full; the
    children :func:`keyed_bones` adds only compensate a stretched parent (§6) and
    are keyed on scale. A line solved on its controls (:func:`solve_controls`)
    keys every bone it names in full: the controls, helpers and placement bone
    carry the evaluated solve's channels, and none of them is on the deformation
    line it was matched on. A bone any line keys in full is keyed in full.
    """
    full: set[str] = set()
    keyed: list[str] = []
    for sol in solutions:
        keyed += sol.bone_names
        if sol.control_line is not None:
            full.update(sol.bone_names)
        else:
            full.update(sol.match.bone_names[i] for i in sol.body_line.bones)
    return tuple(dict.fromkeys(n for n in keyed if n not in full))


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


SPARSE_TOLERANCE = 0.005
"""Sparse keys keep every bone's head and tail this close to the every-frame motion,
as a share of the first body line's rest length."""


def key_channels(
    rest: RestPose,
    solutions: Sequence[Solution],
    key_mode: str = "every-frame",
    fraction: float = SPARSE_TOLERANCE,
) -> tuple[Channel, ...]:
    """The F-Curve channels that key *solutions* on one rig: every frame, or sparse.

    The lines' bones (a control line: its controls) are keyed in full; other
    bones of the merged solution are keyed on scale alone (the compensation §6
    gives a child of a stretched bone, :func:`scale_only_bones`). ``"sparse"``
    fits Bézier keys whose posed motion (the keyed bones' own hierarchy, without
    constraints) stays within *fraction* of the first line's length of the
    every-frame motion. A control line's deformation bones follow through
    constraints, so the Blender side checks those (``addon.batch.bake``).
    """
    names, frame_numbers, rotations, scales, locations = merge_solutions(solutions)
    scale_only = scale_only_bones(solutions)
    if key_mode == "sparse":
        length = float(rest.lengths[list(solutions[0].body_line.bones)].sum())
        return sparse_channels(
            rest,
            names,
            frame_numbers,
            rotations,
            scales,
            locations,
            body_length=length,
            fraction=fraction,
            scale_only=scale_only,
        )
    return every_frame_channels(
        names, frame_numbers, rotations, scales, locations, scale_only=scale_only
    )
