"""Blender UI: the Space-Time Sketch sidebar panel in the 3D view."""

from __future__ import annotations

from . import main_panel

CLASSES: tuple[type, ...] = main_panel.CLASSES
