"""Synthetic hand-drawn-like strokes with known answers, shared by the DLOA tests.

Generators return (points, times) for strokes whose kind is known by
construction: cycloid bounces with k interior cusps, trochoid loops, smooth
S-curves. ``perturb`` adds what raw pen input has: jitter, irregular sampling,
repeated samples (rests), and a similarity transform.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.errors import StrokeError
from space_time_sketch.stc_core.strokes.stroke import Stroke

Raw = tuple[np.ndarray, np.ndarray]


# -- real strokes: the shared Omniglot subset ---------------------------------------
def omniglot_root() -> Path:
    """``$STC_SHARED_DIR/data/omniglot`` or ``<work>/shared/data/omniglot`` beside the repo."""
    env = os.environ.get("STC_SHARED_DIR")
    base = Path(env) if env else Path(__file__).resolve().parents[3] / "shared"
    return base / "data" / "omniglot"


def read_omniglot(path: Path) -> list[np.ndarray]:
    """Strokes of one drawing file: START, then "x,y,t_ms" lines, BREAK after each stroke."""
    strokes: list[np.ndarray] = []
    rows: list[list[float]] = []
    for line in path.read_text().splitlines():
        line = line.strip()
        if line in ("START", "BREAK"):
            if rows:
                strokes.append(np.array(rows, dtype=float))
            rows = []
        elif line:
            rows.append([float(v) for v in line.split(",")])
    if rows:
        strokes.append(np.array(rows, dtype=float))
    return strokes


def omniglot_strokes(min_points: int = 5) -> Iterator[Stroke]:
    """Every usable Omniglot stroke as it is (times in seconds); skips unusable ones."""
    root = omniglot_root()
    if not root.is_dir():
        pytest.skip(f"Omniglot data not found at {root}")
    for path in sorted(root.rglob("*.txt")):
        for k, arr in enumerate(read_omniglot(path)):
            try:
                s = Stroke(arr[:, :2], times=arr[:, 2] / 1000.0, label=f"{path.name}#{k}")
            except StrokeError:
                continue
            if s.n_points >= min_points:
                yield s


def cycloid_bounce(k: int, n: int = 601, hop: float = 2.0, height: float = 1.0) -> Raw:
    """k + 1 cycloid hops (k interior cusps); drawn at constant angular rate, so the
    pen speed goes to zero at every cusp, as a hand slows into a contact."""
    th = np.linspace(0.0, 2 * np.pi * (k + 1), n)
    r = hop / (2 * np.pi)
    pts = np.stack([r * (th - np.sin(th)), 0.5 * height * (1 - np.cos(th))], axis=-1)
    return pts, th / (2 * np.pi) * 0.6


def cycloid_cusps(k: int, hop: float = 2.0) -> np.ndarray:
    """Positions of the k interior cusps of :func:`cycloid_bounce`."""
    return np.stack([hop * np.arange(1, k + 1), np.zeros(k)], -1)


def trochoid_loop(n: int = 600, loops: int = 1) -> Raw:
    """A curve with ``loops`` loops at the top (x = θ + 2 sin θ), drawn at constant rate."""
    th = np.linspace(0.0, 2 * np.pi * loops, n)
    pts = np.stack([th + 2.0 * np.sin(th), -2.0 * np.cos(th)], axis=-1) * 0.5
    return pts, th / (2 * np.pi) * 1.2


def s_curve(n: int = 500) -> Raw:
    """A smooth S-curve drawn with varying speed."""
    tau = np.linspace(0.0, 1.0, n)
    u = tau - 0.05 * np.sin(2 * np.pi * tau)
    pts = np.stack([6.0 * u, 0.9 * np.sin(2 * np.pi * u)], axis=-1)
    return pts, tau * 2.5


def perturb(raw: Raw, variant: str, seed: int = 0) -> Raw:
    """Apply one raw-input variant: clean, noise, resample, duplicates, similarity, all."""
    rng = np.random.default_rng(seed)
    pts, t = raw
    if variant in ("resample", "all"):
        # Irregular sampling: random sample times, 70% as many samples.
        tq = np.sort(rng.uniform(t[0], t[-1], int(0.7 * t.size)))
        tq = np.concatenate([[t[0]], tq, [t[-1]]])
        pts = np.stack([np.interp(tq, t, pts[:, 0]), np.interp(tq, t, pts[:, 1])], -1)
        t = tq
    if variant in ("noise", "all"):
        size = np.ptp(pts, axis=0).max()
        pts = pts + rng.normal(scale=0.002 * size, size=pts.shape)
    if variant in ("duplicates", "all"):
        reps = rng.integers(1, 4, size=t.size)
        pts = np.repeat(pts, reps, axis=0)
        # Repeated samples spread in time: the pen rests.
        t = np.repeat(t, reps) + np.concatenate(
            [np.zeros(1), np.cumsum(np.full(reps.sum() - 1, 1e-3))]
        )
    if variant in ("similarity", "all"):
        pts = similarity(seed)(pts)
    return pts, t


def similarity(seed: int) -> Callable[[np.ndarray], np.ndarray]:
    """The rotation, scaling (x37) and shift the "similarity" variant applies for a seed."""
    rng = np.random.default_rng(seed + 1000)
    a = rng.uniform(-np.pi, np.pi)
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    shift = rng.normal(size=2) * 100
    return lambda p: 37.0 * np.asarray(p) @ rot.T + shift


def expected_points(points: np.ndarray, variant: str, seed: int) -> np.ndarray:
    """Where known points of a raw stroke end up after ``perturb``."""
    return similarity(seed)(points) if variant in ("similarity", "all") else np.asarray(points)


VARIANTS = ("clean", "noise", "resample", "duplicates", "similarity", "all")


def make(raw: Raw, variant: str = "clean", seed: int = 0, *, times: bool = True) -> Stroke:
    pts, t = perturb(raw, variant, seed)
    return Stroke(pts, times=t if times else None, label=f"synthetic/{variant}")


@pytest.mark.parametrize("variant", VARIANTS)
def test_generators_give_valid_strokes(variant: str) -> None:
    for raw in (cycloid_bounce(2), trochoid_loop(), s_curve()):
        s = make(raw, variant, seed=3)
        assert s.n_points > 100
        assert np.all(np.diff(s.times) >= 0)


def test_perturb_similarity_keeps_shape() -> None:
    pts, _ = cycloid_bounce(1)
    q, _ = perturb((pts, np.arange(len(pts), dtype=float)), "similarity", seed=1)
    d0 = np.linalg.norm(pts[1:] - pts[:-1], axis=1)
    d1 = np.linalg.norm(q[1:] - q[:-1], axis=1)
    assert_allclose(d1, 37.0 * d0, rtol=1e-9, atol=1e-9 * d1.max())


def test_omniglot_reader_reads_every_file() -> None:
    root = omniglot_root()
    if not root.is_dir():
        pytest.skip(f"Omniglot data not found at {root}")
    files = sorted(root.rglob("*.txt"))
    assert len(files) > 100
    for path in files[:50]:
        strokes = read_omniglot(path)
        assert strokes
        assert all(s.ndim == 2 and s.shape[1] == 3 for s in strokes)
    assert sum(1 for _ in omniglot_strokes()) > 1000


def slope_jump(dloa: object, s: np.ndarray, t: float, h: float) -> float:
    """Largest jump of ∂x/∂t at time t over the points s, with the curvature term removed.

    The one-sided slopes of a C1 function differ by J(h) = h·x''(t) + O(h³), which is not
    small where x'' is large (a brief flight); a kink gives J(h) ≈ k for every h. So
    2·J(h) - J(2h) is O(h³) on a C1 function and k at a kink: a check on it depends on
    neither the curvature nor the last bits of the arithmetic.
    """

    def jump(step: float) -> np.ndarray:
        x = dloa.evaluate(s, [t - step, t, t + step])  # type: ignore[attr-defined]
        return np.asarray((x[2] - x[1]) / step - (x[1] - x[0]) / step)

    return float(np.max(np.abs(2.0 * jump(h) - jump(2.0 * h))))
