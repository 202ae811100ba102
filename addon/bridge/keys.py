"""The one key writer: F-Curve keys for pose channels, in bulk, into an action or an NLA strip.

What is written
---------------
:func:`write_pose_keys` writes :class:`...stc_core.keys.fitting.Channel` keys:
linear keys on every frame, or sparse Bézier keys with ``ALIGNED`` handles
(ordinary keys in the graph editor). :func:`write_pose_action` is the same for
per-frame arrays. Each curve is ``keyframe_points.add(n)`` + one
``foreach_set`` per key property + ``fc.update()``: ``add`` makes Bézier keys
whatever the user's keyframe preference says, so linear keys get their
``interpolation`` set, as a ``uint8`` array (``BezTriple.ipo`` is a char, which
takes Blender's raw-copy path).

Where it goes
-------------
``output="action"`` (default): the rig's active action. ``"nla-replace"`` /
``"nla-combine"``: a new action played as the only strip of the NLA track
``"STC: <binding>"`` with that blend mode; the active action is left as is.

Safety of the user's animation
------------------------------
The action the rig already plays is never modified or lost:

* If it is *not* ours (no ``stc_generated`` marker, or another binding id), it
  gets ``use_fake_user = True`` and is pushed, with its slot, onto a **muted**
  NLA track named ``"STC: previous <action name>"``. Muted so it does not blend
  under the new keys (bones we do not key would otherwise still move); kept on
  the NLA so the user finds it right where Blender shows animation, and can
  un-mute or re-assign it. The linked action of a library-override rig stays in
  its library (no fake user needed) and is kept on the track the same way.
* If it *is* ours with the same binding id and no other data-block uses it,
  writing again replaces its keys in place (same data-block, same slot), so
  re-baking does not pile up actions. A shared one is kept like a foreign one.
* A linked (library) or otherwise non-editable object or action, or a system
  library override, raises :class:`KeyWriteError` before anything is touched.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ...stc_core.keys import KEY_OUTPUTS
from ...stc_core.keys.fitting import CHANNEL_PROPS, Channel, every_frame_channels
from ..errors import KeyWriteError
from . import compat

__all__ = [
    "BINDING_KEY",
    "MARKER_KEY",
    "NLA_TRACK_PREFIX",
    "OUTPUTS",
    "PREVIOUS_TRACK_PREFIX",
    "KeyWriteError",
    "is_stc_action",
    "write_pose_action",
    "write_pose_keys",
]

#: Custom property marking an action written by this module.
MARKER_KEY = "stc_generated"
#: Custom property holding the binding id the action was written for.
BINDING_KEY = "stc_binding"
#: Name prefix of the muted NLA track that keeps the rig's previous action.
PREVIOUS_TRACK_PREFIX = "STC: previous "

#: Name prefix of the NLA track an ``nla-*`` output plays its strip on (then the binding).
NLA_TRACK_PREFIX = "STC: "
#: Where keys go: the active action, or a strip on its own NLA track (Replace / Combine).
OUTPUTS = KEY_OUTPUTS
_BLEND_TYPES = {"nla-replace": "REPLACE", "nla-combine": "COMBINE"}

_KEY_PROPS = bpy.types.Keyframe.bl_rna.properties
_LINEAR = _KEY_PROPS["interpolation"].enum_items["LINEAR"].value
_ALIGNED = _KEY_PROPS["handle_left_type"].enum_items["ALIGNED"].value


def is_stc_action(action: bpy.types.Action | None, binding: str | None = None) -> bool:
    """True if *action* was written by :func:`write_pose_action` (for *binding*, if given)."""
    if action is None or action.get(MARKER_KEY) != 1:
        return False
    return binding is None or action.get(BINDING_KEY) == binding


def _check_editable(id_block: Any, what: str) -> None:
    override = getattr(id_block, "override_library", None)
    if id_block.library is None and override is not None and override.is_system_override:
        raise KeyWriteError(
            f"{what} {id_block.name!r} is a system library override, not editable "
            "(make it editable: Outliner > right-click > Library Override > Make Editable)"
        )
    if id_block.library is not None or not id_block.is_editable:
        lib = id_block.library.filepath if id_block.library is not None else "not editable"
        raise KeyWriteError(f"{what} {id_block.name!r} is linked or not editable ({lib})")


def _from_library_override(ob: bpy.types.Object, action: bpy.types.Action) -> bool:
    """True if *action* is the linked action a library-override *ob* plays from its library."""
    return getattr(ob, "override_library", None) is not None and action.library is not None


def _validate_arrays(
    ob_name: str,
    n_bones: int,
    frames: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None,
    locations: ArrayLike | None = None,
) -> tuple[
    NDArray[np.float64],
    NDArray[np.float64],
    NDArray[np.float64] | None,
    NDArray[np.float64] | None,
]:
    try:
        f = np.asarray(frames, dtype=np.float64)
        r = np.asarray(rotations, dtype=np.float64)
        s = None if scales is None else np.asarray(scales, dtype=np.float64)
        loc = None if locations is None else np.asarray(locations, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KeyWriteError(f"{ob_name}: keys are not numbers ({exc})") from None
    if f.ndim != 1 or f.shape[0] == 0:
        raise KeyWriteError(f"{ob_name}: frames must be a non-empty (F,) array, got {f.shape}")
    n_f = f.shape[0]
    if r.shape != (n_f, n_bones, 4):
        raise KeyWriteError(
            f"{ob_name}: rotations must have shape (F, B, 4) = {(n_f, n_bones, 4)}, got {r.shape}"
        )
    if s is not None and s.shape != (n_f, n_bones, 3):
        raise KeyWriteError(
            f"{ob_name}: scales must have shape (F, B, 3) = {(n_f, n_bones, 3)}, got {s.shape}"
        )
    if loc is not None and loc.shape != (n_f, n_bones, 3):
        raise KeyWriteError(
            f"{ob_name}: locations must have shape (F, B, 3) = {(n_f, n_bones, 3)}, got {loc.shape}"
        )
    for label, arr in (("frames", f), ("rotations", r), ("scales", s), ("locations", loc)):
        if arr is not None and not np.all(np.isfinite(arr)):
            bad_rows = (~np.isfinite(arr.reshape(n_f, -1))).any(axis=1)
            bad = int(np.flatnonzero(bad_rows)[0])
            raise KeyWriteError(f"{ob_name}: {label}: non-finite value at frame index {bad}")
    if np.any(np.diff(f) <= 0):
        i = int(np.flatnonzero(np.diff(f) <= 0)[0]) + 1
        raise KeyWriteError(
            f"{ob_name}: frames must increase strictly (index {i}: {f[i - 1]} -> {f[i]})"
        )
    return f, r, s, loc


def _write_channel(
    make: Any, path: str, group: str, ch: Channel, enums: dict[tuple[int, int], Any]
) -> None:
    """One F-Curve in bulk: ``add(n)``, then one ``foreach_set`` per key property.

    ``add`` makes Bézier keys whatever the keyframe preference says, so linear keys
    need their interpolation set; *enums* caches the (value, n) enum arrays.
    """
    fc = make(path, ch.index, group)
    n = ch.n_keys
    kp = fc.keyframe_points
    kp.add(n)
    kp.foreach_set("co", np.asarray(ch.co, dtype=np.float32).reshape(-1))
    if ch.handle_left is not None and ch.handle_right is not None:
        # add() makes BEZIER keys; only the handles and their type are set.
        kp.foreach_set("handle_left", np.asarray(ch.handle_left, dtype=np.float32).reshape(-1))
        kp.foreach_set("handle_right", np.asarray(ch.handle_right, dtype=np.float32).reshape(-1))
        aligned = enums.get((_ALIGNED, n))
        if aligned is None:
            aligned = enums[(_ALIGNED, n)] = np.full(n, _ALIGNED, dtype=np.uint8)
        kp.foreach_set("handle_left_type", aligned)
        kp.foreach_set("handle_right_type", aligned)
    else:
        linear = enums.get((_LINEAR, n))
        if linear is None:
            linear = enums[(_LINEAR, n)] = np.full(n, _LINEAR, dtype=np.uint8)
        kp.foreach_set("interpolation", linear)
    fc.update()


def _only_user(action: bpy.types.Action | None, ob: bpy.types.Object) -> bool:
    """True if no data-block other than *ob* uses *action* (fake users do not count)."""
    if action is None:
        return False
    users = bpy.data.user_map(subset={action}).get(action, set())
    return all(u == ob for u in users)


def _keep_previous(ob: bpy.types.Object, action: bpy.types.Action, slot: Any) -> None:
    """Keep *action* safe: fake user plus a muted NLA track playing it with its slot."""
    ad = ob.animation_data
    if action.library is None:
        # A linked action lives in its library file and cannot be lost here.
        action.use_fake_user = True
    track = ad.nla_tracks.new()
    track.name = f"{PREVIOUS_TRACK_PREFIX}{action.name}"
    first = float(action.frame_range[0])
    strip = track.strips.new(action.name, int(np.floor(first)), action)
    if strip.frame_start != first:
        # strips.new only takes whole frames; move the strip so it plays at the action's times.
        strip.frame_start_ui = first
    if slot is not None:
        strip.action_slot = slot
    track.mute = True


def _empty_in_place(act: bpy.types.Action) -> None:
    """Remove every F-Curve and channel group of *act*, keeping its layers, strips and slots.

    Removing a layer does not free its key data (it stays in the saved file), so
    replacing keys by dropping layers grows the action with every rewrite;
    ``fcurves.remove`` frees the curves.
    """
    for layer in act.layers:
        for strip in layer.strips:
            if strip.type != "KEYFRAME":
                continue
            for cb in strip.channelbags:
                fcurves = cb.fcurves
                for fc in list(fcurves):
                    fcurves.remove(fc)
                for grp in list(cb.groups):
                    cb.groups.remove(grp)


def _check_channels(ob: bpy.types.Object, channels: Sequence[Channel]) -> None:
    """Raise :class:`KeyWriteError` naming the first channel that cannot be keyed.

    Valid channels (every re-solve) pass one check over all their keys at once;
    only a failing set is walked channel by channel, for the message.
    """
    if not channels:
        raise KeyWriteError(f"{ob.name}: no channels to key")
    if not _channels_ok(ob, channels):
        _name_bad_channel(ob, channels)
        # Both checks test the same conditions; this is only reached if they disagree.
        raise KeyWriteError(f"{ob.name}: the channels cannot be keyed")


def _channels_ok(ob: bpy.types.Object, channels: Sequence[Channel]) -> bool:
    """True if every channel can be keyed: the checks of :func:`_name_bad_channel`, batched."""
    bones = set(ob.pose.bones.keys())
    seen = {(ch.bone, ch.prop, ch.index) for ch in channels}
    if len(seen) != len(channels):
        return False
    arrays: list[NDArray[Any]] = []
    for ch in channels:
        if ch.bone not in bones or ch.prop not in CHANNEL_PROPS:
            return False
        if not 0 <= ch.index < CHANNEL_PROPS[ch.prop]:
            return False
        n = ch.n_keys
        for arr in (ch.co,) if ch.handle_left is None else (ch.co, ch.handle_left, ch.handle_right):
            if arr is None or arr.ndim != 2 or arr.shape != (n, 2) or n == 0:
                return False
            arrays.append(arr)
    if not np.all(np.isfinite(np.concatenate(arrays))):
        return False
    # Frames increase within each channel: every step but those across two channels.
    frames = np.concatenate([ch.co[:, 0] for ch in channels])
    step = np.diff(frames)
    across = np.cumsum([ch.n_keys for ch in channels])[:-1] - 1
    step[across] = 1.0
    return bool(np.all(step > 0))


def _name_bad_channel(ob: bpy.types.Object, channels: Sequence[Channel]) -> None:
    """Raise :class:`KeyWriteError` for the first channel that cannot be keyed, if any."""
    seen: set[tuple[str, str, int]] = set()
    bones = set(ob.pose.bones.keys())  # one RNA walk, not a lookup per channel
    for ch in channels:
        where = f"{ob.name}: bone {ch.bone!r} {ch.prop}[{ch.index}]"
        if ch.bone not in bones:
            raise KeyWriteError(f"{ob.name}: no pose bone named {ch.bone!r}")
        if ch.prop not in CHANNEL_PROPS or not 0 <= ch.index < CHANNEL_PROPS[ch.prop]:
            raise KeyWriteError(f"{where}: not a keyable pose channel")
        if (ch.bone, ch.prop, ch.index) in seen:
            raise KeyWriteError(f"{where}: keyed twice")
        seen.add((ch.bone, ch.prop, ch.index))
        arrays = [ch.co] + ([] if ch.handle_left is None else [ch.handle_left, ch.handle_right])
        for arr in arrays:
            if arr is None or arr.ndim != 2 or arr.shape != (ch.n_keys, 2) or ch.n_keys == 0:
                raise KeyWriteError(f"{where}: keys must be a non-empty (n, 2) array")
            if not np.all(np.isfinite(arr)):
                raise KeyWriteError(f"{where}: non-finite key or handle")
        if np.any(np.diff(ch.co[:, 0]) <= 0):
            raise KeyWriteError(f"{where}: key frames must increase strictly")


def _reusable_nla_track(ob: bpy.types.Object, binding: str) -> Any:
    """Our NLA track for *binding* if every strip on it plays our action used by *ob* alone."""
    track = ob.animation_data.nla_tracks.get(f"{NLA_TRACK_PREFIX}{binding}")
    if track is None:
        return None
    strips = list(track.strips)
    if all(is_stc_action(st.action, binding) and _only_user(st.action, ob) for st in strips):
        return track
    return None


def _place_strip(
    ob: bpy.types.Object, act: bpy.types.Action, slot: Any, binding: str, output: str
) -> None:
    """Play *act* as the only strip of our NLA track for *binding* (replacing our old strip)."""
    ad = ob.animation_data
    track = _reusable_nla_track(ob, binding)
    if track is None:
        track = ad.nla_tracks.new()
        track.name = f"{NLA_TRACK_PREFIX}{binding}"
    for old in list(track.strips):
        old_action = old.action
        track.strips.remove(old)
        if old_action is not None and old_action.users == 0:
            bpy.data.actions.remove(old_action)
    first = float(act.frame_range[0])
    strip = track.strips.new(act.name, int(np.floor(first)), act)
    if strip.frame_start != first:
        strip.frame_start_ui = first
    strip.action_slot = slot
    strip.blend_type = _BLEND_TYPES[output]


def write_pose_keys(
    ob: bpy.types.Object,
    channels: Sequence[Channel],
    *,
    action_name: str = "STC",
    binding: str = "stc",
    replace: bool | None = None,
    output: str = "action",
) -> bpy.types.Action:
    """Write F-Curve keys (linear every-frame or Bézier sparse) into an action for *ob*.

    Parameters
    ----------
    ob : bpy.types.Object
        An editable armature object (a library override made editable counts).
    channels : sequence of Channel
        One per F-Curve (:mod:`...stc_core.keys.fitting`); Bézier channels get
        ``ALIGNED`` handles, the others ``LINEAR`` keys.
    action_name, binding, replace
        As for :func:`write_pose_action`; *replace* applies to ``output="action"``.
    output : str
        ``"action"``: the object's active action (see module docs). ``"nla-replace"``
        or ``"nla-combine"``: a new action played as the one strip of the NLA track
        ``"STC: <binding>"`` with that blend mode; the active action is left as is,
        and our previous strip on that track is replaced.

    Returns
    -------
    bpy.types.Action
        The action holding the keys.

    Raises
    ------
    KeyWriteError
        Bad channels, non-armature or non-editable object or action, NLA tweak
        mode, unknown *output*. Nothing is changed when it is raised.
    """
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        name = getattr(ob, "name", repr(ob))
        raise KeyWriteError(f"object {name!r} is not an armature")
    _check_editable(ob, "object")
    if output not in OUTPUTS:
        raise KeyWriteError(f"{ob.name}: unknown output {output!r} (choose from {OUTPUTS})")
    _check_channels(ob, channels)
    return _write_keys(ob, channels, action_name, binding, replace, output)


def _write_keys(
    ob: bpy.types.Object,
    channels: Sequence[Channel],
    action_name: str,
    binding: str,
    replace: bool | None,
    output: str,
) -> bpy.types.Action:
    """:func:`write_pose_keys` once *ob* and *channels* are known to be valid."""
    if output not in OUTPUTS:
        raise KeyWriteError(f"{ob.name}: unknown output {output!r} (choose from {OUTPUTS})")
    if not isinstance(binding, str) or not binding:
        raise KeyWriteError(f"{ob.name}: binding id must be a non-empty string")
    ad = ob.animation_data
    if ad is not None and ad.use_tweak_mode:
        raise KeyWriteError(f"{ob.name}: the NLA is in tweak mode; leave it first")
    current = ad.action if ad is not None else None
    to_action = output == "action"
    ours = is_stc_action(current, binding)
    if to_action and replace is True and current is not None and not ours:
        raise KeyWriteError(
            f"{ob.name}: action {current.name!r} was not written by Space-Time Sketch for "
            f"binding {binding!r}; refusing to replace it"
        )
    # Rewriting in place would also change every other rig that plays the action.
    do_replace = to_action and ours and replace is not False and _only_user(current, ob)
    if to_action and current is not None and not _from_library_override(ob, current):
        # Kept actions get a fake user, replaced ones are rewritten: both need editing rights.
        _check_editable(current, "action")

    # --- write ---
    if ad is None:
        ad = ob.animation_data_create()
    if do_replace and current is not None:
        act = current
        slot = ad.action_slot
        if slot is None:
            slot = act.slots.new(id_type="OBJECT", name=ob.name)
        _empty_in_place(act)
    else:
        if to_action and current is not None:
            _keep_previous(ob, current, ad.action_slot)
        act = bpy.data.actions.new(action_name)
        slot = act.slots.new(id_type="OBJECT", name=ob.name)
    make = compat.fcurve_maker(compat.ensure_channelbag(act, slot))
    paths: dict[str, str] = {}
    enums: dict[tuple[int, int], Any] = {}
    for ch in channels:
        if ch.bone not in paths:
            paths[ch.bone] = f'pose.bones["{bpy.utils.escape_identifier(ch.bone)}"]'
        _write_channel(make, f"{paths[ch.bone]}.{ch.prop}", ch.bone, ch, enums)
    act[MARKER_KEY] = 1
    act[BINDING_KEY] = binding
    # Assigned once its curves exist: edits to a playing action re-tag the object each time.
    if to_action and ad.action != act:
        ad.action = act
        ad.action_slot = slot
    elif to_action:
        ad.action_slot = slot
    if not to_action:
        _place_strip(ob, act, slot, binding, output)

    # Only bones with rotation keys that are not already quaternion change mode.
    for name in dict.fromkeys(ch.bone for ch in channels if ch.prop == "rotation_quaternion"):
        pb = ob.pose.bones[name]
        if pb.rotation_mode != "QUATERNION":
            pb.rotation_mode = "QUATERNION"
    return act


def write_pose_action(
    ob: bpy.types.Object,
    bone_names: Sequence[str],
    frames: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None = None,
    *,
    locations: ArrayLike | None = None,
    action_name: str = "STC",
    binding: str = "stc",
    replace: bool | None = None,
    scale_only: Collection[str] = (),
    output: str = "action",
) -> bpy.types.Action:
    """Write a linear key on every frame for *bone_names* into an action played by *ob*.

    Parameters
    ----------
    ob : bpy.types.Object
        An editable armature object.
    bone_names : sequence of str
        The B keyed pose bones, unique.
    frames : array_like, shape (F,)
        Strictly increasing frame numbers (sub-frames allowed).
    rotations : array_like, shape (F, B, 4)
        ``rotation_quaternion`` values, w x y z, written as given.
    scales : array_like, shape (F, B, 3), optional
        ``scale`` values; no scale curves when omitted.
    locations : array_like, shape (F, B, 3), optional
        ``location`` values; curves are written only for bones whose location
        is not zero on every frame (the matcher moves just the line's root).
    action_name : str
        Name of a newly created action (Blender may add a ``.001`` suffix).
    binding : str
        Id of what the keys were made for (e.g. a sketch); stored as
        ``action["stc_binding"]``. Only an action with our marker and the same
        binding is ever replaced.
    replace : bool or None
        ``None``: replace the current action in place if it is ours with this
        binding and no other data-block uses it, else keep it (see module docs).
        ``True``: same, but it is an error if the current action exists and is
        not ours with this binding. ``False``: never replace; always keep the
        current action and write a new one.
    scale_only : collection of str
        Bones of *bone_names* keyed on scale alone: children that only
        compensate a stretched parent; their rotation stays free for the animator.
    output : str
        One of :data:`OUTPUTS` (see :func:`write_pose_keys`).

    Returns
    -------
    bpy.types.Action
        The action now assigned to ``ob.animation_data.action`` (with its slot),
        or played by the NLA strip for ``nla-*`` outputs.

    Raises
    ------
    KeyWriteError
        Bad arrays, unknown or repeated bones, non-armature or linked/non-editable
        object or action, NLA tweak mode. Nothing is changed when it is raised.
    """
    if ob is None or getattr(ob, "type", None) != "ARMATURE":
        name = getattr(ob, "name", repr(ob))
        raise KeyWriteError(f"object {name!r} is not an armature")
    _check_editable(ob, "object")
    names = list(bone_names)
    if not names:
        raise KeyWriteError(f"{ob.name}: no bones to key")
    if len(set(names)) != len(names):
        dup = next(n for n in names if names.count(n) > 1)
        raise KeyWriteError(f"{ob.name}: bone {dup!r} listed twice")
    missing = [n for n in names if ob.pose.bones.get(n) is None]
    if missing:
        raise KeyWriteError(f"{ob.name}: no pose bone named {missing[0]!r}")
    f, r, s, loc = _validate_arrays(ob.name, len(names), frames, rotations, scales, locations)
    channels = every_frame_channels(names, f, r, s, loc, scale_only=scale_only)
    # Channels made from validated arrays of existing bones need no second check.
    return _write_keys(ob, channels, action_name, binding, replace, output)
