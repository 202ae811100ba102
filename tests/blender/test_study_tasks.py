"""The paper's pilot study (Table 2): its three target animations as demo shots.

Each shot is baked onto the demo character built in code, its motion checked
with what the paper says of it, and its entities (strokes and cans; secondary
keys are the wings' keys, counted apart in the paper) counted against Table 2:
the dragon following a path with twisting (≤ 4), the dragon flying with flapping
wings from a wave and a secondary line (≤ 2), the lamp bouncing (≤ 5).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from space_time_sketch.addon.batch import bake, demo, demo_rig
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.shot.twist import TwistLayer
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.solve import Solution, load_shot

DRAGON_LINE = demo_rig.body_line_ends()["spine"]


def entities(name: str) -> int:
    """Strokes (space-time curves, key lines, waves) and twist cans of a bundled shot."""
    doc = json.loads(Path(package_data_path("strokes", name)).read_text())
    strokes = sum(s["role"] in ("stc", "key", "wave") for s in doc["strokes"])
    cans = sum(len(layer["cans"]) for layer in doc["layers"] if layer["type"] == "twist")
    return int(strokes + cans)


def _baked(rig: Any, name: str, line: tuple[str, str], shot: Any = None) -> list[Solution]:
    src = shot if shot is not None else package_data_path("strokes", name)
    sols = bake.solve(src, rig, line)
    bake.write_solutions(rig, sols)
    return sols


def _world(rig: Any, frames: np.ndarray, what: dict[str, tuple[str, str]]) -> dict[str, np.ndarray]:
    """Per frame, world points ("head"/"tail" of a bone) or axes ("x"/"y") of posed bones."""
    out: dict[str, list[np.ndarray]] = {k: [] for k in what}
    scene = bpy.context.scene
    mw = np.array(rig.matrix_world)
    for f in frames:
        scene.frame_set(int(f))
        for key, (bone, part) in what.items():
            pb = rig.pose.bones[bone]
            m = mw @ np.array(pb.matrix)
            if part in ("x", "y"):
                v = m[:3, 0 if part == "x" else 1]
                out[key].append(v / np.linalg.norm(v))
            else:
                p = pb.head if part == "head" else pb.tail
                out[key].append((mw @ np.array([*p, 1.0]))[:3])
    return {k: np.array(v) for k, v in out.items()}


def _dominant_bin(signal: np.ndarray) -> int:
    """The strongest frequency (cycles over the signal) of a zero-mean signal."""
    x = signal - signal.mean()
    return int(np.argmax(np.abs(np.fft.rfft(x))[1:]) + 1)


def test_the_three_study_shots_are_demo_shots() -> None:
    plan = {stroke: stem for stroke, stem, _ in demo.demo_plan()}
    assert plan["twist.json"] == "dragon_twist"
    assert plan["flight.json"] == "dragon_flight"
    assert plan["hops.json"] == "lamp_hops"


def test_dragon_follows_the_path_twisting_with_at_most_four_entities(
    empty_scene: bpy.types.Scene,
) -> None:
    assert entities("twist.json") <= 4
    rig = demo_rig.build_dragon(empty_scene)
    (sol,) = _baked(rig, "twist.json", DRAGON_LINE)
    assert sol.kind == "path"
    bones = [sol.match.bone_names[i] for i in sol.body_line.bones]
    length = sum(rig.data.bones[b].length for b in bones)
    what = {f"j{i}": (b, "head") for i, b in enumerate(bones)}
    what |= {"tip": (bones[-1], "tail"), "head_x": ("head", "x")}
    posed = _world(rig, sol.frames, what)
    # Every joint lies on the line of action, every frame (drawn in the XZ plane).
    joints = np.stack([posed[f"j{i}"] for i in range(len(bones))] + [posed["tip"]], axis=1)
    for k in range(len(sol.frames)):
        a, b = sol.dloa_points[k, :-1], sol.dloa_points[k, 1:]
        ab = b - a
        for p in joints[k][:, [0, 2]]:
            w = np.clip(((p - a) * ab).sum(1) / (ab * ab).sum(1), 0.0, 1.0)
            assert np.min(np.linalg.norm(a + w[:, None] * ab - p, axis=1)) < 1e-3 * length
    # Twist: the head turns out of the drawing plane (its bend axis leaves ±Y) ...
    off_plane = np.arccos(np.clip(np.abs(posed["head_x"][:, 1]), 0.0, 1.0))
    assert off_plane.max() > 1.0
    # ... which it does not do without the cans.
    untwisted = load_shot(package_data_path("strokes", "twist.json"))
    untwisted = dataclasses.replace(
        untwisted, layers=tuple(x for x in untwisted.layers if not isinstance(x, TwistLayer))
    )
    (flat,) = _baked(rig, "", DRAGON_LINE, shot=untwisted)
    head_x = _world(rig, flat.frames, {"x": ("head", "x")})["x"]
    assert np.max(np.arccos(np.clip(np.abs(head_x[:, 1]), 0.0, 1.0))) < 1e-3


def test_dragon_flies_flapping_its_wings_with_the_waves_period(
    empty_scene: bpy.types.Scene,
) -> None:
    assert entities("flight.json") <= 2
    shot = load_shot(package_data_path("strokes", "flight.json"))
    assert {s.name for s in shot.secondaries} == {"wing.L", "wing.R"}  # the wings' keys
    (wave,) = [x for x in shot.layers if isinstance(x, WaveLayer)]
    rig = demo_rig.build_dragon(empty_scene)
    sols = _baked(rig, "flight.json", DRAGON_LINE)
    assert [s.line_name for s in sols] == ["primary", "wing.L", "wing.R"]
    frames = sols[0].frames[:-1]  # one whole number of wave cycles
    posed = _world(
        rig,
        frames,
        {
            "root.L": ("wing.L", "head"),
            "tip.L": ("wing.L.002", "tail"),
            "root.R": ("wing.R", "head"),
            "tip.R": ("wing.R.002", "tail"),
            "hips": ("spine", "y"),
            "chest": ("spine.002", "y"),
        },
    )
    cycles = round(wave.cycles)
    for side in ("L", "R"):
        d = posed[f"tip.{side}"] - posed[f"root.{side}"]
        # Wing angle above the horizontal, seen along the body (the chest plane).
        angle = np.arctan2(d[:, 2], np.abs(d[:, 1]))
        assert np.ptp(angle) > 1.0  # a real flap: up and down
        assert _dominant_bin(angle) == cycles, side
    # The wave bends the body with the same period.
    h, c = posed["hips"], posed["chest"]
    bend = np.arctan2(np.cross(h, c)[:, 1], (h * c).sum(1))
    assert _dominant_bin(bend) == cycles


def test_lamp_bounces_its_base_on_the_ground_with_at_most_five_entities(
    empty_scene: bpy.types.Scene,
) -> None:
    assert entities("hops.json") <= 5
    rig = demo_rig.build_lamp(empty_scene)
    assert [b.name for b in rig.data.bones] == ["base", "arm", "arm.001", "head"]
    (sol,) = _baked(rig, "hops.json", demo_rig.lamp_body_line())
    assert sol.kind == "bounce"
    length = sum(b.length for b in rig.data.bones)
    contacts = np.asarray(sol.dloa.contacts)  # type: ignore[attr-defined]
    assert len(contacts) == 4  # three hops: both ends and two landings
    foot = sol.dloa_points[:, 0]
    base = _world(rig, sol.frames, {"base": ("base", "head")})["base"]
    for c in contacts[1:-1]:
        ground = np.linalg.norm(foot - c, axis=1) < 1e-9  # the line's foot pinned there
        assert ground.sum() >= 3, c
        # The lamp's base is on the contact (drawn in the XZ plane), on the ground (z ~ 0).
        assert np.max(np.linalg.norm(base[ground][:, [0, 2]] - c, axis=1)) < 0.01 * length
        assert np.max(np.abs(base[ground][:, 2])) < 0.05 * length
    # Between contacts it leaves the ground (a hop, not a slide).
    assert base[:, 2].max() > 0.5 * length
