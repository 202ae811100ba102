"""Timing of DLOA synthesis (paper §4): stroke analysis and DLOA evaluation.

Run: ``python bench/bench_dloa.py``. Prints seconds; asserts nothing.

- analysis: :func:`classify` (singular points, self-intersections, loops) and
  :func:`synthesise` on hand-drawn-like strokes (3 hops + one loop, with pen
  jitter and varying speed) of 1k, 10k and 100k samples; goal <= 0.5 s at 100k
  and O(N log N) growth;
- evaluation: ``evaluate`` of each DLOA kind at 1000 frames x 128 samples;
  goal <= 10 ms;
- follow-through: a path shot of 10 s evaluated with and without a dynamics
  layer (simulated over the whole shot on every evaluation), and their ratio.
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from space_time_sketch.stc_core.dloa.classify import classify, clear_synthesis_cache, synthesise
from space_time_sketch.stc_core.dloa.keyframed import KeyframedDloa
from space_time_sketch.stc_core.shot.dynamics import DynamicsLayer
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE
from space_time_sketch.stc_core.strokes.stroke import Stroke


def hand_drawn(n: int, seed: int = 0) -> Stroke:
    """Two cycloid hops, then an arch with a loop, then a hop; jitter; n samples."""
    rng = np.random.default_rng(seed)
    tau = np.sort(rng.uniform(0, 4, n))
    k = np.floor(tau).astype(int)
    th = 2 * np.pi * (tau - k)
    x = th - np.sin(th) + np.where(k == 2, 1.5 * (1 - np.cos(th)) * np.sin(th), 0.0)
    y = (1 - np.cos(th)) * np.where(k == 2, 5.0, 1.0)
    # Hand jitter is smooth in time (a tremor), not white noise per sample.
    freq = rng.uniform(20, 60, size=(6, 1))
    phase = rng.uniform(0, 2 * np.pi, size=(6, 2))
    jitter = 0.01 * np.sin(freq[:, :, None] * tau[None, :, None] + phase[:, None, :]).sum(0)
    pts = np.stack([x + 2 * np.pi * k, y], -1) + jitter
    return Stroke(pts, times=tau * 0.8, label=f"bench/{n}")


def best_of(fn: Callable[[], object], repeat: int = 5) -> float:
    best = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return float(best)


def _uncached_synthesise(s: Stroke) -> None:
    """Synthesis of a stroke not seen before (the cache of recent strokes emptied first)."""
    clear_synthesis_cache()
    synthesise(s)


def main() -> None:
    print("analysis (best of 3)")
    prev = None
    for n in (1_000, 10_000, 100_000):
        s = hand_drawn(n)
        c = classify(s)
        t_cls = best_of(lambda s=s: classify(s), 3)
        t_syn = best_of(lambda s=s: _uncached_synthesise(s), 3)
        synthesise(s)
        t_hit = best_of(lambda s=s: synthesise(s), 3)
        growth = "" if prev is None else f"  x{t_cls / prev:.1f} for x10 samples"
        print(
            f"  N={n:>7}: classify {t_cls * 1e3:8.1f} ms, synthesise {t_syn * 1e3:8.1f} ms"
            f" (again, cached: {t_hit * 1e3:.2f} ms)"
            f"  ({c.kind}, {len(c.singular_points)} singular, {len(c.intersections)} crossings,"
            f" {len(c.loops)} loops){growth}"
        )
        prev = t_cls

    print("evaluation at 1000 frames x 128 samples (best of 5)")
    s = hand_drawn(2_000)
    sg = np.linspace(0, 1, 128)
    tg = np.linspace(0, 1, 1000)
    rng = np.random.default_rng(1)
    keys = [np.cumsum(rng.normal(size=(33, 2)), 0) for _ in range(6)]
    dloas = {
        "path": synthesise(s, mode="path")[0],
        "bounce": synthesise(s, mode="bounce")[0],
        "roll": synthesise(s, mode="roll")[0],
        "keys (6 keys, 32 seg)": KeyframedDloa(np.linspace(0, 1, 6), keys),
    }
    for name, d in dloas.items():
        t_ev = best_of(lambda d=d: d.evaluate(sg, tg))
        t_po = best_of(lambda d=d: d.polar(tg, 64))
        print(f"  {name:<22} evaluate {t_ev * 1e3:6.2f} ms   polar(64) {t_po * 1e3:6.2f} ms")

    print("follow-through: a 10 s path shot at 24 fps, 64 segments, 241 frames (best of 5)")
    base = StcBase(s, mode="path")
    frames = np.linspace(0, 1, 241)
    for falloff in (1.0, 4.0):
        plain = Shot(base, plane=DEFAULT_PLANE, fps=24.0, frame_range=(0, 240))
        layer = DynamicsLayer(frequency=2.0, damping=0.3, falloff=falloff)
        dyn = Shot(base, (layer,), plane=DEFAULT_PLANE, fps=24.0, frame_range=(0, 240))
        t_plain = best_of(lambda sh=plain: sh.evaluate().lines(frames))
        t_dyn = best_of(lambda sh=dyn: sh.evaluate().lines(frames))
        print(
            f"  falloff {falloff:g}: without {t_plain * 1e3:6.2f} ms, with the layer"
            f" {t_dyn * 1e3:6.2f} ms ({t_dyn / t_plain:.1f}x)"
        )


if __name__ == "__main__":
    main()
