"""The ``stc`` command without Blender: inspect, help, exit codes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
from space_time_sketch.addon.batch import cli
from space_time_sketch.stc_core.io._common import package_data_path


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
