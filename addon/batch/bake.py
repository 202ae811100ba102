"""Solving and baking on a live armature: the Blender half of :mod:`...stc_core.solve`.

:func:`solve` gathers the rig's rest pose and the view from Blender and calls the
core; :func:`bake` also writes the keys. :mod:`.api` re-exports both, and
:mod:`.convert` uses them for files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, Protocol

import bpy
import numpy as np

from ...stc_core._typing import FloatArray
from ...stc_core.errors import StcError
from ...stc_core.io.manifest import parse_dynamics
from ...stc_core.keys import KEY_MODES, KEY_OUTPUTS
from ...stc_core.keys.fitting import FIT_MARGIN, Channel, pose_from_channels
from ...stc_core.matching.body_line import body_line_path
from ...stc_core.matching.controls import (
    RigGraph,
    check_constraints,
    forced_root_placement,
    line_is_constrained,
    resolve_control_line,
)
from ...stc_core.matching.rig import RestPose
from ...stc_core.matching.view import CameraView, PlaneView
from ...stc_core.shot.build import build_shot, with_dynamics
from ...stc_core.shot.dynamics import DynamicsLayer
from ...stc_core.shot.model import Shot
from ...stc_core.solve import (
    SPARSE_TOLERANCE,
    BakeSettings,
    MovingFrames,
    Solution,
    key_channels,
    load_shot,
    shot_frames,
    solve_controls,
    solve_shot,
)
from ...stc_core.strokes.record import Plane, StrokeFile
from ..bridge import keys, rig_io, view_io
from ..errors import BakeError


class _Placed(Protocol):
    @property
    def plane(self) -> Plane | None: ...
    @property
    def camera(self) -> str | None: ...


def as_shot(shot: Shot | StrokeFile | str | Path) -> Shot:
    """A :class:`Shot` from a shot, a loaded stroke file or a path to either."""
    if isinstance(shot, Shot):
        return shot
    if isinstance(shot, StrokeFile):
        return build_shot(shot)
    return load_shot(shot)


#: What the API's ``dynamics=`` takes: a layer, or (frequency, damping[, falloff]).
DynamicsSpec = DynamicsLayer | Sequence[float] | str


def add_dynamics(shot: Shot, dynamics: DynamicsSpec | None) -> Shot:
    """*shot* with a follow-through layer on top of its stack (None: as it is).

    *dynamics* is a :class:`DynamicsLayer` (any body line of the shot), or the
    primary line's ``(frequency, damping[, falloff])`` as numbers or as
    ``"F:D[:FALLOFF]"`` text (as ``stc convert --dynamics``).
    """
    if dynamics is None:
        return shot
    if isinstance(dynamics, DynamicsLayer):
        layer = dynamics
    else:
        try:
            spec = dynamics if isinstance(dynamics, str) else list(dynamics)
            f, d, k = parse_dynamics(spec, "dynamics")
        except (TypeError, ValueError) as exc:
            raise BakeError(str(exc)) from None
        layer = DynamicsLayer(frequency=f, damping=d, falloff=k)
    try:
        return with_dynamics(shot, layer)
    except StcError as exc:
        raise BakeError(f"dynamics: {exc}") from None


def view_for(
    placed: _Placed, scene: bpy.types.Scene, camera: bpy.types.Object | None
) -> PlaneView | CameraView:
    """The view strokes were drawn in: their plane, or *camera*."""
    if placed.plane is not None:
        p = placed.plane
        return view_io.plane_view(p.origin, p.u, p.v)
    if camera is None:
        raise BakeError(f"drawn in camera {placed.camera!r}, but no camera was given")
    return view_io.camera_view(scene, camera, bpy.context.evaluated_depsgraph_get())


def uses_controls(graph: RigGraph, body_line: tuple[str, str]) -> bool:
    """Whether *body_line* is solved through the evaluated pose (controls, constraints).

    A line picked on deformation bones that no constraint moves (a metarig, a
    plain rig) is matched and keyed directly.
    """
    rest = graph.rest
    ends = [rest.index(n) for n in body_line]
    if not all(graph.deform[i] for i in ends):
        return True
    return line_is_constrained(graph, body_line_path(rest, *body_line).bones)


def _moving(
    scene: bpy.types.Scene,
    ob: bpy.types.Object,
    frames: tuple[int, int],
    camera: bpy.types.Object | None,
    camera_pinned: bool,
) -> MovingFrames:
    numbers = range(int(frames[0]), int(frames[1]) + 1)
    return rig_io.moving_frames(scene, ob, numbers, None if camera_pinned else camera)


def _solve_with_controls(
    model: Shot,
    ob: bpy.types.Object,
    scene: bpy.types.Scene,
    graph: RigGraph,
    body_line: tuple[str, str],
    view: PlaneView | CameraView,
    settings: BakeSettings,
    secondary_views: dict[str, PlaneView],
    moving: MovingFrames,
) -> list[Solution]:
    rest: RestPose = graph.rest
    ctl = resolve_control_line(graph, *body_line)
    check_constraints(graph, ctl)
    rest_def = forced_root_placement(rest, ctl.deform_line) if ctl.placement else rest
    sols = solve_shot(model, rest_def, ctl.deform_ends, view, settings, secondary_views, moving)
    primary = sols[0]
    place = ctl.placement if primary.match.root_placed else None
    start, end = settings.frames
    evaluator = rig_io.PoseEvaluator(
        scene,
        ob,
        ctl.controls,
        place,
        ctl.deform_line.names,
        range(start, end + 1),
        ctl.helpers,
    )
    try:
        names = [*ctl.controls, *ctl.helpers, *([place] if place else [])]
        base = {n: evaluator.base_channels(n) for n in names}
        solved = solve_controls(primary, rest, ctl, evaluator, settings, base)
    finally:
        evaluator.restore()
    return [solved, *sols[1:]]


def scene_fps(scene: bpy.types.Scene) -> float:
    """The scene's frame rate (``fps / fps_base``)."""
    return float(scene.render.fps) / float(scene.render.fps_base)


