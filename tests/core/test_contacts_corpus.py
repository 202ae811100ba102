"""Contacts from geometry (paper §4.2): a labelled corpus and the smooth Omniglot strokes.

The corpus (:mod:`contact_corpus`) has cycloid, parabolic and circular-arc hops (corner
turns of 60°–179°), 2–6 hops, drawn at constant or slowing speed, resampled, with
duplicated samples, with noise of 1 % of the hop width, rotated and scaled by 0.01–100.
A contact counts as found within 0.1 hop widths of the true one.
"""

from __future__ import annotations

import numpy as np
from contact_corpus import corpus, score
from space_time_sketch.stc_core.dloa.classify import classify
from space_time_sketch.stc_core.dloa.singular_points import detect_singular_points
from test_classify import _abs_turning_deg
from test_dloa_strokes import omniglot_strokes


def _found(cases: list) -> list[np.ndarray]:  # type: ignore[type-arg]
    return [
        np.array([p.position for p in detect_singular_points(c.stroke)]).reshape(-1, 2)
        for c in cases
    ]


def test_corpus_contacts_are_found_whatever_the_speed() -> None:
    """Every contact found and nothing else: precision = recall = 1 (the issue's goal)."""
    cases = list(corpus())
    assert len(cases) == 336
    tp, fp, fn = score(_found(cases), cases)
    assert tp + fn == 924
    assert (tp, fp, fn) == (924, 0, 0)


def test_held_out_corpus_is_exact_too() -> None:
    """The same corpus drawn with another seed (other resampling times, duplicates, noise
    and similarity): the thresholds were chosen on seeds 0-4, this one was not looked at."""
    cases = list(corpus(seed=7))
    tp, fp, fn = score(_found(cases), cases)
    assert (tp, fp, fn) == (924, 0, 0)


def test_steady_speed_hops_are_bounces() -> None:
    """A bounce drawn at a steady pen speed is a bounce, not a path, down to 60° corners."""
    for c in corpus():
        if "/constant/" in c.name and c.name.endswith("noise0"):
            assert classify(c.stroke).kind == "bounce", c.name


def test_no_smooth_omniglot_stroke_has_a_contact() -> None:
    """Smooth: no self-intersection and total absolute turning below 150°."""
    n = 0
    for s in omniglot_strokes():
        c = classify(s)
        if not c.intersections and _abs_turning_deg(s.points) < 150.0:
            n += 1
            assert c.singular_points == (), s.label
    assert n > 300
