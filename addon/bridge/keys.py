"""The one key writer: per-bone rotation/scale curves into a new slotted action, in bulk.

Safety of the user's animation
------------------------------
The action the rig already plays is never modified or lost:

* If it is *not* ours (no ``stc_generated`` marker, or another binding id), it
  gets ``use_fake_user = True`` and is pushed, with its slot, onto a **muted**
  NLA track named ``"STC: previous <action name>"``. Muted so it does not blend
  under the new keys (bones we do not key would otherwise still move); kept on
  the NLA so the user finds it right where Blender shows animation, and can
  un-mute or re-assign it.
* If it *is* ours with the same binding id and no other data-block uses it,
  writing again replaces its keys in place (same data-block, same slot), so
  re-baking does not pile up actions. A shared one is kept like a foreign one.
* A linked (library) or otherwise non-editable object or action raises
  :class:`KeyWriteError` before anything is touched.

Keys are written with ``keyframe_points.add(n)`` + ``foreach_set('co', ...)`` +
``foreach_set('interpolation', LINEAR)`` + ``fc.update()``: hundreds of times
faster than ``keyframe_insert``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import bpy
import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import KeyWriteError
from . import compat

__all__ = [
    "BINDING_KEY",
    "MARKER_KEY",
    "PREVIOUS_TRACK_PREFIX",
    "KeyWriteError",
    "is_stc_action",
    "write_pose_action",
]

#: Custom property marking an action written by this module.
MARKER_KEY = "stc_generated"
#: Custom property holding the binding id the action was written for.
BINDING_KEY = "stc_binding"
#: Name prefix of the muted NLA track that keeps the rig's previous action.
PREVIOUS_TRACK_PREFIX = "STC: previous "

_LINEAR = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value


def is_stc_action(action: bpy.types.Action | None, binding: str | None = None) -> bool:
    """True if *action* was written by :func:`write_pose_action` (for *binding*, if given)."""
    if action is None or action.get(MARKER_KEY) != 1:
        return False
    return binding is None or action.get(BINDING_KEY) == binding


def _check_editable(id_block: Any, what: str) -> None:
    if id_block.library is not None or not id_block.is_editable:
        lib = id_block.library.filepath if id_block.library is not None else "not editable"
        raise KeyWriteError(f"{what} {id_block.name!r} is linked or not editable ({lib})")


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


def _write_curve(cb: Any, path: str, index: int, group: str, frames: Any, values: Any) -> None:
    fc = compat.new_fcurve(cb, path, index, group)
    n = frames.shape[0]
    co = np.empty((n, 2), dtype=np.float32)
    co[:, 0] = frames
    co[:, 1] = values
    kp = fc.keyframe_points
    kp.add(n)
    kp.foreach_set("co", co.ravel())
    kp.foreach_set("interpolation", np.full(n, _LINEAR, dtype=np.int32))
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
) -> bpy.types.Action:
    """Write quaternion (and scale) keys for *bone_names* into an action played by *ob*.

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

    Returns
    -------
    bpy.types.Action
        The action now assigned to ``ob.animation_data.action`` (with its slot).

    Raises
    ------
    KeyWriteError
        Bad arrays, unknown or repeated bones, non-armature or linked/non-editable
        object or action, NLA tweak mode. Nothing is changed when it is raised.
    """
    # --- validate everything before touching any data ---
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
    if not isinstance(binding, str) or not binding:
        raise KeyWriteError(f"{ob.name}: binding id must be a non-empty string")
    f, r, s, loc = _validate_arrays(ob.name, len(names), frames, rotations, scales, locations)

    ad = ob.animation_data
    if ad is not None and ad.use_tweak_mode:
        raise KeyWriteError(f"{ob.name}: the NLA is in tweak mode; leave it first")
    current = ad.action if ad is not None else None
    ours = is_stc_action(current, binding)
    if replace is True and current is not None and not ours:
        raise KeyWriteError(
            f"{ob.name}: action {current.name!r} was not written by Space-Time Sketch for "
            f"binding {binding!r}; refusing to replace it"
        )
    # Rewriting in place would also change every other rig that plays the action.
    do_replace = ours and replace is not False and _only_user(current, ob)
    if current is not None:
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
        for layer in list(act.layers):
            act.layers.remove(layer)
    else:
        if current is not None:
            _keep_previous(ob, current, ad.action_slot)
        act = bpy.data.actions.new(action_name)
        slot = act.slots.new(id_type="OBJECT", name=ob.name)
    ad.action = act
    ad.action_slot = slot

    cb = compat.ensure_channelbag(act, slot)
    for b, name in enumerate(names):
        pb_path = f'pose.bones["{bpy.utils.escape_identifier(name)}"]'
        for i in range(4):
            _write_curve(cb, f"{pb_path}.rotation_quaternion", i, name, f, r[:, b, i])
        if s is not None:
            for i in range(3):
                _write_curve(cb, f"{pb_path}.scale", i, name, f, s[:, b, i])
        if loc is not None and np.any(loc[:, b] != 0.0):
            for i in range(3):
                _write_curve(cb, f"{pb_path}.location", i, name, f, loc[:, b, i])
    act[MARKER_KEY] = 1
    act[BINDING_KEY] = binding

    # Only bones that are keyed and not already quaternion change mode.
    for name in names:
        pb = ob.pose.bones[name]
        if pb.rotation_mode != "QUATERNION":
            pb.rotation_mode = "QUATERNION"
    return act
