"""Blender UI: the Space-Time Sketch sidebar panel in the 3D view."""

from __future__ import annotations

import bpy

from . import main_panel

CLASSES: tuple[type, ...] = main_panel.CLASSES


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
