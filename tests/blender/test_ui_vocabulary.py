"""The Blender side reads the core's tables: enum items, stroke defaults, converter modes."""

from __future__ import annotations

from pathlib import Path

import bpy
import pytest
from space_time_sketch.addon.batch.convert import ConvertOptions
from space_time_sketch.addon.errors import ConvertError, SketchError
from space_time_sketch.addon.sketch import pickup, properties
from space_time_sketch.panels.main_panel import ROLE_ICONS
from space_time_sketch.stc_core.dloa.classify import AUTO, MODE_SPECS, MODES
from space_time_sketch.stc_core.keys import KEY_MODES
from space_time_sketch.stc_core.shot.dynamics import ANCHORS
from space_time_sketch.stc_core.shot.layer import LAYER_KINDS
from space_time_sketch.stc_core.strokes.roles import ROLE_SPECS, ROLES

# FloatProperty defaults are stored as 32-bit floats.
F32 = 1e-6


def _enum(cls: type, prop: str) -> list[tuple[str, str, str]]:
    items = cls.bl_rna.properties[prop].enum_items  # type: ignore[attr-defined]
    return [(i.identifier, i.name, i.description) for i in items]


def test_registered_enums_are_the_core_tables(registered: None) -> None:
    roles = [(r.name, r.label, r.description) for r in ROLE_SPECS.values()]
    assert _enum(properties.STC_StrokeRef, "role") == roles
    modes = [(m.name, m.label, m.description) for m in MODE_SPECS.values()]
    assert _enum(properties.STC_Shot, "mode") == modes
    prompts = [(r.name, r.short_label, r.prompt) for r in ROLE_SPECS.values()]
    assert _enum(properties.STC_SceneSettings, "next_role") == prompts
    assert properties.STC_Shot.bl_rna.properties["mode"].default == AUTO  # type: ignore[attr-defined]
    assert [i[0] for i in properties.ROLE_ITEMS] == list(ROLES)
    assert [i[0] for i in properties.MODE_ITEMS] == list(MODES)
    assert [i[0] for i in properties.KEY_MODE_ITEMS] == list(KEY_MODES)


def test_new_stroke_defaults_are_the_layer_kinds_defaults(registered: None) -> None:
    rna = properties.STC_StrokeRef.bl_rna.properties  # type: ignore[attr-defined]
    twist, wave = LAYER_KINDS["twist"].defaults, LAYER_KINDS["wave"].defaults
    assert rna["angle"].default == pytest.approx(float(twist["angle"]), abs=F32)
    assert rna["cycles"].default == pytest.approx(float(wave["cycles"]), abs=F32)
    assert rna["width"].default == pytest.approx(float(wave["width"]), abs=F32)


def test_follow_through_defaults_are_the_dynamics_layers_defaults(registered: None) -> None:
    rna = properties.STC_FollowThrough.bl_rna.properties  # type: ignore[attr-defined]
    dynamics = LAYER_KINDS["dynamics"].defaults
    for name in ("frequency", "damping", "falloff"):
        assert rna[name].default == pytest.approx(float(dynamics[name]), abs=F32), name
    assert rna["pin_keys"].default is bool(dynamics["pin_keys"])
    assert rna["anchor"].default == str(dynamics["anchor"]).upper()
    items = [i.identifier.lower() for i in rna["anchor"].enum_items]
    assert items == list(ANCHORS)


def test_every_role_has_an_icon_and_a_pick_up_choice(registered: None) -> None:
    assert set(ROLE_ICONS) == set(ROLES)
    rna = bpy.ops.stc.use_last_stroke.get_rna_type()
    assert [i.identifier for i in rna.properties["role"].enum_items] == ["NEXT", *ROLES]


@pytest.mark.parametrize("mode", MODES)
def test_converter_takes_every_mode(mode: str) -> None:
    assert ConvertOptions(rig=Path("rig.blend"), line=("a", "b"), mode=mode).mode == mode


def test_converter_and_pick_up_refuse_unknown_names_listing_the_tables(
    empty_scene: bpy.types.Scene,
) -> None:
    with pytest.raises(ConvertError, match=f"unknown mode 'hop' \\(choose from {', '.join(MODES)}"):
        ConvertOptions(rig=Path("rig.blend"), line=("a", "b"), mode="hop")
    with pytest.raises(
        SketchError, match=f"role 'hop' cannot be sketched here \\(use {', '.join(ROLES)}"
    ):
        pickup.pick_up_stroke(empty_scene, None, "hop")  # type: ignore[arg-type]
