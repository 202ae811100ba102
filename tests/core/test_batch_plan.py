"""Batch planning without Blender: inputs -> shots, worker command lines, up-to-date checks."""

from __future__ import annotations

import os
import sys
import types
from pathlib import Path

import pytest
from space_time_sketch.addon.batch import plan, runner, worker
from space_time_sketch.addon.errors import ConvertError
from space_time_sketch.stc_core.io.manifest import ShotDefaults


def test_inputs_become_shots_with_the_command_line_defaults(tmp_path: Path) -> None:
    d = ShotDefaults(rig=Path("r.blend"), line=("a", "b"), frames=(1, 9), output_dir=tmp_path)
    shots = plan.shots_from_inputs(["x/one.json", "y/two.inkml"], d, output=None)
    assert [s.output for s in shots] == [tmp_path / "one.blend", tmp_path / "two.blend"]
    assert [(s.index, s.row) for s in shots] == [(0, 1), (1, 2)]
    assert all(s.frames == (1, 9) and s.rig == Path("r.blend") for s in shots)
    with pytest.raises(ConvertError, match=r"both write one\.blend"):
        plan.shots_from_inputs(["x/one.json", "y/one.json"], d, output=None)
    with pytest.raises(ConvertError, match="--rig is required"):
        plan.shots_from_inputs(["a.json"], ShotDefaults(line=("a", "b")), output=Path("o.blend"))
    with pytest.raises(ConvertError, match="--output takes one input"):
        plan.shots_from_inputs(
            ["a.json", "b.json"],
            ShotDefaults(rig=Path("r"), line=("a", "b")),
            output=Path("o.blend"),
        )


def test_skip_existing_needs_every_output_newer_than_input_and_rig(tmp_path: Path) -> None:
    src, rig, out = tmp_path / "s.json", tmp_path / "r.blend", tmp_path / "s.blend"
    for p in (src, rig):
        p.write_text("x")
    d = ShotDefaults(rig=rig, line=("a", "b"), output_dir=tmp_path)
    (shot,) = plan.shots_from_inputs([src], d, output=None)
    with_preview = runner.BatchSettings(previews=(Path("p.gif"),))
    assert not runner.up_to_date(shot, runner.BatchSettings())  # no output yet
    out.write_text("blend")
    t = src.stat().st_mtime_ns
    os.utime(out, ns=(t + 10**9, t + 10**9))
    assert runner.up_to_date(shot, runner.BatchSettings())
    assert not runner.up_to_date(shot, with_preview)  # its preview is missing
    os.utime(rig, ns=(t + 2 * 10**9, t + 2 * 10**9))  # the rig changed since
    assert not runner.up_to_date(shot, runner.BatchSettings())


def test_workers_are_this_python_or_the_blender_binary(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delitem(sys.modules, "bpy", raising=False)
    cmd = worker.worker_command()
    assert cmd[:2] == [sys.executable, "-c"]
    assert "addon.batch import serve" in cmd[2]
    fake = types.SimpleNamespace(app=types.SimpleNamespace(binary_path="/opt/blender/blender"))
    monkeypatch.setitem(sys.modules, "bpy", fake)
    cmd = worker.worker_command()
    assert cmd[:4] == ["/opt/blender/blender", "--background", "--factory-startup", "--python-expr"]
    assert cmd[4].endswith("raise SystemExit(serve.main())")


def test_temp_files_of_a_killed_worker_match_the_converter_s_names() -> None:
    # Ours, and the one Blender writes while saving it (renamed when the save ends).
    assert worker.temp_paths_of(4242, ["/out/shot_010.blend"]) == [
        Path("/out/.shot_010.stc-tmp-4242.blend"),
        Path("/out/.shot_010.stc-tmp-4242.blend@"),
    ]
