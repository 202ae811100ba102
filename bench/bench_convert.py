"""Benchmarks: solve, key writing, end-to-end conversion and scaling, against Blender's own bake.

Run::

    .venv/bin/python bench/bench_convert.py [--quick] [--markdown]

Prints one table. The *peer* is the same path-following job done the way a
Blender user does it today: a Follow Path constraint per bone with an animated
offset, baked with ``bpy.ops.nla.bake(visual_keying=True)``, timed in the same
process on the same frames × bones. Not part of the test run.
"""

from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="stc-bench-user-"))

import bpy
import numpy as np
from space_time_sketch.addon.batch import session
from space_time_sketch.addon.batch.capture import BlenderLog
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file
from space_time_sketch.addon.bridge import keys, rig_io, view_io
from space_time_sketch.stc_core.dloa.classify import classify, clear_synthesis_cache
from space_time_sketch.stc_core.io.stroke_json import write_stroke_file
from space_time_sketch.stc_core.keys.fitting import every_frame_channels, sparse_channels
from space_time_sketch.stc_core.solve import BakeSettings, Solution, solve_stroke_file
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE, StrokeFile, StrokeRecord
from space_time_sketch.stc_core.strokes.stroke import Stroke

SIZES = ((250, 32), (1000, 128), (4000, 256))
GOALS = {
    "speedup_1000x128": 20.0,
    "solve_250x32_ms": 5.0,
    "solve_1000x128_ms": 40.0,
    "keys_per_s": 5e6,
    "analysis_100k_s": 0.5,
    "batch_100_s": 20.0,
}


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall time of *repeat* runs (the least disturbed by the shared machine)."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def path_stroke(n: int = 600, length: float = 40.0, seed: int = 0) -> Stroke:
    """A long S-shaped flight path with varying pen speed, on the XZ plane."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    w = u + 0.05 * np.sin(2 * np.pi * u)
    # Hand tremor well below the sample spacing, so more samples do not make a scribble.
    pts = np.c_[length * w, 2.0 * np.sin(3 * np.pi * w)]
    pts += rng.normal(0.0, 0.1 * length / n, (n, 2))
    t = np.cumsum(np.r_[0.0, rng.uniform(0.006, 0.012, n - 1)])
    return Stroke(pts, times=t)


def chain_rig(n_bones: int, bone_length: float = 0.1) -> bpy.types.Object:
    """A connected chain along +X on the XZ plane (the stroke's plane)."""
    arm = bpy.data.armatures.new(f"Chain{n_bones}")
    ob = bpy.data.objects.new(f"Chain{n_bones}", arm)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    parent = None
    for i in range(n_bones):
        eb = arm.edit_bones.new(f"b{i:03d}")
        eb.head = (i * bone_length, 0.0, 0.0)
        eb.tail = ((i + 1) * bone_length, 0.0, 0.0)
        if parent is not None:
            eb.parent = parent
            eb.use_connect = True
        parent = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return ob


def peer_bake(ob: bpy.types.Object, stroke: Stroke, frames: int) -> float:
    """Follow Path per bone with an animated offset, baked with visual keying."""
    pts3 = DEFAULT_PLANE.to_world(stroke.points)
    cu = bpy.data.curves.new("Path", "CURVE")
    cu.dimensions = "3D"
    sp = cu.splines.new("POLY")
    sp.points.add(len(pts3) - 1)
    sp.points.foreach_set("co", np.c_[pts3, np.ones(len(pts3))].ravel().astype(np.float32))
    path_ob = bpy.data.objects.new("Path", cu)
    bpy.context.scene.collection.objects.link(path_ob)
    n = len(ob.pose.bones)
    for i, pb in enumerate(ob.pose.bones):
        c = pb.constraints.new("FOLLOW_PATH")
        c.target = path_ob
        c.use_curve_follow = True
        c.use_fixed_location = True
        c.forward_axis = "FORWARD_Y"
        c.offset_factor = 0.0
        c.keyframe_insert("offset_factor", frame=1)
        c.offset_factor = min(1.0, 0.7 + 0.3 * i / n)
        c.keyframe_insert("offset_factor", frame=frames)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    bpy.ops.object.mode_set(mode="POSE")
    from space_time_sketch.addon.bridge import compat

    for pb in ob.pose.bones:
        compat.bone_select_set(ob, pb.name, True)
    t0 = time.perf_counter()
    bpy.ops.nla.bake(
        frame_start=1,
        frame_end=frames,
        only_selected=True,
        visual_keying=True,
        clear_constraints=False,
        bake_types={"POSE"},
    )
    dt = time.perf_counter() - t0
    bpy.ops.object.mode_set(mode="OBJECT")
    return dt


def our_solve_and_write(
    ob: bpy.types.Object, sf: StrokeFile, frames: int
) -> tuple[float, float, Solution]:
    """(solve seconds, key-writing seconds, solution) for our path-following conversion."""
    rest = rig_io.rest_pose_from_armature(ob)
    view = view_io.plane_view(DEFAULT_PLANE.origin, DEFAULT_PLANE.u, DEFAULT_PLANE.v)
    names = [b.name for b in ob.data.bones]
    settings = BakeSettings(frames=(1, frames), mode="path")
    sol = None

    def solve() -> None:
        nonlocal sol
        # A conversion analyses its stroke once: no repeat may reuse the last one's.
        clear_synthesis_cache()
        sol = solve_stroke_file(sf, rest, (names[0], names[-1]), view, settings)

    t_solve = best_of(solve)
    assert sol is not None
    t0 = time.perf_counter()
    keys.write_pose_action(ob, sol.bone_names, sol.frames, sol.rotations, sol.scales)
    return t_solve, time.perf_counter() - t0, sol


def key_writer_vs_floor(
    ob: bpy.types.Object, sol: Solution, repeat: int = 5
) -> tuple[float, float, float]:
    """Best (writer, floor, floor + interpolation) seconds over *repeat* alternating runs.

    The writer is :func:`keys.write_pose_action` for the solution (7 curves per
    bone); the floor writes the same keys as bare curves with ``add`` +
    ``foreach_set('co')`` + ``update``; the third adds what the writer must also do:
    a channel group per bone, and the ``foreach_set('interpolation')`` linear keys
    need, because ``keyframe_points.add`` makes Bézier keys whatever the user's
    keyframe preference says (see :func:`interpolation_at_creation`).
    """
    # The same numbers the writer writes: 4 rotation and 3 scale curves per bone.
    values = np.concatenate([sol.rotations, sol.scales], axis=2).transpose(1, 2, 0)
    values = values.reshape(-1, sol.frames.shape[0])
    best = [float("inf")] * 3
    for _ in range(repeat):
        _drop_action(ob)
        t0 = time.perf_counter()
        keys.write_pose_action(ob, sol.bone_names, sol.frames, sol.rotations, sol.scales)
        best[0] = min(best[0], time.perf_counter() - t0)
        _drop_action(ob)
        best[1] = min(best[1], foreach_set_floor(values))
        best[2] = min(best[2], foreach_set_floor(values, linear=True, groups=7))
    return best[0], best[1], best[2]


def _drop_action(ob: bpy.types.Object) -> None:
    """Clear *ob*'s animation and remove its action: orphaned repeats of 7 M keys add up
    (the bench process peaked at 19 GiB when every repeat's actions were kept)."""
    act = ob.animation_data.action if ob.animation_data is not None else None
    ob.animation_data_clear()
    if act is not None and act.users == 0:
        bpy.data.actions.remove(act)


def interpolation_at_creation() -> str:
    """The interpolation ``keyframe_points.add`` gives with the LINEAR keyframe preference."""
    prefs = bpy.context.preferences.edit
    saved = prefs.keyframe_new_interpolation_type
    try:
        prefs.keyframe_new_interpolation_type = "LINEAR"
        ob = bpy.data.objects.new("pref_probe", None)
        act = bpy.data.actions.new("pref_probe")
        slot = act.slots.new(id_type="OBJECT", name=ob.name)
        from space_time_sketch.addon.bridge import compat

        fc = compat.ensure_channelbag(act, slot).fcurves.new('["p"]', index=0)
        fc.keyframe_points.add(2)
        return str(fc.keyframe_points[0].interpolation)
    finally:
        prefs.keyframe_new_interpolation_type = saved


def sparse_write(ob: bpy.types.Object, sol: Solution) -> tuple[int, int, float, float]:
    """(every-frame keys, sparse keys, fit seconds, write seconds) for the solution."""
    rest = rig_io.rest_pose_from_armature(ob)
    body = float(rest.lengths[list(sol.body_line.bones)].sum())
    args = (sol.bone_names, sol.frames, sol.rotations, sol.scales, sol.locations)
    dense = every_frame_channels(*args)
    t0 = time.perf_counter()
    chans = sparse_channels(rest, *args, body_length=body)
    t_fit = time.perf_counter() - t0
    t0 = time.perf_counter()
    keys.write_pose_keys(ob, chans, binding="sparse-bench")
    t_write = time.perf_counter() - t0
    return sum(c.n_keys for c in dense), sum(c.n_keys for c in chans), t_fit, t_write


def foreach_set_floor(values: np.ndarray, *, linear: bool = False, groups: int = 0) -> float:
    """Raw ``keyframe_points.add`` + ``foreach_set`` on bare fcurves: the floor for writing keys.

    *values* (C, F) are the keys written, one curve per row at frames 0..F-1: the
    floor writes the same numbers as the writer it is compared with, since
    ``fc.update()`` costs more on real motion than on constant curves. With
    *linear*, also ``foreach_set('interpolation', LINEAR)`` per curve; with
    *groups* = n, every n curves share a channel group (one per bone).
    """
    act = bpy.data.actions.new("floor")
    from space_time_sketch.addon.bridge import compat

    ob = bpy.data.objects.new("floor_ob", None)
    bpy.context.scene.collection.objects.link(ob)
    ob.animation_data_create()
    slot = act.slots.new(id_type="OBJECT", name=ob.name)
    ob.animation_data.action = act
    ob.animation_data.action_slot = slot
    cb = compat.ensure_channelbag(act, slot)
    make = compat.fcurve_maker(cb)
    n_curves, n_keys = values.shape
    co = np.empty((n_curves, n_keys, 2), dtype=np.float32)
    co[:, :, 0] = np.arange(n_keys)
    co[:, :, 1] = values
    flat = co.reshape(n_curves, -1)
    lin = np.full(n_keys, 1, dtype=np.uint8)  # LINEAR; uint8 like BezTriple.ipo
    t0 = time.perf_counter()
    for i in range(n_curves):
        fc = make(f'["p{i}"]', 0, f"g{i // groups}" if groups else None)
        fc.keyframe_points.add(n_keys)
        fc.keyframe_points.foreach_set("co", flat[i])
        if linear:
            fc.keyframe_points.foreach_set("interpolation", lin)
        fc.update()
    seconds = time.perf_counter() - t0
    bpy.data.objects.remove(ob)
    bpy.data.actions.remove(act)
    return seconds


def analysis_growth() -> list[tuple[int, float]]:
    out = []
    for n in (1_000, 10_000, 100_000):
        s = path_stroke(n=n, length=40.0)
        out.append((n, best_of(lambda s=s: classify(s), repeat=3)))
    return out


def batch_100(tmp: Path) -> float:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = chain_rig(32)
    rig = tmp / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(rig), check_existing=False)
    files = []
    for i in range(100):
        p = tmp / f"in{i:03d}.json"
        rec = StrokeRecord(path_stroke(n=300, seed=i))
        sf = StrokeFile((rec,), plane=DEFAULT_PLANE, source=str(p))
        write_stroke_file(sf, p)
        files.append(p)
    del ob
    opts = ConvertOptions(rig=rig, line=("b000", "b031"), frames=(1, 250), force=True)
    t0 = time.perf_counter()
    for p in files:
        convert_file(p, tmp / f"{p.stem}.blend", opts)
    return time.perf_counter() - t0


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--quick", action="store_true", help="smallest size only, no batch")
    ap.add_argument("--markdown", action="store_true", help="print a README-ready table")
    args = ap.parse_args(argv)
    sizes = SIZES[:1] if args.quick else SIZES
    session.claim()  # this process owns its session: convert in place
    with BlenderLog():  # Blender's output off the table
        rows = measure(sizes, quick=args.quick)
    head = (
        f"bpy {bpy.app.version_string}, Python {platform.python_version()}, "
        f"{platform.machine()}, {os.cpu_count()} cores, {time.strftime('%Y-%m-%d')}"
    )
    if args.markdown:
        print(f"Machine: {head}\n\n| figure | value | note |\n|---|---|---|")
        for r in rows:
            print(f"| {r[0]} | {r[1]} | {r[2]} |")
    else:
        print(head)
        w = max(len(r[0]) for r in rows)
        for r in rows:
            print(f"{r[0]:<{w}}  {r[1]:>24}  {r[2]}")
    return 0


