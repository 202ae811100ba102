"""The ``dynamics`` layer in shot files: round trips, the schema, and errors naming the field."""

from __future__ import annotations

import copy
import dataclasses
import json

import numpy as np
import pytest
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.shot_json import (
    SCHEMA_FILE,
    dumps_shot_json,
    loads_shot_json,
    read_shot_file,
    write_shot_file,
)
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer

REFINED = package_data_path("strokes", "refined.json")
S = np.linspace(0.0, 1.0, 33)
T = np.linspace(0.0, 1.0, 61)


def _dynamic_shot(**fields: object):
    """The bundled refined shot (keys, wave, twist) with a dynamics layer on top."""
    shot = read_shot_file(REFINED)
    layer = DynamicsLayer(**fields)  # type: ignore[arg-type]
    return dataclasses.replace(shot, layers=(*shot.layers, layer))


def _doc() -> dict:
    return json.loads(dumps_shot_json(_dynamic_shot(frequency=1.5, damping=0.2, falloff=3.0)))


@pytest.mark.parametrize(
    "fields",
    [
        {},
        {"frequency": 1.5, "damping": 0.2, "falloff": 3.0, "pin_keys": False},
        {"falloff": 2.0, "anchor": "tip"},
    ],
)
def test_written_and_read_layer_is_equal_and_evaluates_within_1e_12(fields, tmp_path):
    shot = _dynamic_shot(**fields)
    path = tmp_path / "dyn.json"
    write_shot_file(shot, path)
    again = read_shot_file(path)
    assert again.layers[-1] == shot.layers[-1]
    assert again == shot
    a = shot.evaluate().dloas["primary"].evaluate(S, T)
    b = again.evaluate().dloas["primary"].evaluate(S, T)
    np.testing.assert_allclose(b, a, rtol=0.0, atol=1e-12)
    # The layer is not a no-op: the line differs from the shot without it.
    plain = read_shot_file(REFINED).evaluate().dloas["primary"].evaluate(S, T)
    assert np.max(np.linalg.norm(a - plain, axis=-1)) > 1e-3


def test_file_object_has_every_field_and_omitted_fields_take_the_defaults():
    doc = _doc()
    layer = doc["layers"][-1]
    assert layer == {
        "type": "dynamics",
        "body_line": "primary",
        "frequency": 1.5,
        "damping": 0.2,
        "falloff": 3.0,
        "pin_keys": True,
        "anchor": "root",
    }
    doc["layers"][-1] = {"type": "dynamics"}
    read = loads_shot_json(json.dumps(doc)).layers[-1]
    assert read == DynamicsLayer()
    assert (read.frequency, read.damping, read.falloff, read.pin_keys, read.anchor) == (
        2.0,
        0.3,
        1.0,
        True,
        "root",
    )


def test_dynamic_shot_validates_against_the_schema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(package_data_path(SCHEMA_FILE).read_text(encoding="utf-8"))
    doc = _doc()
    jsonschema.validate(doc, schema)
    bad = copy.deepcopy(doc)
    bad["layers"][-1]["frequency"] = 0
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def test_a_shot_without_a_duration_says_the_layer_needs_one():
    shot = dataclasses.replace(_dynamic_shot(), fps=None)
    with pytest.raises(Exception, match="needs the shot's duration"):
        shot.evaluate()
    # Given the seconds, it evaluates.
    assert np.all(np.isfinite(shot.evaluate(duration=3.0).dloas["primary"].evaluate(S, T)))


# Range and type errors are reported at the field itself.
BAD = [
    ("frequency", 0, "layers[3].frequency", "frequency must be a positive number"),
    ("frequency", -2.0, "layers[3].frequency", "frequency must be a positive number"),
    ("frequency", "2", "layers[3].frequency", "finite number"),
    ("frequency", None, "layers[3].frequency", "finite number"),
    ("damping", -0.1, "layers[3].damping", "damping must be a ratio"),
    ("damping", "0.3", "layers[3].damping", "finite number"),
    ("falloff", 0, "layers[3].falloff", "falloff must be a positive ratio"),
    ("falloff", -1.0, "layers[3].falloff", "falloff must be a positive ratio"),
    ("pin_keys", "yes", "layers[3].pin_keys", "true or false"),
    ("pin_keys", 1, "layers[3].pin_keys", "true or false"),
    ("anchor", "middle", "layers[3].anchor", "must be one of"),
    ("anchor", 1, "layers[3].anchor", "string"),
    ("stiffness", 3.0, "layers[3]", "unknown key(s) 'stiffness'"),
    ("body_line", "tail", "", "unknown body line 'tail'"),
]


@pytest.mark.parametrize(("field", "value", "where", "problem"), BAD)
def test_malformed_dynamics_layer_names_the_field(field, value, where, problem):
    doc = _doc()
    doc["layers"][-1][field] = value
    with pytest.raises(StrokeFileError) as info:
        loads_shot_json(json.dumps(doc), "bad.json")
    assert info.value.source == "bad.json"
    assert info.value.where == where
    assert problem in info.value.problem
    # The one-line message names the file, the layer and the field (or "body line").
    assert str(info.value).startswith(f"bad.json: {where}")
    assert field in str(info.value) or field.replace("_", " ") in str(info.value)


def test_bundled_whip_shot_whips_the_tail_and_leaves_the_torso_on_the_path():
    """``whip.json`` (the demo's follow-through shot): the tail's dynamics layer meets its
    keys, swings well off the keyed line after the turn, and does not touch the torso."""
    shot = read_shot_file(package_data_path("strokes", "whip.json"))
    (layer,) = shot.layers
    assert isinstance(layer, DynamicsLayer) and layer.body_line == "tail" and layer.pin_keys
    plain = dataclasses.replace(shot, layers=())
    s = np.linspace(0.0, 1.0, 65)
    t = np.linspace(0.0, 1.0, 97)  # every frame of 1..97
    dyn, ref = shot.evaluate().dloas, plain.evaluate().dloas
    np.testing.assert_allclose(
        dyn["primary"].evaluate(s, t), ref["primary"].evaluate(s, t), rtol=0.0, atol=1e-12
    )
    tail, keyed = dyn["tail"].evaluate(s, t), ref["tail"].evaluate(s, t)
    length = float(np.linalg.norm(np.diff(keyed[0], axis=0), axis=-1).sum())
    # Both lines root at the same place; compare shapes about the root.
    off = np.linalg.norm((tail - tail[:, :1]) - (keyed - keyed[:, :1]), axis=-1).max(axis=1)
    times = np.array([k.time for k in shot.secondaries[0].keys])
    at_keys = dyn["tail"].evaluate(s, times) - ref["tail"].evaluate(s, times)
    assert np.abs(at_keys).max() <= 1e-6 * length
    after = t > times[-1]
    assert off[after].max() > 0.25 * length  # the whip: a quarter of the tail and more
    assert off[after][-1] < off[after].max() / 2  # ... and it settles
