"""Add-on preferences; ``bl_idname`` is the package name, whatever Blender calls it."""

from __future__ import annotations


import bpy

# "space_time_sketch" from pip, "bl_ext.user_default.space_time_sketch" as an extension.
PACKAGE = __package__.rpartition(".")[0] if __package__ else "space_time_sketch"


class STC_AddonPreferences(bpy.types.AddonPreferences):
    bl_idname = PACKAGE

    default_fps: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Default FPS",
        description="Frames per second used when a stroke file does not say",
        default=24.0,
        min=1.0,
        max=1000.0,
    )
    line_color: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Line of Action Colour",
        subtype="COLOR",
        size=4,
        min=0.0,
        max=1.0,
        default=(1.0, 0.25, 0.1, 1.0),
    )

    def draw(self, context: bpy.types.Context) -> None:
        col = self.layout.column()
        col.prop(self, "default_fps")
        col.prop(self, "line_color")


CLASSES: tuple[type, ...] = (STC_AddonPreferences,)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)


def unregister() -> None:
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
