"""Python API for bpy scripts: bake a shot or stroke file onto a live armature.

Examples
--------
In Blender's Python console or a ``bpy`` script::

    import space_time_sketch as stc
    action = stc.bake("dragon_path.json", bpy.data.objects["Dragon"],
                      body_line=("tail.007", "head"), frames=(1, 120))

The same work on files, without opening Blender's UI, is
:func:`space_time_sketch.convert_file` (what ``stc convert`` runs).
"""

from __future__ import annotations

from ...stc_core.solve import BakeSettings, load_shot
from .bake import as_shot, bake, solve, view_for  # noqa: F401  (as_shot, view_for: for scripts)
from .convert import ConvertOptions, convert_file, convert_files

__all__ = [
    "BakeSettings",
    "ConvertOptions",
    "bake",
    "convert_file",
    "convert_files",
    "load_shot",
    "solve",
]
