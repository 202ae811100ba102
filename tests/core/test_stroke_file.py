"""The stc-stroke JSON format: round trips, every error path, schema agreement, fuzzing."""

from __future__ import annotations

import contextlib
import copy
import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io import _common as io_common
from space_time_sketch.stc_core.io import stroke_json as sfm
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.io.stroke_json import (
    PLANE_KEYS,
    SCHEMA_FILE,
    STROKE_KEYS,
    TOP_KEYS,
    dumps_stroke_json,
    loads_stroke_json,
    write_stroke_file,
)
from space_time_sketch.stc_core.strokes.record import (
    DEFAULT_PLANE,
    ROLES,
    Plane,
    StrokeFile,
    StrokeRecord,
)
from space_time_sketch.stc_core.strokes.stroke import Stroke

# Bundled stroke files (shot files, "format": "stc-shot", have their own tests).
EXAMPLES = sorted(
    p
    for p in package_data_path("strokes").glob("*.json")
    if json.loads(p.read_text(encoding="utf-8")).get("format") == "stc-stroke"
)


def base_doc() -> dict[str, Any]:
    return {
        "format": "stc-stroke",
        "version": 1,
        "name": "test",
        "plane": {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1]},
        "fps": 24,
        "frame_range": [1, 48],
        "strokes": [
            {"points": [[0, 0], [1, 0], [2, 1]], "t": [0, 0.1, 0.2], "pressure": [0.1, 0.5, 1]},
            {"points": [[0, 0], [0, 1]], "role": "key", "time": 0.5, "name": "k"},
        ],
    }


def load(doc: object) -> StrokeFile:
    return loads_stroke_json(json.dumps(doc), source="doc.json")


# -- valid files --------------------------------------------------------------------
def test_base_document_reads_as_written() -> None:
    sf = load(base_doc())
    assert sf.plane == DEFAULT_PLANE
    assert sf.camera is None
    assert (sf.fps, sf.frame_range, sf.name, sf.source) == (24.0, (1, 48), "test", "doc.json")
    a, b = sf.strokes
    assert (a.role, a.time, a.name, b.role, b.time, b.name) == ("stc", None, None, "key", 0.5, "k")
    np.testing.assert_array_equal(a.stroke.times, [0, 0.1, 0.2])
    np.testing.assert_array_equal(a.stroke.pressure, [0.1, 0.5, 1])
    assert b.stroke.times is None
    assert b.stroke.pressure is None


def test_camera_placement() -> None:
    doc = base_doc()
    del doc["plane"]
    doc["camera"] = "Camera.001"
    sf = load(doc)
    assert sf.camera == "Camera.001"
    assert sf.plane is None


@pytest.mark.parametrize("path", EXAMPLES, ids=lambda p: p.name)
def test_bundled_examples_load(path: Path) -> None:
    sf = read_stroke_file(path)
    assert sf.strokes
    assert sf.plane == DEFAULT_PLANE


def test_keys_example_has_three_timed_keys() -> None:
    sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    assert [r.role for r in sf.strokes] == ["key"] * 3
    assert [r.time for r in sf.strokes] == [0.0, 0.5, 1.0]
    assert all(18 <= r.stroke.n_points <= 25 for r in sf.strokes)


def _random_file(seed: int, with_repeats: bool) -> StrokeFile:
    rng = np.random.default_rng(seed)
    recs = []
    for i in range(4):
        n = int(rng.integers(2, 50))
        # Awkward floats on purpose: tiny, huge, non-terminating binary fractions.
        pts = rng.normal(size=(n, 2)) * 10.0 ** rng.integers(-300, 300, size=(n, 1))
        pts[0] = [0.1, -0.0]
        times = np.cumsum(rng.uniform(0, 0.1, size=n)) + rng.uniform(-1e3, 1e3)
        reps = rng.integers(1, 4, size=n) if with_repeats else np.ones(n, dtype=int)
        pressure = rng.uniform(0, 1, size=n)
        s = Stroke(
            np.repeat(pts, reps, axis=0),
            np.sort(
                np.repeat(times, reps)
                + np.concatenate(
                    [np.zeros(1), np.cumsum(rng.uniform(0, 1e-3, size=int(reps.sum()) - 1))]
                )
            ),
            np.repeat(pressure, reps) if i % 2 else None,
        )
        role = ROLES[i % len(ROLES)]
        time = float(rng.uniform()) if role == "key" or i == 3 else None
        recs.append(StrokeRecord(s, role, time, f"s{i}" if i else None))
    return StrokeFile(
        tuple(recs),
        plane=Plane((1.5, 2, 3), (0.1, 0.2, 0.3), (0, 0, 1)),
        fps=30.0,
        frame_range=(-5, 7),
        name="rt",
    )


