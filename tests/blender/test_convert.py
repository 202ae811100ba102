"""End-to-end conversion through files and Blender's depsgraph (issue: Headless conversion).

Rigs nobody here made (Rigify cat, basic quadruped) and our own chain are saved
as rig files, converted with ``stc convert`` / :func:`convert_file`, reloaded,
and evaluated frame by frame: every body-line bone must point along the DLOA
(within 0.5°) and the line's root must sit on the line.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest
from rigs import make_rig
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file
from space_time_sketch.addon.bridge import keys, rig_io
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.view import PlaneView

ANGLE_TOL_DEG = 0.5
STC = Path(sys.executable).with_name("stc")

# rig name -> (body line, plane u, plane v, plane origin)
CASES: dict[str, tuple[tuple[str, str], tuple[float, ...], tuple[float, ...]]] = {
    # Rigify animals face -Y: draw in the side view (YZ plane), head towards -Y.
    "cat": (("tail.004", "spine.006"), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    "basic_quadruped": (("spine", "spine.011"), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
    # Our chain runs up +Z; draw it in the front view (XZ plane).
    "straight_chain": (("bone.000", "bone.011"), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
}


def _s_curve(length: float, amplitude: float, n: int = 240, seed: int = 0) -> dict:
    """A hand-drawn-like S-curve with varying pen speed and sample times."""
    rng = np.random.default_rng(seed)
    # Pen speed varies: slow, fast, slow — the uniform parameterisation keeps that.
    u = np.linspace(0.0, 1.0, n)
    w = u + 0.08 * np.sin(2 * math.pi * u)
    a = length * w
    b = amplitude * np.sin(2 * math.pi * w)
    pts = np.c_[a, b] + rng.normal(0.0, length * 2e-4, (n, 2))
    t = np.cumsum(np.r_[0.0, rng.uniform(0.006, 0.012, n - 1)])
    return {"points": pts.tolist(), "t": t.tolist(), "role": "stc", "name": "stc"}


def _save_rig(tmp: Path, which: str) -> tuple[Path, bpy.types.Object]:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = make_rig(bpy.context.scene, which)
    # The rig already has an action of the user's: it must survive untouched.
    ob.animation_data_create()
    act = bpy.data.actions.new("UserAction")
    ob.animation_data.action = act
    slot = act.slots.new(id_type="OBJECT", name=ob.name)
    ob.animation_data.action_slot = slot
    first = ob.pose.bones[0].name
    from space_time_sketch.addon.bridge import compat

    cb = compat.ensure_channelbag(act, slot)
    fc = cb.fcurves.new(f'pose.bones["{first}"].location', index=2)
    fc.keyframe_points.add(3)
    fc.keyframe_points.foreach_set("co", [1.0, 0.0, 5.0, 0.3, 9.0, -0.1])
    fc.update()
    path = tmp / f"{which}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    return path, ob


def _stroke_file(tmp: Path, which: str, body_length: float) -> Path:
    _, u, v = CASES[which]
    data = {
        "format": "stc-stroke",
        "version": 1,
        "plane": {"origin": [0.0, 0.0, 0.0], "u": list(u), "v": list(v)},
        "fps": 24,
        "strokes": [_s_curve(length=2.5 * body_length, amplitude=0.3 * body_length)],
    }
    path = tmp / f"{which}_path.json"
    path.write_text(json.dumps(data))
    return path


def _user_action_data() -> list[tuple[str, int, list[float]]]:
    from space_time_sketch.addon.bridge import compat

    act = bpy.data.actions["UserAction"]
    out = []
    for fc in compat.action_fcurves(act):
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out.append((fc.data_path, fc.array_index, co.tolist()))
    return out


def _projected_body_length(ob: bpy.types.Object, line: tuple[str, str], view: PlaneView) -> float:
    rest = rig_io.rest_pose_from_armature(ob)
    bl = body_line_path(rest, *line)
    from space_time_sketch.stc_core.solve import projected_body_length

    return projected_body_length(rest, bl, view)


def _check_follows_dloa(out: Path, which: str, stroke_path: Path) -> None:
    """Reload the output and check each body-line bone against the DLOA, frame by frame."""
    from space_time_sketch.addon.batch import api

    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    line, _, _ = CASES[which]
    sf = read_stroke_file(stroke_path)
    scene = bpy.context.scene
    # Solve again from the rest pose, without writing: the DLOA the keys were made from.
    sol = api.solve(sf, arm, line, frames=(scene.frame_start, scene.frame_end))[0]
    view = api.view_for(sf, scene, None)
    rest = rig_io.rest_pose_from_armature(arm)
    s_joints = sol.body_line.s_values(rest, view)
    names = sol.body_line.names
    dirs = sol.body_line.directions
    mw = np.array(arm.matrix_world)
    worst = 0.0
    checked = 0
    for fi in range(0, len(sol.frames), 7):
        scene.frame_set(int(sol.frames[fi]))
        line2d = sol.dloa_points[fi]
        for k, name in enumerate(names):
            pb = arm.pose.bones[name]
            head = (mw @ np.r_[np.array(pb.head), 1.0])[:3]
            tail = (mw @ np.r_[np.array(pb.tail), 1.0])[:3]
            start, end = (head, tail) if dirs[k] > 0 else (tail, head)
            d_bone = view.project(end) - view.project(start)
            z0 = np.array([np.interp(s_joints[k], sol.s_grid, line2d[:, i]) for i in (0, 1)])
            z1 = np.array([np.interp(s_joints[k + 1], sol.s_grid, line2d[:, i]) for i in (0, 1)])
            d_line = z1 - z0
            if np.linalg.norm(d_line) < 1e-9 or np.linalg.norm(d_bone) < 1e-9:
                continue
            checked += 1
            cos = d_bone @ d_line / (np.linalg.norm(d_bone) * np.linalg.norm(d_line))
            worst = max(worst, math.degrees(math.acos(min(1.0, max(-1.0, cos)))))
    assert worst <= ANGLE_TOL_DEG, f"{which}: worst bone/DLOA angle {worst:.3f}°"
    assert checked > 0


def _check_root_on_line(out: Path, which: str, stroke_path: Path) -> None:
    """The top bone of the line (closest to the rig's root) sits on the DLOA every frame."""
    from space_time_sketch.addon.batch import api

    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    line, _, _ = CASES[which]
    sf = read_stroke_file(stroke_path)
    scene = bpy.context.scene
    sol = api.solve(sf, arm, line, frames=(scene.frame_start, scene.frame_end))[0]
    if not sol.match.root_placed:
        pytest.skip(f"{which}: top bone is connected to its parent; the root cannot move")
    view = api.view_for(sf, scene, None)
    rest = rig_io.rest_pose_from_armature(arm)
    bl = sol.body_line
    s_top = bl.s_values(rest, view)[bl.head_s_index(bl.top)]
    top_name = bl.names[bl.top]
    scale = float(np.ptp(sol.dloa_points[..., 0]) + np.ptp(sol.dloa_points[..., 1]))
    mw = np.array(arm.matrix_world)
    for fi in range(0, len(sol.frames), 5):
        scene.frame_set(int(sol.frames[fi]))
        head = (mw @ np.r_[np.array(arm.pose.bones[top_name].head), 1.0])[:3]
        z = [np.interp(s_top, sol.s_grid, sol.dloa_points[fi, :, i]) for i in (0, 1)]
        gap = float(np.linalg.norm(view.project(head) - np.array(z)))
        assert gap <= 1e-4 * scale, f"{which}: frame {sol.frames[fi]}: root {gap:.2e} off the line"


@pytest.mark.parametrize("which", list(CASES))
def test_convert_follows_dloa_and_keeps_user_action(tmp_path: Path, which: str) -> None:
    rig_path, _ = _save_rig(tmp_path, which)
    bpy.ops.wm.open_mainfile(filepath=str(rig_path), load_ui=False, use_scripts=False)
    before = _user_action_data()
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    line, u, v = CASES[which]
    view = PlaneView(origin=(0.0, 0.0, 0.0), u=u, v=v)
    stroke_path = _stroke_file(tmp_path, which, _projected_body_length(arm, line, view))

    out = tmp_path / f"{which}.out.blend"
    result = convert_file(stroke_path, out, ConvertOptions(rig=rig_path, line=line, frames=(1, 48)))
    assert result.ok and out.is_file()
    assert not list(tmp_path.glob(".*stc-tmp*")), "temp file left behind"

    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    assert _user_action_data() == before
    user = bpy.data.actions["UserAction"]
    assert user.use_fake_user
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    assert keys.is_stc_action(arm.animation_data.action)
    tracks = [t for t in arm.animation_data.nla_tracks if t.strips and t.strips[0].action == user]
    assert tracks and tracks[0].mute
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == (1, 48)
    assert any(
        ob.type.startswith("GREASEPENCIL") or ob.type == "GPENCIL" for ob in bpy.data.objects
    ), [ob.type for ob in bpy.data.objects]
    # The rig file itself was not modified.
    bpy.ops.wm.open_mainfile(filepath=str(rig_path), load_ui=False, use_scripts=False)
    assert not any(keys.is_stc_action(a) for a in bpy.data.actions)

    _check_follows_dloa(out, which, stroke_path)
    _check_root_on_line(out, which, stroke_path)


def _run_stc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(STC), *args], capture_output=True, text=True, check=False)


