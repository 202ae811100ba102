"""The stc-shot JSON format: round trips, stroke files read as shots, strict errors, fuzzing."""

from __future__ import annotations

import contextlib
import copy
import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.io.shot_json import (
    LAYER_KEYS,
    SCHEMA_FILE,
    TOP_KEYS,
    dumps_shot_json,
    loads_shot_json,
    read_shot_file,
    write_shot_file,
)
from space_time_sketch.stc_core.shot.keys import Keyframe, KeyLayer, SketchedKey
from space_time_sketch.stc_core.shot.model import KeyframedBase, Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.shot.twist import TwistCan, TwistLayer
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

REFINED = package_data_path("strokes", "refined.json")
FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
SIDE = Plane((3.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
T = np.linspace(0.0, 1.0, 31)


def _stroke(seed: int, n: int = 30, times: bool = False) -> Stroke:
    r = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    pts = np.stack([6.0 * u, r.uniform(0.2, 1.0) * np.sin(2 * np.pi * u + r.uniform())], -1)
    t = np.cumsum(r.uniform(0.001, 0.03, n)) if times else None
    if times:
        pts[3] = pts[2]  # a rest: collapsed samples and dwell must survive the round trip
    return Stroke(pts, times=t, pressure=r.uniform(0.1, 1.0, n) if times else None)


def _full_shot() -> Shot:
    """Every kind of part: STC base, keys with an explicit interval, wave, cans, secondary."""
    keys = KeyLayer(
        (
            SketchedKey(_stroke(2), 0.25, (0.1, 0.5), "up"),
            SketchedKey(_stroke(3), 0.7, None, "down"),
        ),
        span=0.3,
    )
    wave = WaveLayer(_stroke(4), cycles=2.5, width=0.3, phase=0.1, wrap="mirror", name="ripple")
    cans = TwistLayer(
        (TwistCan(0.0, 0.1, t=0.0), TwistCan(1.0, 1.3, key="up", stroke=_stroke(5, 4)))
    )
    wing_keys = (Keyframe(_stroke(6, 8), 0.0, "w0"), Keyframe(_stroke(7, 8), 0.2, "w1"))
    wing = SecondaryLine("wing", wing_keys, SIDE, period=0.4)
    wing_wave = WaveLayer(_stroke(8), body_line="wing", parameterisation="uniform")
    return Shot(
        StcBase(_stroke(1, 60, times=True), "path", b=0.2, parameterisation="time", name="path"),
        (keys, wave, cans, wing_wave),
        (wing,),
        plane=FRONT,
        fps=30.0,
        frame_range=(1, 61),
        bindings={"primary": ("tail.001", "head"), "wing": ("wing.L", "wing_tip.L")},
        n_segments=40,
        name="full",
    )


def _keyframed_shot() -> Shot:
    base = KeyframedBase((Keyframe(_stroke(1), 0.0, "a"), Keyframe(_stroke(2), 1.0, "b")))
    return Shot(base, (TwistLayer((TwistCan(0.5, 0.2, key="b"),)),), camera="Camera.001")


def _all_lines(shot: Shot) -> dict[str, np.ndarray]:
    ev = shot.evaluate()
    s = np.linspace(0.0, 1.0, 33)
    out = {name: d.evaluate(s, T) for name, d in ev.dloas.items()}
    out.update({f"twist:{name}": f.evaluate(s, T) for name, f in ev.twist.items()})
    return out


# -- round trips ----------------------------------------------------------------------------------
@pytest.mark.parametrize("make", [_full_shot, _keyframed_shot, lambda: read_shot_file(REFINED)])
def test_saved_and_loaded_shot_is_equal_and_evaluates_identically(make):
    shot = make()
    again = loads_shot_json(dumps_shot_json(shot))
    assert again == shot
    a, b = _all_lines(shot), _all_lines(again)
    assert a.keys() == b.keys()
    for name in a:
        np.testing.assert_array_equal(a[name], b[name], err_msg=name)


def test_round_trip_through_a_file(tmp_path):
    path = tmp_path / "shot.json"
    write_shot_file(_full_shot(), path)
    assert read_shot_file(path) == _full_shot()
    assert dumps_shot_json(read_shot_file(path)) == path.read_text(encoding="utf-8")


def test_shot_files_are_written_as_json_only(tmp_path):
    with pytest.raises(StrokeFileError, match="json"):
        write_shot_file(_full_shot(), tmp_path / "shot.txt")


def test_edits_survive_a_round_trip():
    shot = _full_shot().move_key(1, 0.8).with_base_stroke(_stroke(9, 50))
    assert loads_shot_json(dumps_shot_json(shot)) == shot


# -- stroke files read as shots -------------------------------------------------------------------
def test_plain_stroke_file_reads_as_a_shot_with_just_a_base():
    text = json.dumps(
        {
            "format": "stc-stroke",
            "version": 1,
            "camera": "Camera",
            "fps": 24.0,
            "strokes": [{"points": [[0, 0], [1, 0.5], [2, 0.2]], "t": [0, 0.1, 0.2]}],
        }
    )
    shot = loads_shot_json(text, "plain.json")
    assert isinstance(shot.base, StcBase)
    assert shot.layers == () and shot.secondaries == ()
    assert shot.camera == "Camera" and shot.fps == 24.0
    assert np.isfinite(shot.evaluate().dloas["primary"].evaluate([0.0, 1.0], T)).all()


def test_bundled_keys_stroke_file_reads_as_a_keyframed_shot():
    sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    shot = read_shot_file(package_data_path("strokes", "keys.json"))
    assert isinstance(shot.base, KeyframedBase)
    assert [k.time for k in shot.base.keys] == [r.time for r in sf.strokes]
    assert shot.plane == sf.plane and shot.frame_range == sf.frame_range


def test_stroke_file_without_a_base_is_a_clear_error():
    with pytest.raises(StrokeFileError, match="role 'stc' or 'key'"):
        read_shot_file(package_data_path("strokes", "wave.json"))


# -- the bundled example --------------------------------------------------------------------------
def test_bundled_refined_shot_loads_and_evaluates_finite():
    shot = read_shot_file(REFINED)
    kinds = [layer.kind for layer in shot.layers]
    assert kinds == ["keys", "wave", "twist"]
    assert len(shot.layers[2].cans) == 2
    assert shot.frame_range is not None
    frames = np.arange(shot.frame_range[0], shot.frame_range[1] + 1)
    ev = shot.evaluate()
    lines = ev.lines(shot.t_of_frames(frames))
    assert lines["primary"].shape == (frames.size, 65, 2)
    assert np.isfinite(lines["primary"]).all()
    assert np.isfinite(ev.twist["primary"].evaluate(np.linspace(0, 1, 9), T)).all()


# -- schema ---------------------------------------------------------------------------------------
def test_schema_lists_the_fields_the_reader_accepts():
    schema = json.loads(package_data_path(SCHEMA_FILE).read_text(encoding="utf-8"))
    assert set(schema["properties"]) == TOP_KEYS
    kinds = {d["properties"]["type"]["const"]: d for d in schema["$defs"]["layer"]["oneOf"]}
    assert kinds.keys() == LAYER_KEYS.keys()
    for kind, d in kinds.items():
        assert set(d["properties"]) == LAYER_KEYS[kind], kind


def test_bundled_refined_shot_validates_against_the_schema():
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(package_data_path(SCHEMA_FILE).read_text(encoding="utf-8"))
    jsonschema.validate(json.loads(REFINED.read_text(encoding="utf-8")), schema)


# -- errors ---------------------------------------------------------------------------------------
def _doc() -> dict:
    return json.loads(dumps_shot_json(_full_shot()))


def _set(doc: dict, path: str, value: object) -> dict:
    d = copy.deepcopy(doc)
    *head, last = path.split(".")
    node = d
    for part in head:
        node = node[int(part)] if isinstance(node, list) else node[part]
    if value is KeyError:
        del node[int(last) if isinstance(node, list) else last]
    elif isinstance(node, list):
        node[int(last)] = value
    else:
        node[last] = value
    return d


BAD = [
    ("format", "stc-shots", "format", "must be"),
    ("version", 2, "version", "unsupported"),
    ("base", KeyError, "base", "required"),
    ("base.stroke", 99, "base.stroke", "no stroke 99"),
    ("base.stroke", 1, "base.stroke", "role 'key', expected 'stc'"),
    ("base.mode", "spin", "base.mode", "unknown mode"),
    ("base.b", 2.0, "base", "b must be"),
    ("layers.0.type", "blur", "layers[0].type", "unknown layer type"),
    ("layers.0.span", 0.0, "layers[0]", "span"),
    ("layers.0.keys.0.interval", [0.3, 0.2], "layers[0].keys[0]", "interval"),
    ("layers.0.keys.1.stroke", 1, "layers[0].keys[1].stroke", "already used"),
    ("layers.1.width", 0, "layers[1]", "width"),
    ("layers.1.wrap", "loop", "layers[1].wrap", "must be one of"),
    ("layers.2.cans.1.key", "nope", "", "no key named"),
    ("layers.2.cans.0.s", "0.5", "layers[2].cans[0].s", "finite number"),
    ("layers.3.body_line", "tail", "", "unknown body line"),
    ("secondaries.0.plane.u", [0, 0, 0], "secondaries[0].plane.u", "zero vector"),
    ("secondaries.0.period", 0.1, "secondaries[0]", "period"),
    ("secondaries.0.snap", 1, "secondaries[0].snap", "true or false"),
    ("bindings.wing", ["a"], "bindings.wing", "from_bone"),
    ("n_segments", 0, "n_segments", "must be in"),
    ("strokes.3.time", 1.5, "strokes[3].time", "[0, 1]"),
    ("layers", [], "strokes[1]", "not used"),
]


@pytest.mark.parametrize(("path", "value", "where", "problem"), BAD)
def test_malformed_shots_name_the_field(path, value, where, problem):
    text = json.dumps(_set(_doc(), path, value))
    with pytest.raises(StrokeFileError) as info:
        loads_shot_json(text, "bad.json")
    assert info.value.source == "bad.json"
    assert info.value.where == where
    assert problem in info.value.problem


@pytest.mark.parametrize(
    "text", ["", "[]", "{", '{"format": "stc-shot", "version": 1, "version": 1}', "NaN", b"\xff"]
)
def test_invalid_json_is_a_stroke_file_error(text):
    with pytest.raises(StrokeFileError):
        loads_shot_json(text)


# -- fuzzing --------------------------------------------------------------------------------------
JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-5, 100)
    | st.floats(-2.0, 2.0)
    | st.sampled_from(["stc", "key", "wave", "twist", "keys", "primary", "stc-shot", ""]),
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=8), inner, max_size=4)
    ),
    max_leaves=12,
)


