"""Studio batches through the real ``stc`` command: manifests, shards, resumed runs,
reports, rig checks with closest-name hints, a terminal that shows only the tool's lines,
internal failures, and a Python API that leaves the open session alone."""

from __future__ import annotations

import csv
import json
import os
import pty
import re
import select
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.batch import cli, session
from space_time_sketch.addon.batch.convert import ConvertOptions
from space_time_sketch.addon.bridge import compat, keys
from space_time_sketch.addon.errors import ConvertError, PreviewError
from space_time_sketch.addon.preview import solution as solution_preview
from test_data_safety import action_data, add_user_animation, save_rig, write_stroke

STC = Path(sys.executable).with_name("stc")
LINE = "bone.000:bone.005"
TMP_GLOB = ".*.stc-tmp-*"
#: Lines Blender prints while it loads, saves and renders: none may reach the user.
BLENDER_NOISE = ("Read blend", "Saved", "Info:", "render |", "blend   ", "EGL")


def run_stc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(STC), *args], capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def rigs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Two rig files (a 6-bone chain; the first also has a camera 'Cam') and a fake one."""
    tmp = tmp_path_factory.mktemp("rigs")
    a = save_rig(tmp / "rig_a.blend", animated=False)
    bpy.ops.wm.open_mainfile(filepath=str(a), load_ui=False, use_scripts=False)
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    bpy.context.scene.collection.objects.link(cam)
    bpy.ops.wm.save_as_mainfile(filepath=str(a), check_existing=False)
    b = save_rig(tmp / "rig_b.blend", animated=False)
    fake = tmp / "notes.blend"
    fake.write_text("these are my notes, not a .blend file\n")
    return {"a": a, "b": b, "fake": fake}


def _strokes(folder: Path, n: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    return [write_stroke(folder / f"s{i:02d}.json", frame_range=[1, 12]) for i in range(n)]


def _stc_keys(path: Path) -> dict[str, Any]:
    """The keyed numbers of the STC action in *path*."""
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    act = bpy.data.objects["Chain"].animation_data.action
    assert keys.is_stc_action(act), path
    return action_data(act)["curves"]


def _assert_same_keys(a: Path, b: Path) -> None:
    ka, kb = _stc_keys(a), _stc_keys(b)
    assert ka.keys() == kb.keys()
    for name in ka:
        np.testing.assert_allclose(
            np.asarray(ka[name]["co"]), np.asarray(kb[name]["co"]), rtol=0, atol=1e-6
        )


def _report(path: Path) -> dict[str, Any]:
    doc = json.loads(path.read_text())
    assert doc["format"] == "stc-report"
    assert set(doc["counts"]) == {"ok", "skipped", "failed"}
    assert sum(doc["counts"].values()) == len(doc["shots"])
    return doc


# -- a 20-shot manifest: one run, three shards, a resumed run ---------------------------------
def test_manifest_in_three_shards_and_resumed_equals_one_run(
    tmp_path: Path, rigs: dict[str, Path]
) -> None:
    inputs = _strokes(tmp_path / "in", 20)
    inputs[6].write_text('{"format": "stc-stroke", "version": 1, "strokes": [}')  # bad file
    rows = []
    for i, src in enumerate(inputs):
        row = {"input": f"in/{src.name}", "rig": "", "line": "", "frames": ""}
        if i % 2:
            row["rig"] = str(rigs["b"])
        if i == 13:
            row["line"] = "bone.000:Bone.005"  # not a bone of rig_b: 'bone.005' is
        if i % 5 == 0:
            row["frames"] = "1:9"
        rows.append(row)
    manifest = tmp_path / "shots.csv"
    with manifest.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["input", "rig", "line", "frames"])
        writer.writeheader()
        writer.writerows(rows)
    common = ["convert", "--manifest", str(manifest), "--rig", str(rigs["a"]), "--line", LINE]

    one = tmp_path / "one"
    one.mkdir()
    proc = run_stc(*common, "--output-dir", str(one), "--report", str(tmp_path / "one.json"))
    assert proc.returncode == 2, proc.stderr
    whole = _report(tmp_path / "one.json")
    assert whole["counts"] == {"ok": 18, "skipped": 0, "failed": 2}
    status = [s["status"] for s in whole["shots"]]
    assert [i for i, s in enumerate(status) if s == "failed"] == [6, 13]
    assert "s06.json" in whole["shots"][6]["error"]
    assert "did you mean 'bone.005'?" in whole["shots"][13]["error"]
    assert str(rigs["b"]) in whole["shots"][13]["error"]
    for i, shot in enumerate(whole["shots"]):
        assert shot["input"] == str(tmp_path / "in" / f"s{i:02d}.json")
        if shot["status"] == "ok":
            assert shot["frames"] == ([1, 9] if i % 5 == 0 else [1, 12])
            assert shot["bones"] == 6 and shot["keys"] > 0 and shot["seconds"] > 0
            assert shot["kind"] == "path" and shot["error"] is None
    # The shot lines come in manifest order (worker processes finish in any order).
    ok_lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("ok ")]
    assert [ln.split()[1] for ln in ok_lines] == [
        s["input"] for s in whole["shots"] if s["status"] == "ok"
    ]
    errors = [ln for ln in proc.stderr.splitlines() if ln.startswith("stc: error:")]
    assert len(errors) == 2, proc.stderr
    assert not any(n in proc.stdout + proc.stderr for n in BLENDER_NOISE)

    sharded = tmp_path / "sharded"
    sharded.mkdir()
    reports = []
    for i in range(3):
        report = tmp_path / f"shard{i}.json"
        jobs = "1" if i == 0 else "2"
        args = ["--output-dir", str(sharded), "--shard", f"{i}/3", "--jobs", jobs]
        proc = run_stc(*common, *args, "--report", str(report))
        bad_here = {6, 13} & set(range(i, 20, 3))
        assert proc.returncode == (2 if bad_here else 0), proc.stderr
        reports.append(_report(report))
        assert [s["input"] for s in reports[-1]["shots"]] == [
            s["input"] for s in whole["shots"][i::3]
        ]
    assert sorted(p.name for p in sharded.iterdir()) == sorted(p.name for p in one.iterdir())
    assert len(list(one.glob("*.blend"))) == 18 and not list(tmp_path.rglob(TMP_GLOB))
    by_input = {s["input"]: s for r in reports for s in r["shots"]}
    for shot in whole["shots"]:
        got = by_input[shot["input"]]
        for field in ("status", "kind", "frames", "bones", "keys", "error"):
            assert got[field] == shot[field], (shot["input"], field)
        if shot["status"] == "ok":
            assert Path(got["output"]).parent == sharded
            _assert_same_keys(Path(shot["output"]), Path(got["output"]))

    # A retried task converts nothing it already wrote, and still reports the bad rows.
    mtimes = {p: p.stat().st_mtime_ns for p in sharded.iterdir()}
    for i in range(3):
        report = tmp_path / f"retry{i}.json"
        args = ["--output-dir", str(sharded), "--shard", f"{i}/3", "--skip-existing"]
        proc = run_stc(*common, *args, "--report", str(report))
        bad_here = {6, 13} & set(range(i, 20, 3))
        assert proc.returncode == (2 if bad_here else 0), proc.stderr
        retry = _report(report)
        assert retry["counts"]["ok"] == 0 and retry["counts"]["failed"] == len(bad_here)
        assert retry["counts"]["skipped"] == len(retry["shots"]) - len(bad_here)
        assert all(ln.startswith("skipped ") for ln in proc.stdout.splitlines())
    assert {p: p.stat().st_mtime_ns for p in sharded.iterdir()} == mtimes

    # An input newer than its output is converted again (here: refused without --force).
    time.sleep(0.01)
    inputs[0].write_text(inputs[0].read_text())
    proc = run_stc(*common, "--output-dir", str(sharded), "--shard", "0/3", "--skip-existing")
    assert proc.returncode == 2 and "s00.blend: already exists" in proc.stderr


# -- rig checks ------------------------------------------------------------------------------
def test_rig_errors_fail_all_their_shots_with_one_message(
    tmp_path: Path, rigs: dict[str, Path]
) -> None:
    inputs = _strokes(tmp_path / "in", 6)
    missing = tmp_path / "gone.blend"
    rig_of = [missing, missing, missing, rigs["fake"], rigs["fake"], rigs["a"]]
    manifest = tmp_path / "m.json"
    shots = [{"input": str(s), "rig": str(r)} for s, r in zip(inputs, rig_of, strict=True)]
    manifest.write_text(json.dumps({"format": "stc-manifest", "version": 1, "shots": shots}))
    out = tmp_path / "out"
    out.mkdir()
    report = tmp_path / "r.json"
    proc = run_stc(
        "convert",
        "--manifest",
        str(manifest),
        "--line",
        LINE,
        "--output-dir",
        str(out),
        "--report",
        str(report),
    )
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"stc: error: {missing}: rig file not found (3 shots not converted)",
        f"stc: error: {rigs['fake']}: not a .blend file (2 shots not converted)",
    ]
    assert [ln.split()[0] for ln in proc.stdout.splitlines()] == ["ok"]
    assert [p.name for p in out.iterdir()] == ["s05.blend"]
    assert [s["status"] for s in _report(report)["shots"]] == ["failed"] * 5 + ["ok"]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (
            ["--line", "bone.000:Bone.005"],
            "armature 'Chain' has no bone 'Bone.005' (did you mean 'bone.005'?)",
        ),
        (
            ["--line", "bone.000:bone.05"],
            "armature 'Chain' has no bone 'bone.05' (did you mean 'bone.005'?)",
        ),
        (
            ["--line", LINE, "--armature", "chain"],
            "no armature named 'chain' (did you mean 'Chain'?)",
        ),
        (["--line", LINE, "--camera", "cam"], "no camera named 'cam' (did you mean 'Cam'?)"),
        (["--line", LINE, "--camera", "Chain"], "object 'Chain' is a armature, not a camera"),
    ],
)
def test_unknown_names_name_the_rig_file_and_the_closest_name(
    tmp_path: Path, rigs: dict[str, Path], extra: list[str], message: str
) -> None:
    (stroke,) = _strokes(tmp_path, 1)
    out = tmp_path / "o.blend"
    proc = run_stc("convert", str(stroke), "--rig", str(rigs["a"]), "--output", str(out), *extra)
    assert proc.returncode == 2
    assert proc.stderr.splitlines() == [
        f"stc: error: {rigs['a']}: {message} (1 shot not converted)"
    ]
    assert proc.stdout == "" and not out.exists()


def test_a_file_that_is_not_a_blend_says_so_in_one_line(
    tmp_path: Path, rigs: dict[str, Path]
) -> None:
    (stroke,) = _strokes(tmp_path, 1)
    truncated = tmp_path / "truncated.blend"
    truncated.write_bytes(rigs["a"].read_bytes()[:200])
    for rig, says in (
        (rigs["fake"], "not a .blend file"),
        (truncated, "not a readable .blend file"),
    ):
        out = tmp_path / "o.blend"
        proc = run_stc(
            "convert", str(stroke), "--rig", str(rig), "--line", LINE, "--output", str(out)
        )
        assert proc.returncode == 2
        (line,) = proc.stderr.splitlines()
        assert line.startswith(f"stc: error: {rig}: {says}"), line
        assert "Error" not in line and "bpy" not in line and "RuntimeError" not in line


# -- the terminal ------------------------------------------------------------------------------
def _through_a_terminal(args: list[str], timeout: float = 240) -> tuple[int, str]:
    """Run stc with stdout and stderr on a pseudo-terminal; return its code and all output."""
    leader, follower = pty.openpty()
    proc = subprocess.Popen(
        [str(STC), *args], stdout=follower, stderr=follower, stdin=subprocess.DEVNULL
    )
    os.close(follower)
    chunks = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([leader], [], [], 0.5)
        if ready:
            try:
                data = os.read(leader, 65536)
            except OSError:  # the terminal closed: every writer ended
                break
            if not data:
                break
            chunks.append(data)
        elif proc.poll() is not None:
            break
    os.close(leader)
    code = proc.wait(timeout=30)
    return code, b"".join(chunks).decode("utf-8", errors="replace")


def test_a_terminal_shows_only_the_tool_s_lines_and_a_progress_bar(
    tmp_path: Path, rigs: dict[str, Path]
) -> None:
    inputs = _strokes(tmp_path / "in", 3)
    out = tmp_path / "out"
    out.mkdir()
    args = ["convert", *map(str, inputs), "--rig", str(rigs["a"]), "--line", LINE]
    args += ["--output-dir", str(out), "--preview", "p.png", "--jobs", "1"]
    code, text = _through_a_terminal(args)
    assert code == 0, text
    assert not any(noise in text for noise in BLENDER_NOISE), text
    assert re.search(r"\[#*-+\] [12]/3 ", text), "no progress bar"
    # Each line of the tool is whole: the bar is erased before it and drawn after it.
    screen = [seg.split("\x1b[K")[-1] for seg in text.replace("\r\n", "\n").split("\n")]
    ok = [ln for ln in screen if ln.startswith("ok ")]
    assert len(ok) == 3, text
    pattern = re.compile(
        r"^ok +\S+s\d\d\.json -> \S+s\d\d\.blend "
        r"\(path, 6 bones, frames 1-12, \d+ keys, [\d.]+ s\)$"
    )
    assert all(pattern.match(ln) for ln in ok), ok
    assert sorted(p.name for p in out.iterdir()) == sorted(
        [f"s{i:02d}{ext}" for i in range(3) for ext in (".blend", ".png")]
    )


def test_verbose_shows_blender_s_output_and_log_keeps_it(
    tmp_path: Path, rigs: dict[str, Path]
) -> None:
    (stroke,) = _strokes(tmp_path, 1)
    log = tmp_path / "blender.log"
    args = ["convert", str(stroke), "--rig", str(rigs["a"]), "--line", LINE]
    proc = run_stc(*args, "--output", str(tmp_path / "o.blend"), "--log", str(log), "--verbose")
    assert proc.returncode == 0, proc.stderr
    assert "Read blend" in proc.stderr and "Read blend" in log.read_text()
    assert "Read blend" not in proc.stdout
    quiet = run_stc(*args, "--output", str(tmp_path / "p.blend"))
    assert quiet.stderr == "" and len(quiet.stdout.splitlines()) == 1


# -- internal failures -------------------------------------------------------------------------
@pytest.fixture
def own_session(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """Let ``cli.main`` run in this test process, then hand the session back."""
    monkeypatch.setattr(session, "_owned", False)
    handler = signal.getsignal(signal.SIGINT)
    yield
    signal.signal(signal.SIGINT, handler)
    session._owned = False


def test_a_preview_failing_on_our_data_is_an_internal_error(
    tmp_path: Path,
    rigs: dict[str, Path],
    own_session: None,
    monkeypatch: pytest.MonkeyPatch,
    capfd: pytest.CaptureFixture[str],
) -> None:
    def failing(*_: object, **__: object) -> None:
        raise PreviewError("overlay: 0 points to draw")

    monkeypatch.setattr(solution_preview, "write_solution_preview", failing)
    (stroke,) = _strokes(tmp_path, 1)
    out = tmp_path / "o.blend"
    args = ["convert", str(stroke), "--rig", str(rigs["a"]), "--line", LINE, "--jobs", "1"]
    code = cli.main([*args, "--output", str(out), "--preview", str(tmp_path / "p.png")])
    err = capfd.readouterr().err
    assert code == 1, err
    assert f"stc: internal error: {tmp_path / 'p.png'}: preview of {stroke} failed" in err
    assert "Blender's last lines" in err
    assert not out.exists() and not (tmp_path / "p.png").exists()
    # A bad preview path from the user stays bad input.
    code = cli.main([*args, "--output", str(out), "--preview", str(tmp_path / "no" / "p.png")])
    assert code == 2
    assert "folder does not exist" in capfd.readouterr().err


# -- the Python API in a running session -----------------------------------------------------
def _session_state() -> dict[str, Any]:
    prefs = bpy.context.preferences
    return {
        "file": (bpy.data.filepath, bpy.data.is_dirty),
        "objects": {
            ob.name: (
                ob.type,
                [tuple(r) for r in ob.matrix_world],
                ob.data.name if ob.data else None,
            )
            for ob in bpy.data.objects
        },
        "actions": {a.name: action_data(a) for a in bpy.data.actions},
        "scene": (
            bpy.context.scene.name,
            bpy.context.scene.frame_start,
            bpy.context.scene.frame_end,
        ),
        "prefs": (
            prefs.filepaths.use_scripts_auto_execute,
            prefs.edit.use_global_undo,
            prefs.view.show_splash,
        ),
        "handlers": len(bpy.app.handlers.frame_change_pre),
    }


def test_convert_file_leaves_the_open_session_alone(
    tmp_path: Path, rigs: dict[str, Path], empty_scene: bpy.types.Scene
) -> None:
    import space_time_sketch
    from rigs import straight_chain

    prefs = bpy.context.preferences.filepaths
    was = prefs.use_scripts_auto_execute
    prefs.use_scripts_auto_execute = True  # the user's choice, which we must not change
    try:
        ob = straight_chain(empty_scene, n=4, name="UserRig")
        add_user_animation(ob)
        empty_scene.frame_end = 77
        ob.location = (1.0, 2.0, 3.0)  # unsaved changes
        before = _session_state()
        (stroke,) = _strokes(tmp_path, 1)
        out = tmp_path / "o.blend"
        result = space_time_sketch.convert_file(
            stroke,
            out,
            ConvertOptions(rig=rigs["a"], line=tuple(LINE.split(":"))),  # type: ignore[arg-type]
        )
        assert result.ok and result.status == "ok" and out.is_file()
        assert result.input == str(stroke) and len(result.bones) == 6
        assert _session_state() == before
        # Bad input raises the same class of error as in-process conversion would.
        with pytest.raises(ConvertError, match="did you mean"):
            space_time_sketch.convert_file(
                stroke,
                tmp_path / "x.blend",
                ConvertOptions(rig=rigs["a"], line=("bone.000", "Bone.005")),
            )
        assert _session_state() == before
        assert not (tmp_path / "x.blend").exists()
    finally:
        prefs.use_scripts_auto_execute = was
    # The converted file holds our keys on the rig's armature.
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    act = bpy.data.objects["Chain"].animation_data.action
    assert keys.is_stc_action(act)
    assert compat.action_fcurves(act)
