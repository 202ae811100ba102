"""Key counts, .blend sizes and times of the demo shots: every-frame keys vs sparse keys.

Run::

    .venv/bin/python bench/bench_keys.py

Builds the demo dragon and lamp, converts each bundled demo shot (``stc demo``'s:
the dragon's path, bounce, roll, refined, twist and flight, the lamp's hops) twice
with :func:`convert_file` (``key_mode="every-frame"`` and ``"sparse"``) and prints,
per shot, the keys written, the output file sizes, the ratios and the conversion
times, all measured in the same run, with the load average. Then, per shot, the
CPU time of the core key fitting alone (:func:`key_channels` on the solved lines,
every frame vs sparse, best of :data:`REPEATS`) and their ratio. Not part of the
test run.
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="stc-bench-user-"))

import bpy
from space_time_sketch.addon.batch import demo, demo_rig, session
from space_time_sketch.addon.batch.bake import solve
from space_time_sketch.addon.batch.capture import BlenderLog
from space_time_sketch.addon.batch.convert import ConvertOptions, ConvertResult, convert_file
from space_time_sketch.addon.bridge import rig_io
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.solve import key_channels, load_shot

#: The issue's goal for sparse keys on the demo shots.
GOAL_RATIO = 5.0
#: The issue's goal for the core sparse fit of the roll shot (250 frames), CPU seconds.
GOAL_FIT_SECONDS = 0.5
#: Timed repetitions of each core fit; the best is printed.
REPEATS = 3


def fit_times() -> list[tuple[str, int, float, float, int]]:
    """Per shot: name, frames, CPU seconds of the every-frame and the sparse key fit, keys.

    Each character is built in a fresh file and each shot solved once
    (:func:`...bake.solve`); only :func:`key_channels` is timed.
    """
    lines = demo_rig.body_line_ends()
    plan = [
        (demo_rig.build_dragon, [(name, lines[line]) for name, line in demo.DEMO_SHOTS]),
        (demo_rig.build_lamp, [(name, demo_rig.lamp_body_line()) for name in demo.LAMP_SHOTS]),
    ]
    rows = []
    for build, shots in plan:
        bpy.ops.wm.read_homefile(use_empty=True)
        scene = bpy.context.scene
        arm = build(scene)
        rest = rig_io.rest_pose_from_armature(arm)
        for name, line in shots:
            sols = solve(load_shot(package_data_path("strokes", name)), arm, line, scene=scene)
            best = {}
            for mode in ("every-frame", "sparse"):
                spent = []
                for _ in range(REPEATS):
                    t0 = time.process_time()
                    channels = key_channels(rest, sols, mode)
                    spent.append(time.process_time() - t0)
                best[mode] = min(spent)
            n_keys = sum(ch.n_keys for ch in channels)
            frames = int(sols[0].frames.shape[0])
            rows.append((name, frames, best["every-frame"], best["sparse"], n_keys))
    return rows


def convert_demo(
    out: Path,
) -> tuple[int, list[tuple[str, ConvertResult, int, ConvertResult, int]]]:
    """Dragon rig file size; per shot: name, every-frame result and size, sparse ones."""
    dragon = demo.build_demo_rig(out / demo.RIG_FILE)
    lamp = demo.build_lamp_rig(out / demo.LAMP_RIG_FILE)
    lines = demo_rig.body_line_ends()
    plan = [(name, dragon, lines[line]) for name, line in demo.DEMO_SHOTS]
    plan += [(name, lamp, demo_rig.lamp_body_line()) for name in demo.LAMP_SHOTS]
    rows = []
    for name, rig, line in plan:
        src = package_data_path("strokes", name)
        got = []
        for mode in ("every-frame", "sparse"):
            dst = out / f"{Path(name).stem}-{mode}.blend"
            opts = ConvertOptions(rig=rig, line=line, force=True, key_mode=mode)
            got.append((convert_file(src, dst, opts), dst.stat().st_size))
        rows.append((name, got[0][0], got[0][1], got[1][0], got[1][1]))
    return dragon.stat().st_size, rows


def main() -> int:
    session.claim()  # this process owns its session: convert in place
    with tempfile.TemporaryDirectory() as tmp, BlenderLog():
        rig_size, rows = convert_demo(Path(tmp))
        fits = fit_times()
    load = ", ".join(f"{x:.1f}" for x in os.getloadavg())
    print(f"bpy {bpy.app.version_string}; dragon rig {rig_size / 1024:.0f} KiB; load {load}")
    print(
        f"{'shot':<14}{'keys every':>11}{'keys sparse':>12}{'ratio':>7}"
        f"{'KiB every':>10}{'KiB sparse':>11}{'s every':>8}{'s sparse':>9}"
    )
    for name, dense, d_size, sparse, s_size in rows:
        print(
            f"{name:<14}{dense.keys:>11}{sparse.keys:>12}{dense.keys / sparse.keys:>7.1f}"
            f"{d_size / 1024:>10.0f}{s_size / 1024:>11.0f}"
            f"{dense.seconds:>8.2f}{sparse.seconds:>9.2f}"
        )
    total = sum(r[1].keys for r in rows) / sum(r[3].keys for r in rows)
    size = sum(r[2] for r in rows) / sum(r[4] for r in rows)
    print(
        f"all shots: {total:.1f}x fewer keys (goal {GOAL_RATIO:.0f}x each), "
        f"{size:.1f}x smaller files"
    )
    print(f"core key fit, CPU s (best of {REPEATS}); load {load}")
    print(f"{'shot':<14}{'frames':>7}{'s every':>9}{'s sparse':>10}{'sparse/every':>13}{'keys':>7}")
    for name, frames, every, sparse_s, n_keys in fits:
        ratio = sparse_s / every if every > 0 else float("inf")
        print(f"{name:<14}{frames:>7}{every:>9.3f}{sparse_s:>10.3f}{ratio:>13.0f}{n_keys:>7}")
    roll = [r for r in fits if r[0] == "roll.json"]
    if roll:
        print(f"roll sparse fit {roll[0][3]:.2f} s CPU (goal <= {GOAL_FIT_SECONDS} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
