"""Write the three shots of the paper's pilot study (Table 2) for ``stc demo``.

Deterministic: running it again rewrites the same files under
``stc_core/data/strokes/``. Each shot uses at most the paper's count of entities
(strokes and cans): the dragon's twisting path 1 curve + 3 cans (≤ 4), its flight
1 curve + 1 wave (≤ 2) plus the wings' keys, the lamp's hops 1 curve (≤ 5).

    PYTHONPATH=<folder holding space_time_sketch> python tools/make_study_shots.py
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.io.shot_json import write_shot_file
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.shot.twist import TwistCan, TwistLayer
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "stc_core" / "data" / "strokes"
FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
#: The plane across the dragon's chest (x = 1.05) that the wings flap in.
CHEST = Plane((1.05, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
DRAGON = {"primary": ("tail.007", "head")}
HZ = 60.0


def _drawn(xy: FloatArray, seconds: float, label: str) -> Stroke:
    """*xy* sampled at HZ over *seconds*, rounded to 4 decimals (as a file holds them)."""
    t = np.round(np.linspace(0.0, seconds, len(xy)), 4)
    return Stroke(np.round(xy, 4), times=t, label=label)


def twist_path() -> Shot:
    """Task 1: a path with a lot of twisting: one STC and three cans along it."""
    u = np.linspace(0.0, 1.0, int(3.0 * HZ) + 1)
    xy = np.c_[-6.0 + 14.0 * u, 1.6 + 1.3 * np.sin(2.0 * np.pi * u)]
    stc = _drawn(xy, 3.0, "path")
    cans = (TwistCan(None, 0.0, u=0.2), TwistCan(None, np.pi, u=0.5), TwistCan(None, 0.0, u=0.8))
    return Shot(
        StcBase(stc, name="path"),
        layers=(TwistLayer(cans),),
        plane=FRONT,
        fps=24.0,
        frame_range=(1, 73),
        bindings=DRAGON,
        name="twist",
    )


def _wing(tip_side: float, up: bool, name: str) -> Keyframe:
    """A wing line from the wing's root on the chest plane, raised or lowered."""
    root = np.array([0.15 * tip_side, 0.95])
    ang = np.radians(60.0 if up else -25.0)
    d = np.array([np.cos(ang) * tip_side, np.sin(ang)])
    pts = root + np.linspace(0.0, 1.5, 7)[:, None] * d
    return Keyframe(Stroke(np.round(pts, 4), label=name), 0.0 if up else 0.25, name)


def flight() -> Shot:
    """Task 2: flying, the wings flapping: one STC, one wave, the wings' keys."""
    u = np.linspace(0.0, 1.0, int(4.0 * HZ) + 1)
    xy = np.c_[-8.0 + 18.0 * u, 2.5 + 0.6 * np.sin(np.pi * u)]
    stc = _drawn(xy, 4.0, "flight")
    # One whole period of a sine: with wrap "repeat" the body's bend at any s then
    # repeats once per cycle of the warp, 1 / cycles of the shot.
    x = np.linspace(0.0, 2.0, 41)
    wave = Stroke(np.round(np.c_[x, 0.3 * np.sin(np.pi * x)], 4), label="ripple")
    layers = (WaveLayer(wave, cycles=2.0, width=0.5, name="ripple"),)
    secondaries = tuple(
        SecondaryLine(
            name=f"wing.{side}",
            keys=(_wing(sign, True, f"wing.{side} up"), _wing(sign, False, f"wing.{side} down")),
            plane=CHEST,
            period=0.5,  # one flap per cycle of the wave (cycles = 2)
        )
        for side, sign in (("L", 1.0), ("R", -1.0))
    )
    bindings = {**DRAGON, "wing.L": ("wing.L", "wing.L.002"), "wing.R": ("wing.R", "wing.R.002")}
    return Shot(
        StcBase(stc, name="flight"),
        layers=layers,
        secondaries=secondaries,
        plane=FRONT,
        fps=24.0,
        frame_range=(1, 97),
        bindings=bindings,
        name="flight",
    )


def lamp_hops() -> Shot:
    """Task 3: a lamp bouncing: the bundled three hops drawn at the lamp's size."""
    src = next(r.stroke for r in read_stroke_file(OUT / "bounce.json").strokes if r.role == "stc")
    stroke = Stroke(np.round(0.3 * src.points, 5), times=src.times, label="hops")
    return Shot(
        StcBase(stroke, name="hops"),
        plane=FRONT,
        fps=24.0,
        frame_range=(1, 64),
        bindings={"primary": ("base", "head")},
        name="hops",
    )


def main() -> None:
    shots = ((twist_path(), "twist.json"), (flight(), "flight.json"), (lamp_hops(), "hops.json"))
    for shot, file in shots:
        write_shot_file(shot, OUT / file)
        print(OUT / file)


if __name__ == "__main__":
    main()