@pytest.fixture(scope="module")
def chain_rig(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("cli")
    rig_path, ob = _save_rig(tmp, "straight_chain")
    view = PlaneView(origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), v=(0.0, 0.0, 1.0))
    length = _projected_body_length(ob, CASES["straight_chain"][0], view)
    stroke = _stroke_file(tmp, "straight_chain", length)
    return rig_path, stroke


def test_cli_batch_reports_bad_input_and_goes_on(
    tmp_path: Path, chain_rig: tuple[Path, Path]
) -> None:
    rig, stroke = chain_rig
    bad = tmp_path / "bad.json"
    bad.write_text('{"format": "stc-stroke", "version": 1, "strokes": [}')
    good2 = tmp_path / "second.json"
    good2.write_text(stroke.read_text())
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = _run_stc(
        "convert",
        str(stroke),
        str(bad),
        str(good2),
        "--rig",
        str(rig),
        "--line",
        "bone.000:bone.011",
        "--output-dir",
        str(out_dir),
        "--json",
    )
    assert proc.returncode == 2, proc.stderr
    summary = json.loads(proc.stdout)
    assert [r["ok"] for r in summary["results"]] == [True, False, True]
    assert "bad.json" in summary["results"][1]["error"]
    assert sorted(p.name for p in out_dir.iterdir()) == sorted(
        [f"{stroke.stem}.blend", "second.blend"]
    )
    err_lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("stc: error:")]
    assert len(err_lines) == 1 and "bad.json" in err_lines[0]


