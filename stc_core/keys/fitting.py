"""Pose channels as F-Curve keys: a key on every frame, or sparse Bézier keys.

The matcher (paper §6) gives each keyed bone's ``rotation_quaternion``,
``scale`` and root ``location`` on every frame. An animator edits F-Curves, so
the sparse form keeps few keys per channel: cubic Bézier segments whose handles
sit a third of the way along the segment in time. Time is then linear in the
Bézier parameter, and each segment is the cubic Hermite polynomial through its
two keys with the keys' slopes, which is what Blender evaluates for such keys.
The two handles of a key are collinear (one slope per key), so they are
written as ``ALIGNED`` handles: ordinary keys in the graph editor.

The budget is on the joints: every bone's head and tail, posed as Blender poses
the rig (:func:`..matching.fk.pose_matrices`), stays within ``fraction × body
length`` of the every-frame motion on every frame (:func:`sparse_channels`).
Bones are fitted parents first, each to the channels that give its every-frame
pose under its parent's *fitted* pose, so an error is not passed down a chain
as a rotation of everything below; each bone gets a share of the bound and its
fit is judged by how far it moves its tail, its sides and the bones that
follow it rigidly (its lever arm, frame by frame). A bone's rotation, scale and
location are keyed as three groups; the channels of a group are fitted on shared
key frames (a whole rotation at first). Within a group, keys are added where the fit
misses (:func:`fit_keys`), the values and slopes are the least-squares fit of
every frame, and keys that are no longer needed are dropped. Once the shares
have settled, they settle again with each channel keeping only the group's keys
it needs (:func:`thin_channels`): a quaternion's w or a scale axis that barely
moves does not need the keys its group's busiest channel does. Each fitted
quaternion takes the sign of the every-frame one, so rotation channels stay
sign-continuous.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._typing import BoolArray, FloatArray, IntArray
from ..errors import KeyFitError
from ..matching import quaternion as quat
from ..matching.fk import (
    ParentTransform,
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
#: Rounds of tightening (each by :data:`TIGHTENING`) before keying every frame.
MAX_TIGHTENING = 16
#: Factor applied to a bone's share of the bound when a joint it moves misses it.
TIGHTENING = 0.7
#: Rounds that loosen the bones whose joints keep a margin, once the bound holds.
RELAX_ROUNDS = 3
#: A bone is loosened when its joints stay under this share of the bound.
RELAX_BELOW = 0.6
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
    co = np.empty((len(rows), f.shape[0], 2))  # one buffer; each channel's keys are a view
    co[:, :, 0] = f
    co[:, :, 1] = values
    return tuple(Channel(names[b], prop, i, co[c]) for c, (b, prop, i) in enumerate(rows))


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
    *seg* must be non-decreasing with every segment present (frames in order,
    each knot's frame in the segment it starts), as :func:`_hermite_basis` gives.
    """
    n = 2 * n_knots
    # Each segment's 4x4 block of the normal matrix and its 4 rows of A^T y,
    # summed over its (consecutive) frames.
    starts = np.flatnonzero(np.r_[True, np.diff(seg) != 0])
    js = seg[starts]
    block = np.add.reduceat(w[:, :, None] * w[:, None, :], starts, axis=0)  # (S, 4, 4)
    proj = np.add.reduceat(w[:, :, None] * y.T[:, None, :], starts, axis=0)  # (S, 4, C)
    # Upper band storage: ab[3 + i - j, j] = (A^T A)[i, j] for i <= j <= i + 3. A
    # segment's unknowns start at 2 js: within one (r, d) the columns never repeat.
    ab = np.zeros((4, n))
    aty = np.zeros((n, y.shape[0]))
    for r in range(4):
        aty[2 * js + r] += proj[:, r]
        for d in range(4 - r):
            ab[3 - d, 2 * js + r + d] += block[:, r, r + d]
    reg = 1e-12 * max(float(ab[3].mean()), 1.0)
    ab[3, 1::2] += reg
    aty[1::2] += reg * slope_prior.T
    from scipy.linalg import solveh_banded  # lazy: only sparse fitting needs scipy.linalg

    return np.asarray(solveh_banded(ab, aty), dtype=np.float64)


#: A fit's error on some frames as a share of the allowed error: the fitted
#: channels ``(C, N)`` on frame indices ``(N,)`` -> ``(N,)``.
FrameError = Callable[[FloatArray, IntArray], FloatArray]


@dataclass(frozen=True, eq=False)
class KeyFit:
    """Keys shared by C channels: frame indices (K,), values and slopes (C, K)."""

    indices: IntArray
    values: FloatArray
    slopes: FloatArray


