"""Read an armature into the core's plain types, and evaluate its pose for the core.

:func:`rest_pose_from_armature` reads the rest pose (bulk reads with
``foreach_get`` except the parent links and names); :func:`rig_graph_from_armature`
reads what drives what (deform and visibility flags, constraints with their
evaluated influence); :class:`PoseEvaluator` sets control channels, lets the
depsgraph evaluate every constraint and driver, and reads the deformation
bones back, for :func:`stc_core.matching.evaluated.solve_evaluated`;
:func:`moving_frames` reads each frame's armature world matrix and camera view.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from ...stc_core._typing import FloatArray
from ...stc_core.errors import MatchError
from ...stc_core.matching.controls import Constraint, RigGraph, search_order
from ...stc_core.matching.rig import RestPose
from ...stc_core.matching.view import View
from ...stc_core.solve import MovingFrames
from . import view_io

__all__ = [
    "PoseEvaluator",
    "bone_search_items",
    "moving_frames",
    "rest_pose_from_armature",
    "rig_graph_from_armature",
]


def _topological_order(parents: NDArray[np.int64]) -> NDArray[np.int64]:
    """An order of bone indices with every parent before its children.

    Blender's own order is kept when it already satisfies this (the usual case);
    otherwise bones are listed depth-first from the roots, siblings in Blender order.
    """
    n = parents.shape[0]
    idx = np.arange(n)
    if np.all(parents < idx):
        return idx
    children: list[list[int]] = [[] for _ in range(n)]
    for i, p in enumerate(parents.tolist()):
        if p >= 0:
            children[p].append(i)
    order: list[int] = []
    stack = [i for i in range(n) if parents[i] < 0][::-1]
    while stack:
        i = stack.pop()
        order.append(i)
        stack.extend(children[i][::-1])
    return np.asarray(order, dtype=np.int64)


def _enum_identifiers(collection: Any, rna_type: Any, prop: str) -> tuple[str, ...]:
    """Bulk-read an enum property as identifiers (``foreach_get`` yields enum values)."""
    n = len(collection)
    raw = np.empty(n, dtype=np.int32)
    collection.foreach_get(prop, raw)
    by_value = {item.value: item.identifier for item in rna_type.bl_rna.properties[prop].enum_items}
    return tuple(by_value[int(v)] for v in raw)


def rest_pose_from_armature(ob: bpy.types.Object) -> RestPose:
    """The rest pose of armature object *ob*, every parent before its children.

    Parameters
    ----------
    ob : bpy.types.Object
        An armature object with at least one bone. If it is in edit mode, the
        edit bones are flushed first so the result matches what is on screen.

    Returns
    -------
    RestPose
        Bone names, parent indices (-1 for roots), ``head_local``/``tail_local``,
        ``matrix_local`` (armature space), ``use_connect``, ``inherit_scale``,
        ``use_inherit_rotation`` and the object's ``matrix_world``.

    Raises
    ------
    MatchError
        If *ob* is missing, not an armature, or has no bones; the message names it.
    """
    if ob is None:
        raise MatchError("no armature object given")
    name = getattr(ob, "name", repr(ob))
    if getattr(ob, "type", None) != "ARMATURE":
        raise MatchError(
            f"object {name!r} is not an armature (type {getattr(ob, 'type', type(ob).__name__)})"
        )
    if ob.mode == "EDIT":
        ob.update_from_editmode()
    bones = ob.data.bones
    n = len(bones)
    if n == 0:
        raise MatchError(f"armature {name!r} has no bones")

    heads = np.empty(n * 3, dtype=np.float32)
    tails = np.empty(n * 3, dtype=np.float32)
    mats = np.empty(n * 16, dtype=np.float32)
    connected = np.empty(n, dtype=bool)
    inherit_rot = np.empty(n, dtype=bool)
    bones.foreach_get("head_local", heads)
    bones.foreach_get("tail_local", tails)
    bones.foreach_get("matrix_local", mats)
    bones.foreach_get("use_connect", connected)
    bones.foreach_get("use_inherit_rotation", inherit_rot)
    inherit_scale = _enum_identifiers(bones, bpy.types.Bone, "inherit_scale")

    names = [b.name for b in bones]
    index = {nm: i for i, nm in enumerate(names)}
    parents = np.array(
        [-1 if b.parent is None else index[b.parent.name] for b in bones], dtype=np.int64
    )

    order = _topological_order(parents)
    # Remap parent indices into the new order.
    new_index = np.empty(n, dtype=np.int64)
    new_index[order] = np.arange(n)
    p = parents[order]
    parents_sorted = np.where(p >= 0, new_index[np.maximum(p, 0)], -1).astype(np.int64)

    # foreach_get flattens Blender matrices column-major: transpose to row-major.
    matrices = mats.reshape(n, 4, 4).transpose(0, 2, 1).astype(np.float64)[order]
    world = np.array(ob.matrix_world, dtype=np.float64)

    return RestPose(
        names=tuple(names[i] for i in order),
        parents=parents_sorted,
        heads=heads.reshape(n, 3).astype(np.float64)[order],
        tails=tails.reshape(n, 3).astype(np.float64)[order],
        matrices=matrices,
        connected=connected[order],
        inherit_scale=tuple(inherit_scale[i] for i in order),
        inherit_rotation=inherit_rot[order],
        world=world,
    )


def _bone_visible(bone: bpy.types.Bone) -> bool:
    if bone.hide:
        return False
    colls = getattr(bone, "collections", None)
    if colls is None or len(colls) == 0:
        return True
    return any(c.is_visible for c in colls)


def _targets(ob: bpy.types.Object, con: Any) -> list[str | None]:
    """Bones of *ob* that constraint *con* reads (None for other objects)."""
    pairs = (
        [(t.target, t.subtarget) for t in con.targets]
        if con.type == "ARMATURE"
        else [(getattr(con, "target", None), getattr(con, "subtarget", ""))]
    )
    out: list[str | None] = []
    for target, sub in pairs:
        if target is None:
            continue
        out.append(sub if target == ob and sub else None)
    return out


def bone_search_items(ob: bpy.types.Object | None, edit_text: str = "") -> list[str]:
    """Bone names of armature *ob* containing *edit_text* (case-insensitive), controls first.

    Shaped for a ``StringProperty(search=...)`` callback: ``lambda self, context,
    edit_text: bone_search_items(<the armature>, edit_text)``.
    """
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        return []
    bones = ob.data.bones
    names = [b.name for b in bones]
    order = search_order(names, [b.use_deform for b in bones], [_bone_visible(b) for b in bones])
    needle = edit_text.lower()
    return [n for n in order if needle in n.lower()]


def rig_graph_from_armature(ob: bpy.types.Object, rest: RestPose) -> RigGraph:
    """What drives what in armature *ob* (bones in *rest*'s order).

    Constraint influences are read from the evaluated object, so drivers (an
    FK/IK switch) are applied; a muted constraint has influence 0.
    """
    depsgraph = bpy.context.evaluated_depsgraph_get()
    ev = ob.evaluated_get(depsgraph)
    bones = ob.data.bones
    deform = np.array([bones[n].use_deform for n in rest.names], dtype=bool)
    visible = np.array([_bone_visible(bones[n]) for n in rest.names], dtype=bool)
    constraints: list[Constraint] = []
    for pb in ob.pose.bones:
        if not pb.constraints:
            continue
        epb = ev.pose.bones[pb.name]
        for con, econ in zip(pb.constraints, epb.constraints, strict=True):
            influence = 0.0 if getattr(econ, "mute", False) else float(econ.influence)
            for target in _targets(ob, con) or [None]:
                constraints.append(
                    Constraint(
                        bone=pb.name,
                        name=con.name,
                        type=con.type,
                        influence=influence,
                        target=target,
                        mix_mode=str(getattr(con, "mix_mode", "")),
                        owner_space=str(getattr(con, "owner_space", "WORLD")),
                        target_space=str(getattr(con, "target_space", "WORLD")),
                    )
                )
    return RigGraph(rest, deform, visible, tuple(constraints))


def pose_depends_on_time(ob: bpy.types.Object) -> bool:
    """Whether *ob*'s pose may change with the frame (then each frame is evaluated at
    its time): it has an action or NLA tracks, or a bone constraint reads another
    object. Drivers of the armature's own custom properties are constant then."""
    ad = ob.animation_data
    if ad is not None and (ad.action is not None or len(ad.nla_tracks) > 0):
        return True
    for pb in ob.pose.bones:
        for con in pb.constraints:
            targets = (
                [t.target for t in con.targets]
                if con.type == "ARMATURE"
                else [getattr(con, "target", None)]
            )
            if any(t is not None and t != ob for t in targets):
                return True
    return False