@pytest.mark.parametrize("seed", range(4))
def test_json_round_trip_is_exact(seed: int, tmp_path: Path) -> None:
    sf = _random_file(seed, with_repeats=False)
    text = dumps_stroke_json(sf)
    back = loads_stroke_json(text)
    assert back == sf
    assert dumps_stroke_json(back) == text
    path = tmp_path / "rt.json"
    write_stroke_file(sf, path)
    assert read_stroke_file(path) == sf
    json.loads(text)  # plain, standard JSON


@pytest.mark.parametrize("seed", range(4))
def test_round_trip_keeps_collapsed_runs(seed: int) -> None:
    sf = _random_file(seed, with_repeats=True)
    back = loads_stroke_json(dumps_stroke_json(sf))
    for a, b in zip(sf.strokes, back.strokes, strict=True):
        x, y = a.stroke, b.stroke
        np.testing.assert_array_equal(x.points, y.points)
        np.testing.assert_array_equal(x.times, y.times)
        np.testing.assert_array_equal(x.multiplicity, y.multiplicity)
        np.testing.assert_array_equal(x.dwell, y.dwell)
        if x.pressure is not None:
            np.testing.assert_allclose(x.pressure, y.pressure, rtol=4e-16)
        assert x.duration == y.duration
        assert (a.role, a.time, a.name) == (b.role, b.time, b.name)


@settings(max_examples=200, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-1e6, 1e6),  # time step before the run (clipped to >= 0)
            st.floats(0, 1e3),  # dwell of the run
            st.integers(1, 4),  # samples in the run
        ),
        min_size=2,
        max_size=20,
    ),
    st.floats(-1e9, 1e9),
)
def test_dwell_survives_writing_exactly(runs: list[tuple[float, float, int]], t0: float) -> None:
    pts, times = [], []
    t = t0
    for k, (step, dwell, m) in enumerate(runs):
        t += max(step, 0.0)
        for j in range(m):
            pts.append([float(k), 0.0])
            times.append(t + dwell if j == m - 1 and m > 1 else t)
        t = times[-1]
    s = Stroke(pts, times=times)
    sf = StrokeFile((StrokeRecord(s),), camera="C")
    back = loads_stroke_json(dumps_stroke_json(sf)).strokes[0].stroke
    np.testing.assert_array_equal(back.dwell, s.dwell)
    np.testing.assert_array_equal(back.multiplicity, s.multiplicity)
    assert back == s


def test_camera_file_round_trip() -> None:
    s = StrokeRecord(Stroke([[0.25, 0.5], [0.75, 0.5]]))
    sf = StrokeFile((s,), camera="Cam")
    assert loads_stroke_json(dumps_stroke_json(sf)) == sf


# -- errors ---------------------------------------------------------------------------
def _set(path: str, value: object) -> Any:
    """A mutation of base_doc(): set (or, with value ..., delete) a dotted path."""

    def mutate(doc: dict[str, Any]) -> dict[str, Any]:
        parts = path.replace("]", "").replace("[", ".").split(".")
        node: Any = doc
        for p in parts[:-1]:
            node = node[int(p)] if isinstance(node, list) else node[p]
        last: Any = int(parts[-1]) if isinstance(node, list) else parts[-1]
        if value is ...:
            del node[last]
        else:
            node[last] = value
        return doc

    return mutate


