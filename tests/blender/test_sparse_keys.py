"""Sparse keys through Blender's evaluation: the demo shots and a generated rig's controls.

Each shot is baked twice onto a fresh copy of its rig, every frame and sparse; after
each bake Blender's depsgraph evaluates every frame and the world head and tail of
every bone are read back. Sparse keys must keep every one of them within 0.5 % of
the body length of where the every-frame keys put it, on every frame, with at least
5× fewer keys (issue #14 §4). On a Rigify-generated rig the keys go to the controls
and the bones that render are the ``DEF-`` bones their constraints drive: those are
the ones checked.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable
from pathlib import Path

import bpy
import numpy as np
import pytest
from rigs import generate_rigify_rig
from space_time_sketch.addon.batch import api, demo, demo_rig
from space_time_sketch.addon.bridge import compat, rig_io
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.controls import resolve_control_line
from space_time_sketch.stc_core.solve import SPARSE_TOLERANCE

#: The issue's goal: sparse keys are at least this many times fewer than every-frame.
GOAL_RATIO = 5.0


@pytest.fixture(scope="module")
def rigs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("demo_rigs")
    return {
        "dragon": demo.build_demo_rig(folder / demo.RIG_FILE),
        "lamp": demo.build_lamp_rig(folder / demo.LAMP_RIG_FILE),
    }


def _open(path: Path, name: str) -> bpy.types.Object:
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    return bpy.data.objects[name]


def _evaluated_joints(ob: bpy.types.Object, frames: np.ndarray, bones: list[str]) -> np.ndarray:
    """World heads and tails (F, 2B, 3) of *bones*, read from the evaluated object."""
    scene = bpy.context.scene
    out = []
    for f in frames:
        scene.frame_set(int(f))
        ev = ob.evaluated_get(bpy.context.evaluated_depsgraph_get())
        mw = np.array(ev.matrix_world)
        pts = [
            np.r_[np.array(getattr(ev.pose.bones[n], e)), 1.0]
            for n in bones
            for e in ("head", "tail")
        ]
        out.append((np.array(pts) @ mw.T)[:, :3])
    return np.array(out)


def _n_keys(act: bpy.types.Action) -> int:
    return sum(len(fc.keyframe_points) for fc in compat.action_fcurves(act))


def _bake_both(
    open_rig: Callable[[], bpy.types.Object],
    shot: object,
    line: tuple[str, str],
    bones: Callable[[bpy.types.Object], list[str]],
    **settings: object,
) -> tuple[np.ndarray, np.ndarray, int, int]:
    """(every-frame joints, sparse joints, every-frame keys, sparse keys) on every frame."""
    got = []
    for mode in ("every-frame", "sparse"):
        ob = open_rig()
        act = api.bake(shot, ob, line, key_mode=mode, **settings)
        sol_frames = np.arange(bpy.context.scene.frame_start, bpy.context.scene.frame_end + 1)
        first, last = act.frame_range
        frames = sol_frames[(sol_frames >= math.floor(first)) & (sol_frames <= math.ceil(last))]
        got.append((_evaluated_joints(ob, frames, bones(ob)), _n_keys(act)))
    (dense, n_dense), (sparse, n_sparse) = got
    return dense, sparse, n_dense, n_sparse


DEMO = [(n, "dragon", "Dragon", demo_rig.body_line_ends()[line]) for n, line in demo.DEMO_SHOTS]
DEMO += [(n, "lamp", "Lamp", demo_rig.lamp_body_line()) for n in demo.LAMP_SHOTS]


@pytest.mark.parametrize(("shot", "rig", "name", "line"), DEMO, ids=[d[0] for d in DEMO])
def test_demo_shot_sparse_keys_stay_within_tolerance(
    rigs: dict[str, Path], shot: str, rig: str, name: str, line: tuple[str, str]
) -> None:
    def open_rig() -> bpy.types.Object:
        return _open(rigs[rig], name)

    ob = open_rig()
    rest = rig_io.rest_pose_from_armature(ob)
    body = float(rest.lengths[list(body_line_path(rest, *line).bones)].sum())
    scale = float(np.linalg.norm(np.array(ob.matrix_world)[:3, 0]))  # uniform object scale
    dense, sparse, n_dense, n_sparse = _bake_both(
        open_rig, package_data_path("strokes", shot), line, lambda o: [b.name for b in o.pose.bones]
    )
    assert dense.shape == sparse.shape and dense.shape[0] > 1
    worst = float(np.max(np.linalg.norm(sparse - dense, axis=-1))) / (body * scale)
    ratio = n_dense / n_sparse
    print(f"{shot}: {n_dense} -> {n_sparse} keys ({ratio:.2f}x), worst joint {100 * worst:.3f} %")
    assert worst <= SPARSE_TOLERANCE, f"{shot}: a joint is {100 * worst:.3f} % of body length off"
    assert ratio >= GOAL_RATIO, f"{shot}: only {ratio:.2f}x fewer keys"


# -- a generated rig: keys on the controls, tolerance on the DEF bones -----------------------

PICKED = ("tail.004", "tail.001")


def _stroke(tmp: Path, body_length: float) -> Path:
    n = 240
    u = np.linspace(0.0, 1.0, n)
    w = u + 0.08 * np.sin(2 * math.pi * u)
    pts = np.c_[2.5 * body_length * w, 0.3 * body_length * np.sin(2 * math.pi * w)]
    data = {
        "format": "stc-stroke",
        "version": 1,
        "plane": {"origin": [0.0, 0.0, 0.0], "u": [0.0, -1.0, 0.0], "v": [0.0, 0.0, 1.0]},
        "fps": 24,
        "strokes": [{"points": pts.tolist(), "t": (2.0 * u).tolist(), "role": "stc"}],
    }
    path = tmp / "tail.json"
    path.write_text(json.dumps(data))
    return path


def test_control_line_sparse_keys_hold_on_the_deform_bones(tmp_path: Path) -> None:
    rig_path = tmp_path / "cat.blend"
    generate_rigify_rig("cat", rig_path)
    ob = _open(rig_path, "rig")
    rest = rig_io.rest_pose_from_armature(ob)
    line = resolve_control_line(rig_io.rig_graph_from_armature(ob, rest), *PICKED)
    body = float(rest.lengths[list(line.deform_line.bones)].sum())
    deform = list(line.deform_line.names)
    assert all(n.startswith("DEF-") for n in deform)
    stroke = _stroke(tmp_path, body)
    dense, sparse, n_dense, n_sparse = _bake_both(
        lambda: _open(rig_path, "rig"),
        stroke,
        PICKED,
        lambda o: deform,
        frames=(1, 48),
        mode="path",
    )
    worst = float(np.max(np.linalg.norm(sparse - dense, axis=-1))) / body
    print(f"cat tail controls: {n_dense} -> {n_sparse} keys, worst DEF joint {100 * worst:.3f} %")
    assert worst <= SPARSE_TOLERANCE, f"a DEF joint is {100 * worst:.3f} % of body length off"
    assert n_sparse < n_dense
