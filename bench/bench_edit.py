"""Benchmark: one stroke edit in the sketching session, through the operator, undo push included.

Run::

    .venv/bin/python bench/bench_edit.py [--edits 35] [--frames 250] [--bones 32]

A 250-frame camera shot drives a 32-bone chain. An *edit* is what the
animator does after drawing: ``stc.use_last_stroke`` (solve, write the keys,
push an undo step), called as the panel calls it. Two kinds are timed:

* re-drawing the space-time curve (the shot keeps its number of strokes), N
  times in a row: the first, the last and their ratio show whether edits slow
  down as they pile up (they must not: keys are rewritten in place);
* adding one key line to the shot.

Drawing the stroke itself (the Draw tool's work) is not timed. Not part of the
test run.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import tempfile
import time

os.environ.setdefault("BLENDER_USER_RESOURCES", tempfile.mkdtemp(prefix="stc-bench-user-"))

import bpy
import numpy as np
from mathutils import Euler, Vector
from space_time_sketch import register
from space_time_sketch.addon.bridge import view_io
from space_time_sketch.addon.bridge.gpencil_io import layer_to_world
from space_time_sketch.addon.sketch import shots

GOAL_MS = 50.0
#: Draw-tool sampling, ~120 Hz.
SAMPLE_DT = 1.0 / 120.0


def _chain(scene: bpy.types.Scene, n: int) -> bpy.types.Object:
    arm = bpy.data.armatures.new("Chain")
    ob = bpy.data.objects.new("Chain", arm)
    scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    prev = None
    length = 3.0 / n
    for i in range(n):
        eb = arm.edit_bones.new(f"bone.{i:03d}")
        eb.head, eb.tail = (0.0, 0.0, i * length), (0.0, 0.0, (i + 1) * length)
        if prev is not None:
            eb.parent, eb.use_connect = prev, True
        prev = eb
    bpy.ops.object.mode_set(mode="OBJECT")
    return ob


def _draw(scene: bpy.types.Scene, shot: object, pts2d: np.ndarray) -> None:
    """Append a stroke as the Draw tool leaves it: on the plane through the line's root."""
    sketch = shot.sketch  # type: ignore[attr-defined]
    view = view_io.camera_view(scene, shot.camera, bpy.context.evaluated_depsgraph_get())  # type: ignore[attr-defined]
    world = view.unproject_to_plane(pts2d, np.asarray(shot.plane_origin))  # type: ignore[attr-defined]
    ly = sketch.data.layers["STC"]
    m = np.linalg.inv(layer_to_world(sketch, ly))
    local = world @ m[:3, :3].T + m[:3, 3]
    drawing = ly.current_frame().drawing
    n_old = drawing.attributes.domain_size("POINT")
    drawing.add_strokes([len(pts2d)])
    A = drawing.attributes
    n = A.domain_size("POINT")
    pos = np.empty(n * 3, np.float32)
    A["position"].data.foreach_get("vector", pos)
    pos = pos.reshape(n, 3)
    pos[n_old:] = local
    A["position"].data.foreach_set("vector", pos.ravel())
    times = SAMPLE_DT * np.arange(len(pts2d), dtype=np.float32)
    for name, values in (("delta_time", times), ("radius", np.full(len(pts2d), 0.01))):
        attr = A.get(name) or A.new(name, "FLOAT", "POINT")
        buf = np.zeros(n, np.float32)
        attr.data.foreach_get("value", buf)
        buf[n_old:] = values
        attr.data.foreach_set("value", buf)
    drawing.tag_positions_changed()
    sketch.data.update_tag()


def _arc(seed: int) -> np.ndarray:
    u = np.linspace(0.0, 1.0, 160)
    phase = 0.1 * seed
    return np.c_[0.15 + 0.7 * u, 0.45 + 0.12 * np.sin(2.0 * np.pi * u + phase)]


def _key_line() -> np.ndarray:
    v = np.linspace(0.0, 1.0, 40)
    return np.c_[0.5 + 0.1 * np.sin(np.pi * v), 0.3 + 0.4 * v]


def _timed_op(**kw: str) -> tuple[float, float]:
    """Wall and CPU milliseconds of one edit (CPU time is less disturbed by a busy machine)."""
    win = bpy.context.window_manager.windows[0]
    c0, t0 = time.process_time(), time.perf_counter()
    with bpy.context.temp_override(window=win):
        # The window only: an area/region override around an undo push crashes headless.
        # The undo argument True: as a button calls it, the operator pushes its undo step.
        result = bpy.ops.stc.use_last_stroke("EXEC_DEFAULT", True, **kw)
    dt, dc = time.perf_counter() - t0, time.process_time() - c0
    if result != {"FINISHED"}:
        raise SystemExit(f"edit failed: {result}")
    return dt * 1e3, dc * 1e3


def _row(label: str, samples: list[tuple[float, float]]) -> tuple[float, float]:
    wall = statistics.median(s[0] for s in samples)
    cpu = statistics.median(s[1] for s in samples)
    print(f"{label:<48} {wall:8.1f} ms wall {cpu:8.1f} ms CPU")
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--edits", type=int, default=35)
    ap.add_argument("--frames", type=int, default=250)
    ap.add_argument("--bones", type=int, default=32)
    args = ap.parse_args()

    bpy.ops.wm.read_homefile(use_empty=True)
    register()
    scene = bpy.context.scene
    cam = bpy.data.objects.new("Cam", bpy.data.cameras.new("Cam"))
    scene.collection.objects.link(cam)
    cam.location, cam.rotation_euler = Vector((0.0, -12.0, 1.5)), Euler((np.pi / 2, 0.0, 0.0))
    scene.camera = cam
    ob = _chain(scene, args.bones)
    scene.frame_start, scene.frame_end = 1, args.frames
    scene.frame_set(1)
    st = scene.stc
    st.armature, st.from_bone, st.to_bone = ob, ob.data.bones[0].name, ob.data.bones[-1].name
    with bpy.context.temp_override(window=bpy.context.window_manager.windows[0]):
        bpy.ops.stc.new_shot(view="CAMERA")
    shot = shots.active_shot(scene)
    assert shot is not None

    redraw = []
    for i in range(args.edits):
        _draw(scene, shot, _arc(i))
        redraw.append(_timed_op(role="stc"))
    key = []
    for frame in np.linspace(20, args.frames - 20, 5).astype(int):
        scene.frame_set(int(frame))
        _draw(scene, shot, _key_line())
        key.append(_timed_op(role="key"))

    print(f"# stroke edit, {args.frames} frames x {args.bones} bones, undo push included")
    print(f"# bpy {bpy.app.version_string}, Python {sys.version.split()[0]}, {platform.machine()}")
    print(f"# load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores")
    _row("re-drawn curve, edit 1 (cold caches)", redraw[:1])
    first = _row("re-drawn curve, edits 2-4 (median)", redraw[1:4])
    last = _row(f"re-drawn curve, last 3 of {args.edits} (median)", redraw[-3:])
    print(
        f"{'ratio last / first':<48} {last[0] / first[0]:8.2f} wall {last[1] / first[1]:11.2f} CPU"
    )
    _row(f"new key line (median of {len(key)})", key)
    print(f"goal: <= {GOAL_MS:.0f} ms per edit; after {args.edits} edits no slower than after one")


if __name__ == "__main__":
    main()