def test_cli_refuses_to_overwrite_without_force(
    tmp_path: Path, chain_rig: tuple[Path, Path]
) -> None:
    rig, stroke = chain_rig
    out = tmp_path / "x.blend"
    out.write_bytes(b"precious")
    args = [
        "convert",
        str(stroke),
        "--rig",
        str(rig),
        "--line",
        "bone.000:bone.011",
        "--output",
        str(out),
    ]
    proc = _run_stc(*args)
    assert proc.returncode == 2
    assert "already exists" in proc.stderr and out.read_bytes() == b"precious"
    proc = _run_stc(*args, "--force")
    assert proc.returncode == 0, proc.stderr
    assert out.read_bytes()[:7] == b"BLENDER" or out.read_bytes()[:4] == b"\x28\xb5\x2f\xfd"


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--line", "bone.000:no_such_bone"], "no_such_bone"),
        (["--line", "bone.000"], "FROM_BONE:TO_BONE"),
        (["--line", "bone.000:bone.011", "--frames", "10:5"], "--frames"),
        (["--line", "bone.000:bone.011", "--armature", "Nope"], "Nope"),
    ],
)
def test_cli_bad_requests_exit_2_with_one_line(
    tmp_path: Path, chain_rig: tuple[Path, Path], extra: list[str], message: str
) -> None:
    rig, stroke = chain_rig
    out = tmp_path / "o.blend"
    proc = _run_stc("convert", str(stroke), "--rig", str(rig), "--output", str(out), *extra)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.startswith("stc: error:")]
    assert len(lines) == 1 and message in lines[0], proc.stderr
    assert not out.exists()
    assert not list(tmp_path.glob(".*stc-tmp*"))


