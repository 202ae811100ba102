"""The ``stc`` command without Blender: inspect, help, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from space_time_sketch.addon.batch import cli
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.strokes.stroke import PARAMETERISATIONS


def run(capsys: pytest.CaptureFixture[str], *args: str) -> tuple[int, str, str]:
    rc = cli.main(list(args))
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.mark.parametrize("kind", ["path", "bounce", "roll"])
def test_inspect_explains_each_bundled_classification(
    capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    rc, out, _ = run(capsys, "inspect", str(package_data_path("strokes", f"{kind}.json")))
    assert rc == 0
    report = json.loads(out)
    (stroke,) = report["strokes"]
    assert stroke["point_count"] > 100
    assert stroke["duration"] > 0
    cls = stroke["classification"]
    assert cls["kind"] == kind
    assert cls["reason"]
    assert cls["thresholds"]
    if kind == "bounce":
        assert len(cls["singular_points"]) >= 1
        for sp in cls["singular_points"]:
            assert 0.0 < sp["u"] < 1.0
            assert len(sp["position"]) == 2
            assert sp["dwell"] >= 0.0
    if kind == "roll":
        assert cls["intersections"]["count"] >= 1
        u_a, u_b = cls["intersections"]["listed"][0]["u"]
        assert 0.0 < u_a < u_b < 1.0


def test_inspect_mode_override_wins(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(package_data_path("strokes", "bounce.json"))
    rc, out, _ = run(capsys, "inspect", "--mode", "path", path)
    assert rc == 0
    assert json.loads(out)["strokes"][0]["classification"]["kind"] == "path"


def test_inspect_several_files_gives_a_list(capsys: pytest.CaptureFixture[str]) -> None:
    paths = [str(package_data_path("strokes", n)) for n in ("keys.json", "wave.json")]
    rc, out, _ = run(capsys, "inspect", *paths)
    assert rc == 0
    reports = json.loads(out)
    assert [r["stroke_count"] for r in reports] == [3, 1]
    # Key and wave strokes are not space-time curves: no classification.
    assert all(s["classification"] is None for r in reports for s in r["strokes"])


def test_bad_file_exits_2_with_one_line(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "stc-stroke", "version": 1, "plane": 3, "strokes": []}')
    rc, out, err = run(capsys, "inspect", str(bad))
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("stc: error:")
    assert "bad.json" in lines[0]


def test_missing_file_exits_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    rc, _, err = run(capsys, "inspect", str(tmp_path / "nope.json"))
    assert rc == 2
    assert "nope.json" in err


def test_console_script_help_and_version() -> None:
    stc = Path(sys.executable).with_name("stc")
    for args in (["--help"], ["inspect", "--help"], ["convert", "--help"], ["demo", "--help"]):
        proc = subprocess.run([str(stc), *args], capture_output=True, text=True, check=False)
        assert proc.returncode == 0, proc.stderr
        assert "usage: stc" in proc.stdout
    proc = subprocess.run([str(stc), "--version"], capture_output=True, text=True, check=False)
    assert proc.returncode == 0
    assert proc.stdout.startswith("stc 0.1.0")


def test_usage_error_exits_2() -> None:
    stc = Path(sys.executable).with_name("stc")
    proc = subprocess.run([str(stc), "frobnicate"], capture_output=True, text=True, check=False)
    assert proc.returncode == 2


# -- closed pipes, help, exit codes ---------------------------------------------------------
def _stc() -> str:
    return str(Path(sys.executable).with_name("stc"))


def test_a_closed_pipe_ends_quietly_with_0() -> None:
    path = str(package_data_path("strokes", "bounce.json"))
    # The reader is gone before stc writes a byte: its first write meets a closed pipe.
    proc = subprocess.Popen(
        [_stc(), "inspect", path, path, path, "--compact"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    assert proc.stdout is not None and proc.stderr is not None
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) == 0, err
    assert err == ""


def test_inspect_into_head_prints_no_internal_error() -> None:
    path = str(package_data_path("strokes", "bounce.json"))
    script = f'"{_stc()}" inspect "{path}" --compact | head -c 600; exit "${{PIPESTATUS[0]}}"'
    proc = subprocess.run(["bash", "-c", script], capture_output=True, text=True, check=False)
    assert proc.returncode == 0, proc.stderr
    assert "internal error" not in proc.stderr and "BrokenPipe" not in proc.stderr
    assert len(proc.stdout) == 600


def _flat(text: str) -> str:
    return " ".join(text.split())


def test_help_has_examples_and_the_documented_exit_codes() -> None:
    from space_time_sketch.addon.batch import exits

    docs = (Path(__file__).resolve().parents[2] / "docs" / "batches.md").read_text(encoding="utf-8")
    for args in (["--help"], ["convert", "--help"]):
        proc = subprocess.run([_stc(), *args], capture_output=True, text=True, check=False)
        assert proc.returncode == 0
        assert "examples:" in proc.stdout and "stc convert --manifest" in proc.stdout
        assert _flat(exits.EXIT_CODES_HELP) in _flat(proc.stdout)
    assert _flat(exits.EXIT_CODES_HELP) in _flat(docs)
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text(encoding="utf-8")
    assert _flat(exits.EXIT_CODES_HELP) in _flat(readme)
    for code in (0, 1, 2, 130):
        assert f"{code} " in exits.EXIT_CODES_HELP


def test_error_classes_map_to_exit_codes_by_one_table() -> None:
    from space_time_sketch.addon import errors as addon_errors
    from space_time_sketch.addon.batch import exits
    from space_time_sketch.stc_core import errors as core_errors

    bad_input = [
        cls
        for module in (core_errors, addon_errors)
        for cls in vars(module).values()
        if isinstance(cls, type) and issubclass(cls, core_errors.StcError)
    ]
    assert len(bad_input) >= 15
    for cls in bad_input:
        exc = cls("f", "w", "p") if cls is core_errors.StrokeFileError else None
        exc = exc or (cls("f", 1, "c", "p") if cls is core_errors.ManifestError else cls("x"))
        assert exits.classify(exc) == (2, "bad input"), cls
    # A preview failing on a shot that converted is ours, not the user's.
    assert exits.classify(addon_errors.PreviewRenderError("p.png: failed")) == (1, "internal")
    assert exits.classify(addon_errors.PreviewError("--preview: bad path")) == (2, "bad input")
    assert exits.classify(addon_errors.WorkerError("died")) == (1, "internal")
    assert exits.classify(RuntimeError()) == (1, "internal")
    assert exits.classify(KeyboardInterrupt()) == (130, "interrupted")
    assert exits.batch_exit_code(["bad input", "internal", None]) == 1
    assert exits.batch_exit_code(["bad input"]) == 2
    assert exits.batch_exit_code([]) == 0


def test_an_internal_error_exits_1_and_says_so(
    capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    def broken(*_: object, **__: object) -> None:
        raise RuntimeError("a bug")

    monkeypatch.setattr(cli, "summarise_stroke_file", broken)
    rc, _, err = run(capsys, "inspect", str(package_data_path("strokes", "keys.json")))
    assert rc == 1
    assert err.strip() == "stc: internal error: RuntimeError: a bug"


@pytest.mark.parametrize(
    ("args", "match"),
    [
        (["--manifest", "m.csv", "a.json"], "not both"),
        (["a.json"], "--output"),
        (
            ["--rig", "r.blend", "--line", "a:b", "--output-dir", ".", "--shard", "3/3", "a.json"],
            "--shard",
        ),
        (["--line", "a", "--rig", "r.blend", "--output", "o.blend", "a.json"], "FROM_BONE:TO_BONE"),
        (
            ["--fps", "-3", "--rig", "r.blend", "--line", "a:b", "--output", "o.blend", "a.json"],
            "--fps",
        ),
    ],
)
def test_bad_convert_requests_fail_before_blender_starts(
    capsys: pytest.CaptureFixture[str],
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    args: list[str],
    match: str,
) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a.json").write_text("{}")
    (tmp_path / "m.csv").write_text("input\na.json\n")
    rc, out, err = run(capsys, "convert", *args)
    assert rc == 2 and out == ""
    assert err.startswith("stc: error:") and match in err and len(err.splitlines()) == 1
    assert "bpy" not in sys.modules or "bpy" in _PRELOADED


def test_a_bad_manifest_names_the_row_and_column(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    m = tmp_path / "shots.csv"
    m.write_text("input,rig,line,frames\na.json,r.blend,a:b,1:9\nb.json,r.blend,a:b,9:1\n")
    rc, _, err = run(capsys, "convert", "--manifest", str(m), "--output-dir", str(tmp_path))
    assert rc == 2
    problem = "expected START:END with START < END, got '9:1'"
    assert err.strip() == f"stc: error: {m}: row 2: column 'frames': {problem}"


_PRELOADED = set(sys.modules)


def test_convert_takes_the_parameterisation_and_play_as_drawn_choices(tmp_path: Path) -> None:
    """``--parameterisation`` offers exactly the stroke parameterisations; ``--frames drawn``
    and ``--play-as-drawn`` ask for the same shots; both reach every planned shot."""
    src = tmp_path / "a.json"
    src.write_text("{}")
    common = ["convert", str(src), "--rig", "r.blend", "--line", "a:b", "--output-dir"]
    parser = cli.build_parser()
    for p in PARAMETERISATIONS:
        args = parser.parse_args([*common, str(tmp_path), "--parameterisation", p])
        assert [s.parameterisation for s in cli._plan(args)] == [p]
    with pytest.raises(SystemExit):
        parser.parse_args([*common, str(tmp_path), "--parameterisation", "speed"])
    by_frames = cli._plan(parser.parse_args([*common, str(tmp_path), "--frames", "drawn"]))
    by_flag = cli._plan(parser.parse_args([*common, str(tmp_path), "--play-as-drawn"]))
    assert by_frames == by_flag and by_flag[0].frames == "drawn"
    assert cli._plan(parser.parse_args([*common, str(tmp_path)]))[0].parameterisation is None


def test_play_as_drawn_and_an_explicit_range_are_refused_together(
    capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    src = tmp_path / "a.json"
    src.write_text("{}")
    rc, _, err = run(
        capsys, "convert", str(src), "--rig", "r.blend", "--line", "a:b",
        "--output-dir", str(tmp_path), "--frames", "1:9", "--play-as-drawn",
    )  # fmt: skip
    assert rc == 2
    assert err.strip() == "stc: error: give --frames START:END or --play-as-drawn, not both"


def test_dynamics_reaches_every_planned_shot_and_the_worker_request(tmp_path: Path) -> None:
    """``--dynamics F:D[:FALLOFF]`` (falloff 1 when left out) goes into each shot and the
    request a worker converts from; without it no shot has follow-through."""
    from space_time_sketch.addon.batch.runner import BatchSettings, convert_request

    a, b = tmp_path / "a.json", tmp_path / "b.json"
    a.write_text("{}")
    b.write_text("{}")
    common = ["convert", str(a), str(b), "--rig", "r.blend", "--line", "a:b", "--output-dir"]
    parser = cli.build_parser()
    shots = cli._plan(parser.parse_args([*common, str(tmp_path), "--dynamics", "1.5:0.2"]))
    assert [s.dynamics for s in shots] == [(1.5, 0.2, 1.0)] * 2
    shots = cli._plan(parser.parse_args([*common, str(tmp_path), "--dynamics", "2:0.3:4"]))
    assert shots[0].dynamics == (2.0, 0.3, 4.0)
    request = convert_request(shots[0], BatchSettings())
    assert request["dynamics"] == [2.0, 0.3, 4.0]
    assert cli._plan(parser.parse_args([*common, str(tmp_path)]))[0].dynamics is None


@pytest.mark.parametrize(
    ("value", "problem"),
    [
        ("0:0.3", "frequency must be a positive number of Hz"),
        ("-1:0.3", "frequency must be a positive number of Hz"),
        ("fast:0.3", "expected FREQUENCY:DAMPING[:FALLOFF] numbers"),
        ("2", "expected FREQUENCY:DAMPING[:FALLOFF] numbers"),
        ("2:0.3:1:5", "expected FREQUENCY:DAMPING[:FALLOFF] numbers"),
        ("2:-0.1", "damping must be a ratio ≥ 0"),
        ("2:0.3:0", "falloff must be a positive ratio"),
        ("2:nan", "expected FREQUENCY:DAMPING[:FALLOFF] numbers"),
        ("inf:0.3", "expected FREQUENCY:DAMPING[:FALLOFF] numbers"),
    ],
)
def test_bad_dynamics_is_a_usage_error_naming_the_option(
    capsys: pytest.CaptureFixture[str], tmp_path: Path, value: str, problem: str
) -> None:
    src = tmp_path / "a.json"
    src.write_text("{}")
    rc, out, err = run(
        capsys, "convert", str(src), "--rig", "r.blend", "--line", "a:b",
        "--output-dir", str(tmp_path), f"--dynamics={value}",
    )  # fmt: skip
    assert rc == 2 and out == ""
    assert err.startswith("stc: error: --dynamics: ") and problem in err
    assert len(err.splitlines()) == 1
