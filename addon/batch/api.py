"""Python API for bpy scripts: bake a shot or stroke file onto a live armature.

Examples
--------
In Blender's Python console or a ``bpy`` script::

    import space_time_sketch as stc
    action = stc.bake("dragon_path.json", bpy.data.objects["Dragon"],
                      body_line=("tail.007", "head"), frames=(1, 120))

With follow-through (a dynamics layer on top of the shot's stack: the line
lags, overshoots and settles like a damped spring, 1.5 Hz, damping ratio 0.2,
a tip three times looser than the root), as ``stc convert --dynamics 1.5:0.2:3``::

    action = stc.bake("dragon_path.json", bpy.data.objects["Dragon"],
                      body_line=("tail.007", "head"), dynamics=(1.5, 0.2, 3.0))
    # or a layer of any body line, or one already in a shot file:
    action = stc.bake(shot, rig, ("tail.007", "head"),
                      dynamics=stc.DynamicsLayer(frequency=1.5, damping=0.2, falloff=3.0))
    opts = stc.ConvertOptions(rig=Path("rig.blend"), line=("tail.007", "head"),
                              dynamics=(1.5, 0.2, 3.0))

It simulates in seconds: the scene's frame rate (``fps=`` to choose another).
The same work on files, without opening Blender's UI, is
:func:`space_time_sketch.convert_file` (what ``stc convert`` runs).
"""

from __future__ import annotations

from ...stc_core.shot.dynamics import DynamicsLayer
from ...stc_core.solve import BakeSettings, load_shot
from .bake import as_shot, bake, solve, view_for  # noqa: F401  (as_shot, view_for: for scripts)
from .convert import ConvertOptions, convert_file, convert_files

__all__ = [
    "BakeSettings",
    "ConvertOptions",
    "DynamicsLayer",
    "bake",
    "convert_file",
    "convert_files",
    "load_shot",
    "solve",
]
