"""Import a stroke file (JSON, InkML, SVG) as a Grease Pencil sketch object."""

from __future__ import annotations

from typing import ClassVar

import bpy
from bpy_extras.io_utils import ImportHelper

from ..addon.bridge import gpencil_io
from ..stc_core.errors import StcError
from ..stc_core.io.readers import read_stroke_file


class STC_OT_import_strokes(bpy.types.Operator, ImportHelper):
    """Import space-time strokes from a file as a Grease Pencil object"""

    bl_idname = "stc.import_strokes"
    bl_label = "Import Space-Time Strokes"
    bl_options: ClassVar[set[str]] = {"REGISTER", "UNDO"}

    filter_glob: bpy.props.StringProperty(  # type: ignore[valid-type]
        default="*.json;*.inkml;*.svg", options={"HIDDEN", "SKIP_SAVE"}
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.mode == "OBJECT" and context.scene is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        # Read and validate everything before creating any data block.
        try:
            sf = read_stroke_file(self.filepath)
        except (StcError, OSError) as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        try:
            ob = gpencil_io.write_stroke_file_object(context.scene, sf)
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Imported {len(sf.strokes)} stroke(s) into '{ob.name}'")
        return {"FINISHED"}