class PoseEvaluator:
    """Blender's evaluated pose as a function of control channels (see ``Evaluator``).

    Each call sets the controls' ``rotation_quaternion`` and ``scale`` and the
    placement control's and helpers' ``location`` (offsets from their own)
    for each requested state, lets the
    depsgraph evaluate the armature at that state's frame (constraints,
    drivers) and reads the deformation bones' armature-space matrices. The
    controls' own channels are put back by :meth:`restore`.
    """

    def __init__(
        self,
        scene: bpy.types.Scene,
        ob: bpy.types.Object,
        controls: Sequence[str],
        placement: str | None,
        deform_bones: Sequence[str],
        frames: Sequence[int],
        helpers: Sequence[str] = (),
    ) -> None:
        self.scene = scene
        self.ob = ob
        pbs = ob.pose.bones
        self.controls = [pbs[n] for n in controls]
        self.placement = pbs[placement] if placement is not None else None
        self.helpers = [pbs[n] for n in helpers]
        self.deform = [pbs[n] for n in deform_bones]
        self.frames = [int(f) for f in frames]
        self._frame0 = scene.frame_current
        self.time_dependent = pose_depends_on_time(ob)
        touched = [*self.controls, *self.helpers, *([self.placement] if self.placement else [])]
        self._saved = [
            (
                pb,
                pb.rotation_mode,
                tuple(pb.rotation_quaternion),
                tuple(pb.scale),
                tuple(pb.location),
            )
            for pb in touched
        ]
        self._place0 = np.array(self.placement.location) if self.placement is not None else None
        self._helper0 = [np.array(pb.location) for pb in self.helpers]
        for pb in self.controls:
            if pb.rotation_mode != "QUATERNION":
                # The keys are quaternions too (keys.write_pose_action sets this mode).
                pb.rotation_mode = "QUATERNION"

    def base_channels(self, name: str) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The rotation, scale and location bone *name* had before the solve."""
        for pb, _mode, rot, scale, loc in self._saved:
            if pb.name == name:
                return np.array(rot), np.array(scale), np.array(loc)
        raise MatchError(f"bone {name!r} is not set by this evaluator")

    def __call__(
        self,
        frame_index: NDArray[np.int64],
        quats: FloatArray,
        scales: FloatArray,
        locations: FloatArray,
        helper_locations: FloatArray,
    ) -> FloatArray:
        n = len(frame_index)
        place0 = self._place0
        helper0 = self._helper0
        out = np.empty((n, len(self.deform), 4, 4))
        view_layer = bpy.context.view_layer
        current: int | None = None
        for i in range(n):
            frame = self.frames[int(frame_index[i])] if self.time_dependent else self._frame0
            if frame != current and frame != self.scene.frame_current:
                self.scene.frame_set(frame)
                current = frame
            for j, pb in enumerate(self.controls):
                pb.rotation_quaternion = quats[i, j]
                pb.scale = scales[i, j]
            if self.placement is not None:
                self.placement.location = place0 + locations[i]
            for h, pb in enumerate(self.helpers):
                pb.location = helper0[h] + helper_locations[i, h]
            view_layer.update()
            for k, pb in enumerate(self.deform):
                out[i, k] = np.array(pb.matrix, dtype=np.float64)
        return out

    def restore(self) -> None:
        """Put the controls' channels and the scene's frame back as they were."""
        for pb, mode, rot, scale, loc in self._saved:
            pb.rotation_mode = "QUATERNION"
            pb.rotation_quaternion = rot
            pb.scale = scale
            pb.location = loc
            pb.rotation_mode = mode
        self.scene.frame_set(self._frame0)


def _all_equal(arrays: Sequence[FloatArray]) -> bool:
    return all(np.array_equal(a, arrays[0]) for a in arrays[1:])


def moving_frames(
    scene: bpy.types.Scene,
    ob: bpy.types.Object,
    frames: Sequence[int],
    camera: bpy.types.Object | None = None,
) -> MovingFrames:
    """Each frame's evaluated armature world matrix and, with *camera*, camera view.

    Parts that do not move over *frames* are left None (the shot is then solved
    with one matrix, as before).
    """
    frame0 = scene.frame_current
    worlds: list[FloatArray] = []
    views: list[View] = []
    cams: list[FloatArray] = []
    try:
        for f in frames:
            scene.frame_set(int(f))
            worlds.append(np.array(ob.matrix_world, dtype=np.float64))
            if camera is not None:
                depsgraph = bpy.context.evaluated_depsgraph_get()
                v = view_io.camera_view(scene, camera, depsgraph)
                views.append(v)
                cams.append(np.asarray(v.world_to_ndc))
    finally:
        scene.frame_set(frame0)
    return MovingFrames(
        worlds=None if _all_equal(worlds) else np.stack(worlds),
        views=None if camera is None or _all_equal(cams) else tuple(views),
    )