def test_cli_missing_rig_file(tmp_path: Path, chain_rig: tuple[Path, Path]) -> None:
    _, stroke = chain_rig
    proc = _run_stc(
        "convert",
        str(stroke),
        "--rig",
        str(tmp_path / "none.blend"),
        "--line",
        "a:b",
        "--output",
        str(tmp_path / "o.blend"),
    )
    assert proc.returncode == 2
    assert "none.blend" in proc.stderr


def test_convert_camera_strokes_follow_in_the_image(tmp_path: Path) -> None:
    """Strokes drawn in a perspective camera's frame: bones follow them in the image."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    scene.render.resolution_x, scene.render.resolution_y = 640, 480
    make_rig(scene, "straight_chain")
    cam_data = bpy.data.cameras.new("Cam")
    cam = bpy.data.objects.new("Cam", cam_data)
    scene.collection.objects.link(cam)
    cam.location = (0.0, -9.0, 1.5)
    cam.rotation_euler = (math.pi / 2, 0.0, 0.0)
    rig_path = tmp_path / "cam_rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(rig_path), check_existing=False)

    # An S-curve across the frame, in normalised camera coordinates (0..1 from bottom-left).
    u = np.linspace(0.0, 1.0, 200)
    pts = np.c_[0.08 + 0.84 * u, 0.5 + 0.2 * np.sin(2 * math.pi * u)]
    data = {
        "format": "stc-stroke",
        "version": 1,
        "camera": "Cam",
        "strokes": [{"points": pts.tolist(), "t": (u * 2.0).tolist()}],
    }
    stroke_path = tmp_path / "cam.json"
    stroke_path.write_text(json.dumps(data))
    out = tmp_path / "cam_out.blend"
    line = ("bone.000", "bone.011")
    result = convert_file(stroke_path, out, ConvertOptions(rig=rig_path, line=line, frames=(1, 30)))
    assert result.ok

    from space_time_sketch.addon.batch import api

    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    cam = bpy.data.objects["Cam"]
    assert bpy.context.scene.camera == cam
    sf = read_stroke_file(stroke_path)
    sol = api.solve(sf, arm, line, camera=cam, frames=(1, 30))[0]
    view = api.view_for(sf, bpy.context.scene, cam)
    rest = rig_io.rest_pose_from_armature(arm)
    s_joints = sol.body_line.s_values(rest, view)
    worst = 0.0
    for fi in range(0, 30, 4):
        bpy.context.scene.frame_set(int(sol.frames[fi]))
        for k, name in enumerate(sol.body_line.names):
            pb = arm.pose.bones[name]
            d_bone = view.project(np.array(pb.tail)) - view.project(np.array(pb.head))
            z = [
                np.array(
                    [np.interp(s_joints[j], sol.s_grid, sol.dloa_points[fi, :, i]) for i in (0, 1)]
                )
                for j in (k, k + 1)
            ]
            d_line = z[1] - z[0]
            cos = d_bone @ d_line / (np.linalg.norm(d_bone) * np.linalg.norm(d_line))
            worst = max(worst, math.degrees(math.acos(min(1.0, max(-1.0, cos)))))
    assert worst <= ANGLE_TOL_DEG, f"worst image-space angle {worst:.3f}°"
