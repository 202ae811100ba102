"""Pose channels as F-Curve keys: a key on every frame, or sparse Bézier keys.

The matcher (paper §6) gives each keyed bone's ``rotation_quaternion``,
``scale`` and root ``location`` on every frame. An animator edits F-Curves, so
the sparse form keeps few keys per channel: cubic Bézier segments whose handles
sit a third of the way along the segment in time. Time is then linear in the
Bézier parameter, and each segment is the cubic Hermite polynomial through its
two keys with the keys' slopes, which is what Blender evaluates for such keys.
The two handles of a key are collinear (one slope per key), so they are
written as ``ALIGNED`` handles: ordinary keys in the graph editor.

Keys are chosen per bone (its channels share key frames): the values and slopes
at the keys are the least-squares fit of every frame, and a segment where some
channel misses its tolerance gets a key at its worst frame (:func:`fit_keys`).
Bones are fitted parents first, each to the channels that give its every-frame
orientation and scale under its parent's *fitted* pose, so fit errors do not
add up down a chain. The tolerances are tightened until the *evaluated* motion,
every bone's head and tail posed by :func:`..matching.fk.pose_matrices` as
Blender poses the rig, stays within ``fraction × body length`` of the
every-frame motion on every frame. Each fitted quaternion takes the sign of the
every-frame one, so rotation channels stay sign-continuous.
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy.linalg import solveh_banded

from .._typing import FloatArray, IntArray
from ..errors import KeyFitError
from ..matching import quaternion as quat
from ..matching.fk import (
    apply_parent_transform,
    channel_matrices,
    parent_transform,
    pose_heads_tails,
    pose_matrices,
)
from ..matching.rig import RestPose

#: The keyed pose-bone properties, in writing order, with their sizes.
CHANNEL_PROPS: dict[str, int] = {"rotation_quaternion": 4, "scale": 3, "location": 3}
#: Share of the motion bound the fit aims for (float32 keys, Blender's own rounding).
FIT_MARGIN = 0.9
#: Tolerance reductions (each by :data:`TIGHTENING`) before keying every frame.
MAX_TIGHTENING = 16
#: Factor applied to the tolerances when the posed motion misses the bound.
TIGHTENING = 0.7
#: First tolerance factor tried; the errors along a chain seldom add up in full.
START_FACTOR = 3.0


@dataclass(frozen=True, eq=False)
class Channel:
    """The keys of one F-Curve, ``pose.bones[bone].<prop>[index]``.

    Attributes
    ----------
    bone : str
    prop : str
        One of :data:`CHANNEL_PROPS`.
    index : int
        Array index of the property (w, x, y, z for quaternions).
    co : ndarray, shape (n, 2)
        Key (frame, value) pairs, frames strictly increasing.
    handle_left, handle_right : ndarray, shape (n, 2), or None
        Bézier handles of each key; ``None`` for linearly interpolated keys.
    """

    bone: str
    prop: str
    index: int
    co: FloatArray
    handle_left: FloatArray | None = None
    handle_right: FloatArray | None = None

    @property
    def n_keys(self) -> int:
        """Number of keys."""
        return int(self.co.shape[0])

    @property
    def is_bezier(self) -> bool:
        """True for Bézier keys with handles, False for linear keys."""
        return self.handle_left is not None


def _pose_arrays(
    names: Sequence[str],
    frames: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None,
    locations: ArrayLike | None,
) -> tuple[FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
    try:
        f = np.asarray(frames, dtype=np.float64)
        r = np.asarray(rotations, dtype=np.float64)
        s = None if scales is None else np.asarray(scales, dtype=np.float64)
        loc = None if locations is None else np.asarray(locations, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise KeyFitError(f"keys: pose channels are not numbers ({exc})") from None
    n_b = len(names)
    if f.ndim != 1 or f.shape[0] == 0:
        raise KeyFitError(f"keys: frames must be a non-empty (F,) array, got {f.shape}")
    if np.any(np.diff(f) <= 0):
        raise KeyFitError("keys: frames must increase strictly")
    shapes = (("rotations", r, 4), ("scales", s, 3), ("locations", loc, 3))
    for label, arr, size in shapes:
        if arr is None:
            continue
        if arr.shape != (f.shape[0], n_b, size):
            want = (f.shape[0], n_b, size)
            raise KeyFitError(f"keys: {label} must have shape {want}, got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise KeyFitError(f"keys: {label}: non-finite value")
    return f, r, s, loc


def _channel_table(
    names: Sequence[str],
    rotations: FloatArray,
    scales: FloatArray | None,
    locations: FloatArray | None,
    scale_only: Collection[str],
) -> tuple[list[tuple[int, str, int]], FloatArray]:
    """(bone index, prop, component) of every channel to key, and their values (C, F)."""
    rows: list[tuple[int, str, int]] = []
    cols: list[FloatArray] = []
    for b, name in enumerate(names):
        groups: list[tuple[str, FloatArray]] = []
        if name not in scale_only:
            groups.append(("rotation_quaternion", rotations[:, b]))
        if scales is not None:
            groups.append(("scale", scales[:, b]))
        # The matcher moves only the line's root: other bones get no location curves.
        if locations is not None and np.any(locations[:, b] != 0.0):
            groups.append(("location", locations[:, b]))
        for prop, vals in groups:
            for i in range(CHANNEL_PROPS[prop]):
                rows.append((b, prop, i))
                cols.append(vals[:, i])
    values = np.stack(cols) if cols else np.empty((0, rotations.shape[0]))
    return rows, values


def every_frame_channels(
    names: Sequence[str],
    frames: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None = None,
    locations: ArrayLike | None = None,
    *,
    scale_only: Collection[str] = (),
) -> tuple[Channel, ...]:
    """A linear key on every frame for each channel of each bone.

    Parameters
    ----------
    names : sequence of str
        The B keyed bones.
    frames : array_like, shape (F,)
    rotations : array_like, shape (F, B, 4)
    scales, locations : array_like, shape (F, B, 3), optional
        No scale curves without *scales*; location curves only for bones whose
        location is not zero on every frame.
    scale_only : collection of str
        Bones keyed on scale alone (children compensating a stretched parent).

    Returns
    -------
    tuple of Channel
        Per bone: rotation (4), scale (3), location (3) curves, as present.
    """
    f, r, s, loc = _pose_arrays(names, frames, rotations, scales, locations)
    rows, values = _channel_table(names, r, s, loc, scale_only)
    return tuple(
        Channel(names[b], prop, i, np.column_stack([f, values[c]]))
        for c, (b, prop, i) in enumerate(rows)
    )


def _hermite_basis(frames: FloatArray, knots: IntArray) -> tuple[IntArray, FloatArray]:
    """Per frame, its segment and the 4 Hermite weights of (y_a, m_a, y_b, m_b).

    Frame j in segment [x_a, x_b] (knots a = seg, b = seg + 1) has the value
    ``w[j] @ (y_a, m_a, y_b, m_b)``: columns ``2 seg .. 2 seg + 3`` of the design
    matrix whose unknowns are each knot's (value, slope).
    """
    x = frames
    kx = x[knots]
    seg = np.clip(np.searchsorted(kx, x, side="right") - 1, 0, kx.shape[0] - 2)
    h = kx[seg + 1] - kx[seg]
    u = (x - kx[seg]) / h
    u2 = u * u
    u3 = u2 * u
    w = np.stack([2 * u3 - 3 * u2 + 1, (u3 - 2 * u2 + u) * h, -2 * u3 + 3 * u2, (u3 - u2) * h], 1)
    return seg, w


def _solve_fit(
    seg: IntArray, w: FloatArray, y: FloatArray, n_knots: int, slope_prior: FloatArray
) -> FloatArray:
    """Least-squares knot (value, slope) pairs (2K, C), slopes lightly tied to a prior.

    The normal matrix is banded (a frame touches 4 neighbouring unknowns), so it is
    solved as such. The tie (weight 1e-12) only decides slopes no frame constrains.
    """
    n = 2 * n_knots
    cols = 2 * seg[:, None] + np.arange(4)  # (F, 4)
    # Upper band storage: ab[3 + i - j, j] = (A^T A)[i, j] for i <= j <= i + 3.
    ab = np.zeros((4, n))
    for d in range(4):
        for r in range(4 - d):
            np.add.at(ab[3 - d], cols[:, r + d], w[:, r] * w[:, r + d])
    aty = np.zeros((n, y.shape[0]))
    np.add.at(aty, cols, w[:, :, None] * y.T[:, None, :])
    reg = 1e-12 * max(float(ab[3].mean()), 1.0)
    ab[3, 1::2] += reg
    aty[1::2] += reg * slope_prior.T
    return np.asarray(solveh_banded(ab, aty), dtype=np.float64)


@dataclass(frozen=True, eq=False)
class KeyFit:
    """Keys shared by C channels: frame indices (K,), values and slopes (C, K)."""

    indices: IntArray
    values: FloatArray
    slopes: FloatArray


def fit_keys(frames: ArrayLike, values: ArrayLike, tolerances: ArrayLike) -> KeyFit:
    """Few shared keys whose Hermite curves keep each channel within its tolerance.

    The values and slopes at the keys are the least-squares fit of all frames
    (a C1 cubic spline with the keys as knots), so a key need not sit on a
    jittery sample. Keys start at the first and last frame; every segment where
    some channel misses by more than its tolerance gets a new key (at its worst
    frame if that is near its middle, else at its middle), and the fit is
    repeated until no frame misses (at worst a key on every frame, which
    reproduces the samples).

    Parameters
    ----------
    frames : array_like, shape (F,)
        Strictly increasing frame numbers.
    values : array_like, shape (C, F)
        The channels sampled on *frames*.
    tolerances : array_like, shape (C,)
        Largest allowed |fit - sample| per channel, >= 0.

    Examples
    --------
    >>> f = np.arange(1.0, 101.0)
    >>> u = f / 100.0
    >>> fit_keys(f, [u**3 - u], [1e-9]).indices.tolist()  # a cubic is one segment
    [0, 99]
    """
    x = np.asarray(frames, dtype=np.float64)
    y = np.atleast_2d(np.asarray(values, dtype=np.float64))
    tol = np.asarray(tolerances, dtype=np.float64).reshape(-1)
    if x.ndim != 1 or y.shape[1:] != x.shape or tol.shape != y.shape[:1]:
        raise KeyFitError(
            f"keys: expected frames (F,), values (C, F), tolerances (C,); got {x.shape}, "
            f"{y.shape}, {tol.shape}"
        )
    if not np.all(tol >= 0.0):
        raise KeyFitError(f"keys: tolerances must be >= 0, got {tol.min()}")
    n = x.shape[0]
    if n < 2:
        return KeyFit(np.arange(n, dtype=np.int64), y.copy(), np.zeros_like(y))
    keep = np.zeros(n, dtype=bool)
    keep[[0, n - 1]] = True
    # Error relative to each tolerance; a zero tolerance asks for the samples themselves.
    inv_tol = 1.0 / np.where(tol > 0, tol, np.finfo(np.float64).tiny)
    slopes = np.gradient(y, x, axis=1)
    while True:
        knots = np.flatnonzero(keep)
        seg, w = _hermite_basis(x, knots)
        coef = _solve_fit(seg, w, y, knots.shape[0], slopes[:, knots])  # (2K, C)
        cols = 2 * seg[:, None] + np.arange(4)
        fit = np.einsum("fk,fkc->fc", w, coef[cols])
        err = np.max(np.abs(fit - y.T) * inv_tol, axis=1)  # (F,): the worst channel
        bad = err > 1.0
        bad[knots] = False
        cand = np.flatnonzero(bad)
        if cand.shape[0] == 0:
            break
        # One new key per failing segment: at its worst frame if that lies in the
        # segment's middle half (a kink, e.g. a contact), else at its middle.
        seg = np.searchsorted(knots, cand) - 1
        order = np.lexsort((-err[cand], seg))
        first = np.r_[True, np.diff(seg[order]) != 0]
        worst, s_fail = cand[order][first], seg[order][first]
        lo, hi = knots[s_fail], knots[s_fail + 1]
        central = np.abs(2 * worst - lo - hi) <= (hi - lo) // 2
        keep[np.where(central, worst, (lo + hi) // 2)] = True
    return KeyFit(knots.astype(np.int64), coef[0::2].T.copy(), coef[1::2].T.copy())


def _reach_and_span(
    rest: RestPose, heads: FloatArray, tails: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Per bone, over all frames: farthest joint below it, and farthest of its tail and
    its children's heads, measured from its head."""
    n_b = rest.n_bones
    reach = np.zeros(n_b)
    span = np.zeros(n_b)
    children: list[list[int]] = [[] for _ in range(n_b)]
    for c in range(n_b):
        p = int(rest.parents[c])
        if p >= 0:
            children[p].append(c)
    far = np.zeros(n_b)  # per bone, the joints below it (itself included), seen from its head
    for b in range(n_b - 1, -1, -1):  # parents come first in rig order
        below = [b]
        stack = list(children[b])
        while stack:
            c = stack.pop()
            below.append(c)
            stack += children[c]
        pts = np.concatenate([heads[:, below], tails[:, below]], axis=1)
        far[b] = float(np.max(np.linalg.norm(pts - heads[:, b : b + 1], axis=-1)))
        near = np.concatenate([tails[:, [b]], heads[:, children[b]]], axis=1)
        span[b] = float(np.max(np.linalg.norm(near - heads[:, b : b + 1], axis=-1)))
    reach[:] = far
    return reach, span


