"""Pose a body line so that its projection follows a DLOA every frame (paper §6).

Closed form, vectorised over frames and, where the maths allows, over bones. Every
frame starts from the rest pose (no drift). For the body line (see
:mod:`.body_line`) and the DLOA sampled in 2D at ``s_grid``:

1. The DLOA is cast onto the plane through the top bone's rest head facing the
   view, giving ``z(s, t)``; ``z_k`` are the points at the path joints' ``s_k``
   (:func:`_line_targets`).
2. The top bone's head is moved onto the line (``z`` at its head's s) through
   its pose location, unless it is connected to its parent (then it stays
   where the hierarchy puts it and only directions are matched) (:func:`_top_bone`).
   The top bone inherits from its parent at rest, or, when a line solved before
   poses that parent (a wing on a turning spine, §7.1), from the parent's posed
   matrix on each frame: Blender evaluates the line on top of that pose.
3. Directions. For a bone with inherited Y axis ``y``, ``θ`` is the signed
   angle, about the viewing ray ``v`` through its head, from ``y`` to the DLOA
   segment ``±(z_{k+1} - z_k)`` (the sign follows the bone's direction along
   the path): the component of ``y`` along ``v`` is kept and the rest is turned
   onto the segment, so the *image* direction of the bone matches exactly. The
   bone's world orientation is pre-multiplied by ``Q(θ, v)``; its local rotation
   is ``q_i = Q_{i-1}^{-1} Q(θ, v) Q_i``.
   Orthographic views: turning about ``v`` leaves ``vᵀ W`` of every bone's frame
   ``W`` unchanged, so ``v`` in each bone's frame is a product of rest offsets
   and twists down the chain, known before any θ is solved; every bone's target
   direction and X axis then follow for all bones and frames at once
   (:func:`_view_in_bones`, :func:`_ortho_directions`).
4. Twist: ``Δγ_i = γ(σ_i) - γ(σ_parent)`` is applied about the bone's own
   local Y axis, ``σ_i`` being the s of the bone's tail (the top bone gets
   ``γ(σ_top)``): every bone's accumulated twist equals γ at its tail. Twist
   turns about the stroke's direction (increasing s), so for bones the path
   runs tail -> head the local angle is ``-Δγ_i``; a constant γ turns the
   whole line rigidly about itself (:func:`_twist_rotations`).
5. Length: ``l_i(t) = a_i(t) l_i(0) / a_i(0)``, ``a_i(t) = |z_{i+1} - z_i|``
   and ``a_i(0)`` the projected length of the bone after it has been rotated
   onto the line. The stretch ``k = l_i(t)/l_i(0)`` is clamped to
   ``[min_stretch, max_stretch]``.
6. Rotation and scale (:func:`_pose_chain`). The bone's target frame is
   ``(x̂, d̂, ẑ)``; with ``M`` what it inherits (``P_parent O_i``), the pose
   ``P = M R S`` can only have axes that are orthogonal in the metric
   ``(M Mᵀ)⁻¹``, so the posed Y axis is exactly ``k d̂``, Z lies along
   ``M Mᵀ ẑ`` and X is ``x̂`` sheared towards ``d̂`` just enough
   (:func:`_pose_step`); without shear (no stretch, or a parent's scale not
   inherited) that is the target frame itself. Pose-bone scale makes each line
   bone's Y axis exactly ``k`` long (tail at ``k l_i(0)``), X and Z
   ``1/sqrt(k)`` with volume preservation (Blender's Stretch To convention) or 1
   without. Only the pose itself is carried along the chain (a parent's stretch
   shears what its child inherits); the local rotations ``R`` and scales ``S``
   of all bones then follow at once from ``M`` (:func:`_local_channels`).
   Bones hanging off the line (and their descendants) get the inverse of the
   scale they inherit, so a parent's length is not carried to its children
   (paper §6) and every bone keeps the length :attr:`MatchResult.lengths`
   reports (:func:`_compensate_off_line`).

Perspective views (each bone turns about the ray through its own head, which
depends on its parents' poses) and line bones that do not inherit rotation and
scale in full find steps 3 and 5 bone by bone inside the chain pass, from the
inherited ``M`` (:func:`_turn_one_bone`). Without shear both give the pose the
paper's formula gives; with it, the orthographic solve takes each bone's angle
to the view from the unsheared chain and the bone-by-bone one from the sheared
``M``.

Degenerate cases
----------------
* Bone (nearly) parallel to the viewing ray (``sin`` of the angle below
  ``MatchOptions.parallel_tolerance``) or of zero length: its rest rotation
  relative to the parent is kept (θ = 0) and its length too (k = 1); flagged in
  :attr:`MatchResult.degenerate`.
* DLOA segment of (near) zero length: direction undefined, θ = 0; the length
  follows the formula and is clamped at ``min_stretch``; flagged too.
* Top bone connected to its parent: the root cannot be moved onto the line;
  :attr:`MatchResult.root_placed` is False and the offset stays.
* Shear: with a non-uniformly stretched parent and a child rotated relative to
  it, Blender's pose has shear that pose scale cannot cancel; directions and
  Y lengths stay exact, X/Z lengths are exact but not quite orthogonal.
* A non-uniformly scaled armature object is not supported for roll: directions
  stay exact, the roll follows the armature-space conjugation.

Cost
----
Orthographic, fully inheriting lines: everything but the chain pass is a few
numpy calls over all bones and frames, and the chain pass is about seventeen small
calls a bone (:func:`_pose_step`). Found bone by bone (perspective), steps 3 and
5 add about forty. The chain cannot be batched over bones: with shear, what a
bone inherits (``P Pᵀ`` of its parent) depends on its parent's normalised X and
Z axes, not linearly on the grandparent's. Work arrays that never leave the
solve are reused by the next solve of the same shape (:func:`_scratch`). See
``bench/bench_matching.py``.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property, partial

import numpy as np
from numpy.typing import ArrayLike

from .._typing import BoolArray, FloatArray, IntArray
from ..errors import MatchError
from . import quaternion as quat
from .body_line import BodyLine
from .fk import parent_transform
from .rig import RestPose
from .view import View

_BLOCK_VALUES = 8192  # bone-frames per block of batched work (see _bone_blocks)
_SCRATCH_BYTES = 64 << 20  # most scratch memory one thread keeps between solves
_SCRATCH = threading.local()


def _scratch(name: str, shape: tuple[int, ...]) -> FloatArray:
    """An uninitialised float array for work that never leaves the solve, reused by the
    next solve of the same shape (the panel re-solves a shot after every edit; a batch
    solves many shots of one size): fresh memory is faulted in page by page, which
    costs a large share of a long solve. Per thread, one array per name, at most
    ``_SCRATCH_BYTES`` kept; larger work gets fresh arrays.

    Callers must not return the array, or a view of it, in a result."""
    store: dict[str, FloatArray] = _SCRATCH.__dict__.setdefault("arrays", {})
    arr = store.get(name)
    if arr is not None and arr.shape == shape:
        return arr
    store.pop(name, None)
    arr = np.empty(shape)
    if arr.nbytes + sum(a.nbytes for a in store.values()) <= _SCRATCH_BYTES:
        store[name] = arr
    return arr


@dataclass(frozen=True)
class MatchOptions:
    """Settings of :func:`match_body_line`.

    Attributes
    ----------
    stretch : bool
        Squash and stretch bones to the DLOA's lengths (otherwise lengths stay).
    volume : bool
        Preserve volume: X and Z scale ``1/sqrt(k)`` when Y scales by ``k``.
    min_stretch, max_stretch : float
        Limits of the stretch factor ``k``.
    place_root : bool
        Move the top bone's head onto the line through its pose location.
    parallel_tolerance : float
        A bone whose direction makes ``sin(angle) <`` this with the viewing ray
        keeps its rest rotation and length.
    """

    stretch: bool = True
    volume: bool = True
    min_stretch: float = 0.05
    max_stretch: float = 20.0
    place_root: bool = True
    parallel_tolerance: float = 1e-3

    def __post_init__(self) -> None:
        lo, hi = self.min_stretch, self.max_stretch
        if not (np.isfinite(lo) and np.isfinite(hi) and 0 < lo <= 1.0 <= hi):
            raise MatchError(
                f"match options: need 0 < min_stretch <= 1 <= max_stretch, got {lo}, {hi}"
            )
        tol = self.parallel_tolerance
        if not (0 <= tol < 1):
            raise MatchError(f"match options: parallel_tolerance must be in [0, 1), got {tol}")


@dataclass(frozen=True, eq=False)
class MatchResult:
    """Pose channels that make a rig follow a DLOA, per frame.

    Attributes
    ----------
    bone_names : tuple of str
        All B bones of the rig, in rig order.
    rotations : ndarray, shape (F, B, 4)
        ``rotation_quaternion`` (w, x, y, z), sign-continuous over frames;
        identity for bones not on the line.
    scales : ndarray, shape (F, B, 3)
        Pose-bone ``scale`` (ones for untouched bones).
    locations : ndarray, shape (F, B, 3)
        Pose-bone ``location``: non-zero only for the top bone (root placement).
    line_bones : tuple of int
        Rig indices of the line bones, path order.
    target_lengths : ndarray, shape (F, K)
        Length of each line bone after matching (armature units).
    lengths : ndarray, shape (F, B)
        Length of every bone of the rig after matching: the target length for
        line bones, the rest length for the others.
    stretch : ndarray, shape (F, K)
        ``target_lengths / rest length`` (1 for degenerate bones).
    theta : ndarray, shape (F, K)
        The planar rotation angle θ applied to each line bone (radians).
    degenerate : ndarray of bool, shape (F, K)
        Bones whose direction could not be matched (see module notes).
    s_values : ndarray, shape (K+1,)
        DLOA parameter of the path joints.
    root_placed : bool
        Whether the top bone's head was moved onto the line.
    """

    bone_names: tuple[str, ...]
    rotations: FloatArray
    scales: FloatArray
    locations: FloatArray
    line_bones: tuple[int, ...]
    target_lengths: FloatArray
    lengths: FloatArray
    stretch: FloatArray
    theta: FloatArray
    degenerate: BoolArray
    s_values: FloatArray
    root_placed: bool
    # The solver's own line poses: one array each, column-major (K, 3, 3, F) with
    # [k, j] the j-th column, and heads (K, 3, F).
    _line_pose3: tuple[FloatArray, ...] = field(repr=False, default=())
    _line_heads: tuple[FloatArray, ...] = field(repr=False, default=())

    @cached_property
    def line_pose(self) -> FloatArray:
        """Armature-space pose matrices of the line bones, shape (F, K, 4, 4), as Blender
        will evaluate them (assembled on first access)."""
        f = self.rotations.shape[0]
        out = np.zeros((f, len(self.line_bones), 4, 4))
        if self._line_pose3:
            out[..., :3, :3] = self._line_pose3[0].transpose(3, 0, 2, 1)
            out[..., :3, 3] = self._line_heads[0].transpose(2, 0, 1)
        out[..., 3, 3] = 1.0
        out.setflags(write=False)
        return out


# -- input checks ----------------------------------------------------------------


def _check_inputs(
    dloa_points: ArrayLike, s_grid: ArrayLike, twist: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
    """The DLOA samples, grid and twist as float arrays, validated once (MatchError)."""
    try:
        pts = np.asarray(dloa_points, dtype=np.float64)
        sg = np.asarray(s_grid, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"match: DLOA samples are not numbers ({exc})") from None
    if pts.ndim != 3 or pts.shape[2] != 2 or pts.shape[0] < 1:
        raise MatchError(f"match: dloa_points must be (F, S, 2) with F >= 1, got {pts.shape}")
    if sg.ndim != 1 or sg.shape[0] != pts.shape[1] or sg.shape[0] < 2:
        raise MatchError(
            f"match: s_grid must have S = {pts.shape[1]} >= 2 values, got shape {sg.shape}"
        )
    if not np.all(np.isfinite(sg)) or np.any(np.diff(sg) <= 0):
        raise MatchError("match: s_grid must be finite and strictly increasing")
    if sg[0] > 1e-9 or sg[-1] < 1 - 1e-9:
        raise MatchError(f"match: s_grid must cover [0, 1], got [{sg[0]}, {sg[-1]}]")
    bad = np.flatnonzero(~np.isfinite(pts).all(axis=(1, 2)))
    if bad.size:
        raise MatchError(f"match: dloa_points: frame {int(bad[0])}: non-finite value")
    tw: FloatArray | None = None
    if twist is not None:
        try:
            tw = np.asarray(twist, dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise MatchError(f"match: twist is not numbers ({exc})") from None
        if tw.shape != pts.shape[:2]:
            raise MatchError(f"match: twist must have shape {pts.shape[:2]}, got {tw.shape}")
        if not np.all(np.isfinite(tw)):
            raise MatchError("match: twist: non-finite value")
    return pts, sg, tw


def _check_parent_pose(
    rest: RestPose, top_bone: int, parent_pose: ArrayLike | None, frames: int
) -> FloatArray | None:
    """The top bone's parent pose (F, 4, 4) as a float array, validated (MatchError)."""
    if parent_pose is None:
        return None
    name = rest.names[top_bone]
    p = int(rest.parents[top_bone])
    if p < 0:
        raise MatchError(f"match: parent_pose given, but bone {name!r} has no parent")
    where = f"match: parent_pose of bone {name!r} (parent {rest.names[p]!r})"
    try:
        pose = np.asarray(parent_pose, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"{where}: not numbers ({exc})") from None
    if pose.shape != (frames, 4, 4):
        raise MatchError(f"{where}: must have shape ({frames}, 4, 4), got {pose.shape}")
    bad = np.flatnonzero(~np.isfinite(pose).all(axis=(1, 2)))
    if bad.size:
        raise MatchError(f"{where}: frame {int(bad[0])}: non-finite value")
    c = pose[:, :3, :3]
    det = np.einsum("fi,fi->f", c[:, :, 0], np.cross(c[:, :, 1], c[:, :, 2]))
    if np.any(np.abs(det) < 1e-300):
        raise MatchError(f"{where}: a frame's matrix is singular")
    return pose