def solve(
    shot: Shot | StrokeFile | str | Path,
    armature_object: bpy.types.Object,
    body_line: tuple[str, str],
    *,
    camera: bpy.types.Object | None = None,
    frames: tuple[int, int] | str | None = None,
    scene: bpy.types.Scene | None = None,
    camera_pinned: bool = False,
    dynamics: DynamicsSpec | None = None,
    **settings: Any,
) -> list[Solution]:
    """Solve without writing anything: per body line, the DLOA, its evidence and the pose.

    The first solution is the primary line on *body_line*; then come the
    shot's secondary lines that ``shot.bindings`` binds to bones.

    Every frame is solved with that frame's evaluated matrices: the armature's
    world matrix (parents, constraints and animation of the object included)
    and, for strokes drawn through a camera, the camera's projection at that
    frame, so the camera sees the line as drawn on every frame. With
    ``camera_pinned=True`` the strokes are instead pinned to the camera as it
    is on the shot's first frame (a line fixed in the world, which an animated
    camera then films moving).

    *body_line* may name deformation bones (a plain rig or metarig) or the
    controls an animator keys on a generated rig (Rigify): then the
    deformation chain they drive follows the DLOA as Blender evaluates it
    (constraints, drivers) and the keys go to the controls. *frames*,
    *dynamics* and *settings* are as for :func:`bake`.
    """
    scene = scene or bpy.context.scene
    model = add_dynamics(as_shot(shot), dynamics)
    if armature_object is None or getattr(armature_object, "type", None) != "ARMATURE":
        name = getattr(armature_object, "name", repr(armature_object))
        raise BakeError(f"object {name!r} is not an armature")
    if model.camera is not None and camera is None:
        camera = bpy.data.objects.get(model.camera)
        if camera is None or camera.type != "CAMERA":
            raise BakeError(f"the strokes were drawn in camera {model.camera!r}, not in this file")
    fallback = (scene.frame_start, scene.frame_end)
    frames = shot_frames(model, frames, fallback, model.fps or scene_fps(scene))
    # A dynamics layer simulates in the seconds of the scene the keys play in.
    settings.setdefault("fps", scene_fps(scene))
    bake_settings = BakeSettings(frames=frames, **settings)
    frame0 = scene.frame_current
    try:
        # The view (eq. 6 body length) and rest pose as on the shot's first frame.
        scene.frame_set(int(frames[0]))
        view = view_for(model, scene, camera)
        rest = rig_io.rest_pose_from_armature(armature_object)
    finally:
        scene.frame_set(frame0)
    secondary_views = {
        sec.name: view_io.plane_view(sec.plane.origin, sec.plane.u, sec.plane.v)
        for sec in model.secondaries
    }
    graph = rig_io.rig_graph_from_armature(armature_object, rest)
    for name in body_line:
        rest.index(name)
    moving = _moving(scene, armature_object, frames, camera, camera_pinned)
    if uses_controls(graph, body_line):
        return _solve_with_controls(
            model,
            armature_object,
            scene,
            graph,
            body_line,
            view,
            bake_settings,
            secondary_views,
            moving,
        )
    return solve_shot(model, rest, body_line, view, bake_settings, secondary_views, moving)