ERROR_CASES = [
    # (mutation, where, problem fragment)
    (lambda d: [], "", "must be an object"),
    (_set("format", "stc"), "format", "must be 'stc-stroke'"),
    (_set("format", ...), "format", "must be 'stc-stroke'"),
    (_set("version", 2), "version", "unsupported version 2"),
    (_set("version", True), "version", "must be an integer"),
    (_set("version", ...), "version", "is required"),
    (_set("colour", "red"), "", "unknown key(s) 'colour'"),
    (_set("strokes", ...), "strokes", "is required"),
    (_set("strokes", []), "strokes", "at least one"),
    (_set("strokes", {}), "strokes", "must be an array"),
    (_set("plane", ...), "", "exactly one of"),
    (_set("camera", "Cam"), "", "exactly one of"),
    (_set("plane.u", [1, 0]), "plane.u", "3 numbers"),
    (_set("plane.u", [0, 0, 0]), "plane.u", "zero vector"),
    (_set("plane.v", [2, 0, 0]), "plane.u", "parallel"),
    (_set("plane.origin", ...), "plane.origin", "is required"),
    (_set("plane.origin", [0, "1", 0]), "plane.origin[1]", "finite number"),
    (_set("plane.w", [0, 0, 1]), "plane", "unknown key(s) 'w'"),
    (_set("fps", 0), "fps", "positive"),
    (_set("fps", "24"), "fps", "finite number"),
    (_set("name", 3), "name", "must be a string"),
    (_set("frame_range", [5, 5]), "frame_range", "start must be < end"),
    (_set("frame_range", [1, 2, 3]), "frame_range", "[start, end]"),
    (_set("frame_range", [1.0, 2]), "frame_range[0]", "integer"),
    (_set("strokes[0]", 7), "strokes[0]", "must be an object"),
    (_set("strokes[0].colour", 1), "strokes[0]", "unknown key(s) 'colour'"),
    (_set("strokes[0].points", ...), "strokes[0].points", "is required"),
    (_set("strokes[0].points[1]", [1, 2, 3]), "strokes[0].points[1]", "[x, y] pair"),
    (_set("strokes[0].points[2][1]", None), "strokes[0].points[2][1]", "finite number"),
    (_set("strokes[0].points[2][1]", True), "strokes[0].points[2][1]", "finite number"),
    (_set("strokes[0].points", [[0, 0], [0, 0], [0, 0]]), "strokes[0]", "2 distinct points"),
    (_set("strokes[0].t", [0, 1]), "strokes[0].t", "2 values for 3 points"),
    (_set("strokes[0].t[2]", 0.05), "strokes[0].t[2]", "times decrease"),
    (_set("strokes[0].t[1]", "x"), "strokes[0].t[1]", "finite number"),
    (_set("strokes[0].pressure[1]", -1), "strokes[0].pressure[1]", ">= 0"),
    (_set("strokes[0].pressure", [1]), "strokes[0].pressure", "1 values for 3 points"),
    (_set("strokes[0].role", "tail"), "strokes[0].role", "unknown role 'tail'"),
    (_set("strokes[0].role", "key"), "strokes[0].time", "needs a 'time'"),
    (_set("strokes[1].time", 1.5), "strokes[1].time", "[0, 1]"),
    # An untimed key is placed on the STC; with no STC in the file it needs a time.
    (
        lambda d: _set("strokes[1].time", ...)(_set("strokes[0].role", "wave")(d)),
        "strokes[1].time",
        "needs a 'time'",
    ),
    (_set("strokes[1].name", ["k"]), "strokes[1].name", "must be a string"),
    (_set("strokes[1].parameterisation", "speed"), "strokes[1].parameterisation", "unknown"),
]


@pytest.mark.parametrize(("mutate", "where", "problem"), ERROR_CASES)
def test_every_error_names_its_place(mutate: Any, where: str, problem: str) -> None:
    doc = mutate(copy.deepcopy(base_doc()))
    with pytest.raises(StrokeFileError) as info:
        load(doc)
    err = info.value
    assert (err.source, err.where) == ("doc.json", where)
    assert problem in err.problem
    assert str(err).startswith("doc.json: ")