def _sample(values: FloatArray, s_grid: FloatArray, s: FloatArray) -> FloatArray:
    """Linear interpolation of (F, S, D) samples at parameters s (N,) -> (F, N, D)."""
    idx = np.clip(np.searchsorted(s_grid, s, side="right") - 1, 0, s_grid.shape[0] - 2)
    w = (s - s_grid[idx]) / (s_grid[idx + 1] - s_grid[idx])
    w = w[None, :, None]
    lo = np.take(values, idx, axis=1)
    return np.asarray(lo + (np.take(values, idx + 1, axis=1) - lo) * w, dtype=np.float64)


def _sample_rows(values: FloatArray, s_grid: FloatArray, s: FloatArray) -> FloatArray:
    """:func:`_sample` of (F, S, D) samples, laid out component-major: (D, N, F).

    Only the 2N samples either side of the s values are gathered (one ``take``), then
    transposed: the grid has ~8 samples a bone, so transposing the whole (F, S, D)
    first would copy four times as much."""
    n = s.shape[0]
    idx = np.clip(np.searchsorted(s_grid, s, side="right") - 1, 0, s_grid.shape[0] - 2)
    w = ((s - s_grid[idx]) / (s_grid[idx + 1] - s_grid[idx]))[:, None]
    near = np.take(values, np.concatenate([idx, idx + 1]), axis=1)  # (F, 2N, D)
    rows = np.ascontiguousarray(near.transpose(2, 1, 0))  # (D, 2N, F)
    lo = rows[:, :n]
    hi = rows[:, n:]
    hi -= lo
    hi *= w
    hi += lo
    return hi


# -- small vectorised linear algebra -------------------------------------------------
#
# Inside the solve, vectors are stored component-major, shape (3, F), and 3×3
# matrices column-major, shape (3, 3, F) with ``m[j]`` the j-th column: every
# component is a contiguous row, so the per-bone numpy calls (the cost of the
# sequential chain loop) are few and fast, and products with constant 3×3
# matrices are single BLAS calls.


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot products of (F, 3) arrays along the last axis."""
    return np.asarray(np.einsum("...i,...i->...", a, b), dtype=np.float64)


def _dot_t(a: FloatArray, b: FloatArray) -> FloatArray:
    """Dot products of component-major (3, F) arrays."""
    return np.asarray(np.einsum("if,if->f", a, b), dtype=np.float64)


def _unit(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Unit vectors along the last axis (zero stays zero) and the lengths."""
    n = np.sqrt(_dot(v, v))
    return v / np.where(n > 0, n, 1.0)[..., None], n


def _unit_t(v: FloatArray, out: FloatArray | None = None) -> FloatArray:
    """Unit vectors of component-major (3, F) ``v`` (zero stays zero)."""
    n = np.sqrt(_dot_t(v, v))
    pos = n > 0
    if np.count_nonzero(pos) != n.size:  # zero vectors stay zero
        n = np.where(pos, n, 1.0)
    return np.asarray(np.divide(v, n, out=out), dtype=np.float64)


