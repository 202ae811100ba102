"""Pose a body line so that its projection follows a DLOA every frame (paper §6).

Closed form, vectorised over frames, one pass along the chain. Every frame
starts from the rest pose (no drift). For the body line (see
:mod:`.body_line`) and the DLOA sampled in 2D at ``s_grid``:

1. The DLOA is cast onto the plane through the top bone's rest head facing the
   view, giving ``z(s, t)``; ``z_k`` are the points at the path joints' ``s_k``.
2. The top bone's head is moved onto the line (``z`` at its head's s) through
   its pose location, unless it is connected to its parent (then it stays
   where the hierarchy puts it and only directions are matched).
3. Bones are matched from the top bone outward in both directions. For a bone
   with head ``h`` (after its parents are posed), ``θ`` is the signed angle,
   about the viewing ray through ``h``, from the bone's current direction to
   the DLOA segment ``±(z_{k+1} - z_k)`` (the sign follows the bone's
   direction along the path). For an orthographic view this is the angle
   between ``P x_{i+1} - P x_i`` and ``z_{i+1} - z_i`` on the plane; for a
   perspective camera rotating about the ray through the head makes the
   *image* direction of the bone match exactly. The bone's world orientation
   is pre-multiplied by ``Q(θ, v)``; its local rotation is
   ``q_i = Q_{i-1}^{-1} Q(θ, v) Q_i``. When the inherited matrix M is sheared
   or non-uniformly scaled (a stretched parent), the local Y axis is solved as
   ``M^-1 d`` so the posed direction stays exact, and the local X axis is that
   rotation's X made orthogonal to it.
4. Twist: ``Δγ_i = γ(σ_i) - γ(σ_parent)`` is applied about the bone's own
   local Y axis, ``σ_i`` being the s of the bone's tail (the top bone gets
   ``γ(σ_top)``): every bone's accumulated twist equals γ at its tail. Twist
   turns about the stroke's direction (increasing s), so for bones the path
   runs tail -> head the local angle is ``-Δγ_i``; a constant γ turns the
   whole line rigidly about itself.
5. Length: ``l_i(t) = a_i(t) l_i(0) / a_i(0)``, ``a_i(t) = |z_{i+1} - z_i|``
   and ``a_i(0)`` the projected length of the bone after it has been rotated
   onto the line (for an orthographic view without twist this is its rest
   projected length). The stretch ``k = l_i(t)/l_i(0)`` is clamped to
   ``[min_stretch, max_stretch]``.
6. Scale: pose-bone scale is chosen so that, after Blender evaluates the pose
   (inherited scale per ``inherit_scale``), each line bone's Y axis has length
   exactly ``k`` (tail at ``k l_i(0)``), X and Z ``1/sqrt(k)`` with volume
   preservation (Blender's Stretch To convention) or 1 without. Scale a bone
   inherits from a stretched parent is divided out; bones hanging off the line
   (and their descendants) get the inverse of what they inherit, so a parent's
   length is not carried to its children (paper §6) and every bone keeps the
   length :attr:`MatchResult.lengths` reports.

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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import quaternion as quat
from .body_line import BodyLine
from .errors import MatchError
from .fk import parent_transform
from .rig import RestPose
from .view import View

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]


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
    _line_pose3: tuple[FloatArray, ...] = field(repr=False, default=())
    _line_heads: tuple[FloatArray, ...] = field(repr=False, default=())

    @cached_property
    def line_pose(self) -> FloatArray:
        """Armature-space pose matrices of the line bones, shape (F, K, 4, 4), as Blender
        will evaluate them (assembled on first access)."""
        f = self.rotations.shape[0]
        out = np.zeros((f, len(self.line_bones), 4, 4))
        if self._line_pose3:
            out[..., :3, :3] = np.stack(self._line_pose3, axis=1)
            out[..., :3, 3] = np.stack(self._line_heads, axis=1)
        out[..., 3, 3] = 1.0
        out.setflags(write=False)
        return out


# -- input checks ----------------------------------------------------------------


def _check_inputs(
    dloa_points: ArrayLike, s_grid: ArrayLike, twist: ArrayLike | None
) -> tuple[FloatArray, FloatArray, FloatArray | None]:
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


def _sample(values: FloatArray, s_grid: FloatArray, s: FloatArray) -> FloatArray:
    """Linear interpolation of (F, S, D) samples at parameters s (N,) -> (F, N, D)."""
    idx = np.clip(np.searchsorted(s_grid, s, side="right") - 1, 0, s_grid.shape[0] - 2)
    w = (s - s_grid[idx]) / (s_grid[idx + 1] - s_grid[idx])
    w = w[None, :, None]
    return np.asarray(values[:, idx] * (1.0 - w) + values[:, idx + 1] * w, dtype=np.float64)


# -- small vectorised linear algebra -------------------------------------------------


def _dot(a: FloatArray, b: FloatArray) -> FloatArray:
    return np.asarray(np.einsum("...i,...i->...", a, b), dtype=np.float64)


_CROSS_A = np.array([1, 2, 0])
_CROSS_B = np.array([2, 0, 1])


def _cross(a: FloatArray, b: FloatArray) -> FloatArray:
    """Cross product of (F, 3) arrays (numpy's np.cross is several times slower here)."""
    return np.asarray(
        a[:, _CROSS_A] * b[:, _CROSS_B] - a[:, _CROSS_B] * b[:, _CROSS_A], dtype=np.float64
    )


def _unit(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    n = np.sqrt(_dot(v, v))
    return v / np.where(n > 0, n, 1.0)[..., None], n


def _solve3(m: FloatArray, v: FloatArray) -> FloatArray:
    """Solve m x = v for (F, 3, 3) and (F, 3) by Cramer's rule (m is well conditioned here)."""
    c0, c1, c2 = m[:, :, 0], m[:, :, 1], m[:, :, 2]
    det = _dot(c0, np.cross(c1, c2))
    det = np.where(np.abs(det) > 1e-300, det, 1e-300)
    x0 = _dot(v, np.cross(c1, c2))
    x1 = _dot(c0, np.cross(v, c2))
    x2 = _dot(c0, np.cross(c1, v))
    return np.stack([x0, x1, x2], axis=-1) / det[:, None]


class _Projector:
    """Projection P onto the matching plane and viewing rays, in armature space."""

    def __init__(self, rest: RestPose, view: View, plane_point: FloatArray) -> None:
        w3 = rest.world[:3, :3]
        winv = np.linalg.inv(rest.world)
        fwd = np.asarray(view.forward, dtype=np.float64)
        self.normal = _unit(w3.T @ fwd)[0]  # plane normals transform with W^T
        self.p0 = plane_point
        eye = view.eye
        self.eye: FloatArray | None = None
        self.dir: FloatArray = _unit(np.linalg.solve(w3, fwd))[0]
        if eye is not None:
            self.eye = winv[:3, :3] @ np.asarray(eye, dtype=np.float64) + winv[:3, 3]

    def project(self, x: FloatArray) -> FloatArray:
        n = self.normal
        if self.eye is None:
            return np.asarray(
                x - self.dir * (_dot(x - self.p0, n) / float(self.dir @ n))[..., None],
                dtype=np.float64,
            )
        rel = x - self.eye
        den = _dot(rel, n)
        den = np.where(np.abs(den) > 1e-12, den, 1e-12)
        return np.asarray(
            self.eye + rel * (float((self.p0 - self.eye) @ n) / den)[..., None], dtype=np.float64
        )


def _inherited(
    rest: RestPose, bone: int, posed: dict[int, tuple[FloatArray, FloatArray]], frames: int
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray | None]:
    """What a bone inherits before its own channels: (rotscale 3×3, head, loc 3×3, post).

    Parents not posed yet are at rest. The common case (full inheritance) is done
    with one matrix product; other modes go through :func:`.fk.parent_transform`.
    """
    p = int(rest.parents[bone])
    offs = rest.offsets[bone]
    if p < 0:
        m = np.broadcast_to(offs[:3, :3], (frames, 3, 3))
        head = np.broadcast_to(offs[:3, 3], (frames, 3))
        return m, head.copy(), m, None
    if p in posed:
        p3, p_head = posed[p]
    else:
        p3 = np.broadcast_to(rest.matrices[p][:3, :3], (frames, 3, 3))
        p_head = np.broadcast_to(rest.matrices[p][:3, 3], (frames, 3))
    if rest.inherit_scale[bone] == "FULL" and rest.inherit_rotation[bone]:
        flat = np.ascontiguousarray(p3).reshape(-1, 3)
        m = (flat @ offs[:3, :3]).reshape(frames, 3, 3)
        head = (flat @ offs[:3, 3]).reshape(frames, 3) + p_head
        return m, head, m, None
    parent = np.zeros((frames, 4, 4))
    parent[:, :3, :3] = p3
    parent[:, :3, 3] = p_head
    parent[:, 3, 3] = 1.0
    bpt = parent_transform(rest, bone, parent, frames)
    post = None if np.all(bpt.post_scale == 1.0) else bpt.post_scale
    return (
        bpt.rotscale[:, :3, :3],
        bpt.loc[:, :3, 3].copy(),
        bpt.loc[:, :3, :3],
        post,
    )


# -- the solve -----------------------------------------------------------------------


def match_body_line(
    rest: RestPose,
    line: BodyLine,
    view: View,
    dloa_points: ArrayLike,
    s_grid: ArrayLike,
    twist: ArrayLike | None = None,
    options: MatchOptions | None = None,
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

    Returns
    -------
    MatchResult

    Raises
    ------
    MatchError
        On malformed input, a line not from this rig, or a line parallel to the view.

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
    f_count = pts.shape[0]
    k_count = line.n_bones
    top = line.top

    s = line.s_values(rest, view)
    x2d = _sample(pts, sg, s)
    gamma = None if tw is None else _sample(tw[:, :, None], sg, s)[:, :, 0]
    plane_world = line.plane_point(rest)
    z_world = view.unproject_to_plane(x2d, plane_world)
    winv = np.linalg.inv(rest.world)
    z = z_world @ winv[:3, :3].T + winv[:3, 3]
    proj = _Projector(rest, view, rest.heads[line.top_bone])

    # Per-bone quantities in bone-major layout (K, F, ...): the loop reads one bone
    # at a time, contiguously.
    z_k = np.ascontiguousarray(z.transpose(1, 0, 2))
    seg_k = z_k[1:] - z_k[:-1]
    seg_len_k = np.sqrt(np.einsum("kfi,kfi->kf", seg_k, seg_k))
    line_scale = float(seg_len_k.sum(axis=0).max())
    seg_tiny_k = seg_len_k <= 1e-9 * max(line_scale, 1e-12)
    signs = line.directions.astype(np.float64)
    # Orthographic: the rotation axis is constant, so each bone's target direction
    # (perpendicular to the axis) and its 90° turn are computed for all bones at once.
    ortho = proj.eye is None
    if ortho:
        a_const = proj.dir
        goal_all = seg_k * signs[:, None, None]
        goal_all -= (goal_all @ a_const)[..., None] * a_const
        goal_all /= np.maximum(np.sqrt(np.einsum("kfi,kfi->kf", goal_all, goal_all)), 1e-300)[
            ..., None
        ]
        ax, ay, az = a_const
        # a × g as a matrix product: g @ [a]×^T.
        turn_all = goal_all @ np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]]).T
        simple_ortho = abs(float(a_const @ proj.normal)) > 1.0 - 1e-12

    # Twist per bone: Δγ = γ(s of its tail) - γ(s of its parent's tail) (top: γ(s of its tail)).
    cos_g: FloatArray | None = None
    sin_g: FloatArray | None = None
    if gamma is not None:
        tails_s = np.array([line.tail_s_index(k) for k in range(k_count)])
        parent_k = np.array([k - 1 if k > top else k + 1 for k in range(k_count)])
        parent_k[top] = top
        # About the stroke's direction: bones the path runs tail -> head turn the
        # other way about their own +Y.
        d_gamma = signs * (
            gamma[:, tails_s]
            - np.where(np.arange(k_count) == top, 0.0, gamma[:, tails_s[parent_k]])
        )
        cos_g = np.ascontiguousarray(np.cos(d_gamma).T)  # (K, F)
        sin_g = np.ascontiguousarray(np.sin(d_gamma).T)

    scales = np.ones((f_count, b_count, 3))
    locations = np.zeros((f_count, b_count, 3))
    out_rot: list[FloatArray] = [np.empty(0)] * k_count  # per line bone (9, F)
    out_pose: list[FloatArray] = [np.empty(0)] * k_count
    out_head: list[FloatArray] = [np.empty(0)] * k_count
    out_k: list[FloatArray] = [np.empty(0)] * k_count
    out_theta: list[FloatArray] = [np.empty(0)] * k_count
    out_bad: list[NDArray[np.bool_]] = [np.empty(0, dtype=bool)] * k_count
    posed: dict[int, tuple[FloatArray, FloatArray]] = {}  # bone -> (3×3 pose, head)
    on_line = set(line.bones)
    root_placed = False
    tol = opts.parallel_tolerance
    ones = np.ones(f_count)

    order = [top, *range(top + 1, k_count), *range(top - 1, -1, -1)]
    for k in order:
        b = line.bones[k]
        m, head, loc_m3, post = _inherited(rest, b, posed, f_count)
        if k == top and opts.place_root and not rest.connected[b]:
            loc = _solve3(loc_m3, z_k[line.head_s_index(k)] - head)
            head = head + np.einsum("fij,fj->fi", loc_m3, loc)
            locations[:, b] = loc
            root_placed = True

        # The bone's current frame N (rows nx, ny, nz): Gram-Schmidt of the inherited
        # matrix M with Y first, so that M = N^T U with U triangular (order y, x, z).
        mx, my, mz = m[:, :, 0], m[:, :, 1], m[:, :, 2]
        len_y = np.sqrt(_dot(my, my))
        ny = my / len_y[:, None]
        xy = _dot(mx, ny)
        xp = mx - xy[:, None] * ny
        len_x = np.sqrt(_dot(xp, xp))
        nx = xp / len_x[:, None]
        frame = np.stack([nx, ny, _cross(nx, ny)], axis=1)

        if ortho:
            axis: FloatArray = a_const[None, :]
            a_loc = frame @ a_const
            goal = goal_all[k]
            turn = turn_all[k]
        else:
            axis = _unit(head - proj.eye)[0]  # type: ignore[operator]
            a_loc = np.einsum("fij,fj->fi", frame, axis)
            g = proj.project(head) + signs[k] * seg_k[k] - head
            g = g - axis * _dot(axis, g)[:, None]
            goal = _unit(g)[0]
            turn = _cross(axis, goal)
        c1 = a_loc[:, 1]  # axis · y
        sin_view = np.sqrt(np.maximum(1.0 - c1 * c1, 0.0))
        length0 = float(rest.lengths[b])
        parallel = sin_view < tol if length0 > 1e-12 else np.ones(f_count, dtype=bool)
        bad_dir = parallel | seg_tiny_k[k]
        # cos θ, sin θ (times |perp(y)|): the current direction in the plane
        # perpendicular to the axis, in the (goal, axis × goal) frame.
        cu = _dot(ny, goal)
        su = -_dot(ny, turn)
        r = np.hypot(cu, su)
        ok = ~bad_dir & (r > 0)
        r_safe = np.where(ok, r, 1.0)
        cos_t = np.where(ok, cu / r_safe, 1.0)
        sin_t = np.where(ok, su / r_safe, 0.0)
        # Rotated direction: same component along the axis, perpendicular part on goal.
        d_hat = np.where(ok[:, None], c1[:, None] * axis + sin_view[:, None] * goal, ny)

        # Local rotation R = (x_b, u, z_b). u ∝ M^-1 d_hat puts the posed Y axis exactly
        # along d_hat even when M is sheared or non-uniformly scaled (inherited
        # stretch); M^-1 = U^-1 N, solved by back substitution.
        have = np.einsum("fij,fj->fi", frame, d_hat)
        zc = np.einsum("fij,fj->fi", frame, mz)
        uz = have[:, 2] / zc[:, 2]
        ux = (have[:, 0] - zc[:, 0] * uz) / len_x
        uy = (have[:, 1] - xy * ux - zc[:, 1] * uz) / len_y
        u_raw = np.stack([ux, uy, uz], axis=-1)
        u_norm = np.sqrt(_dot(u_raw, u_raw))
        u = u_raw / u_norm[:, None]
        # X axis: the paper's q = Q_{i-1}^-1 Q(θ, v) Q_i, a rotation by θ about the
        # axis seen in N, applied to e_x, then made orthogonal to u.
        ax, az = a_loc[:, 0], a_loc[:, 2]
        one_c = 1.0 - cos_t
        rx = np.stack(
            [cos_t + ax * ax * one_c, az * sin_t + ax * c1 * one_c, ax * az * one_c - c1 * sin_t],
            axis=-1,
        )
        x_b = rx - u * _dot(u, rx)[:, None]
        x_b /= np.sqrt(_dot(x_b, x_b))[:, None]
        z_b = _cross(x_b, u)
        if cos_g is not None and sin_g is not None:
            cg, sg_ = cos_g[k][:, None], sin_g[k][:, None]
            x_b, z_b = cg * x_b - sg_ * z_b, sg_ * x_b + cg * z_b

        if opts.stretch:
            if ortho and simple_ortho:
                a_now = length0 * sin_view
            else:
                a_now = np.linalg.norm(
                    proj.project(head + length0 * d_hat) - proj.project(head), axis=-1
                )
            k_fac = seg_len_k[k] / np.where(a_now > 0, a_now, 1.0)
            k_fac = np.where(parallel, 1.0, np.clip(k_fac, opts.min_stretch, opts.max_stretch))
        else:
            k_fac = ones
        cross = 1.0 / np.sqrt(k_fac) if opts.volume else ones

        # Pose column j = (M R e_j) * scale_j * post_j must have length (cross, k, cross);
        # M u = d_hat / |u_raw| by construction.
        px = np.einsum("fij,fj->fi", m, x_b)
        pz = np.einsum("fij,fj->fi", m, z_b)
        len_px = np.sqrt(_dot(px, px))
        len_pz = np.sqrt(_dot(pz, pz))
        fx, fz = cross / len_px, cross / len_pz
        pose3 = np.stack([px * fx[:, None], d_hat * k_fac[:, None], pz * fz[:, None]], axis=-1)
        scl = np.stack([fx, k_fac * u_norm, fz], axis=-1)
        if post is not None:
            scl /= post
        scales[:, b] = scl
        posed[b] = (pose3, head)
        # Rotation matrix elements as 9 rows (row 3i+j = element (i, j)).
        out_rot[k] = np.stack([v[:, i] for i in range(3) for v in (x_b, u, z_b)])
        out_pose[k], out_head[k] = pose3, head
        out_k[k] = k_fac
        out_theta[k] = np.arctan2(sin_t, cos_t)
        out_bad[k] = bad_dir

    # Bones hanging off the line follow through the hierarchy; their pose scale
    # divides out what they inherit so every one keeps its rest length (a parent's
    # stretch is not carried to its children). Parents come first in rig order.
    if opts.stretch:
        for c in range(b_count):
            if c in on_line or int(rest.parents[c]) not in posed:
                continue
            mc, head_c, _, post_c = _inherited(rest, c, posed, f_count)
            n = np.sqrt(np.einsum("fij,fij->fj", mc, mc))
            if post_c is not None:
                n = n * post_c
            scl_c = np.where(n > 1e-12, 1.0 / np.where(n > 1e-12, n, 1.0), 1.0)
            scales[:, c] = scl_c
            pose_c = mc * scl_c[:, None, :]
            if post_c is not None:
                pose_c = pose_c * post_c[:, None, :]
            posed[c] = (pose_c, head_c)

    stretch = np.stack(out_k, axis=1)
    target = stretch * rest.lengths[np.asarray(line.bones)]
    all_lengths = np.broadcast_to(rest.lengths, (f_count, b_count)).copy()
    all_lengths[:, np.asarray(line.bones)] = target
    theta_out = np.stack(out_theta, axis=1)
    degenerate = np.stack(out_bad, axis=1)
    line_q = quat.from_matrix_elements(np.concatenate(out_rot, axis=1))
    line_q = quat.make_continuous(line_q.reshape(k_count, f_count, 4), axis=1)
    rotations = quat.identity((f_count, b_count))
    rotations[:, np.asarray(line.bones)] = line_q.transpose(1, 0, 2)
    frozen = (rotations, scales, locations, target, all_lengths, stretch, theta_out, degenerate)
    for arr in frozen:
        arr.setflags(write=False)
    s.setflags(write=False)
    return MatchResult(
        bone_names=rest.names,
        rotations=rotations,
        scales=scales,
        locations=locations,
        line_bones=line.bones,
        target_lengths=target,
        lengths=all_lengths,
        stretch=stretch,
        theta=theta_out,
        degenerate=degenerate,
        s_values=s,
        root_placed=root_placed,
        _line_pose3=tuple(out_pose),
        _line_heads=tuple(out_head),
    )