def measure(sizes: tuple[tuple[int, int], ...], *, quick: bool) -> list[tuple[str, str, str]]:
    """Every figure of the table, as (figure, value, note) rows."""
    rows: list[tuple[str, str, str]] = []
    stroke = path_stroke()
    sf = StrokeFile((StrokeRecord(stroke),), plane=DEFAULT_PLANE, source="bench")
    for frames, bones in sizes:
        bpy.ops.wm.read_homefile(use_empty=True)
        ob = chain_rig(bones, bone_length=10.0 / bones)
        t_solve, t_write, sol = our_solve_and_write(ob, sf, frames)
        t_keys, t_floor, t_floor_lin = key_writer_vs_floor(ob, sol, repeat=7)
        # Sparse fitting is timed at the live-editing size only (it grows with frames × bones).
        sparse = sparse_write(ob, sol) if (frames, bones) == SIZES[0] else None
        bpy.ops.wm.read_homefile(use_empty=True)
        ob = chain_rig(bones, bone_length=10.0 / bones)
        t_peer = peer_bake(ob, stroke, frames)
        n_keys = frames * bones * 7
        ours = t_solve + t_write
        rows += [
            (f"solve {frames}×{bones}", f"{t_solve * 1e3:.1f} ms", ""),
            (
                f"write keys {frames}×{bones}",
                f"{n_keys / t_keys / 1e6:.2f} M keys/s",
                f"floor {n_keys / t_floor / 1e6:.2f} M keys/s, ratio {t_floor / t_keys:.2f}; "
                f"vs floor + groups + interpolation: ratio {t_floor_lin / t_keys:.2f} (goal 0.9)",
            ),
            (
                f"solve+write vs nla.bake {frames}×{bones}",
                f"{ours:.3f} s vs {t_peer:.3f} s",
                f"{t_peer / ours:.1f}× faster",
            ),
        ]
        if sparse is not None:
            n_dense, n_sparse, t_fit, t_sparse = sparse
            rows.append(
                (
                    f"sparse keys {frames}×{bones}",
                    f"{n_sparse} keys ({n_dense / n_sparse:.1f}× fewer)",
                    f"fit {t_fit * 1e3:.0f} ms, write {t_sparse * 1e3:.1f} ms "
                    f"({n_sparse / t_sparse / 1e6:.2f} M keys/s)",
                )
            )
    rows.append(("interpolation of add() with LINEAR preference", interpolation_at_creation(), ""))
    for n, t in analysis_growth():
        rows.append((f"stroke analysis {n // 1000} k samples", f"{t * 1e3:.1f} ms", ""))
    if not quick:
        with tempfile.TemporaryDirectory() as tmp:
            t = batch_100(Path(tmp))
        rows.append(("batch of 100 stroke files (250×32 each)", f"{t:.2f} s", ""))
    # ru_maxrss is KiB on Linux: the whole process, Blender included.
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rows.append(("peak resident memory (whole process)", f"{peak:.0f} MiB", ""))
    return rows


if __name__ == "__main__":
    sys.exit(main())