@pytest.mark.parametrize(
    ("text", "where", "problem"),
    [
        (
            '{"format": "stc-stroke",\n  "version": 1,,}',
            "line 2 column 16",
            "invalid JSON",
        ),  # the stray comma
        ("", "line 1 column 1", "invalid JSON"),
        ('{"format": NaN}', "", "NaN is not allowed"),
        ('{"format": Infinity}', "", "Infinity is not allowed"),
        ('{"format": "a", "format": "b"}', "", "duplicate key 'format'"),
        ("[" * 100_000 + "]" * 100_000, "", "invalid JSON"),
    ],
)
def test_invalid_json(text: str, where: str, problem: str) -> None:
    with pytest.raises(StrokeFileError) as info:
        loads_stroke_json(text, source="x.json")
    assert info.value.where == where
    assert problem in info.value.problem


def test_huge_numbers_are_not_finite() -> None:
    doc = base_doc()
    text = json.dumps(doc).replace("[2, 1]", "[2, 1e999]")
    with pytest.raises(StrokeFileError, match="finite number") as info:
        loads_stroke_json(text)
    assert info.value.where == "strokes[0].points[2][1]"
    text = json.dumps(doc).replace("[2, 1]", "[2, 1" + "0" * 400 + "]")
    with pytest.raises(StrokeFileError, match="finite number"):
        loads_stroke_json(text)


def test_non_utf8_bytes() -> None:
    with pytest.raises(StrokeFileError, match="not UTF-8"):
        loads_stroke_json(b'{"a": "\xff"}')


def test_utf8_bom_is_accepted() -> None:
    assert loads_stroke_json(b"\xef\xbb\xbf" + json.dumps(base_doc()).encode()).name == "test"


