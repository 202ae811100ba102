"""Time the DLOA matching solve (paper §6) on long chains.

Prints, for 1000 frames × 128 bones (goal ≤ 40 ms) and 250 frames × 32 bones
(goal ≤ 5 ms), orthographic front view and a perspective camera, with squash &
stretch and twist on:

* wall time of ``match_body_line`` (best and median of the repeats) and its ratio
  to the goal;
* CPU time of the calling thread (best), which leaves out time the process spent
  waiting for a core on a shared machine;
* the cost per bone, and the same figures for ``fk.pose_matrices`` evaluating
  the result.

The first lines are a same-run baseline: the machine's load average and the cost
of one small numpy call (the solve is a chain loop of numpy calls, so figures
scale with it across machines).

    python bench/bench_matching.py [--repeats N]
"""

from __future__ import annotations

import argparse
import os
import time
from collections.abc import Callable

import numpy as np
from space_time_sketch.stc_core.matching.body_line import body_line_path
from space_time_sketch.stc_core.matching.fk import pose_matrices
from space_time_sketch.stc_core.matching.matcher import match_body_line
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import CameraView, PlaneView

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


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, float, float]:
    """(best wall, median wall, best thread CPU) in ms, after one warm-up call."""
    fn()
    wall, cpu = [], []
    for _ in range(repeats):
        c0, t0 = time.thread_time(), time.perf_counter()
        fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.thread_time() - c0)
    return min(wall) * 1e3, float(np.median(wall)) * 1e3, min(cpu) * 1e3


def bench(frames: int, bones: int, view, repeats: int):
    rest, line, dloa, s, twist = problem(frames, bones)
    if isinstance(view, CameraView):
        dloa = view.project(np.stack([dloa[..., 0], np.zeros(dloa.shape[:2]), dloa[..., 1]], -1))
    solve = timed(lambda: match_body_line(rest, line, view, dloa, s, twist=twist), repeats)
    res = match_body_line(rest, line, view, dloa, s, twist=twist)
    fk = timed(lambda: pose_matrices(rest, res.rotations, res.scales, res.locations), repeats)
    return solve, fk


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
            (best, median, cpu), (fk_best, _, fk_cpu) = bench(frames, bones, view, args.repeats)
            size = f"{frames:5d} frames × {bones:3d} bones"
            print(
                f"{size}, {label:18s}: match best {best:7.1f} ms, median {median:7.1f} ms,"
                f" cpu {cpu:7.1f} ms = {best / goal:4.1f}× the goal ≤ {goal} ms"
                f" ({1e3 * cpu / bones:5.0f} µs cpu per bone);"
                f" pose_matrices best {fk_best:6.1f} ms, cpu {fk_cpu:6.1f} ms"
            )


if __name__ == "__main__":
    main()
