"""Whole processes: ``stc convert`` against the same job baked the Blender way, and peak memory.

Run::

    .venv/bin/python bench/bench_process.py [--runs 5] [--frames 1000] [--bones 128]

Both sides are timed from outside as whole processes, alternating, so both pay
``import bpy``, opening the rig and saving the result:

* **ours**: ``stc convert STROKE --rig RIG --line b000:bNNN --frames 1:F --output OUT``;
* **peer**: a Python process that opens the same rig, adds a Follow Path
  constraint per bone with an animated offset, bakes it with
  ``bpy.ops.nla.bake(visual_keying=True)`` and saves (``bench_convert.peer_bake``).

Then the peak resident memory of one ``stc convert`` at 4000 frames × 256 bones
(``--memory-frames``/``--memory-bones``), read from the child's own rusage, beside
Blender alone keying and saving as many keys, saved as ``stc convert`` saves and
through ``bpy.ops`` (which first evaluates a copy of every key: that copy, about as
big as the keys, is what a save used to add).
Prints medians and the ratio; the goals are printed beside the figures. Both
sides run with bytecode cached (as installed), after one untimed run each.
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

GOAL_SPEEDUP = 2.5
GOAL_RSS_GIB = 1.2
HERE = Path(__file__).resolve().parent


def _env(user_dir: Path, pycache: Path) -> dict[str, str]:
    """The children's environment: a private Blender config, and bytecode caching.

    An installed package has its ``.pyc`` files; a session that sets
    ``PYTHONDONTWRITEBYTECODE`` would make both sides recompile every module on
    every run, so the bytecode goes to a private cache folder instead (never
    into the source tree).
    """
    env = dict(os.environ)
    env["BLENDER_USER_RESOURCES"] = str(user_dir)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env["PYTHONPYCACHEPREFIX"] = str(pycache)
    return env


def _run(cmd: list[str], env: dict[str, str]) -> tuple[float, int, float]:
    """(wall seconds, peak RSS in KiB, CPU seconds) of one child process, which must succeed."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    assert proc.stderr is not None
    _, status, usage = os.wait4(proc.pid, 0)
    dt = time.perf_counter() - t0
    err = proc.stderr.read().decode(errors="replace")
    proc.returncode = os.waitstatus_to_exitcode(status)
    if proc.returncode != 0:
        raise SystemExit(
            f"bench_process: {' '.join(cmd)} failed ({proc.returncode}):\n{err[-2000:]}"
        )
    return dt, int(usage.ru_maxrss), usage.ru_utime + usage.ru_stime


def _make_inputs(tmp: Path, bones: int, env: dict[str, str]) -> tuple[Path, Path]:
    rig, stroke = tmp / f"chain{bones}.blend", tmp / "path.json"
    _run([sys.executable, str(Path(__file__)), "--make", str(rig), str(stroke), str(bones)], env)
    return rig, stroke


def _stc() -> list[str]:
    return [sys.executable, "-m", "space_time_sketch.addon.batch.cli"]


def _ours(rig: Path, stroke: Path, bones: int, frames: int, out: Path) -> list[str]:
    return [
        *_stc(),
        "convert",
        str(stroke),
        "--rig",
        str(rig),
        "--line",
        f"b000:b{bones - 1:03d}",
        "--frames",
        f"1:{frames}",
        "--mode",
        "path",
        "--output",
        str(out),
        "--force",
    ]


def _peer(rig: Path, stroke: Path, frames: int, out: Path) -> list[str]:
    return [
        sys.executable,
        str(Path(__file__)),
        "--peer",
        str(rig),
        str(stroke),
        str(frames),
        str(out),
    ]


def child_make(rig: str, stroke: str, bones: int) -> None:
    """Child: write the chain rig and the path stroke file."""
    import bpy

    sys.path.insert(0, str(HERE))
    from bench_convert import chain_rig, path_stroke
    from space_time_sketch.stc_core.io.stroke_json import write_stroke_file
    from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE, StrokeFile, StrokeRecord

    bpy.ops.wm.read_homefile(use_empty=True)
    chain_rig(bones)
    bpy.ops.wm.save_as_mainfile(filepath=rig)
    sf = StrokeFile((StrokeRecord(path_stroke()),), plane=DEFAULT_PLANE, source=stroke)
    write_stroke_file(sf, stroke)


def child_peer(rig: str, stroke: str, frames: int, out: str) -> None:
    """Child: the peer job, as a Blender user would script it."""
    import bpy

    sys.path.insert(0, str(HERE))
    from bench_convert import peer_bake
    from space_time_sketch.stc_core.io.readers import read_stroke_file

    bpy.ops.wm.open_mainfile(filepath=rig)
    ob = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    peer_bake(ob, read_stroke_file(stroke).strokes[0].stroke, frames)
    bpy.ops.wm.save_as_mainfile(filepath=out)