def test_size_limits(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    text = json.dumps(base_doc())
    monkeypatch.setattr(io_common, "MAX_FILE_BYTES", len(text) - 1)
    with pytest.raises(StrokeFileError, match="larger than the limit"):
        loads_stroke_json(text)
    path = tmp_path / "big.json"
    path.write_text(text)
    with pytest.raises(StrokeFileError, match="larger than the limit"):
        read_stroke_file(path)
    monkeypatch.setattr(io_common, "MAX_FILE_BYTES", 64 * 1024 * 1024)
    monkeypatch.setattr(sfm, "MAX_POINTS_PER_STROKE", 2)
    with pytest.raises(StrokeFileError, match="more samples than the limit") as info:
        loads_stroke_json(text)
    assert info.value.where == "strokes[0].points"


def test_file_level_errors(tmp_path: Path) -> None:
    with pytest.raises(StrokeFileError, match=r"unknown stroke file type '\.txt'"):
        read_stroke_file(tmp_path / "a.txt")
    with pytest.raises(StrokeFileError, match="cannot read"):
        read_stroke_file(tmp_path / "missing.json")
    (tmp_path / "d.json").mkdir()
    with pytest.raises(StrokeFileError, match="cannot read"):
        read_stroke_file(tmp_path / "d.json")
    with pytest.raises(StrokeFileError, match="carries its own placement"):
        read_stroke_file(package_data_path("strokes", "keys.json"), camera="Cam")
    sf = load(base_doc())
    with pytest.raises(StrokeFileError, match=r"written as \.json only"):
        write_stroke_file(sf, tmp_path / "out.svg")


# -- Plane and records ----------------------------------------------------------------
def test_plane_geometry() -> None:
    p = Plane((1, 2, 3), (2, 0, 0), (0, 0, 3))
    assert p.normal == (0.0, -1.0, 0.0)
    assert p.view_direction == (0.0, 1.0, 0.0)
    rng = np.random.default_rng(0)
    ab = rng.normal(size=(4, 5, 2))
    w = p.to_world(ab)
    assert w.shape == (4, 5, 3)
    np.testing.assert_allclose(w[..., 0], 1 + 2 * ab[..., 0], rtol=1e-15)
    np.testing.assert_allclose(w[..., 1], 2.0, rtol=0)
    np.testing.assert_allclose(w[..., 2], 3 + 3 * ab[..., 1], rtol=1e-15)
    assert p.to_world([0.0, 0.0]).tolist() == [1.0, 2.0, 3.0]


@pytest.mark.parametrize(
    ("origin", "u", "v", "message"),
    [
        ((0, 0, 0), (0, 0, 0), (0, 0, 1), "zero vector"),
        ((0, 0, 0), (1, 0, 0), (-3, 0, 0), "parallel"),
        ((0, 0, np.nan), (1, 0, 0), (0, 1, 0), "finite"),
        ((0, 0), (1, 0, 0), (0, 1, 0), "3 finite"),
        ((0, 0, 0), ("a", 0, 0), (0, 1, 0), "3 finite"),
    ],
)
def test_bad_planes(origin: Any, u: Any, v: Any, message: str) -> None:
    with pytest.raises(StrokeFileError, match=message):
        Plane(origin, u, v)


def test_to_world_needs_pairs() -> None:
    with pytest.raises(StrokeFileError, match=r"\(\.\.\., 2\)"):
        DEFAULT_PLANE.to_world([1.0, 2.0, 3.0])


def test_record_and_file_invariants() -> None:
    s = Stroke([[0, 0], [1, 1]])
    with pytest.raises(StrokeFileError, match=r"strokes\[0\]\.time: .*needs a 'time'"):
        StrokeFile((StrokeRecord(s, role="key"),), plane=DEFAULT_PLANE)
    StrokeFile((StrokeRecord(s), StrokeRecord(s, role="key")), plane=DEFAULT_PLANE)
    with pytest.raises(StrokeFileError, match="unknown role"):
        StrokeRecord(s, role="tail")
    with pytest.raises(StrokeFileError, match=r"\[0, 1\]"):
        StrokeRecord(s, time=-0.1)
    with pytest.raises(StrokeFileError, match="at least one"):
        StrokeFile((), plane=DEFAULT_PLANE)
    with pytest.raises(StrokeFileError, match="exactly one"):
        StrokeFile((StrokeRecord(s),))
    with pytest.raises(StrokeFileError, match="exactly one"):
        StrokeFile((StrokeRecord(s),), plane=DEFAULT_PLANE, camera="C")


# -- schema agreement (no jsonschema package: compare key sets and enums) -------------
@pytest.fixture(scope="module")
def schema() -> dict[str, Any]:
    schema: dict[str, Any] = json.loads(package_data_path(SCHEMA_FILE).read_text("utf-8"))
    return schema


def test_schema_describes_the_same_format(schema: dict[str, Any]) -> None:
    assert schema["$schema"] == "https://json-schema.org/draft/2020-12/schema"
    assert set(schema["properties"]) == TOP_KEYS
    stroke = schema["$defs"]["stroke"]
    plane = schema["$defs"]["plane"]
    assert set(stroke["properties"]) == STROKE_KEYS
    assert set(plane["properties"]) == PLANE_KEYS
    assert tuple(stroke["properties"]["role"]["enum"]) == ROLES
    assert stroke["properties"]["points"]["maxItems"] == sfm.MAX_POINTS_PER_STROKE
    assert schema["properties"]["format"]["const"] == sfm.FORMAT_NAME
    assert schema["properties"]["version"]["const"] == sfm.FORMAT_VERSION
    assert schema["additionalProperties"] is False
    assert stroke["additionalProperties"] is False
    assert plane["additionalProperties"] is False


def _documents() -> list[tuple[str, dict[str, Any]]]:
    docs = [(p.name, json.loads(p.read_text(encoding="utf-8"))) for p in EXAMPLES]
    docs.append(("written", json.loads(dumps_stroke_json(_random_file(0, True)))))
    return docs


@pytest.mark.parametrize(
    ("name", "doc"), _documents(), ids=lambda x: x if isinstance(x, str) else ""
)
def test_files_agree_with_schema_keys(
    schema: dict[str, Any], name: str, doc: dict[str, Any]
) -> None:
    assert set(schema["required"]) <= set(doc) <= set(schema["properties"]), name
    assert sum(k in doc for k in ("plane", "camera")) == 1
    sd = schema["$defs"]["stroke"]
    for s in doc["strokes"]:
        assert set(sd["required"]) <= set(s) <= set(sd["properties"])
        assert s.get("role", "stc") in sd["properties"]["role"]["enum"]
        if s.get("role") == "key":
            assert "time" in s
    if "plane" in doc:
        assert set(doc["plane"]) == set(schema["$defs"]["plane"]["required"])


# -- fuzzing: only StrokeFileError, whatever the input ---------------------------------
json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=5),
    lambda kids: (
        st.lists(kids, max_size=4)
        | st.dictionaries(
            st.sampled_from([*TOP_KEYS, *STROKE_KEYS, *PLANE_KEYS, "x"]), kids, max_size=5
        )
    ),
    max_leaves=20,
)


