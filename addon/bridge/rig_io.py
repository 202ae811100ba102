"""Read an armature's rest pose into :class:`stc_core.rig.RestPose` (bulk reads, no bpy past here).

Everything is read with ``foreach_get`` except the parent links (pointers cannot
be bulk-read) and the names.
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
from numpy.typing import NDArray

from ...stc_core.errors import MatchError
from ...stc_core.matching.rig import RestPose

__all__ = ["rest_pose_from_armature"]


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
