"""Pen jitter against squash and stretch (issue #13 item 10), measured through the matcher.

Run: ``python bench/bench_jitter.py``. Prints figures; asserts nothing.

For each set-up of tests/core/test_pen_jitter.py: the largest frame-to-frame change of a
bone's length scale on the clean stroke, with 2 px of random jitter per sample (worst of
5 draws), and their ratio (the issue's bound: 3x); then the slow/fast stretch ratio of a
stroke drawn at 1 and 3 units/s (goal: within 5 % of 3), without and with 2 px jitter.
Both speed windows run in the same process: the fixed 6-period one (SPEED_WINDOW_MAX = 1)
and today's, widened with the stroke's measured jitter.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

# The set-ups and the matcher harness live with the tests.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "core"))

import test_pen_jitter as pj
from space_time_sketch.stc_core.strokes import stroke


def flicker(px_per_s: float, hz: float, frames: int, body: float | None, seconds: float) -> str:
    speed = px_per_s * pj.PX
    pts, t = pj._drawn((speed, speed), seconds, hz)
    clean = pj._max_step(pj._length_scales(pts, t, frames, body))
    rng = np.random.default_rng(0)
    noisy = max(
        pj._max_step(
            pj._length_scales(pts + rng.normal(scale=2 * pj.PX, size=pts.shape), t, frames, body)
        )
        for _ in range(5)
    )
    return f"clean {clean:.4f}  2 px {noisy:.4f}  ratio {noisy / clean:.2f}"


def slow_fast(jitter_px: float) -> float:
    pts, t = pj._drawn((1.0, 3.0), 6.0)
    pts = pts + np.random.default_rng(2).normal(scale=jitter_px * pj.PX, size=pts.shape)
    scales = pj._length_scales(pts, t, 144, body_length=0.5).mean(axis=1)
    return float(scales[92:124].mean() / scales[20:52].mean())


def main() -> None:
    today = stroke.SPEED_WINDOW_MAX
    for name, widest in (("fixed 6-period window", 1.0), ("jitter-widened window", today)):
        stroke.SPEED_WINDOW_MAX = widest
        print(f"\n{name} (SPEED_WINDOW_MAX = {widest:g})")
        for px_per_s, hz, frames, body, seconds in pj.SETUPS:
            what = f"{px_per_s:.0f} px/s {hz:.0f} Hz {frames} frames body {body} {seconds:g} s"
            print(f"  {what:<44} {flicker(px_per_s, hz, frames, body, seconds)}")
        print(f"  slow/fast stretch: clean {slow_fast(0.0):.4f}  2 px {slow_fast(2.0):.4f}")
    stroke.SPEED_WINDOW_MAX = today


if __name__ == "__main__":
    main()