def _only_stroke_file_errors(data: str | bytes) -> None:
    with contextlib.suppress(StrokeFileError):
        loads_stroke_json(data, source="fuzz")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_stroke_file_error(data: bytes) -> None:
    _only_stroke_file_errors(data)


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(json_values)
def test_random_json_raises_only_stroke_file_error(value: object) -> None:
    _only_stroke_file_errors(json.dumps(value))


@settings(max_examples=200, deadline=None)
@given(
    st.sampled_from(
        [
            "format",
            "version",
            "strokes",
            "plane",
            "fps",
            "frame_range",
            "plane.u",
            "strokes[0]",
            "strokes[0].points",
            "strokes[0].t",
            "strokes[0].points[1]",
            "strokes[0].pressure",
            "strokes[1].time",
            "strokes[1].role",
        ]
    ),
    json_values,
)
def test_mutated_documents_raise_only_stroke_file_error(path: str, value: object) -> None:
    _only_stroke_file_errors(json.dumps(_set(path, value)(base_doc())))


# -- inspect ---------------------------------------------------------------------------
def test_summaries_are_plain_json_with_independent_figures() -> None:
    from space_time_sketch.stc_core.io.summary import summarise_stroke_file

    pts = np.array([[0, 0], [0, 0], [0, 0], [3, 4], [3, 4], [3, 10]], dtype=float)
    t = np.array([0.0, 0.1, 0.3, 0.5, 0.75, 1.5])
    sf = StrokeFile(
        (StrokeRecord(Stroke(pts, times=t), name="a"), StrokeRecord(Stroke(pts), "key", 0.25)),
        plane=DEFAULT_PLANE,
        fps=24.0,
    )
    d = json.loads(json.dumps(summarise_stroke_file(sf)))  # survives plain JSON
    a, b = d["strokes"]
    assert d["stroke_count"] == 2 and d["placement"]["view_direction"] == [0.0, 1.0, 0.0]
    assert (a["point_count"], a["raw_sample_count"], b["raw_sample_count"]) == (3, 6, 6)
    assert a["length"] == pytest.approx(11.0, rel=1e-15)
    assert a["duration"] == pytest.approx(1.5, abs=1e-15)
    assert a["total_dwell"] == pytest.approx(0.3 + 0.25, abs=1e-15)
    assert (b["duration"], b["total_dwell"], b["role"], b["time"]) == (None, 0.0, "key", 0.25)
    assert a["parameterisation"] == b["parameterisation"] == "uniform"


def test_svg_strokes_summarise_as_arc_length() -> None:
    from space_time_sketch.stc_core.io.summary import summarise_stroke

    sf = read_stroke_file(package_data_path("strokes", "curve.svg"))
    assert {summarise_stroke(r)["parameterisation"] for r in sf.strokes} == {"arc_length"}
    # and the parameterisation survives a JSON round trip
    back = loads_stroke_json(dumps_stroke_json(sf))
    assert back == sf
    assert [r.parameterisation for r in back.strokes] == ["arc_length"] * 2


def test_example_in_the_docs_is_valid() -> None:
    doc = Path(__file__).resolve().parents[2] / "docs" / "stroke-format.md"
    text = doc.read_text(encoding="utf-8")
    block = text.split("```json\n", 1)[1].split("```", 1)[0]
    sf = loads_stroke_json(block, source=str(doc))
    assert [r.role for r in sf.strokes] == ["key", "stc"]
