"""Self-intersections of a stroke polyline (paper §4.2, rolling).

Segments are closed: two segments intersect when they share at least one
point (a proper crossing, a touch at an end point, or a collinear overlap).
Adjacent segments (which always share their common vertex) are ignored.

The search is O(N log N + K): every segment is cut into pieces no longer than
a cell size ``h`` (the mean segment length, so there are at most about 2N
pieces); two pieces can only meet if their midpoints are within ``h``, and a
uniform grid of cell ``h`` lists those pairs (:func:`close_pairs`). Only
candidate pairs are tested exactly.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import FloatArray, IntArray
from ..errors import StcError
from ..strokes.stroke import Parameterisation, Stroke

ERR_POINTS = "points must be an N×2 array of finite numbers with N >= 2"


@dataclass(frozen=True)
class Intersection:
    """Segments ``i < j`` meet at ``point``; ``alpha``/``beta`` locate it on each segment.

    ``u_a`` and ``u_b`` are the stroke parameters of the point on the earlier
    and the later segment (u_a < u_b for a loop).
    """

    i: int
    j: int
    alpha: float
    beta: float
    u_a: float
    u_b: float
    point: tuple[float, float]

    def to_dict(self) -> dict[str, Any]:
        return {
            "segments": [self.i, self.j],
            "u": [self.u_a, self.u_b],
            "point": [self.point[0], self.point[1]],
        }


def _check_points(points: ArrayLike) -> FloatArray:
    try:
        p = np.asarray(points, dtype=np.float64)
    except (TypeError, ValueError):
        raise StcError(f"self-intersections: {ERR_POINTS}") from None
    if p.ndim != 2 or p.shape[1] != 2 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise StcError(f"self-intersections: {ERR_POINTS}, got shape {p.shape}")
    return p


#: Half of the 3×3 cell neighbourhood, so every pair of cells is visited once.
_HALF_NEIGHBOURS = ((0, 0), (0, 1), (1, -1), (1, 0), (1, 1))


def close_pairs(points: FloatArray, r: float) -> IntArray:
    """Index pairs (i, j), i < j, of rows of *points* (M×2) at distance <= *r*.

    A uniform grid of cell *r*: two points within *r* lie in the same or in
    neighbouring cells, so each point is compared only with the points of its
    cell and of four of its neighbours (numpy only, no KD-tree to import).

    Examples
    --------
    >>> close_pairs(np.array([[0.0, 0.0], [0.5, 0.0], [3.0, 0.0]]), 1.0).tolist()
    [[0, 1]]
    """
    n = points.shape[0]
    if n < 2 or not r > 0.0:
        return np.zeros((0, 2), dtype=np.int64)
    cell = np.floor((points - points.min(axis=0)) / r).astype(np.int64)
    width = int(cell[:, 1].max()) + 3  # room for a row offset of -1..+1 without aliasing
    key = cell[:, 0] * width + cell[:, 1]
    order = np.argsort(key, kind="stable")
    sorted_key = key[order]
    found_i: list[IntArray] = []
    found_j: list[IntArray] = []
    for dx, dy in _HALF_NEIGHBOURS:
        target = key + dx * width + dy
        lo = np.searchsorted(sorted_key, target, side="left")
        count = np.searchsorted(sorted_key, target, side="right") - lo
        total = int(count.sum())
        if total == 0:
            continue
        i = np.repeat(np.arange(n, dtype=np.int64), count)
        start = np.cumsum(count) - count
        j = order[np.repeat(lo, count) + np.arange(total) - np.repeat(start, count)]
        diff = points[i] - points[j]
        keep = np.einsum("ij,ij->i", diff, diff) <= r * r
        if dx == 0 and dy == 0:
            keep &= i < j  # same cell: each unordered pair once, no point with itself
        found_i.append(i[keep])
        found_j.append(j[keep])
    if not found_i:
        return np.zeros((0, 2), dtype=np.int64)
    fi, fj = np.concatenate(found_i), np.concatenate(found_j)
    return np.stack([np.minimum(fi, fj), np.maximum(fi, fj)], axis=-1)


def candidate_pairs(points: ArrayLike) -> IntArray:
    """Segment pairs (i, j), i + 1 < j, that may intersect; a superset of the true pairs."""
    p = _check_points(points)
    a, d = p[:-1], np.diff(p, axis=0)
    seg = np.hypot(d[:, 0], d[:, 1])
    n_seg = seg.size
    if n_seg < 3:
        return np.zeros((0, 2), dtype=np.int64)
    h = float(seg.mean())
    if h <= 0.0:
        return np.zeros((0, 2), dtype=np.int64)
    k = np.maximum(np.ceil(seg / h).astype(np.int64), 1)
    parent = np.repeat(np.arange(n_seg, dtype=np.int64), k)
    first = np.cumsum(k) - k
    m = np.arange(parent.size) - first[parent]
    frac = (m + 0.5) / k[parent]
    mid = a[parent] + frac[:, None] * d[parent]
    # Pieces have length <= h: if they meet, their midpoints are within h.
    pairs = close_pairs(mid, h * (1.0 + 1e-9))
    si, sj = parent[pairs[:, 0]], parent[pairs[:, 1]]
    lo, hi = np.minimum(si, sj), np.maximum(si, sj)
    keep = hi - lo > 1
    key = np.unique(lo[keep] * n_seg + hi[keep])
    return np.stack([key // n_seg, key % n_seg], axis=-1)


def _orient(a: FloatArray, b: FloatArray, c: FloatArray) -> FloatArray:
    """Sign of the cross product (b - a) × (c - a)."""
    v: FloatArray = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (
        c[:, 0] - a[:, 0]
    )
    return np.asarray(np.sign(v), dtype=np.float64)


def _on_segment(a: FloatArray, b: FloatArray, c: FloatArray) -> NDArray[np.bool_]:
    """c lies in the bounding box of segment ab (used when collinear)."""
    return (
        (np.minimum(a[:, 0], b[:, 0]) <= c[:, 0])
        & (c[:, 0] <= np.maximum(a[:, 0], b[:, 0]))
        & (np.minimum(a[:, 1], b[:, 1]) <= c[:, 1])
        & (c[:, 1] <= np.maximum(a[:, 1], b[:, 1]))
    )


def segments_intersect(
    p1: ArrayLike, p2: ArrayLike, q1: ArrayLike, q2: ArrayLike
) -> NDArray[np.bool_]:
    """Closed-segment intersection test, vectorised over rows of (K, 2) arrays.

    Examples
    --------
    >>> segments_intersect([[0, 0]], [[2, 2]], [[0, 2]], [[2, 0]]).tolist()
    [True]
    >>> segments_intersect([[0, 0]], [[1, 0]], [[2, 0]], [[3, 0]]).tolist()
    [False]
    """
    a, b, c, d = (np.atleast_2d(np.asarray(x, dtype=np.float64)) for x in (p1, p2, q1, q2))
    o1, o2 = _orient(c, d, a), _orient(c, d, b)
    o3, o4 = _orient(a, b, c), _orient(a, b, d)
    proper = (o1 * o2 < 0) & (o3 * o4 < 0)
    touch = (
        ((o1 == 0) & _on_segment(c, d, a))
        | ((o2 == 0) & _on_segment(c, d, b))
        | ((o3 == 0) & _on_segment(a, b, c))
        | ((o4 == 0) & _on_segment(a, b, d))
    )
    return np.asarray(proper | touch)


def intersection_pairs(points: ArrayLike) -> IntArray:
    """All non-adjacent intersecting segment pairs (i, j), i < j, sorted.

    Examples
    --------
    >>> intersection_pairs([[0, 0], [2, 2], [2, 0], [0, 2]]).tolist()
    [[0, 2]]
    """
    p = _check_points(points)
    cand = candidate_pairs(p)
    if cand.size == 0:
        return cand
    i, j = cand[:, 0], cand[:, 1]
    hit = segments_intersect(p[i], p[i + 1], p[j], p[j + 1])
    return cand[hit]


def _locate(p: FloatArray, pairs: IntArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """alpha, beta and the point of each intersecting pair (collinear: start of overlap)."""
    i, j = pairs[:, 0], pairs[:, 1]
    a, r = p[i], p[i + 1] - p[i]
    c, q = p[j], p[j + 1] - p[j]
    den = r[:, 0] * q[:, 1] - r[:, 1] * q[:, 0]
    ca = c - a
    safe = np.where(den == 0, 1.0, den)
    alpha = (ca[:, 0] * q[:, 1] - ca[:, 1] * q[:, 0]) / safe
    # Collinear overlap: the first point of the overlap along segment i.
    # Squared lengths of segments ~1e-160 long underflow to 0: divide by 1 there, not 0.
    rr = np.einsum("kd,kd->k", r, r)
    rr = np.where(rr > 0, rr, 1.0)
    t0 = np.einsum("kd,kd->k", ca, r) / rr
    t1 = np.einsum("kd,kd->k", ca + q, r) / rr
    alpha_col = np.maximum(np.minimum(t0, t1), 0.0)
    alpha = np.clip(np.where(den == 0, alpha_col, alpha), 0.0, 1.0)
    point = a + alpha[:, None] * r
    qq = np.einsum("kd,kd->k", q, q)
    qq = np.where(qq > 0, qq, 1.0)
    beta = np.clip(np.einsum("kd,kd->k", point - c, q) / qq, 0.0, 1.0)
    return alpha, beta, point


def self_intersections(points: ArrayLike, u: ArrayLike | None = None) -> tuple[Intersection, ...]:
    """Self-intersections of a polyline, with stroke parameters ``u`` (default: arc length).

    Examples
    --------
    >>> (x,) = self_intersections([[0, 0], [2, 2], [2, 0], [0, 2]])
    >>> (x.i, x.j, x.point)
    (0, 2, (1.0, 1.0))
    """
    p = _check_points(points)
    if u is None:
        cum = np.concatenate([[0.0], np.cumsum(np.hypot(*np.diff(p, axis=0).T))])
        uu = cum / cum[-1] if cum[-1] > 0 else np.linspace(0.0, 1.0, p.shape[0])
    else:
        uu = np.asarray(u, dtype=np.float64)
        if uu.shape != (p.shape[0],):
            raise StcError(f"self-intersections: u needs {p.shape[0]} values, got {uu.shape}")
    pairs = intersection_pairs(p)
    if pairs.size == 0:
        return ()
    alpha, beta, point = _locate(p, pairs)
    i, j = pairs[:, 0], pairs[:, 1]
    u_a = uu[i] + alpha * (uu[i + 1] - uu[i])
    u_b = uu[j] + beta * (uu[j + 1] - uu[j])
    return tuple(
        Intersection(
            int(a), int(b), float(al), float(be), float(ua), float(ub), (float(x), float(y))
        )
        for a, b, al, be, ua, ub, (x, y) in zip(i, j, alpha, beta, u_a, u_b, point, strict=True)
    )


def stroke_self_intersections(
    stroke: Stroke, kind: Parameterisation = "arc_length"
) -> tuple[Intersection, ...]:
    """Self-intersections of a stroke, u in the given parameterisation."""
    return self_intersections(stroke.points, stroke.parameters(kind))