def bake(
    shot: Shot | StrokeFile | str | Path,
    armature_object: bpy.types.Object,
    body_line: tuple[str, str],
    *,
    camera: bpy.types.Object | None = None,
    frames: tuple[int, int] | str | None = None,
    scene: bpy.types.Scene | None = None,
    action_name: str | None = None,
    key_mode: str = "every-frame",
    output: str = "action",
    camera_pinned: bool = False,
    dynamics: DynamicsSpec | None = None,
    **settings: Any,
) -> bpy.types.Action:
    """Bake a shot or stroke file onto a live armature and return the new action.

    Parameters
    ----------
    shot : Shot, StrokeFile or path
        A shot (``stc-shot`` JSON), a stroke file (``.json``, ``.inkml``,
        ``.svg``) or a loaded one.
    armature_object : bpy.types.Object
        The rig. Its existing action is kept (fake user and a muted NLA track).
    body_line : (str, str)
        The two end bones of the body line; the path between them in the bone
        tree is matched to the dynamic line of action. On a generated rig,
        the two end controls (e.g. Rigify's ``tail.004``, ``tail.001``): the
        deformation bones they drive follow the line as evaluated, and the
        controls are keyed (see :func:`solve`).
    camera : bpy.types.Object, optional
        The camera for strokes drawn in a camera's frame (default: the shot's
        camera, by name).
    frames : (int, int) or "drawn", optional
        First and last frame (default: the shot's range, else the scene's).
        ``"drawn"`` plays the shot as drawn: it starts on the shot's (else the
        scene's) first frame and lasts the STC's drawing time × fps (the shot's
        fps, else the scene's); the solutions' ``frames`` give the range.
    action_name : str, optional
        Name of the new action (default ``"STC <shot name>"``).
    key_mode : str
        ``"every-frame"`` (a linear key per frame, the default) or ``"sparse"``
        (Bézier keys within :data:`...stc_core.solve.SPARSE_TOLERANCE` of the body length).
    output : str
        ``"action"`` (the rig's active action; the previous one is kept on a muted
        NLA track), ``"nla-replace"`` or ``"nla-combine"`` (a strip on the NLA track
        ``"STC: FROM:TO"`` with that blend mode; the active action is left as is).
    camera_pinned : bool
        Pin camera strokes to the camera as it is on the first frame instead of
        following an animated camera frame by frame (see :func:`solve`).
    dynamics : DynamicsLayer, (frequency, damping[, falloff]) or "F:D[:FALLOFF]", optional
        Follow-through: a dynamics layer put on top of the shot's stack (a
        tuple or text: on the primary line; a layer: on its ``body_line``).
        The line lags, overshoots and settles like a damped spring of that
        natural frequency (Hz) and damping ratio, still meeting every key
        (``docs/shot-format.md``). A shot whose file already has a dynamics
        layer needs nothing here.
    settings
        ``mode`` (auto, path, bounce, roll, keys), ``stretch``, ``volume``,
        ``parameterisation`` (uniform: squash and stretch from drawing speed;
        arc_length: no stretch; time; default: the shot's own), ``fps`` (the
        seconds a dynamics layer simulates in; default: the scene's frame rate):
        see :class:`BakeSettings`.

    Returns
    -------
    bpy.types.Action
        The action holding the rotation, scale (and root location) keys: the body
        line's bones, and the scale of the children that compensate a stretch.
    """
    model = add_dynamics(as_shot(shot), dynamics)
    sols = solve(
        model,
        armature_object,
        body_line,
        camera=camera,
        frames=frames,
        scene=scene,
        camera_pinned=camera_pinned,
        **settings,
    )
    return write_solutions(
        armature_object,
        sols,
        key_mode=key_mode,
        output=output,
        action_name=action_name or f"STC {model.name or 'shot'}",
        binding=f"{body_line[0]}:{body_line[1]}",
    )


