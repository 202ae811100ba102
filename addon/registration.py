"""Registration of the whole extension, in one order (Rigify's, as the VRM add-on lays it out).

:data:`CLASSES` lists every class Blender must know, in dependency order:
preferences, the property groups (a pointer property needs its group first),
operators, then panels and lists (they draw the operators). :func:`register` adds
them, then what hangs on Blender types (``Scene.stc``, whose motion edits re-solve
through :func:`.sketch.solving.on_motion_change`; the File > Import entry),
then the application handlers, the viewport draw handler and the key map (whose
items name the operators). :func:`unregister` is the exact reverse.
"""

from __future__ import annotations

import bpy

from .. import operators, panels
from .sketch import handlers, keymap, overlay, preferences, properties, solving

CLASSES: tuple[type, ...] = (
    *preferences.CLASSES,
    *properties.CLASSES,
    *operators.CLASSES,
    *panels.CLASSES,
)


def register() -> None:
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    properties.attach(solving.on_motion_change)
    operators.add_menu_entries()
    handlers.register()
    overlay.register()
    keymap.register()


def unregister() -> None:
    keymap.unregister()
    overlay.unregister()
    handlers.unregister()
    operators.remove_menu_entries()
    properties.detach()
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
