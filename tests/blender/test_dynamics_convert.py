"""Follow-through through Blender (issue #18): a converted shot with a dynamics layer.

A path with a sharp turn is converted with ``stc convert --dynamics`` (and, the
same layer, from a shot file and through the API); the output is reloaded and
evaluated frame by frame by Blender's depsgraph. The body-line bones must
follow the *dynamic* line with the tolerances the plain conversion meets
(``test_convert.py``: every bone along the line within 0.5°, the root on the
line within 1e-4 of the line's extent), and the dynamic line must differ from
the line without the layer by well over that (so ignoring the layer fails).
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
from space_time_sketch.addon.batch import api
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file
from space_time_sketch.addon.bridge import keys, rig_io
from space_time_sketch.addon.errors import BakeError
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer
from space_time_sketch.stc_core.solve import Solution, projected_body_length

ANGLE_TOL_DEG = 0.5  # as test_convert.py
ROOT_TOL = 1e-4  # of the line's extent, as test_convert.py
STC = Path(sys.executable).with_name("stc")
FRAMES = (1, 48)  # 2 s at 24 fps
DYNAMICS = (1.0, 0.2, 3.0)  # 1 Hz at the root, ζ = 0.2, a tip 3x looser

# rig -> (body line, plane u, plane v)
CASES: dict[str, tuple[tuple[str, str], tuple[float, ...], tuple[float, ...]]] = {
    "straight_chain": (("bone.000", "bone.011"), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)),
    # A rig nobody here made: the Rigify cat, through its root (faces -Y: side view).
    "cat": (("tail.004", "spine.006"), (0.0, -1.0, 0.0), (0.0, 0.0, 1.0)),
}


def _turn_path(body: float, n: int = 240) -> dict:
    """A path that runs straight, turns sharply (~110°) and runs on: the body whips round."""
    u = np.linspace(0.0, 1.0, n)
    first, second, radius = 1.6 * body, 1.4 * body, 0.12 * body
    turn = math.radians(110.0)
    arc = radius * turn
    total = first + arc + second
    d = u * total
    pts = np.empty((n, 2))
    heading_end = np.array([math.cos(turn), math.sin(turn)])
    centre = np.array([first, radius])
    for i, x in enumerate(d):
        if x <= first:
            pts[i] = (x, 0.0)
        elif x <= first + arc:
            a = (x - first) / radius
            pts[i] = centre + radius * np.array([math.sin(a), -math.cos(a)])
        else:
            a_end = centre + radius * np.array([math.sin(turn), -math.cos(turn)])
            pts[i] = a_end + (x - first - arc) * heading_end
    t = np.linspace(0.0, 1.5, n)
    return {"points": pts.tolist(), "t": t.tolist(), "role": "stc", "name": "turn"}


def _save_rig(tmp: Path, which: str) -> tuple[Path, float]:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = make_rig(bpy.context.scene, which)
    line, u, v = CASES[which]
    rest = rig_io.rest_pose_from_armature(ob)
    from space_time_sketch.stc_core.matching.body_line import body_line_path

    body = projected_body_length(rest, body_line_path(rest, *line), PlaneView((0, 0, 0), u, v))
    path = tmp / f"{which}.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    return path, body


def _files(tmp: Path, which: str, body: float) -> tuple[Path, Path]:
    """The turn as a plain stroke file, and as a shot file with the dynamics layer."""
    _, u, v = CASES[which]
    plane = {"origin": [0.0, 0.0, 0.0], "u": list(u), "v": list(v)}
    stroke = {"format": "stc-stroke", "version": 1, "plane": plane, "fps": 24}
    stroke["strokes"] = [_turn_path(body)]
    stroke_path = tmp / f"{which}_turn.json"
    stroke_path.write_text(json.dumps(stroke))
    f, d, k = DYNAMICS
    shot = {
        "format": "stc-shot",
        "version": 1,
        "name": "turn",
        "plane": plane,
        "fps": 24,
        "base": {"stroke": 0, "mode": "path"},
        "layers": [{"type": "dynamics", "frequency": f, "damping": d, "falloff": k}],
        "strokes": [_turn_path(body)],
    }
    shot_path = tmp / f"{which}_turn_shot.json"
    shot_path.write_text(json.dumps(shot))
    return stroke_path, shot_path


def _bone_errors(arm: bpy.types.Object, sol: Solution, view: PlaneView) -> tuple[float, float]:
    """Worst bone/line angle (°) and root gap (of the line's extent) over every 3rd frame."""
    scene = bpy.context.scene
    rest = rig_io.rest_pose_from_armature(arm)
    bl = sol.body_line
    s_joints = bl.s_values(rest, view)
    mw = np.array(arm.matrix_world)
    extent = float(np.ptp(sol.dloa_points[..., 0]) + np.ptp(sol.dloa_points[..., 1]))
    worst_deg, worst_gap = 0.0, 0.0
    for fi in range(0, len(sol.frames), 3):
        scene.frame_set(int(sol.frames[fi]))
        line2d = sol.dloa_points[fi]

        def at(s: float, line2d: np.ndarray = line2d) -> np.ndarray:
            return np.array([np.interp(s, sol.s_grid, line2d[:, i]) for i in (0, 1)])

        for k, name in enumerate(bl.names):
            pb = arm.pose.bones[name]
            head = (mw @ np.r_[np.array(pb.head), 1.0])[:3]
            tail = (mw @ np.r_[np.array(pb.tail), 1.0])[:3]
            start, end = (head, tail) if bl.directions[k] > 0 else (tail, head)
            d_bone = view.project(end) - view.project(start)
            d_line = at(s_joints[k + 1]) - at(s_joints[k])
            if np.linalg.norm(d_line) < 1e-9 or np.linalg.norm(d_bone) < 1e-9:
                continue
            cos = d_bone @ d_line / (np.linalg.norm(d_bone) * np.linalg.norm(d_line))
            worst_deg = max(worst_deg, math.degrees(math.acos(min(1.0, max(-1.0, cos)))))
        if sol.match.root_placed:
            top = arm.pose.bones[bl.names[bl.top]]
            head = (mw @ np.r_[np.array(top.head), 1.0])[:3]
            gap = float(np.linalg.norm(view.project(head) - at(s_joints[bl.head_s_index(bl.top)])))
            worst_gap = max(worst_gap, gap / extent)
    return worst_deg, worst_gap


def _check_output(out: Path, which: str, stroke_path: Path) -> np.ndarray:
    """Reload *out*: its bones follow the dynamic line, not the line without the layer.

    Returns the evaluated heads of the body-line bones (frames, bones, 3).
    """
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    scene = bpy.context.scene
    assert (scene.frame_start, scene.frame_end) == FRAMES
    assert keys.is_stc_action(arm.animation_data.action)
    line, _, _ = CASES[which]
    sf = read_stroke_file(stroke_path)
    view = api.view_for(sf, scene, None)
    # Solve again from the rest pose, without writing: the lines the keys were made from.
    dyn = api.solve(sf, arm, line, frames=FRAMES, dynamics=DYNAMICS)[0]
    plain = api.solve(sf, arm, line, frames=FRAMES)[0]
    rest = rig_io.rest_pose_from_armature(arm)
    body = projected_body_length(rest, dyn.body_line, view)
    apart = float(np.max(np.linalg.norm(dyn.dloa_points - plain.dloa_points, axis=-1))) / body
    # The layer shows: the dynamic line is well away from the plain one somewhere.
    assert apart > 0.05, f"{which}: dynamic line only {100 * apart:.2f} % of body off"
    deg, gap = _bone_errors(arm, dyn, view)
    assert deg <= ANGLE_TOL_DEG, f"{which}: worst bone/dynamic-line angle {deg:.3f}°"
    assert gap <= ROOT_TOL, f"{which}: root {gap:.2e} off the dynamic line"
    # ... and the bones do not follow the line without the layer.
    deg_plain, _ = _bone_errors(arm, plain, view)
    assert deg_plain > 5 * ANGLE_TOL_DEG, f"{which}: bones also on the plain line ({deg_plain}°)"
    heads = []
    for f in range(FRAMES[0], FRAMES[1] + 1, 3):
        scene.frame_set(f)
        heads.append([np.array(arm.pose.bones[n].head) for n in dyn.body_line.names])
    return np.array(heads)


def _run_stc(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(STC), *args], capture_output=True, text=True, check=False)