def write_solutions(
    armature_object: bpy.types.Object,
    solutions: Sequence[Solution],
    *,
    key_mode: str = "every-frame",
    output: str = "action",
    action_name: str = "STC",
    binding: str = "stc",
) -> bpy.types.Action:
    """Key the solved lines of one rig: only their bones, every frame or sparse.

    Bones off every line are keyed on scale alone (the compensation §6 gives a
    child of a stretched bone); the controls a control line is solved on are
    keyed in full (:func:`...stc_core.solve.scale_only_bones`).
    ``key_mode="sparse"`` fits Bézier keys whose posed motion stays within
    :data:`...stc_core.solve.SPARSE_TOLERANCE` of the first line's length of the
    every-frame motion on every frame; for a control line, the motion of the
    deformation bones Blender evaluates (:func:`_sparse_on_deform_bones`).
    """
    if key_mode not in KEY_MODES:
        raise BakeError(f"keys: unknown key mode {key_mode!r} (choose from {', '.join(KEY_MODES)})")
    if output not in KEY_OUTPUTS:
        raise BakeError(f"output: unknown output {output!r} (choose from {', '.join(KEY_OUTPUTS)})")
    rest = rig_io.rest_pose_from_armature(armature_object)
    channels = key_channels(rest, solutions, key_mode)
    if key_mode == "sparse" and any(s.control_line is not None for s in solutions):
        channels = _sparse_on_deform_bones(armature_object, rest, solutions, channels)
    return keys.write_pose_keys(
        armature_object, channels, action_name=action_name, binding=binding, output=output
    )


#: Refits of a control line's sparse keys, tighter each time, before keying every frame.
DEFORM_REFITS = 6


def _deform_joints(
    evaluator: rig_io.PoseEvaluator,
    rest: RestPose,
    sol: Solution,
    channels: Sequence[Channel],
    lengths: FloatArray,
) -> FloatArray:
    """Heads and tails (F, 2D, 3) of the evaluator's deformation bones under *channels*."""
    # Keyed channels hold the bones' absolute values; the evaluator takes the
    # placement's and helpers' locations as offsets from their own.
    rot, scl, loc = pose_from_channels(rest, channels, sol.frames)
    ctl = sol.control_line
    assert ctl is not None
    names = list(sol.bone_names)
    controls = [rest.index(n) for n in ctl.controls]
    f = sol.frames.shape[0]
    offsets = np.zeros((f, 3))
    if ctl.placement in names:
        offsets = loc[:, rest.index(ctl.placement)] - evaluator.base_channels(ctl.placement)[2]
    helpers = [n for n in names if n in ctl.helpers]
    helper_off = np.zeros((f, len(helpers), 3))
    for h, name in enumerate(helpers):
        helper_off[:, h] = loc[:, rest.index(name)] - evaluator.base_channels(name)[2]
    mats = evaluator(np.arange(f), rot[:, controls], scl[:, controls], offsets, helper_off)
    heads = mats[:, :, :3, 3]
    tails = heads + mats[:, :, :3, 1] * lengths[None, :, None]
    return np.concatenate([heads, tails], axis=1)


def _sparse_on_deform_bones(
    ob: bpy.types.Object,
    rest: RestPose,
    solutions: Sequence[Solution],
    channels: tuple[Channel, ...],
) -> tuple[Channel, ...]:
    """Sparse *channels* refitted until a control line's deformation bones, as Blender
    evaluates them, stay on the every-frame motion.

    The core fits the controls' own hierarchy; the deformation line follows the
    controls through constraints (Rigify's tail curl copies each parent's
    rotation, so an error adds up down the chain), which only Blender's
    evaluation knows. Each control line's every-frame and sparse channels are
    evaluated on every frame (:class:`..bridge.rig_io.PoseEvaluator`, which puts
    the controls back afterwards); while a deformation joint is further than
    ``FIT_MARGIN × SPARSE_TOLERANCE`` of the body length from its every-frame
    place, the keys are refitted with the tolerance scaled down by the miss.
    After :data:`DEFORM_REFITS` refits, every frame is keyed.
    """
    dense = key_channels(rest, solutions, "every-frame")
    scene = bpy.context.scene
    for sol in solutions:
        ctl = sol.control_line
        if ctl is None:
            continue
        deform = list(ctl.deform_line.names)
        lengths = rest.lengths[list(ctl.deform_line.bones)]
        body = float(lengths.sum())
        names = list(sol.bone_names)
        place = ctl.placement if ctl.placement in names else None
        helpers = [n for n in names if n in ctl.helpers]
        frames = [int(f) for f in sol.frames]
        evaluator = rig_io.PoseEvaluator(scene, ob, ctl.controls, place, deform, frames, helpers)
        try:
            want = _deform_joints(evaluator, rest, sol, dense, lengths)
            fraction = SPARSE_TOLERANCE
            for _ in range(DEFORM_REFITS):
                got = _deform_joints(evaluator, rest, sol, channels, lengths)
                worst = float(np.max(np.linalg.norm(got - want, axis=-1))) / body
                if worst <= FIT_MARGIN * SPARSE_TOLERANCE:
                    break
                fraction *= FIT_MARGIN * SPARSE_TOLERANCE / worst
                channels = key_channels(rest, solutions, "sparse", fraction)
            else:
                return dense
        finally:
            evaluator.restore()
    return channels
