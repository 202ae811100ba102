"""Time the DLOA matching solve (paper §6) on long chains.

Prints the best and median wall time of ``match_body_line`` for 1000 frames × 128 bones
(goal ≤ 40 ms) and 250 frames × 32 bones (goal ≤ 5 ms), orthographic front view
and a perspective camera, with squash & stretch and twist on.

    python bench/bench_matching.py
"""

from __future__ import annotations

import time

import numpy as np
from space_time_sketch.stc_core.body_line import body_line_path
from space_time_sketch.stc_core.matching import match_body_line
from space_time_sketch.stc_core.rig import make_chain_rest_pose
from space_time_sketch.stc_core.view import CameraView, PlaneView

SAMPLES = 128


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


def bench(frames: int, bones: int, view, repeats: int = 15) -> tuple[float, float]:
    rest, line, dloa, s, twist = problem(frames, bones)
    if isinstance(view, CameraView):
        dloa = view.project(np.stack([dloa[..., 0], np.zeros(dloa.shape[:2]), dloa[..., 1]], -1))
    match_body_line(rest, line, view, dloa, s, twist=twist)  # warm up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        match_body_line(rest, line, view, dloa, s, twist=twist)
        times.append(time.perf_counter() - t0)
    return float(np.min(times)) * 1e3, float(np.median(times)) * 1e3


def numpy_call_cost() -> float:
    """Median time (µs) of one small numpy operation: the solve is a few hundred of
    these per bone, so this calibrates the figures for the machine they ran on."""
    a = np.ones((1000, 3))
    times = []
    for _ in range(2000):
        t0 = time.perf_counter()
        np.multiply(a, a)
        times.append(time.perf_counter() - t0)
    return float(np.median(times)) * 1e6


def main() -> None:
    print(f"one (1000, 3) numpy multiply: {numpy_call_cost():.1f} µs on this machine")
    front = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    for frames, bones, goal in ((1000, 128, 40.0), (250, 32, 5.0)):
        for label, view in (("plane view", front), ("perspective camera", camera())):
            best, median = bench(frames, bones, view)
            size = f"{frames:5d} frames × {bones:3d} bones"
            print(
                f"{size}, {label:18s}: best {best:7.1f} ms, median {median:7.1f} ms"
                f" (goal ≤ {goal} ms)"
            )


if __name__ == "__main__":
    main()
