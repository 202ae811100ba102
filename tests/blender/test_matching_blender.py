"""Matching checked by Blender itself: keys written, the real depsgraph evaluates them.

For rigs nobody here made (Rigify cat, basic quadruped) and our own awkward rigs,
a stretching, twisting DLOA is matched, written as keys and evaluated frame by
frame. Every body-line bone must point along the DLOA (0.5°), have its target
length (1 %), and Blender's pose must equal the pose the core predicted
(``MatchResult.line_pose``, which carries the twist).
"""

from __future__ import annotations

import math

import bpy
import numpy as np
import pytest
from rigs import make_rig
from space_time_sketch.addon.bridge import keys, rig_io
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.fk import to_world
from space_time_sketch.stc_core.matching.matcher import MatchOptions, match_body_line
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.solve import keyed_bones

SIDE = PlaneView(origin=(0.0, 0.0, 0.0), u=(0.0, -1.0, 0.0), v=(0.0, 0.0, 1.0))
FRONT = PlaneView(origin=(0.0, 0.0, 0.0), u=(1.0, 0.0, 0.0), v=(0.0, 0.0, 1.0))

CASES = {
    "cat spine through the root": ("cat", ("tail.004", "spine.006"), SIDE),
    "cat tail": ("cat", ("tail.001", "tail.004"), SIDE),
    "quadruped spine": ("basic_quadruped", ("spine", "spine.011"), SIDE),
    "offset chain": ("offset_chain", ("off.000", "off.007"), FRONT),
    "mid-root rig": ("midroot", ("back.004", "fwd.006"), FRONT),
}
N_FRAMES = 24


def _dloa(rest, line, view, n_s: int = 97) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A wave travelling along the body, stretching by ±25 %, over the rest pose."""
    ends = view.project(to_world(rest, line.joints(rest)))
    start, end = ends[0, 0], ends[-1, 1]
    axis = end - start
    length = float(np.linalg.norm(ends[:, 1] - ends[:, 0], axis=-1).sum())
    along = axis / np.linalg.norm(axis)
    normal = np.array([-along[1], along[0]])
    s = np.linspace(0.0, 1.0, n_s)
    t = np.linspace(0.0, 1.0, N_FRAMES)
    stretch = 1.0 + 0.25 * np.sin(2 * math.pi * t)[:, None, None]
    bend = 0.12 * length * np.sin(2 * math.pi * (s[None, :] - t[:, None]))
    pts = start + stretch * (s[None, :, None] * length * along) + bend[..., None] * normal
    twist = 0.8 * s[None, :] * np.sin(2 * math.pi * t)[:, None]
    return s, pts, twist


@pytest.mark.parametrize("case", list(CASES))
def test_blender_evaluates_what_the_matcher_solved(empty_scene: bpy.types.Scene, case: str) -> None:
    which, ends, view = CASES[case]
    ob = make_rig(empty_scene, which)
    rest = rig_io.rest_pose_from_armature(ob)
    line = body_line_path(rest, *ends)
    s, pts, twist = _dloa(rest, line, view)
    res = match_body_line(rest, line, view, pts, s, twist, MatchOptions(stretch=True, volume=True))
    names = keyed_bones(rest, line, res)
    idx = [rest.index(n) for n in names]
    frames = np.arange(1, N_FRAMES + 1, dtype=np.float64)
    keys.write_pose_action(
        ob,
        names,
        frames,
        res.rotations[:, idx],
        res.scales[:, idx],
        locations=res.locations[:, idx],
    )
    z = view.unproject_to_plane(pts, line.plane_point(rest))
    mw = np.array(ob.matrix_world)
    size = float(np.ptp(rest.heads, axis=0).max())
    worst_deg, worst_len, worst_mat = 0.0, 0.0, 0.0
    for f in range(N_FRAMES):
        empty_scene.frame_set(f + 1)
        for k, b in enumerate(line.bones):
            pb = ob.pose.bones[rest.names[b]]
            got = np.array(pb.matrix)
            worst_mat = max(worst_mat, float(np.abs(got - res.line_pose[f, k]).max()) / size)
            if res.degenerate[f, k]:
                continue
            head = (mw @ np.r_[np.array(pb.head), 1.0])[:3]
            tail = (mw @ np.r_[np.array(pb.tail), 1.0])[:3]
            d_bone = view.project(tail) - view.project(head)
            s0, s1 = res.s_values[line.head_s_index(k)], res.s_values[line.tail_s_index(k)]
            zs = [np.array([np.interp(x, s, z[f, :, i]) for i in range(3)]) for x in (s0, s1)]
            d_line = view.project(zs[1]) - view.project(zs[0])
            cos = d_bone @ d_line / (np.linalg.norm(d_bone) * np.linalg.norm(d_line))
            worst_deg = max(worst_deg, math.degrees(math.acos(min(1.0, max(-1.0, cos)))))
            length = float(np.linalg.norm(tail - head))
            target = float(res.target_lengths[f, k]) * float(np.linalg.norm(mw[:3, 1]))
            worst_len = max(worst_len, abs(length / target - 1.0))
    assert worst_deg <= 0.5, f"{case}: bone/DLOA angle {worst_deg:.3f}°"
    assert worst_len <= 0.01, f"{case}: length off by {100 * worst_len:.2f} %"
    assert worst_mat <= 1e-4, f"{case}: Blender's pose differs from the core's by {worst_mat:.2e}"
    # The stretch is real: bones change length by well over the tolerance.
    assert float(np.ptp(res.stretch)) > 0.1
