"""Benchmark: ``stc convert --jobs 2`` against ``--jobs 1`` on a batch, as whole processes.

Run::

    .venv/bin/python bench/bench_jobs.py [--files 100] [--repeat 3] [--jobs 2]

Writes a 32-bone chain rig and *files* stroke files (250 frames each), then times
whole ``stc convert`` processes from outside, alternating ``--jobs 1`` and
``--jobs N`` so both see the same machine load, and prints the medians and their
ratio (goal: ≤ 0.6 for N = 2 on a 2-core machine). Not part of the test run.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="stc-bench-user-"))

import bpy
from bench_convert import chain_rig, path_stroke
from space_time_sketch.stc_core.io.stroke_json import write_stroke_file
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE, StrokeFile, StrokeRecord

GOAL_RATIO = 0.6
STC = Path(sys.executable).with_name("stc")


def write_batch(tmp: Path, n_files: int, n_bones: int = 32) -> tuple[Path, list[Path]]:
    """A chain rig and *n_files* path strokes (different seeds) in *tmp*."""
    bpy.ops.wm.read_homefile(use_empty=True)
    chain_rig(n_bones)
    rig = tmp / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(rig), check_existing=False)
    files = []
    for i in range(n_files):
        p = tmp / f"in{i:03d}.json"
        sf = StrokeFile((StrokeRecord(path_stroke(n=300, seed=i)),), plane=DEFAULT_PLANE)
        write_stroke_file(sf, p)
        files.append(p)
    return rig, files


def time_run(rig: Path, files: list[Path], out: Path, jobs: int) -> float:
    """Wall time of one whole ``stc convert`` process over *files*."""
    args = [str(STC), "convert", *map(str, files), "--rig", str(rig), "--line", "b000:b031"]
    args += ["--frames", "1:250", "--output-dir", str(out), "--force", "--jobs", str(jobs)]
    t0 = time.perf_counter()
    proc = subprocess.run(args, capture_output=True, text=True, check=False)
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        raise SystemExit(f"stc failed ({proc.returncode}):\n{proc.stderr[-2000:]}")
    if len(list(out.glob("*.blend"))) != len(files):
        raise SystemExit("not every output was written")
    return seconds


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--files", type=int, default=100, help="stroke files in the batch")
    ap.add_argument("--repeat", type=int, default=3, help="runs of each, alternating")
    ap.add_argument("--jobs", type=int, default=2, help="workers of the parallel run")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="stc-bench-jobs-") as name:
        tmp = Path(name)
        rig, files = write_batch(tmp, args.files)
        out = tmp / "out"
        out.mkdir()
        serial: list[float] = []
        parallel: list[float] = []
        for _ in range(args.repeat):
            serial.append(time_run(rig, files, out, 1))
            parallel.append(time_run(rig, files, out, args.jobs))
    s, p = statistics.median(serial), statistics.median(parallel)
    ratio = p / s
    print(
        f"bpy {bpy.app.version_string}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.2f}, "
        f"{time.strftime('%Y-%m-%d %H:%M')}"
    )
    print(f"batch of {args.files} stroke files, 250 frames x 32 bones, whole processes")
    print(f"--jobs 1: median {s:.2f} s  (runs: {', '.join(f'{x:.2f}' for x in serial)})")
    print(
        f"--jobs {args.jobs}: median {p:.2f} s  (runs: {', '.join(f'{x:.2f}' for x in parallel)})"
    )
    verdict = "met" if ratio <= GOAL_RATIO else "missed"
    print(f"ratio --jobs {args.jobs} / --jobs 1: {ratio:.2f} (goal <= {GOAL_RATIO}: {verdict})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