def _solve3(m: FloatArray, v: FloatArray) -> FloatArray:
    """Solve m x = v for (F, 3, 3) and (F, 3) by Cramer's rule (m is well conditioned here)."""
    c0, c1, c2 = m[:, :, 0], m[:, :, 1], m[:, :, 2]
    det = _dot(c0, np.cross(c1, c2))
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    x0 = _dot(v, np.cross(c1, c2))
    x1 = _dot(c0, np.cross(v, c2))
    x2 = _dot(c0, np.cross(c1, v))
    return np.stack([x0, x1, x2], axis=-1) / det[:, None]


def _cols(m: FloatArray) -> FloatArray:
    """(F, 3, 3) matrices -> column-major (3, 3, F)."""
    return np.ascontiguousarray(m.transpose(2, 1, 0))


def _frames_major(c: FloatArray) -> FloatArray:
    """Column-major (3, 3, F) matrices -> (F, 3, 3)."""
    return np.ascontiguousarray(c.transpose(2, 1, 0))


def _world_inverse(rest: RestPose) -> FloatArray:
    """``matrix_world⁻¹`` (4, 4) in closed form (cofactors): a LAPACK call here costs
    more than the whole small solve when the BLAS threads are asleep on a busy machine."""
    w = rest.world
    c0, c1, c2 = w[:3, 0], w[:3, 1], w[:3, 2]
    rows = np.array([np.cross(c1, c2), np.cross(c2, c0), np.cross(c0, c1)])
    out = np.eye(4)
    out[:3, :3] = rows / float(np.sum(rows[0] * c0))
    out[:3, 3] = -np.sum(out[:3, :3] * w[:3, 3], axis=1)
    return out


class _Projector:
    """Projection P onto the matching plane and viewing rays, in armature space."""

    def __init__(self, rest: RestPose, view: View, plane_point: FloatArray) -> None:
        w3 = rest.world[:3, :3]
        winv = _world_inverse(rest)
        fwd = np.asarray(view.forward, dtype=np.float64)
        self.normal = _unit(np.sum(w3 * fwd[:, None], axis=0))[0]  # normals transform with Wᵀ
        self.p0 = plane_point
        eye = view.eye
        self.eye: FloatArray | None = None
        self.dir: FloatArray = _unit(np.sum(winv[:3, :3] * fwd, axis=1))[0]
        if eye is not None:
            eye_w = np.asarray(eye, dtype=np.float64)
            self.eye = np.sum(winv[:3, :3] * eye_w, axis=1) + winv[:3, 3]
        n = self.normal
        self._dir_n = float(self.dir @ n)
        self._eye_c = 0.0 if self.eye is None else float((self.p0 - self.eye) @ n)

    def project_t(self, x: FloatArray) -> FloatArray:
        """Project component-major points (3, F) onto the plane."""
        n = self.normal
        if self.eye is None:
            # (x - p0) · n, summed like the (F, 3) formula.
            d = _dot_t(x - self.p0[:, None], np.broadcast_to(n[:, None], x.shape))
            return np.asarray(x - self.dir[:, None] * (d / self._dir_n), dtype=np.float64)
        eye = self.eye[:, None]
        rel = x - eye
        den = _dot_t(rel, np.broadcast_to(n[:, None], x.shape))
        small = ~(np.abs(den) > 1e-12)
        if np.count_nonzero(small):
            den[small] = 1e-12
        return np.asarray(eye + rel * (self._eye_c / den), dtype=np.float64)

    def offset_t(self, rel: FloatArray) -> FloatArray:
        """Perspective only: ``project_t(eye + rel) - eye`` for rays ``rel`` (3, F)."""
        den = np.matmul(self.normal, rel)
        if np.count_nonzero(np.abs(den) > 1e-12) != den.size:
            den = np.where(np.abs(den) > 1e-12, den, 1e-12)
        return np.asarray(rel * (self._eye_c / den), dtype=np.float64)


def _inherited_general(
    rest: RestPose, bone: int, parent: tuple[FloatArray, FloatArray] | None, frames: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """What a bone inherits before its own channels, through :func:`.fk.parent_transform`.

    ``parent`` is the parent's (column-major pose (3, 3, F), head (3, F)), or None
    when the parent is at rest. Returns (rotscale, head, loc matrix, post scale)
    with rotscale/loc column-major, head (3, F), post (3, F) or None.
    """
    p = int(rest.parents[bone])
    if p < 0:
        offs = rest.offsets[bone]
        m = np.broadcast_to(offs[:3, :3].T[:, :, None], (3, 3, frames))
        head = np.broadcast_to(offs[:3, 3][:, None], (3, frames)).copy()
        return m, head, m, None
    pose = np.zeros((frames, 4, 4))
    if parent is None:
        pose[:] = rest.matrices[p]
    else:
        pose[:, :3, :3] = parent[0].transpose(2, 1, 0)
        pose[:, :3, 3] = parent[1].T
        pose[:, 3, 3] = 1.0
    bpt = parent_transform(rest, bone, pose, frames)
    post = None if np.all(bpt.post_scale == 1.0) else np.ascontiguousarray(bpt.post_scale.T)
    return (
        _cols(bpt.rotscale[:, :3, :3]),
        np.ascontiguousarray(bpt.loc[:, :3, 3].T),
        _cols(bpt.loc[:, :3, :3]),
        post,
    )


def _inherited(
    rest: RestPose,
    bone: int,
    posed: dict[int, tuple[FloatArray, FloatArray]],
    frames: int,
    full: bool,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """What a bone inherits before its own channels: (rotscale, head, loc matrix, post).

    Parents not posed yet are at rest. The common case (full inheritance) is one
    BLAS product with the constant offset; other modes go through
    :func:`.fk.parent_transform`. Layouts as in :func:`_inherited_general`.
    """
    p = int(rest.parents[bone])
    if not full or p < 0:
        return _inherited_general(rest, bone, posed.get(p), frames)
    offs = rest.offsets[bone]
    if p in posed:
        p3, p_head = posed[p]
        flat = p3.reshape(3, 3 * frames)
        # Column k of P @ O is sum_j P[:, j] O[j, k].
        m = (offs[:3, :3].T @ flat).reshape(3, 3, frames)
        head = (offs[:3, 3] @ flat).reshape(3, frames) + p_head
        return m, head, m, None
    rp = rest.matrices[p]
    m3 = rp[:3, :3] @ offs[:3, :3]
    m = np.broadcast_to(m3.T[:, :, None], (3, 3, frames))
    head = np.broadcast_to((rp[:3, :3] @ offs[:3, 3] + rp[:3, 3])[:, None], (3, frames)).copy()
    return m, head, m, None


def _quat_from_elements(c: list[FloatArray]) -> FloatArray:
    """:func:`.quaternion.from_matrix_elements` for 9 element arrays of any shape ``S``.

    Returns (4, *S) (component-major), w >= 0.
    """
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = c
    q = np.empty((4, *a0.shape))
    trace = np.add(a0, a4, out=q[1])
    trace += a8
    big = np.maximum(a0, a4, out=q[2])
    np.maximum(big, a8, out=big)
    if not np.count_nonzero(trace < big):
        # The trace is the largest everywhere (the usual case: modest local rotations).
        w = np.add(a0, 1, out=q[0])
        w += a4
        w += a8
        np.subtract(a7, a5, out=q[1])
        np.subtract(a2, a6, out=q[2])
        np.subtract(a3, a1, out=q[3])
        q /= np.sqrt(np.einsum("i...,i...->...", q, q))
        return q  # w = (1 + trace) / |.| > 0
    flat = np.stack([x.reshape(-1) for x in c])
    return quat.from_matrix_elements(flat).T.reshape(4, *a0.shape)


# -- step 1: the joints' targets on the plane ------------------------------------------


@dataclass(frozen=True, eq=False)
class _Targets:
    """The DLOA at the path joints, bone-major and component-major.

    ``s`` (K+1,) joint parameters; ``z`` (K+1, 3, F) the joints' targets ``z_k`` in
    armature space; ``seg`` (K, 3, F) ``z_{k+1} - z_k`` and ``seg_len``/``tiny`` (K, F)
    its length and whether it is (nearly) zero; ``twist`` (K, 2, 2, F) each bone's
    twist as a rotation of its (x, z) axes about its own Y, or None.
    """

    s: FloatArray
    z: FloatArray
    seg: FloatArray
    seg_len: FloatArray
    tiny: BoolArray
    twist: FloatArray | None


def _line_targets(
    rest: RestPose,
    line: BodyLine,
    view: View,
    pts: FloatArray,
    sg: FloatArray,
    tw: FloatArray | None,
) -> _Targets:
    """Step 1: cast the DLOA onto the plane through the top bone's rest head, facing the
    view, and take ``z(s, t)`` at the path joints' ``s_k`` (and γ for step 4)."""
    s = line.s_values(rest, view)
    winv = _world_inverse(rest)
    if view.eye is None:
        z_k = _ortho_joint_targets(view, _sample_rows(pts, sg, s), line.plane_point(rest), winv)
    else:
        z_world = view.unproject_to_plane(_sample(pts, sg, s), line.plane_point(rest))
        if np.array_equal(winv[:3, :3], np.eye(3)):  # the usual unrotated, unscaled object
            z = z_world + winv[:3, 3]
        else:
            z = z_world @ winv[:3, :3].T + winv[:3, 3]
        z_k = np.ascontiguousarray(z.transpose(1, 2, 0))
    seg = z_k[1:] - z_k[:-1]
    seg_len = np.sqrt(np.einsum("kif,kif->kf", seg, seg))
    line_scale = float(seg_len.sum(axis=0).max())
    tiny = seg_len <= 1e-9 * max(line_scale, 1e-12)
    twist = None
    if tw is not None:
        twist = _twist_rotations(line, _sample_rows(tw[:, :, None], sg, s)[0])
    return _Targets(s, z_k, seg, seg_len, tiny, twist)


def _ortho_joint_targets(
    view: View, ab: FloatArray, plane_point: FloatArray, winv: FloatArray
) -> FloatArray:
    """The joints' targets (N, 3, F) in armature space from drawing points ``ab``
    (2, N, F) for an orthographic view.

    Casting along a fixed direction onto a plane, then ``matrix_world⁻¹``, is affine
    in ``(a, b)``: ``z = z₀ + a (z₁₀ - z₀) + b (z₀₁ - z₀)`` from the cast of three
    points, so each component is two multiply-adds over contiguous rows."""
    corners = view.unproject_to_plane(np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]), plane_point)
    corners = corners @ winv[:3, :3].T + winv[:3, 3]
    z0, du, dv = corners[0], corners[1] - corners[0], corners[2] - corners[0]
    out = np.empty((ab.shape[1], 3, ab.shape[2]))
    for i in range(3):
        row = np.multiply(ab[0], du[i], out=out[:, i])
        row += ab[1] * dv[i]
        row += z0[i]
    return out


