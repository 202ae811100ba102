"""Time the DLOA matching solve (paper §6) on long chains, against the old matcher.

Prints, for 1000 frames × 128 bones (goal ≤ 40 ms) and 250 frames × 32 bones
(goal ≤ 5 ms), orthographic front view and a perspective camera, with squash &
stretch and twist on:

* median wall time of ``match_body_line`` and of the matcher before the batched
  rewrite (``tests/core/reference_matcher.py``), timed interleaved in the same
  run, their ratio, and the goal;
* CPU time of the calling thread (median), which leaves out time the process
  spent waiting for a core on a shared machine;
* the same figures for ``fk.pose_matrices`` evaluating the result.

The first lines are a same-run baseline: the machine's load average and the cost
of one small numpy call.

    python bench/bench_matching.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.fk import pose_matrices
from space_time_sketch.stc_core.matching.matcher import match_body_line
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import CameraView, PlaneView

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "core"))
from reference_matcher import _reference_match

SAMPLES = 128
CASES = ((1000, 128, 40.0), (250, 32, 5.0))  # frames, bones, goal (ms)


def problem(frames: int, bones: int):
    rng = np.random.default_rng(0)
    steps = np.c_[rng.normal(0, 0.02, (bones, 2)), np.full(bones, 0.1)]
    rest = make_chain_rest_pose(np.vstack([np.zeros(3), np.cumsum(steps, axis=0)]))
    line = body_line_path(rest, rest.names[0], rest.names[-1])
    s = np.linspace(0.0, 1.0, SAMPLES)
    t = np.linspace(0.0, 1.0, frames)[:, None]
    ang = 1.2 + 2.0 * t * s + 0.3 * np.sin(6 * t + 4 * s)
    step = 1.3 * bones * 0.1 / (SAMPLES - 1)
    d = np.stack([np.cos(ang), np.sin(ang)], axis=-1) * step
    dloa = np.concatenate([np.zeros((frames, 1, 2)), np.cumsum(d[:, :-1], axis=1)], axis=1)
    twist = 2.0 * t * s
    return rest, line, dloa, s, twist


def camera() -> CameraView:
    cam = np.eye(4)
    cam[:3, :3] = [[1, 0, 0], [0, 0, 1], [0, -1, 0]]  # looks along +Y
    cam[:3, 3] = [0.0, -30.0, 5.0]
    near, far = 0.1, 100.0
    proj = np.array(
        [
            [2.8, 0, 0, 0],
            [0, 2.8, 0, 0],
            [0, 0, -(far + near) / (far - near), -2 * far * near / (far - near)],
            [0, 0, -1, 0],
        ]
    )
    return CameraView(proj @ np.linalg.inv(cam), cam, perspective=True)


def timed(
    fns: dict[str, Callable[[], object]], repeats: int
) -> dict[str, tuple[float, float, float]]:
    """(median wall, median thread CPU, best wall) in ms of each function, after one
    warm-up call each; the functions take turns so that load on a shared machine hits
    them alike."""
    for fn in fns.values():
        fn()
    wall: dict[str, list[float]] = {k: [] for k in fns}
    cpu: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for name, fn in fns.items():
            c0, t0 = time.thread_time(), time.perf_counter()
            fn()
            wall[name].append((time.perf_counter() - t0) * 1e3)
            cpu[name].append((time.thread_time() - c0) * 1e3)
    return {
        k: (float(np.median(wall[k])), float(np.median(cpu[k])), float(np.min(wall[k])))
        for k in fns
    }


def bench(frames: int, bones: int, view, repeats: int) -> dict[str, tuple[float, float, float]]:
    rest, line, dloa, s, twist = problem(frames, bones)
    if isinstance(view, CameraView):
        dloa = view.project(np.stack([dloa[..., 0], np.zeros(dloa.shape[:2]), dloa[..., 1]], -1))
    res = match_body_line(rest, line, view, dloa, s, twist=twist)
    return timed(
        {
            "new": lambda: match_body_line(rest, line, view, dloa, s, twist=twist),
            "old": lambda: _reference_match(rest, line, view, dloa, s, twist=twist),
            "fk": lambda: pose_matrices(rest, res.rotations, res.scales, res.locations),
        },
        repeats,
    )


def numpy_call_cost() -> float:
    """Median time (µs) of one small numpy operation: the solve is about a hundred of
    these per bone, so this calibrates the figures for the machine they ran on."""
    a = np.ones((1000, 3))
    times = []
    for _ in range(2000):
        t0 = time.perf_counter()
        np.multiply(a, a)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    args = parser.parse_args()
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"load average (1, 5, 15 min): {load} on {os.cpu_count()} cores")
    print(f"one (1000, 3) numpy multiply: {numpy_call_cost():.1f} µs on this machine")
    front = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    for frames, bones, goal in CASES:
        for label, view in (("plane view", front), ("perspective camera", camera())):
            t = bench(frames, bones, view, args.repeats)
            (new, new_cpu, new_best), (old, old_cpu, old_best) = t["new"], t["old"]
            met = "met" if new <= goal else "missed"
            print(
                f"{frames:5d} × {bones:3d}, {label:18s}: median {new:6.1f} ms"
                f" (old {old:6.1f}, {old / new:3.1f}×), cpu {new_cpu:6.1f} (old {old_cpu:6.1f},"
                f" {old_cpu / new_cpu:3.1f}×), best {new_best:6.1f} (old {old_best:6.1f},"
                f" {old_best / new_best:3.1f}×); goal ≤ {goal:4.1f} ms: {met};"
                f" pose_matrices {t['fk'][0]:5.1f} ms"
            )


if __name__ == "__main__":
    main()
