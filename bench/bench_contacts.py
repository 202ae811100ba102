"""Precision and recall of contact (singular point) detection, paper §4.2.

Run: ``python bench/bench_contacts.py`` (Omniglot negatives need ``STC_SHARED_DIR``).
Prints figures; asserts nothing.

- corpus: tests/core/contact_corpus.py — cycloid, parabolic and circular-arc hops
  (corner turns 60°–179°), 2–6 hops, constant and slowing pen speed, resampled,
  duplicated samples, noise of 1 % of the hop width, rotated and scaled; a contact
  is found when a detection lies within 0.1 hop widths of it;
- negatives: the smooth Omniglot strokes (no self-intersection, total absolute
  turning below 150°): any detection on them is a false bounce.

Both today's detector and the previous one (bench/legacy_contacts.py, which needed
the pen to slow down and a 115° turn) are scored in the same run, on the corpus of
seed 0 and on the held-out corpus of seed 7 (other resampling times, duplicates,
noise and similarities; the thresholds were chosen on seeds 0-4).
"""

from __future__ import annotations

import sys
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

import numpy as np

# The corpus and the Omniglot reader live with the tests.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "core"))

from contact_corpus import Case, corpus, score
from legacy_contacts import detect_singular_points as legacy
from space_time_sketch.stc_core.dloa.intersections import stroke_self_intersections
from space_time_sketch.stc_core.dloa.singular_points import detect_singular_points
from space_time_sketch.stc_core.strokes.stroke import Stroke
from test_classify import _abs_turning_deg
from test_dloa_strokes import omniglot_root, omniglot_strokes

Detector = Callable[[Stroke], list[tuple[float, float]]]


def today(s: Stroke) -> list[tuple[float, float]]:
    return [p.position for p in detect_singular_points(s)]


def run(name: str, det: Detector, cases: list[Case], negatives: list[Stroke]) -> None:
    t0 = time.perf_counter()
    found = [np.array(det(c.stroke), dtype=float).reshape(-1, 2) for c in cases]
    secs = time.perf_counter() - t0
    tp, fp, fn = score(found, cases)
    by: dict[str, np.ndarray] = defaultdict(lambda: np.zeros(3, dtype=int))
    for f, c in zip(found, cases, strict=True):
        s = np.array(score([f], [c]))
        shape, hops, timing, variant, noise = c.name.split("/")
        for key in (shape, hops, timing, variant, noise):
            by[key] += s
    false_bounces = sum(1 for s in negatives if det(s))
    print(f"\n{name}: {len(cases)} strokes, {tp + fn} contacts, {secs:.2f} s")
    print(f"  precision {tp / max(tp + fp, 1):.4f}  recall {tp / max(tp + fn, 1):.4f}")
    print(f"  (found {tp}, extra {fp}, missed {fn})")
    if negatives:
        print(f"  smooth Omniglot strokes called a bounce: {false_bounces} / {len(negatives)}")
    for key, (a, b, c) in sorted(by.items()):
        print(f"    {key:<18} recall {a / max(a + c, 1):.3f}  extra {b:3d}  missed {c:3d}")


def main() -> None:
    cases = list(corpus())
    negatives: list[Stroke] = []
    if omniglot_root().is_dir():
        negatives = [
            s
            for s in omniglot_strokes()
            if not stroke_self_intersections(s) and _abs_turning_deg(s.points) < 150.0
        ]
    else:
        print(f"(Omniglot data not found at {omniglot_root()}: no negatives)")
    held_out = list(corpus(seed=7))
    run("today (geometry), seed 0", today, cases, negatives)
    run("today (geometry), held-out seed 7", today, held_out, [])
    run("previous (slow pen + 115° turn), seed 0", legacy, cases, negatives)
    run("previous (slow pen + 115° turn), held-out seed 7", legacy, held_out, [])


if __name__ == "__main__":
    main()
