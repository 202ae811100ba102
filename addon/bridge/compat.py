"""Every Blender 4.5 LTS vs 5.x API difference, in one module.

Everything else in :mod:`space_time_sketch.addon` calls these helpers instead of
testing ``bpy.app.version`` itself. Each difference is probed by feature
(``hasattr``), not by version number, so a point release that back-ports or
removes something still takes the right branch.

Differences handled here (verified on bpy 4.5.4, 5.0.1 and 5.3.0):

=================================  =========================  ==========================
thing                              4.5 LTS                    5.0 and later
=================================  =========================  ==========================
Grease Pencil v3 data collection   ``bpy.data.grease_pencils_v3``  ``bpy.data.grease_pencils``
Grease Pencil v3 data type         ``bpy.types.GreasePencilv3``    ``bpy.types.GreasePencil``
``ChannelbagFCurves.new``          no ``group_name`` argument ``group_name`` accepted
legacy ``Action.fcurves``          present                    removed
bone selection flag                ``Bone.select``            ``PoseBone.select``
``_bpy.ops.call``                  present (also 5.0)         removed in 5.3
=================================  =========================  ==========================

On 4.5 ``bpy.data.grease_pencils`` / ``bpy.types.GreasePencil`` still exist but
are the *legacy* (v2) Grease Pencil, which this project does not support.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import bpy

from ...stc_core.errors import MatchError

__all__ = [
    "GP_OBJECT_TYPE",
    "action_fcurves",
    "bone_select_get",
    "bone_select_set",
    "ensure_channelbag",
    "fcurve_maker",
    "gp_data_collection",
    "gp_data_type",
    "is_gp_data",
    "new_fcurve",
    "save_copy",
]

#: ``Object.type`` of a Grease Pencil v3 object (4.5 legacy GP objects are ``'GPENCIL'``).
GP_OBJECT_TYPE = "GREASEPENCIL"


# -- Grease Pencil v3 ------------------------------------------------------------
def gp_data_collection() -> Any:
    """The ``bpy.data`` collection of Grease Pencil v3 data-blocks.

    Returns
    -------
    bpy_prop_collection
        ``bpy.data.grease_pencils_v3`` on 4.5, ``bpy.data.grease_pencils`` on 5.x.
    """
    # hasattr, not getattr(...) or ...: an empty bpy_prop_collection is falsy.
    if hasattr(bpy.data, "grease_pencils_v3"):
        return bpy.data.grease_pencils_v3
    return bpy.data.grease_pencils


def gp_data_type() -> type:
    """The RNA type of GP v3 data: ``GreasePencilv3`` on 4.5, ``GreasePencil`` on 5.x."""
    if hasattr(bpy.types, "GreasePencilv3"):
        return bpy.types.GreasePencilv3  # type: ignore[no-any-return]
    return bpy.types.GreasePencil  # type: ignore[no-any-return]


def is_gp_data(data: object) -> bool:
    """True if *data* is Grease Pencil v3 data (not legacy GP, not anything else)."""
    return isinstance(data, gp_data_type())


# -- slotted actions --------------------------------------------------------------
def ensure_channelbag(action: bpy.types.Action, slot: bpy.types.ActionSlot) -> Any:
    """The channelbag of *slot* in *action*'s first keyframe strip, created if missing.

    Uses the low-level path (``layers.new`` → ``strips.new('KEYFRAME')`` →
    ``strip.channelbag(slot, ensure=True)``), which exists on 4.5 and 5.x alike;
    ``bpy_extras.anim_utils.action_ensure_channelbag_for_slot`` is 5.x only.
    """
    layer = action.layers.new("Layer") if len(action.layers) == 0 else action.layers[0]
    strips = [s for s in layer.strips if s.type == "KEYFRAME"]
    strip = strips[0] if strips else layer.strips.new(type="KEYFRAME")
    return strip.channelbag(slot, ensure=True)


def fcurve_maker(channelbag: Any) -> Callable[[str, int, str | None], Any]:
    """A function ``(data_path, index, group) -> F-Curve`` creating curves in *channelbag*.

    5.x's ``fcurves.new`` finds or creates the channel group itself
    (``group_name``); 4.5's has no such argument, so there the group is found or
    created through ``channelbag.groups`` and assigned afterwards. The probe is
    made once per channelbag: it costs as much as writing a short curve.
    """
    fcurves = channelbag.fcurves
    if "group_name" in fcurves.bl_rna.functions["new"].parameters:

        def make(data_path: str, index: int, group: str | None) -> Any:
            if group is None:
                return fcurves.new(data_path, index=index)
            return fcurves.new(data_path, index=index, group_name=group)

        return make

    def make_45(data_path: str, index: int, group: str | None) -> Any:
        fc = fcurves.new(data_path, index=index)
        if group is not None:
            grp = channelbag.groups.get(group)
            if grp is None:
                grp = channelbag.groups.new(group)
            fc.group = grp
        return fc

    return make_45


def new_fcurve(channelbag: Any, data_path: str, index: int, group: str | None = None) -> Any:
    """Create an F-Curve in *channelbag*, optionally in the channel group *group*.

    One call of :func:`fcurve_maker`; use that directly to create many curves.
    """
    return fcurve_maker(channelbag)(data_path, index, group)


def action_fcurves(action: bpy.types.Action) -> Iterator[Any]:
    """Every F-Curve of *action*: all channelbags of all strips, plus legacy ones on 4.5."""
    for layer in action.layers:
        for strip in layer.strips:
            if strip.type != "KEYFRAME":
                continue
            for cb in strip.channelbags:
                yield from cb.fcurves
    # Legacy (un-slotted) actions only exist on 4.x; 5.x converts them on load.
    legacy = getattr(action, "is_action_legacy", False)
    if legacy and hasattr(action, "fcurves"):
        yield from action.fcurves


# -- bone selection ---------------------------------------------------------------
def _select_owner(ob: bpy.types.Object, bone_name: str) -> Any:
    pb = ob.pose.bones.get(bone_name) if ob.pose is not None else None
    if pb is None:
        raise MatchError(f"armature {ob.name!r}: no bone named {bone_name!r}")
    # 5.x moved the selection flag from Bone to PoseBone.
    if hasattr(pb, "select"):
        return pb
    return pb.bone


def bone_select_get(ob: bpy.types.Object, bone_name: str) -> bool:
    """Whether bone *bone_name* of armature object *ob* is selected (pose mode selection)."""
    return bool(_select_owner(ob, bone_name).select)


def bone_select_set(ob: bpy.types.Object, bone_name: str, value: bool) -> None:
    """Select or deselect bone *bone_name* of armature object *ob*."""
    _select_owner(ob, bone_name).select = bool(value)


# -- saving ------------------------------------------------------------------------
def save_copy(filepath: str) -> None:
    """Save the open file as a copy at *filepath* without evaluating the depsgraph first.

    ``bpy.ops`` updates the view layer before (and after) every operator: with keys
    just written, that evaluates a copy of the whole action, which doubles the memory
    the keys take (0.48 GiB more at 4000 frames × 1795 F-curves) and the file never
    needs it, as a .blend holds the original data only. Up to 5.0 the operator is
    called as ``bpy.ops`` calls it, minus that update; 5.3's ``bpy.ops`` has no such
    entry point, so there the evaluation stays.

    Raises
    ------
    RuntimeError
        As ``bpy.ops.wm.save_as_mainfile`` does, on an error report.
    """
    kwargs = {"filepath": filepath, "check_existing": False, "copy": True}
    try:
        from _bpy import ops as _ops  # lazy: Blender's own module, present only in Blender
    except ImportError:
        _ops = None
    call = getattr(_ops, "call", None)
    if call is None:
        bpy.ops.wm.save_as_mainfile(**kwargs)
        return
    result = call("wm.save_as_mainfile", kwargs)
    if "FINISHED" not in result:
        raise RuntimeError(f"saving {filepath} ended {sorted(result)}")
