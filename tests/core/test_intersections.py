"""Self-intersections (stc_core/intersections.py): exact pairs, against brute force."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.intersections import (
    candidate_pairs,
    close_pairs,
    intersection_pairs,
    self_intersections,
    stroke_self_intersections,
)
from space_time_sketch.stc_core.errors import StcError
from space_time_sketch.stc_core.strokes.stroke import Stroke, StrokeCurve
from test_dloa_strokes import omniglot_strokes, trochoid_loop

RNG = np.random.default_rng(11)


def brute_force_pairs(p: np.ndarray) -> set[tuple[int, int]]:
    """Reference: every non-adjacent pair of closed segments, tested one by one."""

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
        return float(np.sign((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])))

    def on_box(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> bool:
        return bool(
            min(a[0], b[0]) <= c[0] <= max(a[0], b[0])
            and min(a[1], b[1]) <= c[1] <= max(a[1], b[1])
        )

    out = set()
    n = len(p) - 1
    for i in range(n):
        a, b = p[i], p[i + 1]
        for j in range(i + 2, n):
            c, d = p[j], p[j + 1]
            o1, o2, o3, o4 = orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d)
            if (o1 * o2 < 0 and o3 * o4 < 0) or (
                (o1 == 0 and on_box(c, d, a))
                or (o2 == 0 and on_box(c, d, b))
                or (o3 == 0 and on_box(a, b, c))
                or (o4 == 0 and on_box(a, b, d))
            ):
                out.add((i, j))
    return out


def brute_force_vectorised(p: np.ndarray) -> set[tuple[int, int]]:
    """Same reference, all O(N²) pairs at once (for the larger strokes)."""
    n = len(p) - 1
    i, j = np.triu_indices(n, 2)
    a, b, c, d = p[i], p[i + 1], p[j], p[j + 1]

    def orient(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        return np.sign(
            (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
        )

    def on_box(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        return np.all((lo <= c) & (c <= hi), axis=1)

    o1, o2, o3, o4 = orient(c, d, a), orient(c, d, b), orient(a, b, c), orient(a, b, d)
    hit = ((o1 * o2 < 0) & (o3 * o4 < 0)) | (
        ((o1 == 0) & on_box(c, d, a))
        | ((o2 == 0) & on_box(c, d, b))
        | ((o3 == 0) & on_box(a, b, c))
        | ((o4 == 0) & on_box(a, b, d))
    )
    return set(zip(i[hit].tolist(), j[hit].tolist(), strict=True))


def as_set(pairs: np.ndarray) -> set[tuple[int, int]]:
    return {(int(a), int(b)) for a, b in pairs}


@pytest.mark.parametrize(
    ("points", "expected"),
    [
        ([[0, 0], [2, 2], [2, 0], [0, 2]], {(0, 2)}),  # proper crossing
        ([[0, 0], [2, 0], [2, 1], [1, 1], [1, 0]], {(0, 3)}),  # end touches the middle (T)
        ([[0, 0], [4, 0], [4, 1], [1, 1], [1, 0], [3, 0]], {(0, 3), (0, 4)}),  # touch + overlap
        ([[0, 0], [1, 0], [1, 1], [3, 1], [3, 0], [2, 0]], set()),  # collinear but disjoint
        ([[0, 0], [1, 0], [0.5, 0]], set()),  # retrace of the adjacent segment: ignored
        ([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]], {(0, 3)}),  # closed square: ends meet
    ],
)
def test_small_cases(points: list[list[float]], expected: set[tuple[int, int]]) -> None:
    p = np.asarray(points, dtype=float)
    assert as_set(intersection_pairs(p)) == expected
    assert brute_force_pairs(p) == expected  # the reference agrees on the table


def test_pentagram_has_five_crossings_and_one_touch() -> None:
    a = np.pi / 2 + 2 * np.pi * np.arange(5) / 5
    v = np.stack([np.cos(a), np.sin(a)], -1)
    p = v[[0, 2, 4, 1, 3, 0]]
    xs = self_intersections(p)
    assert {(x.i, x.j) for x in xs} == {(0, 2), (0, 3), (1, 3), (1, 4), (2, 4), (0, 4)}
    inner = [x for x in xs if (x.i, x.j) != (0, 4)]
    # The five crossings lie on the inner pentagon, radius cos(72°)/cos(36°).
    r = np.hypot(*np.array([x.point for x in inner]).T)
    assert_allclose(r, np.cos(2 * np.pi / 5) / np.cos(np.pi / 5), rtol=1e-12)


@pytest.mark.parametrize("loops", [1, 2, 3])
def test_trochoid_loops_and_their_parameters(loops: int) -> None:
    pts, t = trochoid_loop(n=400 * loops, loops=loops)
    s = Stroke(pts, times=t)
    xs = stroke_self_intersections(s)
    assert len(xs) == loops
    # Crossings are those of the drawn samples, at the samples' parameters.
    curve = StrokeCurve(u=s.parameters("arc_length"), points=s.points)
    for x in xs:
        assert x.u_a < x.u_b
        assert_allclose(curve.evaluate(x.u_a), x.point, atol=1e-12)
        assert_allclose(curve.evaluate(x.u_b), x.point, atol=1e-9)
    # Crossings of x = θ + 2 sin θ, y = -2 cos θ (scaled 0.5) sit at y = -cos(π ± φ), sin φ/φ = 1/2.
    phi = 1.895494267034
    assert_allclose([x.point[1] for x in xs], 0.5 * -2 * np.cos(np.pi - phi), atol=2e-3)


@pytest.mark.parametrize("seed", range(6))
def test_random_polylines_match_brute_force(seed: int) -> None:
    r = np.random.default_rng(seed)
    n = int(r.integers(3, 400))
    p = np.cumsum(r.normal(size=(n, 2)), axis=0)
    if seed % 2:
        p = np.round(p * 3)  # integer grid: many touches and collinear overlaps
    if seed == 5:
        p[n // 2] = p[0] + 1e3  # one very long segment crossing everything
    assert as_set(intersection_pairs(p)) == brute_force_vectorised(p)


def test_candidates_are_a_small_superset() -> None:
    th = np.linspace(0, 40 * np.pi, 20000)
    p = np.stack([th * np.cos(th), th * np.sin(th)], -1)  # a spiral: no crossing
    cand = candidate_pairs(p)
    assert len(intersection_pairs(p)) == 0
    assert len(cand) < 10 * len(p)  # far from the 2·10⁸ pairs of brute force


@pytest.mark.parametrize("seed", range(4))
def test_close_pairs_match_brute_force(seed: int) -> None:
    """The grid lists exactly the pairs within r: clustered, spread and negative points."""
    rng = np.random.default_rng(seed)
    pts = np.concatenate([rng.normal(-3.0, 0.3, (150, 2)), rng.uniform(-10.0, 10.0, (150, 2))])
    r = 0.4
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
    ii, jj = np.nonzero(np.triu(d <= r, k=1))
    got = close_pairs(pts, r)
    assert got.shape[1] == 2 and np.all(got[:, 0] < got[:, 1])
    assert len(got) == len({tuple(x) for x in got.tolist()})  # each pair once
    assert {tuple(x) for x in got.tolist()} == set(zip(ii.tolist(), jj.tolist(), strict=True))


def test_invariant_under_similarity() -> None:
    p = np.cumsum(RNG.normal(size=(300, 2)), axis=0)
    a = 0.7
    rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    q = 250.0 * p @ rot.T + [1e3, -5e2]
    assert as_set(intersection_pairs(p)) == as_set(intersection_pairs(q))


def test_omniglot_strokes_match_brute_force_exactly() -> None:
    n_strokes = n_crossing = 0
    for s in omniglot_strokes(min_points=3):
        ref = brute_force_vectorised(s.points)
        got = as_set(intersection_pairs(s.points))
        assert got == ref, s.label
        xs = stroke_self_intersections(s)
        assert {(x.i, x.j) for x in xs} == ref, s.label
        n_strokes += 1
        n_crossing += bool(ref)
    assert n_strokes > 1000
    assert n_crossing > 20  # the data does have crossings to find


@pytest.mark.parametrize(
    "points", [[[0, 0]], [[0, 0, 0], [1, 1, 1]], [[0, 0], [np.nan, 1], [2, 2]], "abc"]
)
def test_bad_points_are_rejected(points: object) -> None:
    with pytest.raises(StcError, match="N×2 array"):
        intersection_pairs(points)  # type: ignore[arg-type]


def test_bad_u_is_rejected() -> None:
    with pytest.raises(StcError, match="u needs 3 values"):
        self_intersections([[0, 0], [1, 0], [1, 1]], u=[0.0, 1.0])