def _twist_rotations(line: BodyLine, gamma: FloatArray) -> FloatArray:
    """Step 4: ``Δγ_i = γ(σ_i) - γ(σ_parent)`` as (K, 2, 2, F) rotations of (x, z).

    ``gamma`` (K+1, F) is γ at the joints; ``σ_i`` is the s of bone i's tail (the top
    bone gets ``γ(σ_top)``). Twist turns about the stroke's direction, so bones the path
    runs tail -> head turn by ``-Δγ_i`` about their own +Y.
    """
    k_count, top = line.n_bones, line.top
    signs = line.directions.astype(np.float64)[:, None]
    tails_s = np.array([line.tail_s_index(k) for k in range(k_count)])
    parent_k = np.array([k - 1 if k > top else k + 1 for k in range(k_count)])
    parent_k[top] = top
    d_gamma = gamma[tails_s]
    d_gamma -= gamma[tails_s[parent_k]]
    d_gamma[top] = gamma[tails_s[top]]
    d_gamma *= signs
    rot = np.empty((k_count, 2, 2, gamma.shape[1]))
    np.cos(d_gamma, out=rot[:, 0, 0])
    np.sin(d_gamma, out=rot[:, 1, 0])
    np.negative(rot[:, 1, 0], out=rot[:, 0, 1])
    rot[:, 1, 1] = rot[:, 0, 0]
    return rot


def _chain_order(line: BodyLine) -> tuple[list[int], list[int]]:
    """Path positions from the top bone outward in both directions (parents first), and
    each position's parent on the path (-1 for the top bone)."""
    top, k_count = line.top, line.n_bones
    order = [top, *range(top + 1, k_count), *range(top - 1, -1, -1)]
    parent = [k - 1 if k > top else k + 1 for k in range(k_count)]
    parent[top] = -1
    return order, parent


