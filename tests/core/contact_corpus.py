"""A labelled corpus of bouncing strokes with known contacts (tests and bench only).

Each case is a stroke of 2–6 hops whose contacts (singular points) are known by
construction: cycloid hops (cusps), parabolic hops, and circular-arc hops meeting
at corners whose turn is 60°–179°, drawn at constant speed or slowing into every contact, then
resampled at random times, with duplicated samples, with per-sample noise up to
1 % of the hop's width, and rotated and scaled.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
from space_time_sketch.stc_core.strokes.stroke import Stroke

SAMPLES_PER_HOP = 100
CORNERS_DEG = (60.0, 90.0, 120.0, 150.0, 179.0)
HOPS = (2, 3, 4, 6)
NOISE = (0.0, 0.01)
TIMINGS = ("constant", "slowing")
VARIANTS = ("plain", "resampled", "duplicates")


@dataclass(frozen=True)
class Case:
    """A stroke and where its contacts are (positions, in the stroke's coordinates)."""

    name: str
    stroke: Stroke
    contacts: np.ndarray
    hop_width: float


def _hop_shape(shape: str, corner_deg: float) -> np.ndarray:
    """One hop from (0, 0) to (1, 0), densely sampled.

    ``cycloid``: cusps (a turn of 180°). ``parabola``: a ballistic hop as tall as half its
    width (turn 2·atan(2) ≈ 127° at a contact). ``arc``: a circular arc leaving the ground
    at corner_deg / 2, so two of them meet at a corner turning by corner_deg.
    """
    x = np.linspace(0.0, 1.0, 4001)
    if shape == "cycloid":
        th = 2 * np.pi * x
        return np.stack([(th - np.sin(th)) / (2 * np.pi), (1 - np.cos(th)) / (2 * np.pi)], -1)
    if shape == "parabola":
        return np.stack([x, 0.5 * (1 - (2 * x - 1) ** 2)], -1)
    half = np.deg2rad(corner_deg) / 2  # takeoff angle = half the arc's angle
    r = 0.5 / np.sin(half)
    phi = np.pi / 2 + half - 2 * half * x  # from the left end, clockwise over the top
    cy = -r * np.cos(half)
    return np.stack([0.5 + r * np.cos(phi), cy + r * np.sin(phi)], -1)


def _draw(hop: np.ndarray, n_hops: int, timing: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Samples at 100 Hz of n_hops hops drawn in a row; returns points, times, contact indices."""
    seg = np.hypot(*np.diff(hop, axis=0).T)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    a = cum / cum[-1]  # arc fraction within a hop
    n = SAMPLES_PER_HOP
    if timing == "constant":
        f = np.linspace(0.0, 1.0, n + 1)
    else:  # slows into each contact and leaves slowly: speed ∝ distance to the contact
        tau = np.linspace(0.0, 1.0, n + 1)
        f = 0.5 * (1 - np.cos(np.pi * tau))
    one = np.stack([np.interp(f, a, hop[:, 0]), np.interp(f, a, hop[:, 1])], -1)
    pts = [one[0:1]]
    for k in range(n_hops):
        pts.append(one[1:] + np.array([k, 0.0]))
    p = np.concatenate(pts)
    t = np.arange(len(p)) / 100.0
    contacts = np.arange(1, n_hops) * n
    return p, t, contacts


def corpus(seed: int = 0) -> Iterator[Case]:
    """Every combination of shape, hops, timing, variant and noise, with a random similarity."""
    rng = np.random.default_rng(seed)
    shapes = [("cycloid", 180.0), ("parabola", 126.87)] + [("arc", c) for c in CORNERS_DEG]
    for shape, corner in shapes:
        hop = _hop_shape(shape, corner)
        for n_hops in HOPS:
            for timing in TIMINGS:
                for variant in VARIANTS:
                    for noise in NOISE:
                        p, t, idx = _draw(hop, n_hops, timing)
                        true = p[idx].copy()
                        if variant == "resampled":
                            tq = np.sort(rng.uniform(t[0], t[-1], int(0.7 * t.size)))
                            tq = np.concatenate([[t[0]], tq, [t[-1]]])
                            p = np.stack([np.interp(tq, t, p[:, 0]), np.interp(tq, t, p[:, 1])], -1)
                            t = tq
                        if variant == "duplicates":
                            reps = rng.integers(1, 4, size=t.size)
                            p = np.repeat(p, reps, axis=0)
                            t = np.repeat(t, reps) + np.cumsum(np.full(reps.sum(), 1e-3))
                        if noise:
                            p = p + rng.normal(scale=noise, size=p.shape)  # hop width is 1
                        ang = rng.uniform(-np.pi, np.pi)
                        scale = float(np.exp(rng.uniform(np.log(0.01), np.log(100.0))))
                        rot = np.array([[np.cos(ang), -np.sin(ang)], [np.sin(ang), np.cos(ang)]])
                        shift = rng.normal(size=2) * 10 * scale
                        p = scale * p @ rot.T + shift
                        true = scale * true @ rot.T + shift
                        name = f"{shape}{corner:g}/{n_hops}hops/{timing}/{variant}/noise{noise:g}"
                        yield Case(name, Stroke(p, times=t, label=name), true, scale)


def score(found: list[np.ndarray], cases: list[Case], tol: float = 0.1) -> tuple[int, int, int]:
    """(true positives, false positives, false negatives): a contact found within ``tol`` hop
    widths of a true one counts once; everything else found is extra."""
    tp = fp = fn = 0
    for got, case in zip(found, cases, strict=True):
        used = np.zeros(len(case.contacts), dtype=bool)
        for g in got:
            d = np.hypot(*(case.contacts - g).T) / case.hop_width
            k = int(np.argmin(d)) if d.size else -1
            if k >= 0 and d[k] <= tol and not used[k]:
                used[k] = True
                tp += 1
            else:
                fp += 1
        fn += int((~used).sum())
    return tp, fp, fn