def _paths(node: object, prefix: str = "") -> list[str]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, f"{prefix}.{k}" if prefix else k)
    elif isinstance(node, list):
        for i, v in enumerate(node[:3]):
            out += _paths(v, f"{prefix}.{i}" if prefix else str(i))
    return out


DOC = _doc()
PATHS = [p for p in _paths(DOC) if ".points." not in p and ".t." not in p and ".pressure." not in p]


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tree=JSON)
def test_random_json_gives_a_shot_or_a_stroke_file_error(tree):
    with contextlib.suppress(StrokeFileError):
        loads_shot_json(json.dumps(tree))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(path=st.sampled_from(PATHS), value=JSON | st.just(KeyError))
def test_mutated_shot_gives_a_shot_or_a_stroke_file_error(path, value):
    try:
        shot = loads_shot_json(json.dumps(_set(DOC, path, value)))
    except StrokeFileError:
        return
    assert isinstance(shot, Shot)


def test_loaded_shot_keeps_stroke_timing_exactly():
    shot = loads_shot_json(dumps_shot_json(_full_shot()))
    assert isinstance(shot.base, StcBase)
    original = _full_shot().base
    assert isinstance(original, StcBase)
    assert_allclose(shot.base.stroke.dwell, original.stroke.dwell, rtol=0, atol=0)