def child_floor(rig: str, curves: int, frames: int, out: str, evaluate: bool = False) -> None:
    """Child: Blender alone holding and saving as many keys as ``stc convert`` writes.

    Opens the rig, adds *curves* F-curves of *frames* keys each with ``add`` +
    ``foreach_set`` (no solve, no arrays of ours kept) and saves a copy: the
    memory that ``import bpy``, the keys and the save need whoever writes them.
    Saved as ``stc convert`` saves (:func:`compat.save_copy`, no depsgraph
    evaluation first) unless *evaluate*: then through ``bpy.ops``, whose view
    layer update evaluates a copy of the whole action first.
    """
    import bpy
    import numpy as np
    from space_time_sketch.addon.bridge import compat

    bpy.ops.wm.open_mainfile(filepath=rig, load_ui=False, use_scripts=False)
    ob = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    act = bpy.data.actions.new("floor")
    slot = act.slots.new(id_type="OBJECT", name=ob.name)
    ob.animation_data_create()
    ob.animation_data.action = act
    ob.animation_data.action_slot = slot
    make = compat.fcurve_maker(compat.ensure_channelbag(act, slot))
    co = np.empty((frames, 2), dtype=np.float32)
    co[:, 0] = np.arange(1, frames + 1)
    for i in range(curves):
        co[:, 1] = np.sin(np.arange(frames) * (0.01 + 1e-4 * i))  # real motion, not constants
        fc = make(f'["p{i}"]', 0, None)
        fc.keyframe_points.add(frames)
        fc.keyframe_points.foreach_set("co", co.reshape(-1))
        fc.update()
    if evaluate:
        bpy.ops.wm.save_as_mainfile(filepath=out, check_existing=False, copy=True)
    else:
        compat.save_copy(out)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--frames", type=int, default=1000)
    ap.add_argument("--bones", type=int, default=128)
    ap.add_argument("--memory-frames", type=int, default=4000)
    ap.add_argument("--memory-bones", type=int, default=256)
    ap.add_argument("--memory-only", action="store_true", help="only the peak memory figures")
    ap.add_argument("--make", nargs=3, help=argparse.SUPPRESS)
    ap.add_argument("--peer", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--floor", nargs=4, help=argparse.SUPPRESS)
    ap.add_argument("--floor-evaluated", nargs=4, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.make:
        child_make(args.make[0], args.make[1], int(args.make[2]))
        return
    for floor_args, evaluate in ((args.floor, False), (args.floor_evaluated, True)):
        if floor_args:
            rig_, curves_, frames_, out_ = floor_args
            child_floor(rig_, int(curves_), int(frames_), out_, evaluate)
            return
    if args.peer:
        child_peer(args.peer[0], args.peer[1], int(args.peer[2]), args.peer[3])
        return

    with tempfile.TemporaryDirectory(prefix="stc-bench-proc-") as d:
        tmp = Path(d)
        user = tmp / "user"
        user.mkdir()
        env = _env(user, tmp / "pycache")
        if not args.memory_only:
            _speed(tmp, env, args)
        _memory(tmp, env, args)


def _speed(tmp: Path, env: dict[str, str], args: argparse.Namespace) -> None:
    """Whole processes, alternating: ours against the peer's bake."""
    rig, stroke = _make_inputs(tmp, args.bones, env)
    # One untimed run of each fills the bytecode cache.
    _run(_ours(rig, stroke, args.bones, args.frames, tmp / "o.blend"), env)
    _run(_peer(rig, stroke, args.frames, tmp / "p.blend"), env)
    ours_t: list[float] = []
    peer_t: list[float] = []
    ours_cpu: list[float] = []
    peer_cpu: list[float] = []
    for _ in range(args.runs):  # alternate, so both see the same machine load
        dt, _, cpu = _run(_ours(rig, stroke, args.bones, args.frames, tmp / "o.blend"), env)
        ours_t.append(dt)
        ours_cpu.append(cpu)
        dt, _, cpu = _run(_peer(rig, stroke, args.frames, tmp / "p.blend"), env)
        peer_t.append(dt)
        peer_cpu.append(cpu)
    mo, mp = statistics.median(ours_t), statistics.median(peer_t)
    co, cp = statistics.median(ours_cpu), statistics.median(peer_cpu)
    print(f"whole process, {args.frames} frames x {args.bones} bones, {args.runs} runs each")
    print(f"  stc convert  median {mo:6.2f} s  (runs: {', '.join(f'{t:.2f}' for t in ours_t)})")
    print(f"  peer bake    median {mp:6.2f} s  (runs: {', '.join(f'{t:.2f}' for t in peer_t)})")
    print(f"  speed-up     {mp / mo:6.2f}x   (goal >= {GOAL_SPEEDUP}x)")
    # CPU time (user + system, all threads) is less disturbed by a loaded machine.
    print(f"  CPU seconds  stc convert {co:.2f}, peer {cp:.2f}: ratio {cp / co:.2f}x")


def _memory(tmp: Path, env: dict[str, str], args: argparse.Namespace) -> None:
    """Peak RSS of one large ``stc convert``, beside Blender alone keying and saving."""
    (tmp / "m").mkdir()
    mrig, mstroke = _make_inputs(tmp / "m", args.memory_bones, env)
    cmd = _ours(mrig, mstroke, args.memory_bones, args.memory_frames, tmp / "m.blend")
    dt, rss, _ = _run(cmd, env)
    gib = rss / 2**20
    print(
        f"peak RSS of one stc convert at {args.memory_frames} x {args.memory_bones}: "
        f"{gib:.2f} GiB in {dt:.1f} s (goal <= {GOAL_RSS_GIB} GiB)"
    )
    # 4 rotation + 3 scale curves per bone, 3 location curves for the root.
    curves = 7 * args.memory_bones + 3
    floor_args = [str(mrig), str(curves), str(args.memory_frames), str(tmp / "f.blend")]
    _, frss, _ = _run([sys.executable, str(Path(__file__)), "--floor", *floor_args], env)
    print(
        f"  Blender alone, same {curves} curves x {args.memory_frames} keys, keyed and saved: "
        f"{frss / 2**20:.2f} GiB; stc convert / that = {rss / frss:.2f}"
    )
    evaluated = [sys.executable, str(Path(__file__)), "--floor-evaluated", *floor_args]
    _, erss, _ = _run(evaluated, env)
    print(
        f"  the same saved through bpy.ops (its view layer update evaluates a copy of "
        f"the keys first): {erss / 2**20:.2f} GiB"
    )


if __name__ == "__main__":
    main()