@pytest.mark.parametrize("which", list(CASES))
def test_converted_shot_with_follow_through_plays_on_the_dynamic_line(
    tmp_path: Path, which: str
) -> None:
    rig, body = _save_rig(tmp_path, which)
    stroke_path, shot_path = _files(tmp_path, which, body)
    line = ":".join(CASES[which][0])
    f, d, k = DYNAMICS
    by_cli = tmp_path / "cli.blend"
    proc = _run_stc(
        "convert", str(stroke_path), "--rig", str(rig), "--line", line, "--mode", "path",
        "--frames", f"{FRAMES[0]}:{FRAMES[1]}", "--dynamics", f"{f}:{d}:{k}",
        "--output", str(by_cli),
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    heads_cli = _check_output(by_cli, which, stroke_path)

    # The same layer from a shot file, converted through the Python API: the same motion.
    by_file = tmp_path / "file.blend"
    opts = ConvertOptions(rig=rig, line=CASES[which][0], frames=FRAMES, mode="path")
    assert convert_file(shot_path, by_file, opts).ok
    heads_file = _check_output(by_file, which, stroke_path)
    np.testing.assert_allclose(heads_file, heads_cli, rtol=0.0, atol=1e-4 * body)


def test_bake_with_dynamics_keys_the_dynamic_line_in_the_scene_fps(tmp_path: Path) -> None:
    """``api.bake(dynamics=...)`` in a live scene simulates in that scene's seconds: the
    same 2 s shot keyed at 24 and at 48 fps passes through the same poses at the same times."""
    rig, body = _save_rig(tmp_path, "straight_chain")
    stroke_path, _ = _files(tmp_path, "straight_chain", body)
    line = CASES["straight_chain"][0]
    poses = {}
    for fps, frames in ((24, (1, 49)), (48, (1, 97))):
        bpy.ops.wm.open_mainfile(filepath=str(rig), load_ui=False, use_scripts=False)
        scene = bpy.context.scene
        scene.render.fps, scene.render.fps_base = fps, 1.0
        arm = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
        api.bake(str(stroke_path), arm, line, frames=frames, mode="path", dynamics=DYNAMICS)
        heads = []
        for sec in np.linspace(0.0, 2.0, 9):
            scene.frame_set(frames[0] + round(float(sec) * fps))
            heads.append([np.array(pb.head) for pb in arm.pose.bones])
        poses[fps] = np.array(heads)
    np.testing.assert_allclose(poses[48], poses[24], rtol=0.0, atol=0.01 * body)
    # A DynamicsLayer is the same request as its numbers (in the 48 fps scene still open).
    f, d, k = DYNAMICS
    layer = DynamicsLayer(frequency=f, damping=d, falloff=k)
    api.bake(str(stroke_path), arm, line, frames=(1, 97), mode="path", dynamics=layer)
    heads = []
    for sec in np.linspace(0.0, 2.0, 9):
        scene.frame_set(1 + round(float(sec) * 48))
        heads.append([np.array(pb.head) for pb in arm.pose.bones])
    np.testing.assert_allclose(np.array(heads), poses[48], rtol=0.0, atol=1e-5 * body)
    with pytest.raises(BakeError, match="unknown body line 'tail'"):
        api.bake(str(stroke_path), arm, line, dynamics=DynamicsLayer(body_line="tail"))
    with pytest.raises(BakeError, match=r"^dynamics: frequency must be a positive number"):
        api.bake(str(stroke_path), arm, line, frames=(1, 49), dynamics=(0.0, 0.2))


def test_convert_options_check_and_carry_the_dynamics() -> None:
    """``ConvertOptions.dynamics`` is checked as ``--dynamics`` is, falloff 1 by default, and
    survives the trip to a worker (``to_dict`` / ``from_dict``)."""
    from space_time_sketch.addon.errors import ConvertError

    opts = ConvertOptions(rig=Path("r.blend"), line=("a", "b"), dynamics=(1.5, 0.2))
    assert opts.dynamics == (1.5, 0.2, 1.0)
    assert ConvertOptions.from_dict(json.loads(json.dumps(opts.to_dict()))) == opts
    for bad, problem in (((0.0, 0.2), "frequency"), ((1.0, -1.0), "damping"), ((1.0,), "expected")):
        with pytest.raises(ConvertError, match=f"^--dynamics: .*{problem}"):
            ConvertOptions(rig=Path("r.blend"), line=("a", "b"), dynamics=bad)  # type: ignore[arg-type]
