"""Blender operators: thin — gather data, call ``stc_core``, write results."""

from __future__ import annotations

import bpy

from . import import_strokes, pick_body_line, sketch

CLASSES: tuple[type, ...] = (
    import_strokes.STC_OT_import_strokes,
    *sketch.CLASSES,
    *pick_body_line.CLASSES,
)


def _menu_import(self: bpy.types.Menu, context: bpy.types.Context) -> None:
    self.layout.operator(import_strokes.STC_OT_import_strokes.bl_idname, text="Space-Time Strokes")


def add_menu_entries() -> None:
    bpy.types.TOPBAR_MT_file_import.append(_menu_import)


def remove_menu_entries() -> None:
    bpy.types.TOPBAR_MT_file_import.remove(_menu_import)
