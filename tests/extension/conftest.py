"""Extension-tier fixtures: a temp user resource dir (and so a temp user extension repo)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

_USER_DIR = Path(tempfile.mkdtemp(prefix="stc-ext-user-"))
os.environ["BLENDER_USER_RESOURCES"] = str(_USER_DIR)

import bpy  # noqa: E402
import pytest  # noqa: E402


def pytest_report_header() -> str:
    return f"bpy {bpy.app.version_string}; BLENDER_USER_RESOURCES={_USER_DIR}"


@pytest.fixture(scope="session")
def user_dir() -> Path:
    return _USER_DIR