def bezier_channel(
    bone: str, prop: str, index: int, frames: ArrayLike, values: ArrayLike, slopes: ArrayLike
) -> Channel:
    """Bézier keys at *frames* with *values* and *slopes*, handles at a third of each segment.

    Each key's handles are collinear through it (slope *slopes*); the first
    key's left and the last key's right handle mirror their other handle.
    """
    x = np.asarray(frames, dtype=np.float64)
    y = np.asarray(values, dtype=np.float64)
    m = np.asarray(slopes, dtype=np.float64)
    if x.shape[0] < 2:
        raise KeyFitError(f"keys: {bone} {prop}[{index}]: Bézier keys need 2 frames or more")
    h = np.diff(x) / 3.0
    back = np.r_[h[:1], h]
    fwd = np.r_[h, h[-1:]]
    left = np.column_stack([x - back, y - m * back])
    right = np.column_stack([x + fwd, y + m * fwd])
    return Channel(bone, prop, index, np.column_stack([x, y]), left, right)


def evaluate_channel(channel: Channel, at: ArrayLike) -> FloatArray:
    """The channel's value at frames *at*, as Blender evaluates the F-Curve.

    Linear keys interpolate linearly; Bézier keys must have their handles at
    a third of each segment in time (what :func:`bezier_channel` makes), so the
    Bézier parameter is linear in time. Outside the keys the value is constant.
    """
    t = np.asarray(at, dtype=np.float64)
    x, y = channel.co[:, 0], channel.co[:, 1]
    if not channel.is_bezier or channel.n_keys < 2:
        return np.asarray(np.interp(t, x, y), dtype=np.float64)
    assert channel.handle_left is not None and channel.handle_right is not None
    hl, hr = channel.handle_left, channel.handle_right
    third = np.diff(x) / 3.0
    scale = np.maximum(np.abs(x[1:]), 1.0)
    if not (
        np.allclose(hr[:-1, 0] - x[:-1], third, rtol=0, atol=1e-5 * scale.max())
        and np.allclose(x[1:] - hl[1:, 0], third, rtol=0, atol=1e-5 * scale.max())
    ):
        raise KeyFitError(
            f"keys: {channel.bone} {channel.prop}[{channel.index}]: handles are not at "
            "a third of each segment"
        )
    tc = np.clip(t, x[0], x[-1])
    seg = np.clip(np.searchsorted(x, tc, side="right") - 1, 0, x.shape[0] - 2)
    u = (tc - x[seg]) / (x[seg + 1] - x[seg])
    v = 1.0 - u
    out = (
        v**3 * y[seg]
        + 3 * v * v * u * hr[seg, 1]
        + 3 * v * u * u * hl[seg + 1, 1]
        + u**3 * y[seg + 1]
    )
    return np.asarray(out, dtype=np.float64)


