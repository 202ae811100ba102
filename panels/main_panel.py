"""The N-panel tab "Space-Time"."""

from __future__ import annotations

import bpy


class STC_PT_main(bpy.types.Panel):
    bl_label = "Space-Time Sketch"
    bl_idname = "STC_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Space-Time"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        layout.operator("stc.import_strokes", icon="IMPORT")
