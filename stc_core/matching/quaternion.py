"""Small vectorised quaternion helpers, ``(w, x, y, z)`` order like Blender.

All functions take arrays whose last axis holds the quaternion (4) or vector
(3) and broadcast over the leading axes. Rotation matrices act on column
vectors (``R @ v``), as ``mathutils`` and Blender's pose matrices do.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray


def identity(shape: tuple[int, ...] = ()) -> FloatArray:
    """Identity quaternions of the given leading shape.

    Examples
    --------
    >>> identity((2,)).tolist()
    [[1.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0]]
    """
    q = np.zeros((*shape, 4))
    q[..., 0] = 1.0
    return q


def normalize(q: ArrayLike) -> FloatArray:
    """Unit quaternions; zero quaternions become the identity (as Blender's ``normalize_qt``)."""
    a = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(a, axis=-1, keepdims=True)
    safe = n > 1e-35
    if np.all(safe):  # the usual case: no zero quaternions
        return np.asarray(a / n, dtype=np.float64)
    out = np.where(safe, a / np.where(safe, n, 1.0), identity(a.shape[:-1]))
    return np.asarray(out, dtype=np.float64)


def multiply(a: ArrayLike, b: ArrayLike) -> FloatArray:
    """Hamilton product ``a b`` (apply b first, then a).

    Examples
    --------
    >>> qz = from_axis_angle([0, 0, 1], np.pi / 2)
    >>> np.round(rotate(multiply(qz, qz), [1.0, 0, 0]), 9).tolist()
    [-1.0, 0.0, 0.0]
    """
    p = np.asarray(a, dtype=np.float64)
    q = np.asarray(b, dtype=np.float64)
    w1, x1, y1, z1 = p[..., 0], p[..., 1], p[..., 2], p[..., 3]
    w2, x2, y2, z2 = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    return np.stack(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ],
        axis=-1,
    )


def conjugate(q: ArrayLike) -> FloatArray:
    """Conjugate (the inverse of a unit quaternion)."""
    a = np.array(q, dtype=np.float64)
    a[..., 1:] *= -1.0
    return a


def from_axis_angle(axis: ArrayLike, angle: ArrayLike) -> FloatArray:
    """Rotation by ``angle`` radians about ``axis`` (normalised here; zero axis -> identity).

    Examples
    --------
    >>> np.round(from_axis_angle([0, 2, 0], np.pi), 9).tolist()
    [0.0, 0.0, 1.0, 0.0]
    """
    ax = np.asarray(axis, dtype=np.float64)
    ang = np.asarray(angle, dtype=np.float64)
    n = np.linalg.norm(ax, axis=-1, keepdims=True)
    unit = np.where(n > 0, ax / np.where(n > 0, n, 1.0), 0.0)
    shape = np.broadcast_shapes(unit.shape[:-1], ang.shape)
    out = np.empty((*shape, 4))
    out[..., 0] = np.cos(0.5 * ang)
    out[..., 1:] = np.sin(0.5 * ang)[..., None] * unit
    return out


def to_matrix(q: ArrayLike) -> FloatArray:
    """Rotation matrices (..., 3, 3) of (normalised) quaternions, as Blender's ``quat_to_mat3``."""
    u = normalize(q)
    # Component-major copy: the products below then run over contiguous rows.
    w, x, y, z = np.moveaxis(u, -1, 0).copy()
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty((*u.shape[:-1], 3, 3))
    m[..., 0, 0] = 1 - 2 * (yy + zz)
    m[..., 0, 1] = 2 * (xy - wz)
    m[..., 0, 2] = 2 * (xz + wy)
    m[..., 1, 0] = 2 * (xy + wz)
    m[..., 1, 1] = 1 - 2 * (xx + zz)
    m[..., 1, 2] = 2 * (yz - wx)
    m[..., 2, 0] = 2 * (xz - wy)
    m[..., 2, 1] = 2 * (yz + wx)
    m[..., 2, 2] = 1 - 2 * (xx + yy)
    return m


def from_matrix(m: ArrayLike) -> FloatArray:
    """Unit quaternions (w >= 0) of rotation matrices (..., 3, 3) (Shepperd's method).

    Each matrix uses the formula pivoting on the largest of its trace and
    diagonal, which stays accurate near 180° turns.

    Examples
    --------
    >>> q = from_axis_angle([1, 2, 3], 2.5)
    >>> bool(np.allclose(from_matrix(to_matrix(q)), q))
    True
    """
    r = np.asarray(m, dtype=np.float64)
    lead = r.shape[:-2]
    # One transposing copy, then every element is a contiguous row: big batches are
    # limited by memory traffic, not arithmetic.
    comps = np.ascontiguousarray(r.reshape(-1, 9).T)
    return from_matrix_elements(comps).reshape(*lead, 4)


def from_matrix_elements(comps: ArrayLike) -> FloatArray:
    """:func:`from_matrix` for matrices given as 9 rows of elements, shape (9, N).

    Row ``3 i + j`` holds element ``(i, j)`` (row i, column j) of every matrix.
    Returns (N, 4).
    """
    c = np.asarray(comps, dtype=np.float64)
    diag = c[[0, 4, 8]]
    pivot = np.argmax(np.concatenate([diag.sum(axis=0)[None], diag]), axis=0)
    q = np.empty((4, c.shape[1]))
    for k in range(4):
        sel = np.flatnonzero(pivot == k)
        if sel.size == 0:
            continue
        a = c[:, sel]
        if k == 0:
            rows = (1 + a[0] + a[4] + a[8], a[7] - a[5], a[2] - a[6], a[3] - a[1])
        elif k == 1:
            rows = (a[7] - a[5], 1 + a[0] - a[4] - a[8], a[1] + a[3], a[2] + a[6])
        elif k == 2:
            rows = (a[2] - a[6], a[1] + a[3], 1 - a[0] + a[4] - a[8], a[5] + a[7])
        else:
            rows = (a[3] - a[1], a[2] + a[6], a[5] + a[7], 1 - a[0] - a[4] + a[8])
        sub = np.stack(rows)
        sub /= np.sqrt(np.einsum("ij,ij->j", sub, sub))
        q[:, sel] = sub
    q *= np.where(q[0] < 0, -1.0, 1.0)
    return np.ascontiguousarray(q.T)


def rotate(q: ArrayLike, v: ArrayLike) -> FloatArray:
    """Rotate vectors (..., 3) by quaternions (..., 4)."""
    u = normalize(q)
    vec = np.asarray(v, dtype=np.float64)
    w = u[..., :1]
    xyz = u[..., 1:]
    t = 2.0 * np.cross(xyz, vec)
    return np.asarray(vec + w * t + np.cross(xyz, t), dtype=np.float64)


def make_continuous(q: ArrayLike, axis: int = 0) -> FloatArray:
    """Flip signs along ``axis`` (frames) so consecutive quaternions have a non-negative dot.

    ``q`` and ``-q`` are the same rotation; interpolating keys between them
    would spin the bone the long way round.

    Examples
    --------
    >>> q = np.array([[1.0, 0, 0, 0], [-1.0, 0, 0, 0], [0.9, 0.1, 0, 0]])
    >>> make_continuous(q)[:, 0].tolist()
    [1.0, 1.0, 0.9]
    """
    a = np.moveaxis(np.array(q, dtype=np.float64), axis, 0)
    if a.shape[0] > 1:
        dots = np.sum(a[1:] * a[:-1], axis=-1)
        flips = np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=0)
        a[1:] *= flips[..., None]
    return np.moveaxis(a, 0, axis)
