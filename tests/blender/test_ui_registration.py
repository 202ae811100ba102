"""Registering the UI adds types, a scene property, handlers, a draw handler and key map items;
unregistering removes every one of them."""

from __future__ import annotations

import bpy
import pytest


def _our_types() -> set[str]:
    return {n for n in dir(bpy.types) if n.startswith(("STC_", "stc_"))}


def _our_handlers() -> list[tuple[str, str]]:
    found = []
    for name in ("depsgraph_update_post", "load_post", "undo_post", "redo_post"):
        for fn in getattr(bpy.app.handlers, name):
            if getattr(fn, "__module__", "").startswith("space_time_sketch"):
                found.append((name, fn.__name__))
    return found


def _our_keymap_items() -> list[str]:
    kc = bpy.context.window_manager.keyconfigs.addon
    if kc is None:
        return []
    return [
        kmi.idname for km in kc.keymaps for kmi in km.keymap_items if kmi.idname.startswith("stc.")
    ]


EXPECTED_TYPES = {
    "STC_OT_new_shot",
    "STC_OT_use_last_stroke",
    "STC_OT_bake",
    "STC_OT_clear",
    "STC_OT_add_binding",
    "STC_OT_remove_binding",
    "STC_OT_remove_stroke",
    "STC_OT_draw",
    "STC_OT_bones_from_selection",
    "STC_OT_delete_shot",
    "STC_OT_import_strokes",
    "STC_OT_place_can",
    "STC_OT_remove_can",
    "STC_UL_cans",
    "STC_PT_main",
    "STC_PT_shot",
    "STC_PT_follow_through",
    "STC_UL_strokes",
    "STC_UL_bindings",
    "STC_UL_shots",
}


def _all_classes() -> list[type]:
    """Every class the add-on registers (PropertyGroups and preferences are not in bpy.types)."""
    from space_time_sketch import operators, panels
    from space_time_sketch.addon.sketch import preferences, properties

    return [*preferences.CLASSES, *properties.CLASSES, *operators.CLASSES, *panels.CLASSES]


def test_register_adds_ui_and_unregister_removes_all(empty_scene: bpy.types.Scene) -> None:
    import space_time_sketch
    from space_time_sketch.addon.sketch import overlay

    assert not _our_types() and not _our_handlers() and not _our_keymap_items()
    space_time_sketch.register()
    try:
        assert _our_types() >= EXPECTED_TYPES
        assert all(cls.is_registered for cls in _all_classes())
        assert hasattr(bpy.types.Scene, "stc")
        assert {h for h, _ in _our_handlers()} == {
            "depsgraph_update_post",
            "load_post",
            "undo_post",
            "redo_post",
        }
        assert overlay.is_installed()
        assert sorted(_our_keymap_items()) == [
            "stc.bake",
            "stc.place_can",
            "stc.use_last_stroke",
            "stc.use_last_stroke",
        ]
    finally:
        space_time_sketch.unregister()
    assert _our_types() == set()
    assert not any(cls.is_registered for cls in _all_classes())
    assert not hasattr(bpy.types.Scene, "stc")
    assert _our_handlers() == []
    assert not overlay.is_installed()
    assert _our_keymap_items() == []


@pytest.mark.parametrize("cycles", [3])
def test_register_cycles_do_not_accumulate(empty_scene: bpy.types.Scene, cycles: int) -> None:
    import space_time_sketch

    for _ in range(cycles):
        space_time_sketch.register()
        n_handlers, n_keys = len(_our_handlers()), len(_our_keymap_items())
        space_time_sketch.unregister()
        assert (n_handlers, n_keys) == (4, 4)
    assert not _our_types() and not _our_handlers() and not _our_keymap_items()


def test_panels_draw_without_a_shot_and_with_one(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """The panel's poll hides the shot sub-panel when there is no shot."""
    from space_time_sketch.panels.main_panel import STC_PT_follow_through, STC_PT_shot

    assert not STC_PT_shot.poll(bpy.context)
    assert not STC_PT_follow_through.poll(bpy.context)
    empty_scene.stc.shots.add()
    assert STC_PT_shot.poll(bpy.context)
    assert STC_PT_follow_through.poll(bpy.context)


class _FakeOp:
    """Operator button properties: only real properties of the operator may be set."""

    def __init__(self, idname: str) -> None:
        mod, name = idname.split(".")
        rna = getattr(getattr(bpy.ops, mod), name).get_rna_type()
        object.__setattr__(self, "_props", set(rna.properties.keys()))
        object.__setattr__(self, "idname", idname)

    def __setattr__(self, key: str, value: object) -> None:
        assert key in self._props, f"{self.idname} has no property {key!r}"


class _FakeLayout:
    """Records nothing, but checks every property path and operator the panel names."""

    def __init__(self) -> None:
        self.used: list[str] = []

    def _sub(self, *args: object, **kwargs: object) -> _FakeLayout:
        return self

    row = column = box = split = _sub

    def label(self, **kwargs: object) -> None:
        pass

    def prop(self, data: object, name: str, **kwargs: object) -> None:
        assert name in data.bl_rna.properties, f"{data!r} has no property {name!r}"
        self.used.append(name)

    def prop_search(
        self, data: object, name: str, sdata: object, sname: str, **kwargs: object
    ) -> None:
        assert name in data.bl_rna.properties and sname in sdata.bl_rna.properties

    def operator(self, idname: str, **kwargs: object) -> _FakeOp:
        self.used.append(idname)
        return _FakeOp(idname)

    def template_list(
        self,
        list_type: str,
        list_id: str,
        data: object,
        prop: str,
        active_data: object,
        active_prop: str,
        **kwargs: object,
    ) -> None:
        assert hasattr(bpy.types, list_type), list_type
        assert prop in data.bl_rna.properties and active_prop in active_data.bl_rna.properties


def test_panels_name_only_real_properties_and_operators(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """Draw both panels (with a shot, a stroke of each kind, a secondary line) into a checking
    layout: a typo in a property or operator name fails here, not in the user's face."""
    from space_time_sketch.panels.main_panel import (
        STC_PT_follow_through,
        STC_PT_main,
        STC_PT_shot,
    )

    st = empty_scene.stc
    arm = bpy.data.objects.new("A", bpy.data.armatures.new("A"))
    empty_scene.collection.objects.link(arm)
    st.armature = arm
    shot = st.shots.add()
    for role in ("stc", "key", "wave", "twist", "secondary"):
        shot.strokes.add().role = role
    shot.secondaries.add()
    shot.status = "ok"
    layout = _FakeLayout()
    for panel_cls in (STC_PT_main, STC_PT_shot, STC_PT_follow_through):
        panel = type("P", (), {"layout": layout})()
        panel_cls.draw(panel, bpy.context)
    assert {
        "stc.new_shot",
        "stc.use_last_stroke",
        "stc.bake",
        "stc.clear",
        "stc.add_binding",
        "stc.add_secondary",
        "stc.draw",
        "mode",
        "stretch",
        "volume",
        "auto_mode",
        "show_overlay",
        "enabled",
        "frequency",
        "damping",
        "falloff",
        "pin_keys",
    } <= set(layout.used)
    # And the list rows: every role's editable fields exist.
    from space_time_sketch.panels.main_panel import STC_UL_strokes

    for ref in shot.strokes:
        STC_UL_strokes.draw_item(None, bpy.context, layout, shot, ref, 0, shot, "stroke_index")
