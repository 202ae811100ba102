"""Key lines as timeline markers: one marker per key line, at its frame; dragging it moves the key.

A marker is named as the animator counts key lines, ``"<shot> key line <n>"``
(the n-th key line of the shot; renumbered when one is removed).
:func:`place_markers` puts the markers of a shot where its key lines are,
adding and removing as needed;
:func:`follow_markers` reads them back: a marker the animator dragged sets its
key line's frame, which re-solves the shot as any frame edit does.
"""

from __future__ import annotations

import bpy

from .properties import STC_Shot, STC_StrokeRef

__all__ = ["follow_markers", "marker_name", "markers_moved", "place_markers"]

#: The timed roles shown as markers: key lines (the ones an animator retimes by dragging).
MARKED_ROLES = ("key",)


def marker_name(shot: STC_Shot, ref: STC_StrokeRef) -> str:
    """The marker name of key line *ref* of *shot*: by its order among the shot's key lines."""
    keys = [r.uid for r in shot.strokes if r.role == ref.role]
    n = keys.index(ref.uid) + 1 if ref.uid in keys else len(keys) + 1
    return f"{_prefix(shot)}{n}"


def _prefix(shot: STC_Shot) -> str:
    return f"{shot.name} key line "


def _ours(scene: bpy.types.Scene, shot: STC_Shot) -> dict[str, bpy.types.TimelineMarker]:
    prefix = _prefix(shot)
    return {
        m.name: m
        for m in scene.timeline_markers
        if m.name.startswith(prefix) and m.name[len(prefix) :].isdigit()
    }


def place_markers(scene: bpy.types.Scene, shot: STC_Shot) -> None:
    """Markers at the frames of *shot*'s key lines: added, moved or removed to match."""
    want = {marker_name(shot, r): r.frame for r in shot.strokes if r.role in MARKED_ROLES}
    have = _ours(scene, shot)
    for name, marker in have.items():
        if name not in want:
            scene.timeline_markers.remove(marker)
    for name, frame in want.items():
        marker = have.get(name)
        if marker is None:
            scene.timeline_markers.new(name, frame=frame)
        elif marker.frame != frame:
            marker.frame = frame


def markers_moved(scene: bpy.types.Scene) -> bool:
    """True if a key line's marker is not at the key line's frame (the animator dragged it)."""
    if not hasattr(scene, "stc"):
        return False
    for shot in scene.stc.shots:
        have = _ours(scene, shot)
        for ref in shot.strokes:
            marker = have.get(marker_name(shot, ref))
            if ref.role in MARKED_ROLES and marker is not None and marker.frame != ref.frame:
                return True
    return False


def follow_markers(scene: bpy.types.Scene) -> int:
    """Move each key line to its marker's frame where the animator dragged one.

    A marker dragged outside its shot is put back (a key outside the shot's
    frames cannot be solved). Returns how many key lines moved.
    """
    if not hasattr(scene, "stc"):
        return 0
    moved = 0
    for shot in scene.stc.shots:
        have = _ours(scene, shot)
        for ref in shot.strokes:
            marker = have.get(marker_name(shot, ref))
            if ref.role not in MARKED_ROLES or marker is None or marker.frame == ref.frame:
                continue
            if shot.frame_start <= marker.frame <= shot.frame_end:
                ref.frame = marker.frame  # its update callback re-solves the shot
                moved += 1
            else:
                marker.frame = ref.frame
    return moved
