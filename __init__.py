"""Space-Time Sketch: one pen stroke becomes a coordinated character animation.

The package is both a Blender extension (``register``/``unregister``) and a
plain Python package (``pip install .``). Nothing here imports ``bpy`` at import
time, so ``space_time_sketch.stc_core`` works in any Python.
"""

from __future__ import annotations

from typing import Any

__all__ = ["register", "unregister"]

# The bpy-facing Python API (see addon/api.py), loaded on first use only.
_API_NAMES: tuple[str, ...] = (
    "BakeSettings",
    "ConvertOptions",
    "DynamicsLayer",
    "bake",
    "convert_file",
    "convert_files",
    "load_shot",
    "solve",
)


def register() -> None:
    """Register the Blender extension (see :mod:`.addon.registration`)."""
    from .addon import registration  # lazy: imports bpy

    registration.register()


def unregister() -> None:
    """Unregister the Blender extension in exact reverse order."""
    from .addon import registration  # lazy: imports bpy

    registration.unregister()


def __getattr__(name: str) -> Any:
    if name in _API_NAMES:
        from .addon.batch import api  # lazy: imports bpy

        return getattr(api, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
