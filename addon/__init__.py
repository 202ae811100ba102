"""Blender side of Space-Time Sketch: registration, preferences, bpy I/O and the CLI.

Nothing is imported from ``bpy`` at module import time, so ``stc inspect`` and
the pure core work without Blender. ``register`` follows Rigify's order:
submodules (each registering its own classes), then the properties attached to
Blender types, then handlers, the draw handler and the key map; ``unregister``
is its exact reverse.
"""

from __future__ import annotations

from types import ModuleType

_registered: list[ModuleType] = []


def _modules() -> tuple[ModuleType, ...]:
    from .. import operators, panels
    from .sketch import handlers, keymap, overlay, preferences, properties

    # Key map items need their operators; handlers and overlay need Scene.stc.
    return (preferences, properties, operators, panels, handlers, overlay, keymap)


def register() -> None:
    for module in _modules():
        module.register()
        _registered.append(module)


def unregister() -> None:
    while _registered:
        _registered.pop().unregister()
