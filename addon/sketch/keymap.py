"""Keyboard shortcuts for the common sketching actions (3D View, any mode).

=================  ==========================================
Ctrl Alt S         Use Last Stroke as the space-time curve
Ctrl Alt K         Use Last Stroke as a key line (current frame)
Ctrl Alt B         Bake (re-solve the shot, rewrite its keys)
Ctrl Alt T         Place a twist can on the curve under the mouse
=================  ==========================================

The can is placed from the viewport, not from a panel button: an operator run
from the sidebar gets the sidebar's mouse position, not the curve's.

Entries live in the add-on key configuration and are removed on unregister.
"""

from __future__ import annotations

import contextlib
from typing import Any

import bpy

__all__ = ["KEYMAP_ITEMS", "registered_items"]

#: (operator, key, properties) — all with Ctrl+Alt, in the "3D View" keymap.
KEYMAP_ITEMS: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("stc.use_last_stroke", "S", {"role": "stc"}),
    ("stc.use_last_stroke", "K", {"role": "key"}),
    ("stc.bake", "B", {}),
    ("stc.place_can", "T", {}),
)

_items: list[tuple[Any, Any]] = []


def registered_items() -> list[tuple[Any, Any]]:
    """The (keymap, item) pairs this module added (empty when unregistered)."""
    return list(_items)


def register() -> None:
    kc = bpy.context.window_manager.keyconfigs.addon
    if kc is None:  # no add-on key configuration (some headless set-ups)
        return
    km = kc.keymaps.new(name="3D View", space_type="VIEW_3D")
    for idname, key, props in KEYMAP_ITEMS:
        kmi = km.keymap_items.new(idname, key, "PRESS", ctrl=True, alt=True)
        for name, value in props.items():
            setattr(kmi.properties, name, value)
        _items.append((km, kmi))


def unregister() -> None:
    while _items:
        km, kmi = _items.pop()
        # The key configuration may already be freed (Blender is quitting).
        with contextlib.suppress(ReferenceError, RuntimeError):
            km.keymap_items.remove(kmi)