def fit_keys(
    frames: ArrayLike,
    values: ArrayLike,
    tolerances: ArrayLike,
    start: ArrayLike | None = None,
    *,
    error: FrameError | None = None,
    prune: bool = False,
) -> KeyFit:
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
    start : array_like of int, optional
        Frame indices keyed from the start (e.g. a looser fit's keys).
    error : callable, optional
        ``error(fit, at) -> (N,)``: the error of the fitted channels ``fit``
        (C, N) on the frame indices ``at`` (N,), as a share of what is allowed
        (a frame fails above 1).
        It replaces the per-channel check against *tolerances* (then unused but
        for their shape), so a fit can be judged by what it moves, e.g. joints.
    prune : bool
        Then try dropping keys (each with a local refit of its neighbours,
        all keys tested in one batch, :func:`_prune`), keeping the drops after
        which every frame still fits: fewer keys, more fitting time.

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
    if start is not None:
        keep[np.asarray(start, dtype=np.int64)] = True
    # Error relative to each tolerance; a zero tolerance asks for the samples themselves.
    inv_tol = 1.0 / np.where(tol > 0, tol, np.finfo(np.float64).tiny)
    slopes = np.gradient(y, x, axis=1)

    every = np.arange(n)

    def frame_error(fit: FloatArray, at: IntArray) -> FloatArray:
        """Error (N,) of the fitted channels (C, N) on frame indices *at*."""
        if error is None:
            worst = np.max(np.abs(fit - y[:, at]) * inv_tol[:, None], axis=0)  # the worst channel
            return np.asarray(worst, dtype=np.float64)
        return np.asarray(error(fit, at), dtype=np.float64)

    def fitted(knots: IntArray) -> tuple[FloatArray, FloatArray]:
        """Least-squares (value, slope) pairs (2K, C) on *knots*, and each frame's error."""
        seg, w = _hermite_basis(x, knots)
        coef = _solve_fit(seg, w, y, knots.shape[0], slopes[:, knots])  # (2K, C)
        fit = np.einsum("fk,fkc->fc", w, coef[2 * seg[:, None] + np.arange(4)])
        return coef, frame_error(fit.T, every)

    while True:
        knots = np.flatnonzero(keep)
        coef, err = fitted(knots)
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
    if prune:
        knots, coef = _prune(x, y, knots, coef, frame_error)
    return KeyFit(knots.astype(np.int64), coef[0::2].T.copy(), coef[1::2].T.copy())


def _hermite_values(x: FloatArray, knots: IntArray, coef: FloatArray) -> FloatArray:
    """The curves (C, F) on every frame *x* of knots' (value, slope) pairs *coef* (2K, C)."""
    seg, w = _hermite_basis(x, knots)
    fit = np.einsum("fk,fkc->fc", w, coef[2 * seg[:, None] + np.arange(4)])
    return np.asarray(fit.T, dtype=np.float64)


def thin_channels(
    frames: ArrayLike, values: ArrayLike, fit: KeyFit, error: FrameError
) -> list[KeyFit]:
    """Each channel of a shared-key fit with its own keys: those it needs, alone.

    The channels of a group share key frames in :func:`fit_keys`, but a channel
    that moves little (a quaternion's w, a scale axis that barely changes) does
    not need the keys another one does. Channel by channel, keys are dropped
    (:func:`_prune`, a local refit of the channel alone) while *error* of the
    whole group, the other channels as they are fitted now, stays within 1 on
    every frame: the group's error never exceeds what the shared fit allowed.

    Returns
    -------
    list of KeyFit
        One per channel (its row of *values*), each with one channel.

    Examples
    --------
    >>> f = np.arange(0.0, 41.0)
    >>> y = np.stack([np.sin(f / 4.0), 0.001 * f])  # the second is a line
    >>> shared = fit_keys(f, y, [1e-3, 1e-3])
    >>> err = lambda fit, at: np.max(np.abs(fit - y[:, at]), axis=0) / 1e-3
    >>> [k.indices.shape[0] for k in thin_channels(f, y, shared, err)][1]
    2
    """
    x = np.asarray(frames, dtype=np.float64)
    y = np.atleast_2d(np.asarray(values, dtype=np.float64))
    knots = fit.indices
    coef = np.empty((2 * knots.shape[0], y.shape[0]))
    coef[0::2], coef[1::2] = fit.values.T, fit.slopes.T
    current = _hermite_values(x, knots, coef)  # every channel on every frame, as fitted now
    out: list[KeyFit] = []
    for c in range(y.shape[0]):

        def alone(fit_c: FloatArray, at: IntArray, c: int = c) -> FloatArray:
            full = current[:, at].copy()
            full[c] = fit_c[0]
            return np.asarray(error(full, at), dtype=np.float64)

        k_c, coef_c = _prune(x, y[c : c + 1], knots, coef[:, c : c + 1], alone)
        current[c] = _hermite_values(x, k_c, coef_c)[0]
        out.append(KeyFit(k_c.astype(np.int64), coef_c[0::2].T.copy(), coef_c[1::2].T.copy()))
    return out


def _prune(
    x: FloatArray,
    y: FloatArray,
    knots: IntArray,
    coef: FloatArray,
    frame_error: Callable[[FloatArray, IntArray], FloatArray],
) -> tuple[IntArray, FloatArray]:
    """Drop inner keys while a local refit still keeps every frame within 1.

    Keys added for one failing segment are often not needed once their
    neighbours move. Removing key p refits the (value, slope) of the keys
    between p's second neighbours on each side (held), by least squares on the
    frames between them: the curve elsewhere does not change, so only those
    frames are checked. All keys are tried at once (:func:`_drop_tests`); the
    drops that pass are made from the first on, skipping any within 3 keys of
    one just made (their windows would overlap it), and the keys next to a
    drop are tried again, until no drop passes.
    """
    knots = knots.copy()
    coef = coef.copy()
    # Keys whose window changed since they were last tried (all, at first).
    dirty = np.ones(knots.shape[0], dtype=bool)
    while knots.shape[0] > 2:
        n_k = knots.shape[0]
        p = np.arange(1, n_k - 1)
        a, b = np.maximum(p - 2, 0), np.minimum(p + 2, n_k - 1)
        seen = np.r_[0, np.cumsum(dirty)]
        test = p[seen[b + 1] > seen[a]]
        if test.shape[0] == 0:
            break
        ok, refit = _drop_tests(x, y, knots, coef, test, frame_error)
        drops: list[int] = []
        for t in np.flatnonzero(ok):
            if not drops or test[t] - drops[-1] >= 4:
                drops.append(int(test[t]))
                pt = drops[-1]
                # The neighbours' refit (slots of the dropped key's window).
                if pt - 1 > 0:
                    coef[2 * (pt - 1) : 2 * pt] = refit[t, 0:2]
                if pt + 1 < n_k - 1:
                    coef[2 * (pt + 1) : 2 * (pt + 2)] = refit[t, 2:4]
        if not drops:
            break
        dirty = np.zeros(n_k, dtype=bool)
        at = np.asarray(drops)
        dirty[at - 1] = True
        dirty[at + 1] = True
        keep = np.ones(n_k, dtype=bool)
        keep[at] = False
        knots, dirty = knots[keep], dirty[keep]
        coef = coef.reshape(n_k, 2, -1)[keep].reshape(-1, coef.shape[1])
    return knots, coef


def _drop_tests(
    x: FloatArray,
    y: FloatArray,
    knots: IntArray,
    coef: FloatArray,
    test: IntArray,
    frame_error: Callable[[FloatArray, IntArray], FloatArray],
) -> tuple[BoolArray, FloatArray]:
    """For each inner key p in *test*: does the fit hold without it, and the refit.

    The window of key p runs from key a = max(p - 2, 0) to key b = min(p + 2, K - 1)
    (held). Its unknowns are the (value, slope) of keys p - 1 and p + 1 when
    they lie strictly inside it: four slots (a, p - 1, p + 1, b), the missing
    ones left out. All windows' frames are stacked in one design matrix, the
    small normal equations are solved as one batch, and one call of
    *frame_error* judges every frame of every window.

    Returns
    -------
    ok : ndarray of bool, shape (T,)
        Every frame of the window stays within 1 (a key's own frame aside).
    refit : ndarray, shape (T, 4, C)
        (value, slope) of keys p - 1 and p + 1 (rows 0-1 and 2-3).
    """
    n_k, n_c = knots.shape[0], coef.shape[1]
    n_t = test.shape[0]
    slot = np.stack([np.maximum(test - 2, 0), test - 1, test + 1, np.minimum(test + 2, n_k - 1)], 1)
    valid = np.ones((n_t, 4), dtype=bool)
    valid[:, 1] = test - 1 > slot[:, 0]
    valid[:, 2] = test + 1 < slot[:, 3]
    # A missing slot takes its left neighbour's key: no frame falls before it.
    slot[:, 1] = np.where(valid[:, 1], slot[:, 1], slot[:, 0])
    slot[:, 2] = np.where(valid[:, 2], slot[:, 2], slot[:, 1])
    kf = knots[slot]  # (T, 4) frame indices of the slots
    lo, hi = kf[:, 0], kf[:, 3]
    length = hi - lo + 1
    start = np.r_[0, np.cumsum(length)[:-1]]
    cand = np.repeat(np.arange(n_t), length)
    frame = lo[cand] + np.arange(cand.shape[0]) - start[cand]
    kr = kf[cand]
    # Each frame's segment: the last slot at or before it, the first after it (b at the end).
    before = kr[:, :3] <= frame[:, None]
    left = 2 - np.argmax(before[:, ::-1] & valid[cand, 2::-1], axis=1)
    after = (kr[:, 1:] > frame[:, None]) & valid[cand, 1:]
    after[:, 2] = True
    right = 1 + np.argmax(after, axis=1)
    rows = np.arange(cand.shape[0])
    xa, xb = x[kr[rows, left]], x[kr[rows, right]]
    h = xb - xa
    u = (x[frame] - xa) / h
    u2 = u * u
    u3 = u2 * u
    design = np.zeros((cand.shape[0], 8))
    design[rows, 2 * left] = 2 * u3 - 3 * u2 + 1
    design[rows, 2 * left + 1] = (u3 - 2 * u2 + u) * h
    design[rows, 2 * right] = -2 * u3 + 3 * u2
    design[rows, 2 * right + 1] = (u3 - u2) * h
    held = coef.reshape(n_k, 2, n_c)
    held_a, held_b = held[slot[:, 0]], held[slot[:, 3]]  # (T, 2, C)
    rhs = (
        y[:, frame].T
        - np.einsum("rk,rkc->rc", design[:, 0:2], held_a[cand])
        - np.einsum("rk,rkc->rc", design[:, 6:8], held_b[cand])
    )
    free = design[:, 2:6]
    normal = np.add.reduceat(free[:, :, None] * free[:, None, :], start, axis=0)  # (T, 4, 4)
    proj = np.add.reduceat(free[:, :, None] * rhs[:, None, :], start, axis=0)  # (T, 4, C)
    # Equilibrated normal equations; a missing slot's unknowns are pinned to 0.
    missing = ~np.repeat(valid[:, 1:3], 2, axis=1)  # (T, 4)
    diag = np.einsum("tii->ti", normal)
    diag[missing] = 1.0
    d = 1.0 / np.sqrt(np.maximum(diag, np.finfo(np.float64).tiny))
    scaled = normal * d[:, :, None] * d[:, None, :]
    scaled[:, np.arange(4), np.arange(4)] += 1e-12
    sol = _solve_small_spd(scaled, proj * d[:, :, None]) * d[:, :, None]
    sol[missing] = 0.0
    fit = (
        np.einsum("rk,rkc->rc", design[:, 0:2], held_a[cand])
        + np.einsum("rk,rkc->rc", free, sol[cand])
        + np.einsum("rk,rkc->rc", design[:, 6:8], held_b[cand])
    )
    err = np.asarray(frame_error(fit.T, frame), dtype=np.float64)
    err[(kr == frame[:, None]).any(axis=1)] = 0.0  # a key's own frame is not re-keyed
    ok = np.maximum.reduceat(err, start) <= 1.0
    return ok, sol


def _solve_small_spd(a: FloatArray, rhs: FloatArray) -> FloatArray:
    """Solve a stack of small symmetric positive definite systems (T, n, n) @ x = (T, n, C).

    Gaussian elimination without pivoting (stable for such matrices), vectorised
    over the stack: a LAPACK call per tiny system is slow where BLAS threads
    compete for the cores.
    """
    a = a.copy()
    b = rhs.copy()
    n = a.shape[1]
    for k in range(n - 1):
        f = a[:, k + 1 :, k] / a[:, k, k][:, None]
        a[:, k + 1 :, k:] -= f[:, :, None] * a[:, None, k, k:]
        b[:, k + 1 :] -= f[:, :, None] * b[:, None, k]
    x = np.empty_like(b)
    for k in range(n - 1, -1, -1):
        acc = b[:, k] - np.einsum("tj,tjc->tc", a[:, k, k + 1 :], x[:, k + 1 :])
        x[:, k] = acc / a[:, k, k][:, None]
    return x


def _rotations(q: FloatArray) -> FloatArray:
    """Rotation matrices (N, 3, 3) of quaternions given component-major (4, N).

    As :func:`..matching.quaternion.to_matrix` (normalised first, a zero
    quaternion is the identity), without its copy to component-major order.
    """
    n = np.sqrt(np.einsum("cn,cn->n", q, q))
    safe = n > 1e-35
    w, x, y, z = np.where(safe, q / np.where(safe, n, 1.0), np.array([[1.0], [0], [0], [0]]))
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    m = np.empty((q.shape[1], 3, 3))
    m[:, 0, 0] = 1 - 2 * (yy + zz)
    m[:, 0, 1] = 2 * (xy - wz)
    m[:, 0, 2] = 2 * (xz + wy)
    m[:, 1, 0] = 2 * (xy + wz)
    m[:, 1, 1] = 1 - 2 * (xx + zz)
    m[:, 1, 2] = 2 * (yz - wx)
    m[:, 2, 0] = 2 * (xz - wy)
    m[:, 2, 1] = 2 * (yz + wx)
    m[:, 2, 2] = 1 - 2 * (xx + yy)
    return m


def _inverse3(m: FloatArray) -> FloatArray:
    """Inverses of a stack of 3×3 matrices (..., 3, 3) by the adjugate."""
    a, b, c = m[..., 0, :], m[..., 1, :], m[..., 2, :]
    adj = np.stack([np.cross(b, c), np.cross(c, a), np.cross(a, b)], axis=-1)
    det = np.einsum("...i,...i->...", a, adj[..., :, 0])
    return np.asarray(adj / det[..., None, None], dtype=np.float64)


def _rotation_keeping_y(m: FloatArray) -> FloatArray:
    """The rotations (F, 3, 3) whose Y axis is that of *m*, Z as close as can be.

    A parent's fitted scale that differs a little from its every-frame one
    leaves its child a wanted matrix with some shear, which no rotation and
    scale reproduce; keeping the Y axis exact puts the child's tail (its bone
    axis) where it should be, and leaves the shear to the sides.
    """
    y = m[:, :, 1] / np.linalg.norm(m[:, :, 1], axis=1, keepdims=True)
    z = m[:, :, 2] - np.einsum("fi,fi->f", m[:, :, 2], y)[:, None] * y
    z /= np.linalg.norm(z, axis=1, keepdims=True)
    return np.stack([np.cross(y, z), y, z], axis=2)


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
    atol = 1e-5 * max(float(np.max(np.abs(x[1:]))), 1.0)
    # One max of each offset rather than np.allclose (this runs once per curve and round).
    off_r = float(np.max(np.abs(hr[:-1, 0] - x[:-1] - third)))
    off_l = float(np.max(np.abs(x[1:] - hl[1:, 0] - third)))
    if not (off_r <= atol and off_l <= atol):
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


def _path_shares(rest: RestPose, keyed: Collection[int]) -> FloatArray:
    """Each bone's share of the error bound: 1 / (keyed bones on its longest root-leaf path).

    A joint's error is the sum of the errors of the keyed bones above it (each
    bone is fitted under its parent's fitted pose), so shares that sum to at
    most 1 along every path keep every joint within the bound.
    """
    n = rest.n_bones
    own = np.array([1.0 if i in keyed else 0.0 for i in range(n)])
    above = own.copy()  # keyed bones from the top of the rig down to the bone
    for i in range(n):  # parents come before children
        p = int(rest.parents[i])
        if p >= 0:
            above[i] += above[p]
    below = own.copy()  # keyed bones on the longest path from the bone to a leaf
    for i in range(n - 1, -1, -1):
        p = int(rest.parents[i])
        if p >= 0:
            below[p] = max(below[p], own[p] + below[i])
    return np.asarray(1.0 / np.maximum(above + below - own, 1.0), dtype=np.float64)


def _levers(rest: RestPose, turning: Collection[int]) -> FloatArray:
    """Each bone's lever arm: how far from its head a point it moves rigidly can be.

    A bone moves its own tail and the flesh around it (a bone length away), and
    every joint of the descendants that do not key their own rotation (bones
    keyed on scale alone, or not keyed): they cannot undo a rotation error of
    the bone, so the error moves them by the angle times their distance.
    """
    n = rest.n_bones
    lever = np.asarray(rest.lengths, dtype=np.float64).copy()
    for d in range(n):
        # d's head goes with every ancestor up to the first that turns on its own
        # (inclusive); its tail too, unless d turns on its own.
        points = [rest.heads[d]] if d in turning else [rest.heads[d], rest.tails[d]]
        p = int(rest.parents[d])
        while p >= 0:
            for pt in points:
                lever[p] = max(lever[p], float(np.linalg.norm(pt - rest.heads[p])))
            if p in turning:
                break
            p = int(rest.parents[p])
    return lever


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

    Each bone is fitted after its parent, to the channels that give its
    every-frame orientation and scale *under its parent's fitted pose*, so a
    parent's error is not passed down as a rotation of the whole chain: a joint
    is off by the sum of the errors of the bones above it. That sum is bounded
    by giving each bone a share of the bound (:func:`_path_shares`) and judging
    each bone's fit by what it moves on every frame: its tail and the ends of
    its X and Z axes at a bone length from its head, through its parent's
    fitted pose (so a bone stretched 3× or under a stretched parent counts 3×;
    a roll or a side scale counts as it moves the flesh around the bone, not
    as nothing). A bone's rotation, scale and location are keyed as groups with
    their own key frames (the four quaternion components of a bone share keys,
    so each key is a whole rotation); the groups split the bone's share.
    The shares are loosened by :data:`START_FACTOR` and tightened until every
    bone's head and tail posed by :func:`..matching.fk.pose_matrices` stays
    within :data:`FIT_MARGIN` of the bound of the every-frame motion (a wide
    miss takes a bigger step, down to ``TIGHTENING**3``). A round refits only
    the bones whose share changed and those below a refitted bone; a bone
    whose share did not change first tries its old keys under its parent's new
    fit. The rounds stop once no bone can be loosened. From the shares that
    gave the fewest keys, the rounds run again with each channel thinned to the
    keys it needs (:func:`thin_channels`); the fewer keys of the two are kept.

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
    ref_rot, ref_scl, ref_loc = pose_from_channels(rest, reference, f)
    pose = pose_matrices(rest, ref_rot, ref_scl, ref_loc)
    heads, tails = pose_heads_tails(rest, pose)
    ref_joints = np.concatenate([heads, tails], axis=1)
    keyed = {rest.index(n) for n in names}
    share = _path_shares(rest, keyed)
    levers = _levers(rest, {rest.index(n) for n in names if n not in scale_only})
    by_bone: dict[int, list[int]] = {}
    for c, (b, _, _) in enumerate(rows):
        by_bone.setdefault(b, []).append(c)
    # Parents first (rig order), so a bone's parent is fitted before it.
    bone_order = sorted(by_bone, key=lambda b: rest.index(names[b]))
    ref_chan = np.zeros((f.shape[0], rest.n_bones, 3, 3))
    ref_chan[:] = quat.to_matrix(ref_rot) * ref_scl[..., None, :]
    n_f = f.shape[0]

    # Per bone, its reference rotscale in armature space (the same every round).
    ref_axes: dict[int, FloatArray] = {}

    def targets(b: int, bpt: ParentTransform) -> FloatArray:
        """Bone b's channel values (its rows) that reproduce its reference pose.

        *bpt* is the bone's parent transform through its parent's fitted pose.
        """
        i = rest.index(names[b])
        p = int(rest.parents[i])
        cols = by_bone[b]
        out = values[cols].copy()
        if p < 0:
            return out
        fit_ps = bpt.rotscale[:, :3, :3]
        if b not in ref_axes:
            ref_ps = parent_transform(rest, i, pose[:, p], n_f).rotscale[:, :3, :3]
            ref_axes[b] = np.einsum("fij,fjk->fik", ref_ps, ref_chan[:, i])
        # Wanted R @ S, (F, 3, 3). Explicit 3×3 inverses: a stack of tiny LAPACK
        # solves is slow where BLAS threads compete for the cores.
        m = np.einsum("fij,fjk->fik", _inverse3(fit_ps), ref_axes[b])
        scl = np.linalg.norm(m, axis=1)
        q = quat.from_matrix(_rotation_keeping_y(m))
        # Same sign as the reference quaternion on every frame: sign-continuous.
        q *= np.where(np.einsum("fc,fc->f", q, ref_rot[:, i]) < 0, -1.0, 1.0)[:, None]
        for j, c in enumerate(cols):
            prop, comp = rows[c][1], rows[c][2]
            if prop == "rotation_quaternion":
                out[j] = q[:, comp]
            elif prop == "scale":
                out[j] = scl[:, comp]
        return out

    def group_error(
        b: int,
        want: FloatArray,
        cols: list[int],
        members: list[int],
        bpt: ParentTransform,
        budget: float,
    ) -> FrameError:
        """How far a fit of bone b's channels *members* (of *cols*) moves it, over *budget*.

        *members* are all components of one property (a key group), so the other
        groups hold their wanted values and the products with the parent's
        matrices that do not depend on the fit are made once, here.
        """
        i = rest.index(names[b])
        full = {"rotation_quaternion": ref_rot[:, i].copy(), "scale": ref_scl[:, i].copy()}
        full["location"] = ref_loc[:, i].copy()
        for j, c in enumerate(cols):
            full[rows[c][1]][:, rows[c][2]] = want[j]
        prop = rows[cols[members[0]]][1]
        comps = [rows[cols[j]][2] for j in members]
        if any(rows[cols[j]][1] != prop for j in members) or comps != list(range(len(comps))):
            raise KeyFitError(f"keys: {names[b]}: a key group must be one whole property")
        ps, pl = bpt.rotscale[:, :3, :3], bpt.loc[:, :3, :3]
        scale = 1.0 / budget
        if prop == "location":
            moved_loc = np.einsum("fij,fj->fi", pl, full["location"])

            def moved_location(fit: FloatArray, at: IntArray) -> FloatArray:
                d = np.einsum("fij,jf->fi", pl[at], fit) - moved_loc[at]
                return np.asarray(np.sqrt(np.einsum("fi,fi->f", d, d)) * scale)

            return moved_location
        rot_want = quat.to_matrix(full["rotation_quaternion"])
        # The parent's rotscale times the wanted matrix R @ S: where the fit should put
        # the bone's axes, armature-wide.
        axes_want = np.einsum("fij,fjk->fik", ps, rot_want) * full["scale"][:, None, :]
        lever = float(levers[i]) * scale
        if prop == "scale":
            ps_rot = np.einsum("fij,fjk->fik", ps, rot_want)

            def moved_scale(fit: FloatArray, at: IntArray) -> FloatArray:
                d = ps_rot[at] * fit.T[:, None, :] - axes_want[at]
                return np.asarray(lever * np.sqrt(np.einsum("fij,fij->fj", d, d)).max(axis=1))

            return moved_scale
        scl_want = full["scale"]

        def moved_rotation(fit: FloatArray, at: IntArray) -> FloatArray:
            d = np.einsum("fij,fjk->fik", ps[at], _rotations(fit)) * scl_want[at][:, None, :]
            d -= axes_want[at]
            return np.asarray(lever * np.sqrt(np.einsum("fij,fij->fj", d, d)).max(axis=1))

        return moved_rotation

    previous: dict[tuple[int, str], IntArray] = {}
    # Each bone's last fit: its factor and channels. A bone whose factor is unchanged
    # and whose parent was not refitted has the same wanted channels and error: kept.
    last: dict[int, tuple[float, list[tuple[int, Channel]]]] = {}
    # The fitted poses follow bone by bone; a kept bone keeps its column.
    fit_pose = pose.copy()

    # Each curve as Blender evaluates it on every frame, once per curve: a kept bone's
    # curves are the same objects round after round.
    curves: dict[Channel, FloatArray] = {}

    def evaluated(ch: Channel) -> FloatArray:
        got = curves.get(ch)
        if got is None:
            got = curves[ch] = evaluate_channel(ch, f)
        return got

    def pose_of(chs: Sequence[Channel]) -> tuple[FloatArray, FloatArray, FloatArray]:
        """As :func:`pose_from_channels` on every frame, from :func:`evaluated`."""
        rot = np.zeros((n_f, rest.n_bones, 4))
        rot[..., 0] = 1.0
        got = {"rotation_quaternion": rot, "scale": np.ones((n_f, rest.n_bones, 3))}
        got["location"] = np.zeros((n_f, rest.n_bones, 3))
        for ch in chs:
            got[ch.prop][:, rest.index(ch.bone), ch.index] = evaluated(ch)
        return got["rotation_quaternion"], got["scale"], got["location"]

    # Whether build gives each channel its own keys (:func:`thin_channels`).
    thinning = [False]

    def build(factors: FloatArray) -> tuple[Channel, ...]:
        out: list[Channel | None] = [None] * len(rows)
        # A keyed bone's parent is keyed too, or has no keyed bone above it (then its
        # fitted pose is its reference pose).
        refitted = np.zeros(rest.n_bones, dtype=bool)
        for b in bone_order:
            cols = by_bone[b]
            i = rest.index(names[b])
            p = int(rest.parents[i])
            factor = float(factors[i])
            kept = last.get(b)
            parent_refitted = p >= 0 and bool(refitted[p])
            if kept is not None and kept[0] == factor and factor > 0.0 and not parent_refitted:
                for c, ch in kept[1]:
                    out[c] = ch
                continue
            refitted[i] = True
            # Only the parent's fit changed: the old keys, refitted, are tried first.
            same = kept is not None and kept[0] == factor
            bpt = parent_transform(rest, i, fit_pose[:, p] if p >= 0 else None, n_f)
            want = targets(b, bpt)
            groups: dict[str, list[int]] = {}
            for j, c in enumerate(cols):
                groups.setdefault(rows[c][1], []).append(j)
            # The groups' errors add up: each gets an equal part of the bone's share.
            budget = factor * share[i] * bound / len(groups)
            mine: list[tuple[int, Channel]] = []
            for prop, members in groups.items():
                key = (b, prop)
                zero = np.zeros(len(members))
                if factor > 0.0:
                    moved = group_error(b, want, cols, members, bpt, budget)
                    start = previous.get(key)
                    fit = fit_keys(f, want[members], zero, start, error=moved, prune=not same)
                    if same and start is not None and fit.indices.shape[0] > start.shape[0]:
                        # The old keys miss under the parent's new fit: prune the new ones too.
                        fit = fit_keys(f, want[members], zero, fit.indices, error=moved, prune=True)
                else:  # the last resort: a key on every frame
                    fit = fit_keys(f, want[members], zero)
                previous[key] = fit.indices
                # Each channel keeps only the shared keys it needs (a whole-group check).
                if factor > 0.0 and thinning[0]:
                    own_fits = thin_channels(f, want[members], fit, moved)
                else:
                    own_fits = [
                        KeyFit(fit.indices, fit.values[k : k + 1], fit.slopes[k : k + 1])
                        for k in range(len(members))
                    ]
                for k, j in enumerate(members):
                    _, prop_j, comp = rows[cols[j]]
                    one = own_fits[k]
                    kf = f[one.indices]
                    ch = bezier_channel(names[b], prop_j, comp, kf, one.values[0], one.slopes[0])
                    out[cols[j]] = ch
                    mine.append((cols[j], ch))
            last[b] = (factor, mine)
            rot_b, scl_b, loc_b = np.zeros((n_f, 4)), np.ones((n_f, 3)), np.zeros((n_f, 3))
            rot_b[:, 0] = 1.0
            own = {"rotation_quaternion": rot_b, "scale": scl_b, "location": loc_b}
            for _, ch in mine:
                own[ch.prop][:, ch.index] = evaluated(ch)
            chan = channel_matrices(rot_b, scl_b, loc_b, bool(rest.connected[i]))
            fit_pose[:, i] = apply_parent_transform(bpt, chan)
        return tuple(ch for ch in out if ch is not None)

    is_keyed = np.isin(np.arange(rest.n_bones), list(keyed))
    n_j = rest.n_bones

    def settle(factors: FloatArray) -> tuple[tuple[Channel, ...] | None, int, FloatArray]:
        """The fewest keys within the bound over the rounds, their count and factors.

        Tightens only the bones above a joint that misses the bound, and loosens
        those whose joints all keep a wide margin: each bone's share settles on its own.
        """
        best: tuple[Channel, ...] | None = None
        best_keys = 0
        best_factors = factors.copy()
        relaxed = 0
        for _ in range(MAX_TIGHTENING + RELAX_ROUNDS):
            channels = build(factors)
            got = _joints(rest, *pose_of(channels))
            worst = np.max(np.linalg.norm(got - ref_joints, axis=-1), axis=0) / bound  # (2B,)
            # Each bone's worst joint error among the joints it moves (its tail, the
            # heads and tails below it); a head is moved by the bones strictly above.
            below = np.zeros(rest.n_bones)
            for j in range(2 * n_j):
                b = int(j % n_j)
                a = b if j >= n_j else int(rest.parents[b])
                while a >= 0:
                    below[a] = max(below[a], worst[j])
                    a = int(rest.parents[a])
            n_keys = sum(ch.n_keys for ch in channels)
            if worst.max() <= FIT_MARGIN:
                if best is None or n_keys < best_keys:
                    best, best_keys, best_factors = channels, n_keys, factors.copy()
                if relaxed >= RELAX_ROUNDS:
                    break
                relaxed += 1
                loose = (below < RELAX_BELOW * FIT_MARGIN) & is_keyed
                if not np.any(loose):
                    break  # the same factors would give the same keys again
                factors = factors.copy()
                factors[loose] /= TIGHTENING
            else:
                miss = below > FIT_MARGIN
                # A wide miss takes a bigger step (down to TIGHTENING**3), a near one TIGHTENING.
                step = FIT_MARGIN / np.maximum(below[miss], FIT_MARGIN)
                factors = factors.copy()
                factors[miss] *= np.clip(step, TIGHTENING**3, TIGHTENING)
        return best, best_keys, best_factors

    # The shares settle with shared keys per group first (fast), then again from
    # there with each channel thinned to the keys it needs (slower, fewer keys).
    best, best_keys, settled = settle(np.full(rest.n_bones, START_FACTOR))
    if best is not None:
        thinning[0] = True
        last.clear()
        thinned, thinned_keys, _ = settle(settled)
        if thinned is not None and thinned_keys < best_keys:
            best = thinned
    if best is not None:
        return best
    thinning[0] = False
    return build(np.zeros(rest.n_bones))
