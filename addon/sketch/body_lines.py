"""Body lines of an armature for the sketching UI: from the pose selection, and checked."""

from __future__ import annotations

import bpy

from ...stc_core.errors import StcError
from ...stc_core.matching.body_line import body_line_path
from ...stc_core.matching.rig import RestPose
from ..bridge import compat, rig_io
from ..errors import SketchError

__all__ = ["body_line_from_selection", "check_body_line"]


def _selected_bones(ob: bpy.types.Object) -> list[str]:
    return [pb.name for pb in ob.pose.bones if compat.bone_select_get(ob, pb.name)]


def body_line_from_selection(ob: bpy.types.Object | None) -> tuple[str, str]:
    """The two end bones of the selected pose bones of armature *ob*.

    The selection must lie on one path of the bone tree; the ends are the pair of
    selected bones whose path contains every selected bone (the longest such
    path). One selected bone is a body line of one bone.

    Raises
    ------
    SketchError
        Not an armature, nothing selected, or the selection is not one chain.
    """
    if ob is None or ob.type != "ARMATURE":
        raise SketchError("select an armature first")
    names = _selected_bones(ob)
    if not names:
        raise SketchError(f"{ob.name}: select the bones of the body line in pose mode")
    if len(names) == 1:
        return names[0], names[0]
    rest = rig_io.rest_pose_from_armature(ob)
    chosen = set(names)
    best: tuple[int, str, str] | None = None
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            try:
                path = body_line_path(rest, a, b).names
            except StcError:
                continue
            if chosen <= set(path) and (best is None or len(path) > best[0]):
                best = (len(path), path[0], path[-1])
    if best is None:
        raise SketchError(
            f"{ob.name}: the selected bones ({', '.join(sorted(names))}) are not on one chain"
        )
    return best[1], best[2]


def check_body_line(ob: bpy.types.Object | None, from_bone: str, to_bone: str) -> RestPose:
    """The rest pose of armature *ob* once the body line *from_bone* -> *to_bone* is valid.

    Raises
    ------
    SketchError
        No armature, a missing bone, or bones not on one chain.
    """
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        raise SketchError("no armature: pick one in the Space-Time panel")
    for name in (from_bone, to_bone):
        if not name:
            raise SketchError(f"{ob.name}: choose both bones of the body line")
        if ob.data.bones.get(name) is None:
            raise SketchError(f"{ob.name}: no bone named {name!r}")
    rest = rig_io.rest_pose_from_armature(ob)
    try:
        body_line_path(rest, from_bone, to_bone)
    except StcError as exc:
        raise SketchError(f"{ob.name}: broken bone chain {from_bone} -> {to_bone}: {exc}") from None
    return rest