def pose_from_channels(
    rest: RestPose, channels: Sequence[Channel], at: ArrayLike
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Every bone's (rotations, scales, locations) at frames *at*, shapes (F, B, 4|3|3).

    Channels not keyed hold their rest values (identity, one, zero).
    """
    t = np.asarray(at, dtype=np.float64)
    n_f, n_b = t.shape[0], rest.n_bones
    rot = np.zeros((n_f, n_b, 4))
    rot[..., 0] = 1.0
    out = {
        "rotation_quaternion": rot,
        "scale": np.ones((n_f, n_b, 3)),
        "location": np.zeros((n_f, n_b, 3)),
    }
    for ch in channels:
        out[ch.prop][:, rest.index(ch.bone), ch.index] = evaluate_channel(ch, t)
    return out["rotation_quaternion"], out["scale"], out["location"]


def _joints(rest: RestPose, rot: FloatArray, scl: FloatArray, loc: FloatArray) -> FloatArray:
    heads, tails = pose_heads_tails(rest, pose_matrices(rest, rot, scl, loc))
    return np.concatenate([heads, tails], axis=1)


def motion_error(
    rest: RestPose, reference: Sequence[Channel], channels: Sequence[Channel], at: ArrayLike
) -> float:
    """Largest distance (armature space) of any head or tail posed by the two key sets."""
    a = _joints(rest, *pose_from_channels(rest, reference, at))
    b = _joints(rest, *pose_from_channels(rest, channels, at))
    return float(np.max(np.linalg.norm(a - b, axis=-1)))


def sparse_channels(
    rest: RestPose,
    names: Sequence[str],
    frames: ArrayLike,
    rotations: ArrayLike,
    scales: ArrayLike | None = None,
    locations: ArrayLike | None = None,
    *,
    body_length: float,
    fraction: float = 0.005,
    scale_only: Collection[str] = (),
) -> tuple[Channel, ...]:
    """Sparse Bézier keys whose posed motion stays within ``fraction × body_length``.

    Parameters
    ----------
    rest : RestPose
        The rig the channels pose; every name must be one of its bones.
    names, frames, rotations, scales, locations, scale_only
        As for :func:`every_frame_channels`.
    body_length : float
        The body line's length in armature units (sum of its bones' rest lengths).
    fraction : float
        Allowed distance of every bone's head and tail, on every frame, from
        where the every-frame keys put it, as a share of *body_length*.

    Returns
    -------
    tuple of Channel
        The same channels as :func:`every_frame_channels`, as Bézier keys. If
        no tolerance reaches the bound, every frame is keyed (as Bézier keys).

    Raises
    ------
    KeyFitError
        Bad shapes, non-finite values, unknown bones, or a non-positive bound.
    """
    f, r, s, loc = _pose_arrays(names, frames, rotations, scales, locations)
    if not (np.isfinite(body_length) and body_length > 0.0):
        raise KeyFitError(f"keys: body length must be a positive number, got {body_length}")
    if not (np.isfinite(fraction) and fraction > 0.0):
        raise KeyFitError(f"keys: fraction must be a positive number, got {fraction}")
    unknown = [n for n in names if n not in rest.names]
    if unknown:
        raise KeyFitError(f"keys: no bone named {unknown[0]!r} in the rig")
    reference = every_frame_channels(names, f, r, s, loc, scale_only=scale_only)
    if f.shape[0] < 2:
        return reference
    rows, values = _channel_table(names, r, s, loc, scale_only)
    bound = fraction * body_length
    pose = pose_matrices(rest, *pose_from_channels(rest, reference, f))
    heads, tails = pose_heads_tails(rest, pose)
    ref_joints = np.concatenate([heads, tails], axis=1)
    # Each bone is fitted after its parent, to the channels that give its reference
    # orientation and scale *under the parent's fitted pose*: a parent's fit error is
    # not passed down the chain, so a channel error ε moves joints by ~ε times the
    # bone's own length, and the errors add up to at most ~ε × the keyed length above.
    keyed = {rest.index(n) for n in names}
    down = np.zeros(rest.n_bones)  # keyed bone lengths from the top of the rig to the tail
    for i in range(rest.n_bones):
        p = int(rest.parents[i])
        down[i] = (down[p] if p >= 0 else 0.0) + (rest.lengths[i] if i in keyed else 0.0)
    extent = max(float(down.max()), 1e-12)
    tol = np.empty(len(rows))
    for c, (_, prop, _) in enumerate(rows):
        tol[c] = 0.5 * bound if prop == "location" else bound / extent
    by_bone: dict[int, list[int]] = {}
    for c, (b, _, _) in enumerate(rows):
        by_bone.setdefault(b, []).append(c)
    # Parents first (rig order), so a bone's parent is fitted before it.
    bone_order = sorted(by_bone, key=lambda b: rest.index(names[b]))
    ref_rot, ref_scl, _ = pose_from_channels(rest, reference, f)
    ref_chan = np.zeros((f.shape[0], rest.n_bones, 3, 3))
    ref_chan[:] = quat.to_matrix(ref_rot) * ref_scl[..., None, :]

    def targets(b: int, fit_pose: FloatArray) -> FloatArray:
        """Bone b's channel values (its rows) that reproduce its reference pose."""
        i = rest.index(names[b])
        p = int(rest.parents[i])
        cols = by_bone[b]
        out = values[cols].copy()
        if p < 0:
            return out
        fit_ps = parent_transform(rest, i, fit_pose[:, p], f.shape[0]).rotscale[:, :3, :3]
        ref_ps = parent_transform(rest, i, pose[:, p], f.shape[0]).rotscale[:, :3, :3]
        m = np.linalg.solve(fit_ps, ref_ps @ ref_chan[:, i])  # wanted R @ S, (F, 3, 3)
        scl = np.linalg.norm(m, axis=1)
        q = quat.from_matrix(m / scl[:, None, :])
        # Same sign as the reference quaternion on every frame: sign-continuous.
        q *= np.where(np.einsum("fc,fc->f", q, ref_rot[:, i]) < 0, -1.0, 1.0)[:, None]
        for j, c in enumerate(cols):
            prop, comp = rows[c][1], rows[c][2]
            if prop == "rotation_quaternion":
                out[j] = q[:, comp]
            elif prop == "scale":
                out[j] = scl[:, comp]
        return out

    def build(factor: float) -> tuple[Channel, ...]:
        out: list[Channel | None] = [None] * len(rows)
        # A keyed bone's parent is keyed too, or has no keyed bone above it (then its
        # fitted pose is its reference pose): the fitted poses follow bone by bone.
        fit_pose = pose.copy()
        for b in bone_order:
            cols = by_bone[b]
            # A bone's channels share their key frames: one column of keys per bone.
            fit = fit_keys(f, targets(b, fit_pose), tol[cols] * factor)
            kf = f[fit.indices]
            mine = []
            for j, c in enumerate(cols):
                _, prop, comp = rows[c]
                mine.append(bezier_channel(names[b], prop, comp, kf, fit.values[j], fit.slopes[j]))
                out[c] = mine[-1]
            i = rest.index(names[b])
            p = int(rest.parents[i])
            rot_b, scl_b, loc_b = (a[:, i] for a in pose_from_channels(rest, mine, f))
            chan = channel_matrices(rot_b, scl_b, loc_b, bool(rest.connected[i]))
            parent = fit_pose[:, p] if p >= 0 else None
            bpt = parent_transform(rest, i, parent, f.shape[0])
            fit_pose[:, i] = apply_parent_transform(bpt, chan)
        return tuple(ch for ch in out if ch is not None)

    factor = START_FACTOR
    for _ in range(MAX_TIGHTENING):
        channels = build(factor)
        got = _joints(rest, *pose_from_channels(rest, channels, f))
        if float(np.max(np.linalg.norm(got - ref_joints, axis=-1))) <= FIT_MARGIN * bound:
            return channels
        factor *= TIGHTENING
    return build(0.0)