def _bone_blocks(k_count: int, f_count: int) -> list[slice]:
    """Runs of bones whose (·, 3, 3, F) arrays fit in a core's cache together: work
    batched over bones goes block by block, so a long line over many frames is not
    streamed through memory once per numpy call."""
    step = max(1, _BLOCK_VALUES // max(f_count, 1))
    return [slice(i, min(i + step, k_count)) for i in range(0, k_count, step)]


# -- step 2: the top bone -------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class _Top:
    """What the top bone inherits from the rest of the rig (its parent at rest, or posed
    per frame), after root placement: rotscale ``m`` (3, 3, F), ``head`` (3, F), ``post``
    scale or None, and the pose location (F, 3) or None when the root was not placed."""

    m: FloatArray
    head: FloatArray
    post: FloatArray | None
    location: FloatArray | None


def _top_bone(
    rest: RestPose,
    line: BodyLine,
    targets: _Targets,
    opts: MatchOptions,
    full: bool,
    parent_pose: FloatArray | None = None,
) -> _Top:
    """Step 2: move the top bone's head onto the line (``z`` at its head's s) through its
    pose location, unless it is connected to its parent.

    ``parent_pose`` (F, 4, 4) is the top bone's parent's armature-space pose per frame
    (None: at rest); the top bone inherits from it as Blender evaluates the pose."""
    f_count = targets.z.shape[2]
    b = line.top_bone
    posed: dict[int, tuple[FloatArray, FloatArray]] = {}
    if parent_pose is not None:
        posed[int(rest.parents[b])] = (
            _cols(parent_pose[:, :3, :3]),
            np.ascontiguousarray(parent_pose[:, :3, 3].T),
        )
    m, head, loc_m3, post = _inherited(rest, b, posed, f_count, full)
    if not opts.place_root or rest.connected[b]:
        return _Top(m, head, post, None)
    loc_f = _frames_major(loc_m3)
    loc = _solve3(loc_f, (targets.z[line.head_s_index(line.top)] - head).T)
    head = head + np.einsum("fij,fj->if", loc_f, loc)
    return _Top(m, head, post, loc)


# -- step 3, orthographic: every bone's direction at once ---------------------------------


def _ortho_goals(targets: _Targets, line: BodyLine, a: FloatArray) -> FloatArray:
    """Each bone's goal ``ĝ``: its DLOA segment ``±(z_{k+1} - z_k)`` (the sign follows
    the bone along the path) made perpendicular to the viewing direction ``v``, and its
    turn ``v × ĝ``; shape (K, 2, 3, F)."""
    seg = targets.seg
    out = _scratch("goal_turn", (seg.shape[0], 2, 3, seg.shape[2]))
    signs = line.directions.astype(np.float64)[:, None, None]
    ax, ay, az = a
    a_cross = np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
    for sl in _bone_blocks(seg.shape[0], seg.shape[2]):
        goal = np.multiply(seg[sl], signs[sl], out=out[sl, 0])
        goal -= np.matmul(a, goal)[:, None, :] * a[:, None]
        goal /= np.maximum(np.sqrt(np.einsum("kif,kif->kf", goal, goal)), 1e-300)[:, None, :]
        np.matmul(a_cross, goal, out=out[sl, 1])
    return out


def _gram_schmidt_frame(m: FloatArray) -> FloatArray:
    """Rows (x, y, z) of the orthonormal frame of column-major 3×3 ``m`` (``m[j]`` the
    j-th column), Y first."""
    ny = m[1] / np.linalg.norm(m[1])
    xp = m[0] - (m[0] @ ny) * ny
    nx = xp / np.linalg.norm(xp)
    return np.stack([nx, ny, np.cross(nx, ny)])


def _top_view(m: FloatArray, a: FloatArray) -> FloatArray:
    """``Wᵀ v`` of the top bone (3, F), ``W`` the orthonormal frame of what it inherits
    (``m``, (3, 3, F)): one product when ``m`` is the same every frame (a parent at rest),
    else frame by frame (a posed parent)."""
    if m.strides[2] == 0 or np.array_equal(m, np.broadcast_to(m[..., :1], m.shape)):
        return (_gram_schmidt_frame(m[..., 0]) @ a)[:, None]
    ny = m[1] / np.sqrt(_dot_t(m[1], m[1]))
    xp = m[0] - _dot_t(m[0], ny) * ny
    nx = xp / np.sqrt(_dot_t(xp, xp))
    nz = _cross(nx, ny)
    return np.stack([a @ nx, a @ ny, a @ nz])


def _view_in_bones(
    rest: RestPose, line: BodyLine, top: _Top, a: FloatArray, twist: FloatArray | None
) -> tuple[FloatArray, FloatArray]:
    """The viewing direction ``v`` in each bone's own frame, before and after its twist,
    each (K, 3, F).

    Rotating a bone about ``v`` leaves ``vᵀ W`` unchanged, so for bone i with parent p
    ``Wᵢᵀ v = Ry(Δγᵢ)ᵀ Oᵢᵀ Wₚᵀ v``: a product of the rest offsets ``Oᵢ`` and twists
    down the chain, known before any θ is solved. Two small products per bone.
    """
    order, parent_k = _chain_order(line)
    f_count = top.m.shape[2]
    k_count = line.n_bones
    pre = np.empty((k_count, 3, f_count))
    post = np.empty((k_count, 3, f_count))
    offs_t = rest.offsets[:, :3, :3].transpose(0, 2, 1)
    for k in order:
        if parent_k[k] < 0:
            pre[k] = _top_view(top.m, a)
        else:
            np.matmul(offs_t[line.bones[k]], post[parent_k[k]], out=pre[k])
        post[k] = pre[k]
        if twist is not None:
            np.einsum("abf,bf->af", twist[k], pre[k, ::2], out=post[k, ::2])
    return pre, post


@dataclass(frozen=True, eq=False)
class _Directions:
    """Step 3's result per bone and frame, (K, F) each: the coefficients ``coef``
    (K, 5, F) of the target Y and X directions in the view direction ``v``, goal ``ĝ``
    and turn ``v × ĝ`` (see :func:`_ortho_directions`), ``sin`` of the angle to the
    view, and the masks of bones parallel to the view, degenerate (parallel or on a
    collapsed segment), and matched (not degenerate and with a defined turn)."""

    coef: tuple[FloatArray, ...]
    sin_view: FloatArray
    parallel: BoolArray
    degenerate: BoolArray
    ok: BoolArray

    def frames(self, a: FloatArray, goal_turn: FloatArray) -> FloatArray:
        """Every bone's target frame, rows ``(d̂, x̂, ẑ)``, shape (K, 3, 3, F)."""
        k_count, f_count = goal_turn.shape[0], goal_turn.shape[3]
        out = _scratch("frames", (k_count, 3, 3, f_count))
        v = a[None, :, None]
        for sl in _bone_blocks(k_count, f_count):
            goal, turn = goal_turn[sl, 0], goal_turn[sl, 1]
            c = [x[sl, None] for x in self.coef]
            for row, (cv, cg, ct) in enumerate(((0, 1, None), (2, 3, 4), (5, 6, 7))):
                o = np.multiply(v, c[cv], out=out[sl, row])
                o += goal * c[cg]
                if ct is not None:
                    o += turn * c[ct]
        return out


def _ortho_directions(
    pre: FloatArray,
    post: FloatArray,
    lengths: FloatArray,
    tiny: BoolArray,
    tol: float,
) -> _Directions:
    """Step 3 for an orthographic view, for all bones at once.

    The component along ``v`` is kept (``c = v · y``), the part perpendicular to it
    is turned onto the goal: ``d̂ = c v + s ĝ``, ``s = sqrt(1 - c²)``. The bone's whole
    frame ``W`` follows from ``W e_y = d̂`` and ``W (Wᵀ v) = v``: its X and Z axes are
    ``x̂ = (aₓ/p)(s v - c ĝ) - (a_z/p)(v × ĝ)`` and ``ẑ = (a_z/p)(s v - c ĝ) + (aₓ/p)(v × ĝ)``
    with ``(aₓ, c, a_z) = Wᵀ v`` (after the twist) and ``p`` the length of ``(aₓ, a_z)``.
    The (K, F) coefficients are stored; :meth:`_Directions.frames` forms the vectors.
    """
    c1 = pre[:, 1]
    sin_view = np.sqrt(np.maximum(1.0 - c1 * c1, 0.0))
    parallel = (sin_view < tol) | (lengths <= 1e-12)[:, None]
    bad = parallel | tiny
    ax, az = post[:, 0], post[:, 2]
    p = np.sqrt(ax * ax + az * az)
    ok = ~bad & (p > 0) & (sin_view > 0)
    inv_p = 1.0 / np.where(p > 0, p, 1.0)
    cx, cz = ax * inv_p, az * inv_p
    coef = (c1, sin_view, cx * sin_view, -cx * c1, -cz, cz * sin_view, -cz * c1, cx)
    return _Directions(coef, sin_view, parallel, bad, ok)


def _ortho_stretch(
    dirs: _Directions,
    goal_turn: FloatArray,
    seg_len: FloatArray,
    lengths: FloatArray,
    proj: _Projector,
    opts: MatchOptions,
) -> FloatArray:
    """Step 5 for all bones at once: ``k = |z_{k+1} - z_k| / a_i(0)``, ``a_i(0)`` the
    projected length of the bone once rotated onto the line, clamped; parallel bones 1."""
    if not opts.stretch:
        return np.ones(seg_len.shape)
    if abs(float(proj.dir @ proj.normal)) > 1.0 - 1e-12:
        a_now = lengths[:, None] * dirs.sin_view
    else:  # oblique: the projection along v onto the plane is linear
        c1, sin_view = dirs.coef[0], dirs.coef[1]
        d_hat = c1[:, None] * proj.dir[None, :, None] + sin_view[:, None] * goal_turn[:, 0]
        tail = lengths[:, None, None] * d_hat
        diff = (
            tail
            - proj.dir[None, :, None]
            * (np.einsum("i,kif->kf", proj.normal, tail) / proj._dir_n)[:, None, :]
        )
        a_now = np.sqrt(np.einsum("kif,kif->kf", diff, diff))
    k_fac = seg_len / np.where(a_now > 0, a_now, 1.0)
    k_fac = np.clip(k_fac, opts.min_stretch, opts.max_stretch)
    k_fac[dirs.parallel] = 1.0
    return np.asarray(k_fac, dtype=np.float64)


# -- step 6: local rotations and scales along the chain ----------------------------------


@dataclass(frozen=True, eq=False)
class _Chain:
    """The posed line, bone-major: inherited rotscale ``m``, local rotation ``rot`` and
    pose ``pose`` (column-major, (K, 3, 3, F)), ``head`` (K, 3, F), pose ``scale``
    (K, 3, F), and per bone and frame θ, the stretch ``k`` and the degenerate flags."""

    m: FloatArray
    rot: FloatArray
    pose: FloatArray
    head: FloatArray
    scale: FloatArray
    theta: FloatArray
    stretch: FloatArray
    degenerate: BoolArray


@dataclass(frozen=True, eq=False)
class _Goals:
    """Steps 3 and 5 for every line bone: the target frame ``frame`` (K, 3, 3, F), rows
    ``(d̂, x̂, ẑ)``; per bone and frame whether the turn is defined (``ok``), the
    degenerate flags, the stretch ``k`` and θ."""

    frame: FloatArray
    ok: BoolArray
    degenerate: BoolArray
    k: FloatArray
    theta: FloatArray

    @classmethod
    def empty(cls, k_count: int, f_count: int) -> _Goals:
        """Room for goals found bone by bone."""
        shape = (k_count, f_count)
        return cls(
            _scratch("frames", (k_count, 3, 3, f_count)),
            np.empty(shape, dtype=bool),
            np.empty(shape, dtype=bool),
            np.empty(shape),
            np.empty(shape),
        )


def _cross5(a5: FloatArray, b5: FloatArray, out: FloatArray) -> FloatArray:
    """``a × b`` for vectors stored in rows (x, y, z, x, y), shape (5, ...)."""
    np.multiply(a5[1:4], b5[2:5], out=out)
    out -= a5[2:5] * b5[1:4]
    return out


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """``a × b`` along the first axis of (3, ...) arrays."""
    a5 = np.concatenate([a, a[:2]])
    b5 = np.concatenate([b, b[:2]])
    return _cross5(a5, b5, np.empty(a.shape))


def _pose_step(
    m: FloatArray,
    frame: FloatArray,
    lengths: tuple[FloatArray, FloatArray],
    pose: FloatArray,
    keep: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    y_done: bool = False,
) -> None:
    """One bone's pose (step 6): Y axis ``k d̂``, X and Z axes of length ``c``, as close to
    the target frame (rows ``d̂, x̂, ẑ``) as what the bone inherits (``M``) allows.

    A pose ``P = M R S`` (R a rotation, S diagonal) is reachable exactly when
    ``M⁻¹ P`` has orthogonal columns, i.e. the posed axes are orthogonal in the metric
    ``(M Mᵀ)⁻¹``. With ``A = M Mᵀ`` (the parent's ``P Pᵀ`` for full inheritance): Z is
    ``A ẑ``, and X is ``x̂ - β d̂`` with ``β`` making it orthogonal to ``d̂`` in that
    metric (``w = A ẑ × A x̂ ∝ A⁻¹ d̂``). Without shear (A a multiple of the identity)
    this is the target frame itself: the paper's ``q_i = Q_{i-1}⁻¹ Q(θ, v) Q_i``.
    ``lengths`` is (k, c); ``keep`` receives, for :func:`_local_channels`, ``w``,
    ``(Mᵀ x̂, Mᵀ ẑ)``, ``(d̂ · w, x̂ · w)`` and the lengths of ``(x̂ - β d̂, A ẑ)``.
    ``y_done``: the Y column ``k d̂`` is in ``pose`` already (written for all bones at once).
    """
    k_fac, cross = lengths
    w, mt, dx, n = keep
    a5 = np.empty((2, 5, m.shape[2]))
    np.einsum("jif,vif->vjf", m, frame[1:], out=mt)
    np.einsum("jif,vjf->vif", m, mt, out=a5[:, :3])  # A x̂, A ẑ
    a5[:, 3:] = a5[:, :2]
    _cross5(a5[1], a5[0], w)
    np.einsum("vif,if->vf", frame[:2], w, out=dx)
    np.subtract(frame[1], (dx[1] / dx[0]) * frame[0], out=a5[0, :3])  # X: x̂ - β d̂
    np.sqrt(np.einsum("vif,vif->vf", a5[:, :3], a5[:, :3]), out=n)
    fac = np.divide(cross, n, out=a5[:, 3])
    np.multiply(a5[:, :3], fac[:, None], out=pose[::2])  # X and Z columns at once
    if not y_done:
        np.multiply(frame[0], k_fac, out=pose[1])


def _local_channels(
    m_k: FloatArray,
    kept: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
    lengths: tuple[FloatArray, FloatArray],
) -> tuple[FloatArray, FloatArray]:
    """Local rotations and pose scales of all line bones at once from what they inherit
    (``M``, (K, 3, 3, F)) and :func:`_pose_step`'s leftovers: ``u ∝ Mᵀ w ∝ M⁻¹ d̂``,
    ``z ∝ Mᵀ ẑ``, ``x = u × z``; scales ``(c / |M x|, k (d̂ · w) / |Mᵀ w|, c |Mᵀ ẑ| / |A ẑ|)``
    (``|M u| = |Mᵀ w| / (d̂ · w)``, ``|M z| = |A ẑ| / |Mᵀ ẑ|``). Returns the rotations
    (K, 3, 3, F), column-major, and the scales (K, 3, F) before any post scale."""
    w, mt, dx, n = kept
    k_fac, cross = lengths
    rot = _scratch("rot", m_k.shape)
    scale = np.empty(w.shape)
    for sl in _bone_blocks(m_k.shape[0], m_k.shape[3]):
        m, u, z = m_k[sl], rot[sl, 1], rot[sl, 2]
        np.einsum("kjif,kif->kjf", m, w[sl], out=u)
        z[:] = mt[sl, 1]
        len_u = np.sqrt(np.einsum("kif,kif->kf", u, u))
        len_z = np.sqrt(np.einsum("kif,kif->kf", z, z))
        u /= len_u[:, None]
        z /= len_z[:, None]
        for i in range(3):
            j, h = (i + 1) % 3, (i + 2) % 3
            np.subtract(u[:, j] * z[:, h], u[:, h] * z[:, j], out=rot[sl, 0, i])
        mx = np.einsum("kjif,kjf->kif", m, rot[sl, 0])
        np.divide(cross[sl], np.sqrt(np.einsum("kif,kif->kf", mx, mx)), out=scale[sl, 0])
        np.multiply(k_fac[sl], dx[sl, 0] / len_u, out=scale[sl, 1])
        np.multiply(cross[sl], len_z / n[sl, 1], out=scale[sl, 2])
    return rot, scale


def _kept_goals(
    m: FloatArray, twist: FloatArray | None, keep: BoolArray, frame: FloatArray
) -> None:
    """Frames ``keep`` keep the rest rotation relative to the parent (θ = 0, then the
    twist): the target frame becomes ``M e_y`` and ``M Ry(Δγ) e_x`` (orthonormalised)."""
    mk = m[:, :, keep]
    d = mk[1] / np.sqrt(np.einsum("if,if->f", mk[1], mk[1]))
    x = mk[0] if twist is None else mk[0] * twist[0, 0, keep] - mk[2] * twist[1, 0, keep]
    frame[0][:, keep], frame[1][:, keep], frame[2][:, keep] = _orthonormal_goal(d, x)


def _orthonormal_goal(d: FloatArray, x: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """``(d, x', x' × d)`` with ``x'`` the unit part of ``x`` orthogonal to unit ``d``."""
    x = x - d * np.einsum("if,if->f", d, x)
    x = x / np.sqrt(np.einsum("if,if->f", x, x))
    return d, x, _cross(x, d)


def _pose_chain(
    rest: RestPose,
    line: BodyLine,
    top: _Top,
    opts: MatchOptions,
    goals: _Goals,
    fill: Callable[[int, FloatArray, FloatArray], None] | None,
    twist: FloatArray | None,
) -> _Chain:
    """Step 6 from the top bone outward: what each bone inherits (``M = P_parent O_i``, one
    product, or :func:`.fk.parent_transform` for partial inheritance) and its pose
    (:func:`_pose_step`); then every local rotation and scale at once
    (:func:`_local_channels`). ``fill(k, M, head)``, if given, writes bone k's goals
    into ``goals`` first (perspective views, partial inheritance).

    This is the one pass that must follow the chain: a stretched parent shears what
    its child inherits (and in a perspective view the ray each bone turns about goes
    through its own head). About seventeen small numpy calls a bone (twenty-one before).
    """
    order, parent_k = _chain_order(line)
    k_count, f_count = line.n_bones, top.head.shape[1]
    # Each bone's M and head offset side by side: both are one product with the parent's pose.
    m_head = _scratch("m_head", (k_count, 4, 3, f_count))
    m_k, head_k = m_head[:, :3], m_head[:, 3]
    pose_k = np.empty((k_count, 3, 3, f_count))
    kept = (
        _scratch("w", (k_count, 3, f_count)),
        _scratch("mt", (k_count, 2, 3, f_count)),
        _scratch("dx", (k_count, 2, f_count)),
        _scratch("n", (k_count, 2, f_count)),
    )
    cross = np.ones((k_count, f_count))
    if fill is None and opts.volume:
        np.divide(1.0, np.sqrt(goals.k), out=cross)
    # Rows (O[:, 0], O[:, 1], O[:, 2], o) of each bone's rest offset: column j of P O is
    # sum_i P[:, i] O[i, j], its head P o (+ the parent's head).
    offs = rest.offsets
    offs_t = np.concatenate([offs[:, :3, :3].transpose(0, 2, 1), offs[:, None, :3, 3]], axis=1)
    offs_t = np.ascontiguousarray(offs_t)
    y_done = fill is None  # goals known up front: every Y column k d̂ at once
    if y_done:
        np.multiply(goals.frame[:, 0], goals.k[:, None], out=pose_k[:, 1])
        all_ok = np.all(goals.ok, axis=1)
    posed: dict[int, tuple[FloatArray, FloatArray]] = {}
    posts: dict[int, FloatArray] = {} if top.post is None else {line.top: top.post}
    for k in order:
        b, pk = line.bones[k], parent_k[k]
        if pk < 0:
            m_k[k], head_k[k] = top.m, top.head
        elif rest.inherit_scale[b] == "FULL" and bool(rest.inherit_rotation[b]):
            flat = pose_k[pk].reshape(3, 3 * f_count)
            np.matmul(offs_t[b], flat, out=m_head[k].reshape(4, 3 * f_count))
            head_k[k] += head_k[pk]
        else:
            m_k[k], head_k[k], _, post = _inherited(rest, b, posed, f_count, False)
            if post is not None:
                posts[k] = post
        if fill is not None:
            fill(k, m_k[k], head_k[k])
            if opts.volume:
                np.divide(1.0, np.sqrt(goals.k[k]), out=cross[k])
        y_k = y_done
        if (not all_ok[k]) if y_done else np.count_nonzero(goals.ok[k]) != f_count:
            _kept_goals(m_k[k], None if twist is None else twist[k], ~goals.ok[k], goals.frame[k])
            y_k = False  # d̂ changed on the kept frames
        keep = (kept[0][k], kept[1][k], kept[2][k], kept[3][k])
        _pose_step(m_k[k], goals.frame[k], (goals.k[k], cross[k]), pose_k[k], keep, y_k)
        posed[b] = (pose_k[k], head_k[k])
    rot_k, scale_k = _local_channels(m_k, kept, (goals.k, cross))
    for k, post in posts.items():
        scale_k[k] /= post
    # The result keeps the heads: a copy, so that it does not hold every M too.
    head_c = np.ascontiguousarray(head_k)
    return _Chain(m_k, rot_k, pose_k, head_c, scale_k, goals.theta, goals.k, goals.degenerate)


# -- steps 3 and 5 bone by bone: perspective views and partial inheritance ----------------


@dataclass(frozen=True, eq=False)
class _PerBone:
    """What :func:`_turn_one_bone` needs besides the bone's ``M`` and head."""

    rest: RestPose
    line: BodyLine
    proj: _Projector
    targets: _Targets
    opts: MatchOptions
    goal_turn: FloatArray | None  # orthographic: (K, 2, 3, F) from _ortho_goals
    signed_seg: FloatArray  # (K, 3, F)


def _axis_and_goal(
    ctx: _PerBone, k: int, head: FloatArray
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None, FloatArray | None]:
    """The rotation axis (5, F), rows (x, y, z, x, y), and the goal and turn directions
    (3, F) of bone k; for a perspective view also the ray ``head - eye`` and the
    projected head minus the eye.

    Orthographic: the view direction and the precomputed goal. Perspective: the ray
    from the eye through the head, and the DLOA segment seen from the head's
    projection, made perpendicular to the ray."""
    proj = ctx.proj
    axis5 = np.empty((5, head.shape[1]))
    if ctx.goal_turn is not None:
        axis5[:] = proj.dir[[0, 1, 2, 0, 1], None]
        return axis5, ctx.goal_turn[k, 0], ctx.goal_turn[k, 1], None, None
    assert proj.eye is not None
    rel = head - proj.eye[:, None]
    axis = _unit_t(rel, out=axis5[:3])
    axis5[3:] = axis5[:2]
    off_head = proj.offset_t(rel)  # projected head - eye
    g5 = np.empty_like(axis5)
    g = np.subtract(off_head, rel, out=g5[:3])
    g += ctx.signed_seg[k]
    g -= axis * _dot_t(axis, g)
    _unit_t(g, out=g)
    g5[3:] = g5[:2]
    return axis5, g, _cross5(axis5, g5, np.empty(rel.shape)), rel, off_head


def _turn_one_bone(ctx: _PerBone, goals: _Goals, k: int, m: FloatArray, head: FloatArray) -> None:
    """Steps 3 and 5 for one bone from what it inherits, written into ``goals``: θ about
    the axis from its current Y axis ``M e_y`` to the goal, ``d̂`` keeping the component
    along the axis, the X goal ``Q(θ, v) M Ry(Δγ) e_x`` (made orthogonal to ``d̂``; the
    pose step needs only the plane it spans with ``d̂``), and the stretch."""
    length0 = float(ctx.rest.lengths[ctx.line.bones[k]])
    axis5, goal, turn, rel, off_head = _axis_and_goal(ctx, k, head)
    axis = axis5[:3]
    ny = m[1] / np.sqrt(_dot_t(m[1], m[1]))
    c1 = _dot_t(axis, ny)
    sin_view = np.sqrt(np.maximum(1.0 - c1 * c1, 0.0))
    tol = ctx.opts.parallel_tolerance
    parallel = sin_view < tol if length0 > 1e-12 else np.ones(c1.shape, dtype=bool)
    bad = parallel | ctx.targets.tiny[k]
    cs = np.einsum("if,cif->cf", ny, np.stack([goal, turn]))
    np.negative(cs[1], out=cs[1])
    r = np.hypot(cs[0], cs[1])
    ok = ~bad & (r > 0)
    if np.count_nonzero(ok) == ok.size:
        cs /= r
    else:
        cs /= np.where(ok, r, 1.0)
        cs[0][~ok], cs[1][~ok] = 1.0, 0.0
    cos_t, sin_t = cs
    frame = goals.frame[k]
    d_hat = np.multiply(c1, axis, out=frame[0])
    d_hat += sin_view * goal
    twist = ctx.targets.twist
    v5 = np.empty_like(axis5)
    if twist is None:
        v5[:3] = m[0]
    else:
        np.subtract(m[0] * twist[k, 0, 0], m[2] * twist[k, 1, 0], out=v5[:3])
    v5[3:] = v5[:2]
    v = v5[:3]
    # Rodrigues: Q(θ, a) v = cos v + sin (a × v) + (1 - cos)(a · v) a.
    x5 = np.empty_like(axis5)
    x_hat = _cross5(axis5, v5, x5[:3])
    x_hat *= sin_t
    x_hat += cos_t * v
    x_hat += ((1.0 - cos_t) * _dot_t(axis, v)) * axis
    x_hat -= d_hat * _dot_t(d_hat, x_hat)
    frame[1] = x_hat
    x5[3:] = x5[:2]
    d5 = np.concatenate([d_hat, d_hat[:2]])
    _cross5(x5, d5, frame[2])
    goals.k[k] = _one_bone_stretch(ctx, k, head, d_hat, sin_view, parallel, (rel, off_head))
    goals.ok[k], goals.degenerate[k] = ok, bad
    np.arctan2(sin_t, cos_t, out=goals.theta[k])


def _one_bone_stretch(
    ctx: _PerBone,
    k: int,
    head: FloatArray,
    d_hat: FloatArray,
    sin_view: FloatArray,
    parallel: BoolArray,
    ray: tuple[FloatArray | None, FloatArray | None],
) -> FloatArray:
    """Step 5 for one bone: ``k = a_i(t) / a_i(0)``, ``a_i(0)`` the projected length of
    the bone rotated onto the line, clamped to the limits; parallel bones keep 1."""
    opts, proj = ctx.opts, ctx.proj
    seg_len = ctx.targets.seg_len[k]
    if not opts.stretch:
        return np.ones(seg_len.shape)
    length0 = float(ctx.rest.lengths[ctx.line.bones[k]])
    rel, off_head = ray
    if rel is None and abs(float(proj.dir @ proj.normal)) > 1.0 - 1e-12:
        a_now = length0 * sin_view
    elif rel is None:
        diff = proj.project_t(head + length0 * d_hat) - proj.project_t(head)
        a_now = np.sqrt(_dot_t(diff, diff))
    else:
        assert off_head is not None
        diff = proj.offset_t(length0 * d_hat + rel) - off_head
        a_now = np.sqrt(_dot_t(diff, diff))
    k_fac = seg_len / np.where(a_now > 0, a_now, 1.0)
    k_fac = np.minimum(np.maximum(k_fac, opts.min_stretch), opts.max_stretch)
    k_fac[parallel] = 1.0
    return np.asarray(k_fac, dtype=np.float64)


# -- bones off the line, and the result --------------------------------------------------


def _compensate_off_line(rest: RestPose, line: BodyLine, chain: _Chain, scales: FloatArray) -> None:
    """Bones hanging off the line follow through the hierarchy; their pose scale
    divides out what they inherit, so each keeps its rest length (a parent's stretch
    is not carried to its children, paper §6). Writes ``scales`` (F, B, 3)."""
    f_count = scales.shape[0]
    posed = {b: (chain.pose[k], chain.head[k]) for k, b in enumerate(line.bones)}
    on_line = set(line.bones)
    for c in range(rest.n_bones):  # parents come first in rig order
        if c in on_line or int(rest.parents[c]) not in posed:
            continue
        full = rest.inherit_scale[c] == "FULL" and bool(rest.inherit_rotation[c])
        mc, head_c, _, post_c = _inherited(rest, c, posed, f_count, full)
        n = np.sqrt(np.einsum("jif,jif->jf", mc, mc))
        if post_c is not None:
            n = n * post_c
        big = n > 1e-12
        scl_c = np.where(big, 1.0 / np.where(big, n, 1.0), 1.0)
        scales[:, c] = scl_c.T
        pose_c = mc * scl_c[:, None, :]
        if post_c is not None:
            pose_c = pose_c * post_c[:, None, :]
        posed[c] = (pose_c, head_c)


def _line_quaternions(rot_k: FloatArray) -> FloatArray:
    """Local rotations (K, 3, 3, F), column-major, as quaternions (4, K, F), sign-continuous
    over frames (element (i, j) of each rotation is ``rot_k[:, j, i]``)."""
    q = _scratch("quat", (4, rot_k.shape[0], rot_k.shape[3]))  # the caller copies it out
    for sl in _bone_blocks(rot_k.shape[0], rot_k.shape[3]):
        q[:, sl] = _quat_from_elements([rot_k[sl, j, i] for i in range(3) for j in range(3)])
    if q.shape[2] > 1:
        dots = np.einsum("ckf,ckf->kf", q[:, :, 1:], q[:, :, :-1])
        if np.count_nonzero(dots < 0):
            q[:, :, 1:] *= np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=1)
    return q


def _result(
    rest: RestPose,
    line: BodyLine,
    opts: MatchOptions,
    targets: _Targets,
    top: _Top,
    chain: _Chain,
) -> MatchResult:
    """Lay the per-bone solve out as (F, B, ...) pose channels."""
    f_count, b_count = chain.head.shape[2], rest.n_bones
    line_idx = np.asarray(line.bones)
    off_line = np.setdiff1d(np.arange(b_count), line_idx)
    # A line running down the rig order (the usual chain) is written through a slice:
    # a strided copy, several times cheaper than an index array's scatter.
    lo = int(line_idx[0])
    on: slice | IntArray = line_idx
    if np.array_equal(line_idx, np.arange(lo, lo + line_idx.shape[0])):
        on = slice(lo, lo + line_idx.shape[0])
    scales = np.empty((f_count, b_count, 3))
    scales[:, on] = chain.scale.transpose(2, 0, 1)
    scales[:, off_line] = 1.0
    if opts.stretch:
        _compensate_off_line(rest, line, chain, scales)
    locations = np.zeros((f_count, b_count, 3))
    if top.location is not None:
        locations[:, line.top_bone] = top.location
    rotations = np.empty((f_count, b_count, 4))
    rotations[:, on] = _line_quaternions(chain.rot).transpose(2, 1, 0)
    rotations[:, off_line] = (1.0, 0.0, 0.0, 0.0)
    stretch = np.ascontiguousarray(chain.stretch.T)
    target = stretch * rest.lengths[line_idx]
    all_lengths = np.broadcast_to(rest.lengths, (f_count, b_count)).copy()
    all_lengths[:, on] = target
    theta = np.ascontiguousarray(chain.theta.T)
    degenerate = np.ascontiguousarray(chain.degenerate.T)
    s = targets.s
    for arr in (rotations, scales, locations, target, all_lengths, stretch, theta, degenerate, s):
        arr.setflags(write=False)
    return MatchResult(
        bone_names=rest.names,
        rotations=rotations,
        scales=scales,
        locations=locations,
        line_bones=line.bones,
        target_lengths=target,
        lengths=all_lengths,
        stretch=stretch,
        theta=theta,
        degenerate=degenerate,
        s_values=s,
        root_placed=top.location is not None,
        _line_pose3=(chain.pose,),
        _line_heads=(chain.head,),
    )


# -- the solve -----------------------------------------------------------------------


def _batched_solve(
    rest: RestPose,
    line: BodyLine,
    proj: _Projector,
    targets: _Targets,
    top: _Top,
    opts: MatchOptions,
) -> _Chain:
    """Steps 3-6 for an orthographic view and fully inheriting line bones: every
    direction, stretch and twist for all bones at once (:func:`_ortho_directions`),
    then the pass along the chain (:func:`_pose_chain`) and θ for all bones."""
    a = proj.dir
    goal_turn = _ortho_goals(targets, line, a)
    pre, post = _view_in_bones(rest, line, top, a, targets.twist)
    lengths = rest.lengths[np.asarray(line.bones)]
    dirs = _ortho_directions(pre, post, lengths, targets.tiny, opts.parallel_tolerance)
    k_fac = _ortho_stretch(dirs, goal_turn, targets.seg_len, lengths, proj, opts)

    theta = np.empty(k_fac.shape)
    goals = _Goals(dirs.frames(a, goal_turn), dirs.ok, dirs.degenerate, k_fac, theta)
    chain = _pose_chain(rest, line, top, opts, goals, None, targets.twist)
    # θ: the turn about v from the inherited Y axis M e_y to the goal.
    for sl in _bone_blocks(*k_fac.shape):
        my = chain.m[sl, 1]
        cos_t = np.einsum("kif,kif->kf", my, goal_turn[sl, 0])
        sin_t = -np.einsum("kif,kif->kf", my, goal_turn[sl, 1])
        good = dirs.ok[sl] & ((cos_t != 0) | (sin_t != 0))
        theta[sl] = np.where(good, np.arctan2(sin_t, cos_t), 0.0)
    return chain


def _fully_inheriting(rest: RestPose, line: BodyLine) -> bool:
    """Whether every line bone below the top inherits rotation and scale in full."""
    return all(
        rest.inherit_scale[b] == "FULL" and bool(rest.inherit_rotation[b])
        for k, b in enumerate(line.bones)
        if k != line.top
    )


def match_body_line(
    rest: RestPose,
    line: BodyLine,
    view: View,
    dloa_points: ArrayLike,
    s_grid: ArrayLike,
    twist: ArrayLike | None = None,
    options: MatchOptions | None = None,
    parent_pose: ArrayLike | None = None,
) -> MatchResult:
    """Pose channels that make ``line`` follow the DLOA in every frame.

    Parameters
    ----------
    rest : RestPose
    line : BodyLine
        From :func:`.body_line.body_line_path` on the same rig.
    view : PlaneView or CameraView
        The view the DLOA was drawn in.
    dloa_points : array_like, shape (F, S, 2)
        The DLOA in 2D drawing coordinates at ``s_grid``, per frame; s = 0 is
        the ``from_bone`` end of the line.
    s_grid : array_like, shape (S,)
        Strictly increasing, covering [0, 1].
    twist : array_like, shape (F, S), optional
        Twist angle γ(s, t) in radians at ``s_grid``.
    options : MatchOptions, optional
    parent_pose : array_like, shape (F, 4, 4), optional
        Armature-space pose matrices (``PoseBone.matrix``) of the top bone's parent
        on each frame, e.g. from :func:`.fk.pose_matrices` of a line solved before
        (a wing whose chain hangs off a posed spine, §7.1). The top bone then
        inherits from this posed parent, as Blender evaluates the pose, and the
        channels make the *evaluated* line follow the DLOA. Default: the parent
        (and every other bone off the line) at rest.

    Returns
    -------
    MatchResult

    Raises
    ------
    MatchError
        On malformed input, a line not from this rig, a line parallel to the view,
        or a ``parent_pose`` for a top bone without parent or of the wrong shape.

    Examples
    --------
    >>> from .rig import make_chain_rest_pose
    >>> from .body_line import body_line_path
    >>> from .view import PlaneView
    >>> rp = make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 0, 2]])   # vertical chain
    >>> line = body_line_path(rp, "bone.000", "bone.001")
    >>> front = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    >>> dloa = np.array([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]])       # horizontal line
    >>> res = match_body_line(rp, line, front, dloa, [0.0, 0.5, 1.0])
    >>> np.round(res.line_pose[0, :, :3, 1], 6).tolist()           # bone Y axes now along +X
    [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]]
    """
    opts = options if options is not None else MatchOptions()
    pts, sg, tw = _check_inputs(dloa_points, s_grid, twist)
    b_count = rest.n_bones
    if any(not 0 <= b < b_count for b in line.bones) or tuple(
        rest.names[b] for b in line.bones
    ) != tuple(line.names):
        raise MatchError(f"match: body line {line.names} does not belong to this rig")
    b = line.top_bone
    parent = _check_parent_pose(rest, b, parent_pose, pts.shape[0])
    targets = _line_targets(rest, line, view, pts, sg, tw)
    proj = _Projector(rest, view, rest.heads[line.top_bone])
    top = _top_bone(
        rest,
        line,
        targets,
        opts,
        rest.inherit_scale[b] == "FULL" and bool(rest.inherit_rotation[b]),
        parent,
    )
    if proj.eye is None and _fully_inheriting(rest, line):
        chain = _batched_solve(rest, line, proj, targets, top, opts)
    else:
        goal_turn = _ortho_goals(targets, line, proj.dir) if proj.eye is None else None
        signed = targets.seg * line.directions.astype(np.float64)[:, None, None]
        ctx = _PerBone(rest, line, proj, targets, opts, goal_turn, signed)
        goals = _Goals.empty(line.n_bones, pts.shape[0])
        fill = partial(_turn_one_bone, ctx, goals)
        chain = _pose_chain(rest, line, top, opts, goals, fill, targets.twist)
    return _result(rest, line, opts, targets, top, chain)
