"""Add-on preferences; ``bl_idname`` is the package name, whatever Blender calls it."""

from __future__ import annotations

from typing import Any

import bpy

# "space_time_sketch" from pip, "bl_ext.user_default.space_time_sketch" as an extension:
# the extension's package is this module's, less "addon.sketch".
PACKAGE = __package__.removesuffix(".addon.sketch") if __package__ else "space_time_sketch"

#: Defaults used when the preferences are not available (e.g. not registered).
DEFAULTS: dict[str, Any] = {
    "auto_mode": False,
    "line_color": (1.0, 0.25, 0.1, 1.0),
    "ghost_color": (1.0, 0.6, 0.2, 0.35),
    "curve_color": (0.2, 0.6, 1.0, 0.8),
    "mark_color": (1.0, 1.0, 0.2, 1.0),
    "line_width": 3.0,
}


def _color(name: str, label: str) -> Any:
    return bpy.props.FloatVectorProperty(
        name=label, subtype="COLOR", size=4, min=0.0, max=1.0, default=DEFAULTS[name]
    )


class STC_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    auto_mode: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Auto Mode in New Shots",
        description="New shots pick up each stroke as soon as it is drawn",
        default=DEFAULTS["auto_mode"],
    )
    line_color: _color("line_color", "Line of Action Colour")  # type: ignore[valid-type]
    ghost_color: _color("ghost_color", "Ghost Colour")  # type: ignore[valid-type]
    curve_color: _color("curve_color", "Space-Time Curve Colour")  # type: ignore[valid-type]
    mark_color: _color("mark_color", "Singular Point / Loop Colour")  # type: ignore[valid-type]
    line_width: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Line Width", default=DEFAULTS["line_width"], min=1.0, max=10.0
    )

    def draw(self, context: bpy.types.Context) -> None:
        col = self.layout.column()
        col.prop(self, "auto_mode")
        col.prop(self, "line_color")
        col.prop(self, "ghost_color")
        col.prop(self, "curve_color")
        col.prop(self, "mark_color")
        col.prop(self, "line_width")


def get(name: str) -> Any:
    """A preference value, or its default when the add-on preferences are not there."""
    addon = bpy.context.preferences.addons.get(PACKAGE)
    prefs = getattr(addon, "preferences", None) if addon is not None else None
    if prefs is not None and hasattr(prefs, name):
        value = getattr(prefs, name)
        return tuple(value) if name.endswith("_color") else value
    return DEFAULTS[name]


CLASSES: tuple[type, ...] = (STC_AddonPreferences,)
