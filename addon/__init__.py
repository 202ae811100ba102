"""Blender side of Space-Time Sketch: registration, preferences, bpy I/O and the CLI.

Nothing is imported from ``bpy`` at module import time, so ``stc inspect`` and
the pure core work without Blender. ``register`` follows Rigify's order:
submodules, then their classes, then properties; ``unregister`` is its exact
reverse.
"""

from __future__ import annotations

from types import ModuleType

_registered: list[ModuleType] = []


def _modules() -> tuple[ModuleType, ...]:
    from .. import operators, panels
    from . import preferences

    return (preferences, operators, panels)


def register() -> None:
    for module in _modules():
        module.register()
        _registered.append(module)


def unregister() -> None:
    while _registered:
        _registered.pop().unregister()
