"""Shot manifests (.json and .csv): columns, defaults, errors naming row and column, shards."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st
from space_time_sketch.stc_core.errors import ManifestError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.manifest import (
    COLUMNS,
    ShotDefaults,
    ShotSpec,
    parse_shard,
    read_manifest,
    select_shard,
)
from space_time_sketch.stc_core.solve import MODES

SCHEMA = "stc-manifest-1.schema.json"


def _json(tmp: Path, shots: list[dict[str, object]], **top: object) -> Path:
    p = tmp / "shots.json"
    doc = {"format": "stc-manifest", "version": 1, "shots": shots, **top}
    p.write_text(json.dumps(doc))
    return p


def _csv(tmp: Path, text: str) -> Path:
    p = tmp / "shots.csv"
    p.write_text(text)
    return p


FULL_ROW = {
    "input": "a.json",
    "rig": "rigs/hero.blend",
    "armature": "Hero",
    "line": "tail:head",
    "camera": "Cam",
    "frames": "10:58",
    "fps": 30,
    "mode": "bounce",
    "parameterisation": "arc_length",
    "dynamics": "1.5:0.2:3",
    "output": "out/a_final.blend",
}


def test_json_and_csv_give_the_same_shots(tmp_path: Path) -> None:
    from_json = read_manifest(_json(tmp_path, [FULL_ROW]))
    header = ",".join(COLUMNS)
    cells = ",".join(str(FULL_ROW[c]) for c in COLUMNS)
    from_csv = read_manifest(_csv(tmp_path, f"{header}\n{cells}\n"))
    assert from_json == from_csv
    (shot,) = from_json
    # Relative paths are relative to the manifest's folder.
    assert shot.input == tmp_path / "a.json"
    assert shot.rig == tmp_path / "rigs" / "hero.blend"
    assert shot.output == tmp_path / "out" / "a_final.blend"
    assert (shot.line, shot.frames, shot.fps, shot.mode) == (
        ("tail", "head"),
        (10, 58),
        30.0,
        "bounce",
    )
    assert (shot.armature, shot.camera, shot.index, shot.row) == ("Hero", "Cam", 0, 1)
    assert shot.parameterisation == "arc_length"
    assert shot.dynamics == (1.5, 0.2, 3.0)


def test_missing_columns_and_empty_cells_take_the_command_line_defaults(tmp_path: Path) -> None:
    defaults = ShotDefaults(
        rig=Path("/rigs/r.blend"),
        line=("a", "b"),
        frames=(1, 24),
        fps=24.0,
        mode="path",
        camera="Main",
        output_dir=Path("/out"),
    )
    path = _csv(tmp_path, "input,rig,frames\nx.json,,\ny.json,own.blend,5:9\n")
    x, y = read_manifest(path, defaults)
    assert (x.rig, x.frames, x.output) == (Path("/rigs/r.blend"), (1, 24), Path("/out/x.blend"))
    assert (y.rig, y.frames, y.output) == (tmp_path / "own.blend", (5, 9), Path("/out/y.blend"))
    assert all(
        (s.line, s.fps, s.mode, s.camera) == (("a", "b"), 24.0, "path", "Main") for s in (x, y)
    )
    assert [s.index for s in (x, y)] == [0, 1]


@pytest.mark.parametrize(
    ("row", "column", "match"),
    [
        ({"input": "a.json", "frames": "9:3"}, "frames", "START < END"),
        ({"input": "a.json", "frames": [1.5, 3]}, "frames", "integers"),
        ({"input": "a.json", "fps": -2}, "fps", "positive"),
        ({"input": "a.json", "fps": True}, "fps", "positive"),
        ({"input": "a.json", "mode": "fly"}, "mode", "unknown mode"),
        ({"input": "a.json", "line": "head"}, "line", "FROM_BONE:TO_BONE"),
        ({"input": "a.json", "output": "a.fbx"}, "output", ".blend"),
        ({"input": "a.json", "armature": 3}, "armature", "non-empty string"),
        ({"input": "a.json", "speed": 2}, "speed", "unknown column"),
        ({"rig": "r.blend"}, "input", "missing"),
    ],
)
def test_every_bad_cell_names_its_row_and_column(
    tmp_path: Path, row: dict[str, object], column: str, match: str
) -> None:
    good = {"input": "ok.json"}
    path = _json(tmp_path, [good, good | {"input": "ok2.json"}, row])
    defaults = ShotDefaults(rig=Path("r.blend"), line=("a", "b"), output_dir=tmp_path)
    with pytest.raises(ManifestError, match=match) as info:
        read_manifest(path, defaults)
    assert (info.value.row, info.value.column) == (3, column)
    assert str(info.value).startswith(f"{path}: row 3: column {column!r}: ")


@pytest.mark.parametrize(
    ("column", "defaults"),
    [
        ("rig", ShotDefaults(line=("a", "b"), output_dir=Path("/o"))),
        ("line", ShotDefaults(rig=Path("r.blend"), output_dir=Path("/o"))),
        ("output", ShotDefaults(rig=Path("r.blend"), line=("a", "b"))),
    ],
)
def test_a_column_missing_everywhere_says_which_option_gives_it(
    tmp_path: Path, column: str, defaults: ShotDefaults
) -> None:
    with pytest.raises(ManifestError, match="no --") as info:
        read_manifest(_csv(tmp_path, "input\na.json\n"), defaults)
    assert (info.value.row, info.value.column) == (1, column)


def test_two_rows_writing_one_output_are_refused(tmp_path: Path) -> None:
    path = _csv(tmp_path, "input,rig,line\nd1/a.json,r.blend,a:b\nd2/a.json,r.blend,a:b\n")
    with pytest.raises(ManifestError, match="same output as row 1") as info:
        read_manifest(path, ShotDefaults(output_dir=tmp_path))
    assert (info.value.row, info.value.column) == (2, "output")


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ("input,colour\na.json,red\n", "unknown column"),
        ("input,input\na.json,b.json\n", "twice"),
        ("input\n", "no shots"),
        ("", "no header"),
        ("input,rig\na.json,r.blend,extra\n", "3 cells for 2 columns"),
    ],
)
def test_bad_csv_tables(tmp_path: Path, text: str, match: str) -> None:
    with pytest.raises(ManifestError, match=match):
        read_manifest(_csv(tmp_path, text), ShotDefaults(rig=Path("r"), line=("a", "b")))


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ([], "JSON object"),
        ({"format": "stc-stroke", "version": 1, "shots": [{"input": "a"}]}, "format"),
        ({"format": "stc-manifest", "version": 2, "shots": [{"input": "a"}]}, "version"),
        ({"format": "stc-manifest", "version": 1, "shots": []}, "non-empty"),
        ({"format": "stc-manifest", "version": 1, "shots": [3]}, "row 1: must be an object"),
        ({"format": "stc-manifest", "version": 1, "shots": [], "extra": 1}, "unknown key"),
    ],
)
def test_bad_json_documents(tmp_path: Path, doc: object, match: str) -> None:
    p = tmp_path / "m.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(ManifestError, match=match):
        read_manifest(p)


def test_wrong_suffix_and_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ManifestError, match=r"\.json or \.csv"):
        read_manifest(tmp_path / "shots.yaml")
    with pytest.raises(ManifestError, match="cannot read"):
        read_manifest(tmp_path / "none.csv")


def test_schema_lists_the_columns_and_modes_the_reader_accepts() -> None:
    schema = json.loads(package_data_path(SCHEMA).read_text(encoding="utf-8"))
    shot = schema["$defs"]["shot"]
    assert tuple(shot["properties"]) == COLUMNS
    assert shot["required"] == ["input"]
    assert set(shot["properties"]["mode"]["enum"]) - {None} == set(MODES)


def test_a_manifest_the_reader_accepts_validates_against_the_schema(tmp_path: Path) -> None:
    jsonschema = pytest.importorskip("jsonschema")
    schema = json.loads(package_data_path(SCHEMA).read_text(encoding="utf-8"))
    rows = [FULL_ROW, {"input": "b.json", "frames": [1, 5], "line": ["x", "y"], "fps": None}]
    path = _json(tmp_path, rows)
    read_manifest(path, ShotDefaults(rig=Path("r.blend"), line=("a", "b"), output_dir=tmp_path))
    jsonschema.validate(json.loads(path.read_text()), schema)
    bad = json.loads(path.read_text()) | {"shots": [{"input": "a", "speed": 1}]}
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(bad, schema)


def _spec(i: int) -> ShotSpec:
    return ShotSpec(i, i + 1, Path(f"{i}.json"), Path("r.blend"), ("a", "b"), Path(f"{i}.blend"))


@given(n_shots=st.integers(0, 60), n=st.integers(1, 8))
def test_shards_split_a_manifest_into_disjoint_parts_that_cover_it(n_shots: int, n: int) -> None:
    shots = [_spec(i) for i in range(n_shots)]
    parts = [select_shard(shots, (i, n)) for i in range(n)]
    assert sorted(s.index for p in parts for s in p) == list(range(n_shots))
    for i, part in enumerate(parts):
        assert all(s.index % n == i for s in part)
        assert [s.index for s in part] == sorted(s.index for s in part)  # manifest order kept
    assert select_shard(shots, None) == shots


@pytest.mark.parametrize("text", ["3/3", "-1/2", "1", "a/b", "0/0", "1/"])
def test_bad_shards_are_refused(text: str) -> None:
    with pytest.raises(ValueError, match="--shard"):
        parse_shard(text)


def test_frames_drawn_and_the_parameterisation_column(tmp_path: Path) -> None:
    """``frames`` may be ``drawn`` (play as drawn); ``parameterisation`` is one of the
    stroke parameterisations, else the command line's default, else None (the file's)."""
    defaults = ShotDefaults(rig=Path("/r.blend"), line=("a", "b"), parameterisation="time")
    m = _csv(
        tmp_path,
        "input,frames,parameterisation,output\na.json,drawn,uniform,a.blend\nb.json,,,b.blend\n",
    )
    a, b = read_manifest(m, defaults)
    assert (a.frames, a.parameterisation) == ("drawn", "uniform")
    assert (b.frames, b.parameterisation) == (None, "time")
    (c,) = read_manifest(_json(tmp_path, [{**FULL_ROW, "frames": "drawn"}]))
    assert c.frames == "drawn"
    bad = _csv(tmp_path, "input,rig,line,parameterisation\na.json,r.blend,a:b,speed\n")
    with pytest.raises(ManifestError) as err:
        read_manifest(bad, ShotDefaults(output_dir=tmp_path))
    assert (err.value.row, err.value.column) == (1, "parameterisation")
    assert "unknown parameterisation 'speed' (choose from uniform, time, arc_length)" in str(
        err.value
    )
    bad = _csv(tmp_path, "input,rig,line,frames\na.json,r.blend,a:b,all\n")
    with pytest.raises(ManifestError, match="expected START:END integers or 'drawn', got 'all'"):
        read_manifest(bad, ShotDefaults(output_dir=tmp_path))


def test_dynamics_column_adds_follow_through_and_bad_values_name_the_column(
    tmp_path: Path,
) -> None:
    """``dynamics`` is FREQUENCY:DAMPING[:FALLOFF] (JSON: also a list), else ``--dynamics``."""
    defaults = ShotDefaults(rig=Path("/r.blend"), line=("a", "b"), dynamics=(2.0, 0.3, 1.0))
    a, b = read_manifest(
        _csv(tmp_path, "input,dynamics,output\na.json,1:0.2,a.blend\nb.json,,b.blend\n"),
        defaults,
    )
    assert (a.dynamics, b.dynamics) == ((1.0, 0.2, 1.0), (2.0, 0.3, 1.0))
    (c,) = read_manifest(
        _json(tmp_path, [{"input": "c.json", "dynamics": [4, 0.5, 2]}]),
        ShotDefaults(rig=Path("/r.blend"), line=("a", "b"), output_dir=tmp_path),
    )
    assert c.dynamics == (4.0, 0.5, 2.0)
    for cell, problem in [
        ("0:0.3", "frequency must be a positive number"),
        ("2:-1", "damping must be a ratio"),
        ("2:0.3:0", "falloff must be a positive ratio"),
        ("fast", "expected FREQUENCY:DAMPING[:FALLOFF]"),
        ("1:2:3:4", "expected FREQUENCY:DAMPING[:FALLOFF]"),
    ]:
        bad = _csv(tmp_path, f"input,rig,line,dynamics\na.json,r.blend,a:b,{cell}\n")
        with pytest.raises(ManifestError) as err:
            read_manifest(bad, ShotDefaults(output_dir=tmp_path))
        assert (err.value.row, err.value.column) == (1, "dynamics"), cell
        assert problem in str(err.value), cell
