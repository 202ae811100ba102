"""Body lines of an armature for the sketching UI: from the pose selection, and checked."""

from __future__ import annotations

import bpy
import numpy as np
from bpy_extras import view3d_utils

from ...stc_core.errors import StcError
from ...stc_core.matching.body_line import body_line_path
from ...stc_core.matching.rig import RestPose
from ..bridge import compat, rig_io
from ..errors import SketchError

__all__ = ["PICK_RADIUS", "body_line_from_selection", "bone_at", "check_body_line"]

#: A click farther than this from every bone on screen (pixels, at UI scale 1) picks none.
PICK_RADIUS = 12.0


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


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    denom = float(ab @ ab)
    t = 0.0 if denom == 0.0 else min(1.0, max(0.0, float((p - a) @ ab) / denom))
    return float(np.linalg.norm(p - (a + t * ab)))


def bone_at(
    context: bpy.types.Context,
    region: bpy.types.Region,
    rv3d: bpy.types.RegionView3D,
    region_xy: tuple[float, float],
    armature: bpy.types.Object | None = None,
) -> tuple[bpy.types.Object, str] | None:
    """The armature and pose bone drawn nearest a click in a 3D view's region, if any is near.

    Each bone is its segment from head to tail as posed, projected into *region*;
    the nearest within :data:`PICK_RADIUS` pixels (times the UI scale) wins. Only
    *armature* is searched when given, else every visible armature.
    """
    if armature is not None:
        obs = [armature]
    else:
        obs = [
            ob for ob in context.view_layer.objects if ob.type == "ARMATURE" and ob.visible_get()
        ]
    p = np.asarray(region_xy, dtype=np.float64)
    prefs = context.preferences
    # The system scale (DPI and preference) is 0 until a window has drawn: then the preference.
    radius = PICK_RADIUS * (prefs.system.ui_scale or prefs.view.ui_scale)
    best: tuple[float, bpy.types.Object, str] | None = None
    for ob in obs:
        m = ob.matrix_world
        for pb in ob.pose.bones:
            ends = [
                view3d_utils.location_3d_to_region_2d(region, rv3d, m @ v)
                for v in (pb.head, pb.tail)
            ]
            if ends[0] is None or ends[1] is None:  # behind the view
                continue
            d = _segment_distance(p, np.asarray(ends[0]), np.asarray(ends[1]))
            if d <= radius and (best is None or d < best[0]):
                best = (d, ob, pb.name)
    return None if best is None else (best[1], best[2])
