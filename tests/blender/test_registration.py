"""Registering from source adds our classes and menu entries; unregistering removes all."""

from __future__ import annotations

from pathlib import Path

import bpy
import pytest


def _ours() -> set[str]:
    return {n for n in dir(bpy.types) if n.startswith(("STC_", "stc_"))}


def _import_menu_draw_count() -> int:
    return len(bpy.types.TOPBAR_MT_file_import._dyn_ui_initialize())


def test_user_config_is_temp(user_dir: Path) -> None:
    config = Path(bpy.utils.user_resource("CONFIG"))
    assert user_dir in config.parents or config == user_dir


def test_register_unregister_leaves_nothing(empty_scene: bpy.types.Scene) -> None:
    import space_time_sketch
    from space_time_sketch.addon.sketch import preferences

    before_types = _ours()
    before_menu = _import_menu_draw_count()
    assert not before_types
    space_time_sketch.register()
    try:
        assert {"STC_OT_import_strokes", "STC_PT_main"} <= _ours()
        assert all(cls.is_registered for cls in preferences.CLASSES)
        assert hasattr(bpy.ops.stc, "import_strokes")
        assert _import_menu_draw_count() == before_menu + 1
    finally:
        space_time_sketch.unregister()
    assert _ours() == before_types
    assert not any(cls.is_registered for cls in preferences.CLASSES)
    assert _import_menu_draw_count() == before_menu


@pytest.mark.parametrize("cycles", [2])
def test_register_twice_in_a_row(empty_scene: bpy.types.Scene, cycles: int) -> None:
    import space_time_sketch

    for _ in range(cycles):
        space_time_sketch.register()
        space_time_sketch.unregister()
    assert not _ours()


def test_lazy_api_names_match_the_api_module() -> None:
    """``space_time_sketch.bake`` & co. resolve lazily; the list must match addon.api."""
    import space_time_sketch
    from space_time_sketch.addon.batch import api

    assert set(space_time_sketch._API_NAMES) == set(api.__all__)
    for name in api.__all__:
        assert getattr(space_time_sketch, name) is getattr(api, name)
