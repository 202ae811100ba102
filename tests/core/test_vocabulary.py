"""One vocabulary: modes, roles and layer kinds come from one table each, and the data agrees.

The JSON schemas are data files written by hand, so they are compared with the
tables here; the Blender enums are compared in tests/blender/test_ui_vocabulary.py.
"""

from __future__ import annotations

import argparse
import json
from typing import Any

import pytest
from space_time_sketch.addon.batch.cli import build_parser
from space_time_sketch.stc_core.dloa.classify import AUTO, MODE_SPECS, MODES, STC_MODES, classify
from space_time_sketch.stc_core.errors import DloaError, ShotError, StrokeFileError
from space_time_sketch.stc_core.io import shot_json, stroke_json
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.shot.build import build_shot
from space_time_sketch.stc_core.shot.keys import SKETCHED_KEY_FIELDS
from space_time_sketch.stc_core.shot.layer import LAYER_KINDS
from space_time_sketch.stc_core.shot.model import MODES as SHOT_MODES
from space_time_sketch.stc_core.shot.model import StcBase
from space_time_sketch.stc_core.shot.twist import CAN_FIELDS
from space_time_sketch.stc_core.shot.wave import WRAPS
from space_time_sketch.stc_core.solve import BakeSettings
from space_time_sketch.stc_core.strokes.record import StrokeFile, StrokeRecord
from space_time_sketch.stc_core.strokes.roles import (
    ROLE_SPECS,
    ROLES,
    STROKE_FILE_ROLES,
    TIMED_ROLES,
)
from space_time_sketch.stc_core.strokes.stroke import PARAMETERISATIONS, Stroke


def _schema(name: str) -> dict[str, Any]:
    doc: dict[str, Any] = json.loads(package_data_path(name).read_text(encoding="utf-8"))
    return doc


SHOT = _schema(shot_json.SCHEMA_FILE)
STROKE = _schema(stroke_json.SCHEMA_FILE)


def _layer_schemas() -> dict[str, dict[str, Any]]:
    return {d["properties"]["type"]["const"]: d for d in SHOT["$defs"]["layer"]["oneOf"]}


# -- the schemas agree with the tables ---------------------------------------------------
@pytest.mark.parametrize("schema", [SHOT, STROKE], ids=["stc-shot", "stc-stroke"])
def test_schema_role_and_parameterisation_enums_are_the_tables(schema: dict[str, Any]) -> None:
    stroke = schema["$defs"]["stroke"]["properties"]
    assert tuple(stroke["role"]["enum"]) == ROLES
    assert stroke["role"]["default"] == ROLES[0]
    assert tuple(stroke["parameterisation"]["enum"]) == PARAMETERISATIONS


def test_schema_base_mode_enum_is_the_modes_an_stc_base_takes() -> None:
    stc_base = SHOT["$defs"]["base"]["oneOf"][0]["properties"]
    assert tuple(stc_base["mode"]["enum"]) == STC_MODES
    assert stc_base["mode"]["default"] == AUTO


def test_schema_layer_types_fields_and_defaults_are_the_layer_registry() -> None:
    layers = _layer_schemas()
    assert list(layers) == list(LAYER_KINDS)
    for kind, d in layers.items():
        cls = LAYER_KINDS[kind]
        props = d["properties"]
        assert set(props) == cls.fields, kind
        schema_defaults = {k: v["default"] for k, v in props.items() if "default" in v}
        schema_defaults.pop("body_line", None)  # the shared $ref default, checked below
        assert schema_defaults == {k: v for k, v in cls.defaults.items() if k in props}, kind
    assert SHOT["$defs"]["bodyLine"]["default"] == "primary"
    assert tuple(layers["wave"]["properties"]["wrap"]["enum"]) == WRAPS
    sketched = layers["keys"]["properties"]["keys"]["items"]["properties"]
    assert set(sketched) == SKETCHED_KEY_FIELDS
    assert set(SHOT["$defs"]["can"]["properties"]) == CAN_FIELDS


# -- the tables themselves -----------------------------------------------------------------
def test_mode_table_has_a_synthesiser_for_every_kind() -> None:
    assert MODES[0] == AUTO and MODE_SPECS[AUTO].synthesise is None
    assert all(MODE_SPECS[m].synthesise is not None for m in MODES[1:])
    assert set(STC_MODES) < set(MODES) and AUTO in STC_MODES
    assert SHOT_MODES == STC_MODES
    # Every mode is an override the classifier reports back as the kind.
    stroke = Stroke([[0, 0], [1, 0.4], [2, 0], [3, 0.4], [4, 0]])
    for mode in MODES[1:]:
        assert classify(stroke, mode=mode).kind == mode


def test_role_table_and_its_views() -> None:
    assert tuple(ROLE_SPECS) == ROLES
    assert all(
        r.label and r.short_label and r.description and r.prompt for r in ROLE_SPECS.values()
    )
    assert {"key", "twist", "secondary"} == TIMED_ROLES
    assert {"stc", "key", "wave"} == STROKE_FILE_ROLES


# -- every consumer reads the tables ---------------------------------------------------------
def _mode_choices(command: str) -> tuple[str, ...]:
    ap = build_parser()
    sub = next(a for a in ap._actions if isinstance(a, argparse._SubParsersAction))
    action = next(a for a in sub.choices[command]._actions if a.dest == "mode")
    assert action.choices is not None
    return tuple(action.choices)


@pytest.mark.parametrize("command", ["inspect", "convert"])
def test_cli_mode_choices_are_the_modes(command: str) -> None:
    assert _mode_choices(command) == MODES


@pytest.mark.parametrize("mode", MODES)
def test_every_mode_is_accepted_by_the_solve_settings(mode: str) -> None:
    assert BakeSettings(frames=(1, 10), mode=mode).mode == mode


def test_unknown_mode_is_refused_by_name_everywhere() -> None:
    with pytest.raises(DloaError, match="unknown mode 'hop'"):
        BakeSettings(frames=(1, 10), mode="hop")
    stc = Stroke([[0, 0], [1, 0], [2, 1]])
    with pytest.raises(ShotError, match="unknown mode 'hop'"):
        StcBase(stc, mode="hop")
    with pytest.raises(ShotError, match="unknown mode 'hop'"):
        build_shot(StrokeFile((StrokeRecord(stc),), camera="Camera"), mode="hop")


def test_shot_file_mode_is_read_from_the_table() -> None:
    doc = {
        "format": "stc-shot",
        "version": 1,
        "camera": "Camera",
        "strokes": [{"points": [[0, 0], [1, 0], [2, 1]]}],
        "base": {"stroke": 0},
    }
    for mode in STC_MODES:
        doc["base"] = {"stroke": 0, "mode": mode}
        assert shot_json.loads_shot_json(json.dumps(doc)).base.mode == mode  # type: ignore[union-attr]
    doc["base"] = {"stroke": 0, "mode": "keys"}
    with pytest.raises(StrokeFileError, match=r"base\.mode"):
        shot_json.loads_shot_json(json.dumps(doc))


def test_builder_refuses_roles_a_stroke_file_cannot_hold() -> None:
    stc = StrokeRecord(Stroke([[0, 0], [1, 0], [2, 1]]))
    for role in set(ROLES) - STROKE_FILE_ROLES:
        other = StrokeRecord(Stroke([[0, 0], [0, 1]]), role, 0.5)
        with pytest.raises(ShotError, match=f"role\\(s\\) \\['{role}'\\] need an stc-shot file"):
            build_shot(StrokeFile((stc, other), camera="Camera"))
