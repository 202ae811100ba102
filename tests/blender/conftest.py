"""Blender-tier fixtures: the PyPI ``bpy`` module with a throw-away user config.

``BLENDER_USER_RESOURCES`` must point at a temp dir *before* ``bpy`` is first
imported, otherwise Blender writes under ``~/.config/blender``.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

_USER_DIR = Path(tempfile.mkdtemp(prefix="stc-blender-user-"))
os.environ["BLENDER_USER_RESOURCES"] = str(_USER_DIR)

import bpy  # noqa: E402
import pytest  # noqa: E402


def pytest_report_header() -> str:
    return f"bpy {bpy.app.version_string}; BLENDER_USER_RESOURCES={_USER_DIR}"


@pytest.fixture
def user_dir() -> Path:
    """The temp dir Blender uses as its user resources for this session."""
    return _USER_DIR


@pytest.fixture
def empty_scene() -> Iterator[bpy.types.Scene]:
    """A fresh empty file for each test."""
    bpy.ops.wm.read_homefile(use_empty=True)
    yield bpy.context.scene
    bpy.ops.wm.read_homefile(use_empty=True)


@pytest.fixture
def registered() -> Iterator[None]:
    """The extension registered from source for one test, then unregistered."""
    import space_time_sketch

    space_time_sketch.register()
    try:
        yield
    finally:
        space_time_sketch.unregister()
