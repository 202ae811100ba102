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

from ...stc_core.keys import KEY_MODES, KEY_OUTPUTS
from ...stc_core.keys.fitting import every_frame_channels, sparse_channels
from ...stc_core.matching.view import CameraView, PlaneView
from ...stc_core.shot.build import build_shot
from ...stc_core.shot.model import Shot
from ...stc_core.solve import (
    BakeSettings,
    Solution,
    load_shot,
    merge_solutions,
    shot_frames,
    solve_shot,
)
from ...stc_core.strokes.record import Plane, StrokeFile
from ..bridge import keys, rig_io, view_io
from ..errors import BakeError

#: Sparse keys keep every bone's head and tail this close to the every-frame motion,
#: as a share of the body line's length.
SPARSE_TOLERANCE = 0.005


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
    **settings: Any,
) -> list[Solution]:
    """Solve without writing anything: per body line, the DLOA, its evidence and the pose.

    The first solution is the primary line on *body_line*; then come the
    shot's secondary lines that ``shot.bindings`` binds to bones. *frames* and
    *settings* are as for :func:`bake`.
    """
    scene = scene or bpy.context.scene
    model = as_shot(shot)
    if armature_object is None or getattr(armature_object, "type", None) != "ARMATURE":
        name = getattr(armature_object, "name", repr(armature_object))
        raise BakeError(f"object {name!r} is not an armature")
    if model.camera is not None and camera is None:
        camera = bpy.data.objects.get(model.camera)
        if camera is None or camera.type != "CAMERA":
            raise BakeError(f"the strokes were drawn in camera {model.camera!r}, not in this file")
    view = view_for(model, scene, camera)
    rest = rig_io.rest_pose_from_armature(armature_object)
    fallback = (scene.frame_start, scene.frame_end)
    frames = shot_frames(model, frames, fallback, model.fps or scene_fps(scene))
    secondary_views = {
        sec.name: view_io.plane_view(sec.plane.origin, sec.plane.u, sec.plane.v)
        for sec in model.secondaries
    }
    return solve_shot(
        model, rest, body_line, view, BakeSettings(frames=frames, **settings), secondary_views
    )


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
        tree is matched to the dynamic line of action.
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
        (Bézier keys within :data:`SPARSE_TOLERANCE` of the body length).
    output : str
        ``"action"`` (the rig's active action; the previous one is kept on a muted
        NLA track), ``"nla-replace"`` or ``"nla-combine"`` (a strip on the NLA track
        ``"STC: FROM:TO"`` with that blend mode; the active action is left as is).
    settings
        ``mode`` (auto, path, bounce, roll, keys), ``stretch``, ``volume``,
        ``parameterisation`` (uniform: squash and stretch from drawing speed;
        arc_length: no stretch; time; default: the shot's own): see
        :class:`BakeSettings`.

    Returns
    -------
    bpy.types.Action
        The action holding the rotation, scale (and root location) keys: the body
        line's bones, and the scale of the children that compensate a stretch.
    """
    model = as_shot(shot)
    sols = solve(
        model, armature_object, body_line, camera=camera, frames=frames, scene=scene, **settings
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
    child of a stretched bone). ``key_mode="sparse"`` fits Bézier keys whose
    posed motion stays within :data:`SPARSE_TOLERANCE` of the first line's
    length of the every-frame motion on every frame.
    """
    if key_mode not in KEY_MODES:
        raise BakeError(f"keys: unknown key mode {key_mode!r} (choose from {', '.join(KEY_MODES)})")
    if output not in KEY_OUTPUTS:
        raise BakeError(f"output: unknown output {output!r} (choose from {', '.join(KEY_OUTPUTS)})")
    names, frame_numbers, rotations, scales, locations = merge_solutions(solutions)
    on_lines = {sol.match.bone_names[i] for sol in solutions for i in sol.body_line.bones}
    scale_only = [n for n in names if n not in on_lines]
    if key_mode == "sparse":
        rest = rig_io.rest_pose_from_armature(armature_object)
        first = solutions[0]
        length = float(rest.lengths[list(first.body_line.bones)].sum())
        channels = sparse_channels(
            rest,
            names,
            frame_numbers,
            rotations,
            scales,
            locations,
            body_length=length,
            fraction=SPARSE_TOLERANCE,
            scale_only=scale_only,
        )
    else:
        channels = every_frame_channels(
            names, frame_numbers, rotations, scales, locations, scale_only=scale_only
        )
    return keys.write_pose_keys(
        armature_object, channels, action_name=action_name, binding=binding, output=output
    )
