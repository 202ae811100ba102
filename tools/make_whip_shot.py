"""Write ``stc_core/data/strokes/whip.json``: the dragon's tail whips after a sharp turn (#18).

The dragon's torso (hips to head, the primary line) follows a path that runs
level, turns sharply upwards (110°) and climbs on. The tail is a secondary body
line hanging from the hips, keyed to trail straight behind the hips before and
after the turn, with a ``dynamics`` layer on it: it lags through the turn,
swings past the keyed shape after it and settles, while meeting both keys.

Why a secondary line for the tail, and not the primary line over spine and
tail with a falloff: a dynamics layer keeps the root (s = 0) of its line where
the line below puts it and lets the shape swing from there. The whole-body
line ``tail.007:head`` has its root at the tail tip, so the hips and head
would swing off the path instead of the tail. The tail's own line is rooted at
the hips (carried by the torso, which stays on the path) and its tip is free.

Deterministic: running it again rewrites the same file.

    PYTHONPATH=<folder holding space_time_sketch> .venv/bin/python tools/make_whip_shot.py
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from space_time_sketch.addon.batch.demo_rig import DEMO_BONES
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.io.shot_json import write_shot_file
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "stc_core" / "data" / "strokes" / "whip.json"
FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
HZ = 60.0
SECONDS = 4.0
FPS = 24.0
TURN_DEG = 110.0
#: The tail's spring: 1.6 Hz at its root, a tip 3x looser (0.53 Hz), light damping.
TAIL_DYNAMICS = DynamicsLayer(body_line="tail", frequency=1.6, damping=0.2, falloff=3.0)
TORSO = ("spine", "head")
TAIL = ("tail", "tail.007")


def _xz(p: tuple[float, float, float]) -> FloatArray:
    return np.array([p[0], p[2]])


def _bones(prefix: str) -> list[tuple[FloatArray, FloatArray]]:
    return [
        (_xz(b.head), _xz(b.tail))
        for b in DEMO_BONES
        if b.name == prefix or b.name.startswith(prefix + ".")
    ]


def turn_path(length_before: float, length_after: float, radius: float) -> FloatArray:
    """Level to the right, a sharp turn of TURN_DEG upwards, then straight on, in metres."""
    turn = math.radians(TURN_DEG)
    arc = radius * turn
    total = length_before + arc + length_after
    d = np.linspace(0.0, total, int(SECONDS * HZ) + 1)
    start = np.array([-5.0, 1.6])
    centre = start + np.array([length_before, radius])
    leave = centre + radius * np.array([math.sin(turn), -math.cos(turn)])
    heading = np.array([math.cos(turn), math.sin(turn)])
    pts = np.empty((d.size, 2))
    for i, x in enumerate(d):
        if x <= length_before:
            pts[i] = start + np.array([x, 0.0])
        elif x <= length_before + arc:
            a = (x - length_before) / radius
            pts[i] = centre + radius * np.array([math.sin(a), -math.cos(a)])
        else:
            pts[i] = leave + (x - length_before - arc) * heading
    return pts


def _tail_key(hips: FloatArray, heading: float, time: float, name: str) -> Keyframe:
    """The tail's rest shape behind hips whose first spine bone points along *heading*."""
    spine0 = _bones("spine")[0]
    rest_heading = math.atan2(*(spine0[1] - spine0[0])[::-1])
    tail = _bones("tail")
    pts = np.array([tail[0][0], *(t for _, t in tail)]) - tail[0][0]
    a = heading - rest_heading
    rot = np.array([[math.cos(a), -math.sin(a)], [math.sin(a), math.cos(a)]])
    return Keyframe(Stroke(np.round(hips + pts @ rot.T, 4), label=name), round(time, 4), name)


def whip() -> Shot:
    torso = _bones("spine") + _bones("head")
    body = float(sum(np.linalg.norm(t - h) for h, t in torso))
    xy = turn_path(4.5, 6.5, 0.45)
    stroke = Stroke(np.round(xy, 4), times=np.round(np.linspace(0.0, SECONDS, len(xy)), 4))
    length = float(np.linalg.norm(np.diff(xy, axis=0), axis=-1).sum())
    base = StcBase(stroke, mode="path", b=round(body / length, 4), name="turn")
    frames = (1, 1 + round(SECONDS * FPS))
    plain = Shot(base, plane=FRONT, fps=FPS, frame_range=frames)
    # Where the hips are and which way the torso's first bone points, over the shot.
    t = np.linspace(0.0, 1.0, 2001)
    line = plain.evaluate().dloas["primary"].evaluate(np.array([0.0, 0.02]), t)
    d = line[:, 1] - line[:, 0]
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    turned = np.abs(heading - heading[0]) > math.radians(1.0)
    t_in = float(t[np.argmax(turned)])
    done = np.abs(heading - heading[-1]) < math.radians(1.0)
    t_out = float(t[np.argmax(done)])
    keys = (
        _tail_key(line[np.argmax(turned), 0], float(heading[0]), t_in, "tail before"),
        _tail_key(line[np.argmax(done), 0], float(heading[-1]), t_out, "tail after"),
    )
    tail = SecondaryLine(name="tail", keys=keys, plane=FRONT, snap=False)
    return Shot(
        base,
        layers=(TAIL_DYNAMICS,),
        secondaries=(tail,),
        plane=FRONT,
        fps=FPS,
        frame_range=frames,
        bindings={"primary": TORSO, "tail": TAIL},
        name="whip",
    )


def main() -> None:
    write_shot_file(whip(), OUT)
    print(OUT)


if __name__ == "__main__":
    main()
