"""A sketched shot's keys as one NLA strip that owns the shot's frame range.

Shots on one rig compose: each shot's action is played by a strip spanning
exactly its keys (``REPLACE``, extrapolation ``NOTHING``), on a track of its
own. The rig's active action (the animator's own keys) is left as it is, so
it keeps playing on top of the strips: bones the shots do not key keep their
motion. Writing a shot again rewrites its action in place (same data-block,
F-Curves replaced, see :func:`keys.write_pose_keys`), and every strip that
plays it, wherever the animator moved it on the NLA, is resized to the new
keys, so no action or track piles up and a moved strip keeps following its
shot.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np

from ...stc_core.keys.fitting import Channel
from ..errors import KeyWriteError
from . import compat
from .keys import (
    BINDING_KEY,
    MARKER_KEY,
    _check_channels,
    _check_editable,
    _empty_in_place,
    _only_user,
    _write_channel,
    is_stc_action,
)

__all__ = [
    "remove_shot_strips",
    "shot_action",
    "shot_strips",
    "write_shot_strip",
]


def shot_strips(ob: bpy.types.Object, binding: str) -> list[Any]:
    """Every NLA strip of *ob* that plays the action written for *binding*."""
    ad = ob.animation_data
    if ad is None:
        return []
    return [
        strip
        for track in ad.nla_tracks
        for strip in track.strips
        if is_stc_action(strip.action, binding)
    ]


def shot_action(ob: bpy.types.Object, binding: str) -> bpy.types.Action | None:
    """The action *ob*'s NLA plays for *binding*, or None."""
    strips = shot_strips(ob, binding)
    return strips[0].action if strips else None


def _fit_strip(strip: Any, act: bpy.types.Action) -> None:
    """Make *strip* play all of *act* once, starting at the action's first key."""
    first, last = (float(x) for x in act.frame_range)
    strip.use_sync_length = False
    strip.scale, strip.repeat = 1.0, 1.0
    strip.action_frame_start, strip.action_frame_end = first, last
    # frame_start_ui moves the strip keeping its length (plain frame_start would stretch it).
    strip.frame_start_ui = first


def _overwrite_keys(cb: Any, channels: Sequence[Channel], paths: Sequence[str]) -> bool:
    """Set the keys of *cb*'s F-Curves in place if they are exactly *channels*' curves.

    Every F-Curve must match one linear channel with the same number of keys
    (a re-solve of an unchanged shot layout); then only the key values are set,
    which is several times cheaper than making the curves again. Returns False,
    changing nothing, when the layout differs.
    """
    fcurves = {(fc.data_path, fc.array_index): fc for fc in cb.fcurves}
    if len(fcurves) != len(channels):
        return False
    pairs = []
    for ch, path in zip(channels, paths, strict=True):
        fc = fcurves.get((path, ch.index))
        if fc is None or ch.handle_left is not None or len(fc.keyframe_points) != ch.n_keys:
            return False
        pairs.append((fc, ch))
    for fc, ch in pairs:
        fc.keyframe_points.foreach_set("co", ch.co.astype(np.float32).ravel())
        fc.update()
    return True


def write_shot_strip(
    ob: bpy.types.Object,
    channels: Sequence[Channel],
    *,
    binding: str,
    action_name: str,
    track_name: str,
    blend_type: str = "REPLACE",
) -> bpy.types.Action:
    """Write *channels* into the action of shot *binding* on *ob*, played by its own strip.

    *blend_type* is the strip's NLA blend mode (``"REPLACE"`` or ``"COMBINE"``).

    The first time, a new action and a ``REPLACE`` strip on a new track
    *track_name* (on top of *ob*'s NLA) are made. Afterwards the action is
    rewritten in place and every strip playing it is fitted to the new keys.
    The active action is never touched.

    Raises
    ------
    KeyWriteError
        Bad channels, non-armature or non-editable object, NLA tweak mode, or the
        shot's action is shared with another data-block. Nothing is changed then.
    """
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        name = getattr(ob, "name", repr(ob))
        raise KeyWriteError(f"object {name!r} is not an armature")
    _check_editable(ob, "object")
    _check_channels(ob, channels)
    ad = ob.animation_data
    if ad is not None and ad.use_tweak_mode:
        raise KeyWriteError(f"{ob.name}: the NLA is in tweak mode; leave it first")
    strips = shot_strips(ob, binding)
    act = strips[0].action if strips else None
    if act is not None:
        _check_editable(act, "action")
        if not _only_user(act, ob):
            raise KeyWriteError(
                f"{ob.name}: action {act.name!r} of this shot is also used elsewhere; "
                "make it single-user first"
            )

    if ad is None:
        ad = ob.animation_data_create()
    if act is None:
        act = bpy.data.actions.new(action_name)
        slot = act.slots.new(id_type="OBJECT", name=ob.name)
    else:
        slot = strips[0].action_slot or act.slots.new(id_type="OBJECT", name=ob.name)
    cb = compat.ensure_channelbag(act, slot)
    paths = [f'pose.bones["{bpy.utils.escape_identifier(ch.bone)}"].{ch.prop}' for ch in channels]
    if not _overwrite_keys(cb, channels, paths):
        _empty_in_place(act)
        make = compat.fcurve_maker(compat.ensure_channelbag(act, slot))
        enums: dict[tuple[int, int], Any] = {}
        for ch, path in zip(channels, paths, strict=True):
            _write_channel(make, path, ch.bone, ch, enums)
    act[MARKER_KEY] = 1
    act[BINDING_KEY] = binding

    if not strips:
        track = ad.nla_tracks.new()
        track.name = track_name
        first = float(act.frame_range[0])
        strip = track.strips.new(act.name, int(np.floor(first)), act)
        strip.action_slot = slot
        # The shot owns its frame range and nothing outside it.
        strip.extrapolation = "NOTHING"
        strips = [strip]
    for strip in strips:
        strip.blend_type = blend_type
        _fit_strip(strip, act)

    for name in dict.fromkeys(ch.bone for ch in channels if ch.prop == "rotation_quaternion"):
        pb = ob.pose.bones[name]
        if pb.rotation_mode != "QUATERNION":
            pb.rotation_mode = "QUATERNION"
    return act


def remove_shot_strips(ob: bpy.types.Object, binding: str) -> bool:
    """Remove the strips of shot *binding* from *ob*, tracks left empty, and the unused action.

    Returns True if anything was removed.
    """
    strips = shot_strips(ob, binding)
    if not strips:
        return False
    ad = ob.animation_data
    act = strips[0].action
    for track in list(ad.nla_tracks):
        mine = [st for st in track.strips if is_stc_action(st.action, binding)]
        for st in mine:
            track.strips.remove(st)
        if mine and len(track.strips) == 0:
            ad.nla_tracks.remove(track)
    if act is not None and act.users == 0:
        bpy.data.actions.remove(act)
    return True
