"""Today's matcher (before the batched rewrite), kept only as a test reference.

A verbatim copy of ``stc_core/matching/matcher.py::match_body_line`` as of commit
6e416c9 (one pass along the chain, vectorised over frames), renamed
``_reference_match``. ``tests/core/test_matching_batched.py`` compares the batched
matcher with it live, and ``bench/bench_matching.py`` times it in the same run.
Not part of the package.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching import quaternion as quat
from space_time_sketch.stc_core.matching.body_line import BodyLine
from space_time_sketch.stc_core.matching.fk import parent_transform
from space_time_sketch.stc_core.matching.matcher import MatchOptions, MatchResult
from space_time_sketch.stc_core.matching.rig import RestPose
from space_time_sketch.stc_core.matching.view import View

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
    n = np.sqrt(_dot(v, v))
    return v / np.where(n > 0, n, 1.0)[..., None], n


def _unit_t(v: FloatArray, out: FloatArray | None = None) -> FloatArray:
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


# -- the solve -----------------------------------------------------------------------


def _reference_match(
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
    bones = line.bones
    line_idx = np.asarray(bones)

    s = line.s_values(rest, view)
    x2d = _sample(pts, sg, s)
    gamma = None if tw is None else _sample(tw[:, :, None], sg, s)[:, :, 0]
    plane_world = line.plane_point(rest)
    z_world = view.unproject_to_plane(x2d, plane_world)
    winv = np.linalg.inv(rest.world)
    if np.array_equal(winv[:3, :3], np.eye(3)):  # the usual unrotated, unscaled object
        z = z_world + winv[:3, 3]
    else:
        z = z_world @ winv[:3, :3].T + winv[:3, 3]
    proj = _Projector(rest, view, rest.heads[line.top_bone])

    # Per-bone quantities bone-major and component-major, (K, 3, F): the loop reads
    # one bone at a time, each component a contiguous row.
    z_k = np.ascontiguousarray(z.transpose(1, 2, 0))
    seg_k = z_k[1:] - z_k[:-1]
    seg_len_k = np.sqrt(np.einsum("kif,kif->kf", seg_k, seg_k))
    line_scale = float(seg_len_k.sum(axis=0).max())
    seg_tiny_k = seg_len_k <= 1e-9 * max(line_scale, 1e-12)
    signs = line.directions.astype(np.float64)
    # Orthographic: the rotation axis is constant, so each bone's target direction
    # (perpendicular to the axis) and its 90° turn are computed for all bones at once,
    # stored together so one product gives both components.
    ortho = proj.eye is None
    a_const = proj.dir
    a_col = a_const[:, None]
    goal_turn: FloatArray | None = None
    simple_ortho = False
    if ortho:
        goal_turn = np.empty((k_count, 2, 3, f_count))
        goal_all = np.multiply(seg_k, signs[:, None, None], out=goal_turn[:, 0])
        goal_all -= np.matmul(a_const, goal_all)[:, None, :] * a_col
        goal_all /= np.maximum(np.sqrt(np.einsum("kif,kif->kf", goal_all, goal_all)), 1e-300)[
            :, None, :
        ]
        ax, ay, az = a_const
        # a × g as one product with a constant matrix.
        a_cross = np.array([[0.0, -az, ay], [az, 0.0, -ax], [-ay, ax, 0.0]])
        np.matmul(a_cross, goal_all, out=goal_turn[:, 1])
        simple_ortho = abs(float(a_const @ proj.normal)) > 1.0 - 1e-12

    # Twist per bone: Δγ = γ(s of its tail) - γ(s of its parent's tail) (top: γ(s of its tail)),
    # as the (K, 2, 2, F) rotations of (x, z) about the bone's own Y.
    twist_rot: FloatArray | None = None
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
        twist_rot = np.empty((k_count, 2, 2, f_count))
        np.cos(d_gamma.T, out=twist_rot[:, 0, 0])
        np.sin(d_gamma.T, out=twist_rot[:, 1, 0])
        np.negative(twist_rot[:, 1, 0], out=twist_rot[:, 0, 1])
        twist_rot[:, 1, 1] = twist_rot[:, 0, 0]

    # Outputs of the loop, filled in place: local rotation and pose columns
    # (column-major), heads, cos/sin θ, stretch, pose scale, degenerate flags.
    rot_k = np.empty((k_count, 3, 3, f_count))
    pose_k = np.empty((k_count, 3, 3, f_count))
    head_k = np.empty((k_count, 3, f_count))
    cs_k = np.empty((k_count, 2, f_count))
    stretch_k = np.empty((k_count, f_count))
    scale_k = np.empty((k_count, 3, f_count))
    bad_k = np.empty((k_count, f_count), dtype=bool)
    locations = np.zeros((f_count, b_count, 3))
    posed: dict[int, tuple[FloatArray, FloatArray]] = {}  # bone -> (pose cols, head)
    root_placed = False
    tol = opts.parallel_tolerance
    lo, hi = opts.min_stretch, opts.max_stretch
    full = [
        rest.inherit_scale[b] == "FULL" and bool(rest.inherit_rotation[b]) for b in range(b_count)
    ]
    # Work buffers reused by every bone. Vectors that enter a cross product are kept
    # in (5, F) rows (x, y, z, x, y) so a × b is two products of row slices.
    frame5 = np.empty((3, 5, f_count))  # rows nx, ny, nz of the Gram-Schmidt frame N
    frame = frame5[:, :3]
    u5 = np.empty((5, f_count))
    x5 = np.empty((5, f_count))
    tmp = np.empty((2, 3, f_count))
    u_raw = np.empty((3, f_count))
    rx = np.empty((3, f_count))
    xz = np.empty((2, 3, f_count))
    pxz = np.empty((2, 3, f_count))
    use_hypot = tol <= 1e-150  # otherwise |perp(y)| >= ~tol, far from underflow
    axis5 = np.empty((5, f_count))  # perspective: per-bone axis and (goal, turn)
    gt5 = np.empty((2, 5, f_count))
    signed_seg = seg_k * signs[:, None, None] if not ortho else seg_k
    parents = rest.parents.tolist()
    offs_rot_t = np.ascontiguousarray(rest.offsets[:, :3, :3].transpose(0, 2, 1))
    offs_loc = np.ascontiguousarray(rest.offsets[:, :3, 3])
    lengths0 = rest.lengths.tolist()

    def cross5(a5: FloatArray, b5: FloatArray, out: FloatArray) -> None:
        np.multiply(a5[1:4], b5[2:5], out=tmp[0])
        np.multiply(a5[2:5], b5[1:4], out=tmp[1])
        np.subtract(tmp[0], tmp[1], out=out)

    order = [top, *range(top + 1, k_count), *range(top - 1, -1, -1)]
    for k in order:
        b = bones[k]
        p = parents[b]
        if full[b] and p in posed:
            # Inline of _inherited's usual case: column k of P @ O is sum_j P[:, j] O[j, k].
            flat = posed[p][0].reshape(3, 3 * f_count)
            m = np.matmul(offs_rot_t[b], flat).reshape(3, 3, f_count)
            head = np.matmul(offs_loc[b], flat).reshape(3, f_count)
            head += posed[p][1]
            loc_m3, post = m, None
        else:
            m, head, loc_m3, post = _inherited(rest, b, posed, f_count, full[b])
        if k == top and opts.place_root and not rest.connected[b]:
            loc_f = _frames_major(loc_m3)
            loc = _solve3(loc_f, (z_k[line.head_s_index(k)] - head).T)
            head = head + np.einsum("fij,fj->if", loc_f, loc)
            locations[:, b] = loc
            root_placed = True

        # The bone's current frame N (rows nx, ny, nz): Gram-Schmidt of the inherited
        # matrix M with Y first, so that M = N^T U with U triangular (order y, x, z).
        mx, my, mz = m[0], m[1], m[2]
        len_y = np.sqrt(_dot_t(my, my))
        ny = np.divide(my, len_y, out=frame5[1, :3])
        frame5[1, 3:] = frame5[1, :2]
        xy = _dot_t(mx, ny)
        xp = mx - xy * ny
        len_x = np.sqrt(_dot_t(xp, xp))
        np.divide(xp, len_x, out=frame5[0, :3])  # nx
        frame5[0, 3:] = frame5[0, :2]
        cross5(frame5[0], frame5[1], frame5[2, :3])

        if ortho:
            axis = a_col
            a_loc = np.matmul(a_const, frame)
            assert goal_turn is not None
            gt = goal_turn[k]
            goal = gt[0]
        else:
            # The ray from the eye through the head: its direction is the axis; the
            # goal is the DLOA segment seen from the head's projection, made
            # perpendicular to the ray.
            assert proj.eye is not None
            rel = head - proj.eye[:, None]
            axis = _unit_t(rel, out=axis5[:3])
            axis5[3:] = axis5[:2]
            a_loc = np.einsum("rif,if->rf", frame, axis)
            off_head = proj.offset_t(rel)  # projected head - eye
            g = off_head - rel
            g += signed_seg[k]
            g -= axis * _dot_t(axis, g)
            goal = _unit_t(g, out=gt5[0, :3])
            gt5[0, 3:] = gt5[0, :2]
            cross5(axis5, gt5[0], gt5[1, :3])
            gt = gt5[:, :3]
        c1 = a_loc[1]  # axis · y
        sin_view = np.sqrt(np.maximum(1.0 - c1 * c1, 0.0))
        length0 = lengths0[b]
        parallel = sin_view < tol if length0 > 1e-12 else np.ones(f_count, dtype=bool)
        bad_dir = np.logical_or(parallel, seg_tiny_k[k], out=bad_k[k])
        # cos θ, sin θ (times |perp(y)|): the current direction in the plane
        # perpendicular to the axis, in the (goal, axis × goal) frame.
        cusu = np.einsum("if,cif->cf", ny, gt)
        np.negative(cusu[1], out=cusu[1])  # su = -(y · turn), signed zero included
        r = np.hypot(*cusu) if use_hypot else np.sqrt(np.einsum("cf,cf->f", cusu, cusu))
        cs = cs_k[k]
        # Rotated direction: same component along the axis, perpendicular part on goal.
        if not np.count_nonzero(bad_dir) and np.count_nonzero(r) == f_count:
            np.divide(cusu, r, out=cs)
            d_hat = c1 * axis
            d_hat += sin_view * goal
        else:
            ok = ~bad_dir & (r > 0)
            np.divide(cusu, np.where(ok, r, 1.0), out=cs)
            cs[0][~ok] = 1.0
            cs[1][~ok] = 0.0
            d_hat = np.where(ok, c1 * axis + sin_view * goal, ny)
        cos_t, sin_t = cs[0], cs[1]

        # Local rotation R = (x_b, u, z_b). u ∝ M^-1 d_hat puts the posed Y axis exactly
        # along d_hat even when M is sheared or non-uniformly scaled (inherited
        # stretch); M^-1 = U^-1 N, solved by back substitution.
        have = np.einsum("rif,if->rf", frame, d_hat)
        zc = np.einsum("rif,if->rf", frame, mz)
        uz = np.divide(have[2], zc[2], out=u_raw[2])
        ux = np.divide(have[0] - zc[0] * uz, len_x, out=u_raw[0])
        np.divide(have[1] - xy * ux - zc[1] * uz, len_y, out=u_raw[1])
        u_norm = np.sqrt(_dot_t(u_raw, u_raw))
        rot = rot_k[k]
        u = np.divide(u_raw, u_norm, out=u5[:3])
        u5[3:] = u5[:2]
        rot[1] = u
        # X axis: the paper's q = Q_{i-1}^-1 Q(θ, v) Q_i, a rotation by θ about the
        # axis seen in N, applied to e_x (Rodrigues), then made orthogonal to u.
        ax_l, az_l = a_loc[0], a_loc[2]
        one_c = 1.0 - cos_t
        np.add(cos_t, ax_l * ax_l * one_c, out=rx[0])
        np.add(az_l * sin_t, ax_l * c1 * one_c, out=rx[1])
        np.subtract(ax_l * az_l * one_c, c1 * sin_t, out=rx[2])
        x_b = np.subtract(rx, u * _dot_t(u, rx), out=x5[:3])
        x_b /= np.sqrt(_dot_t(x_b, x_b))
        x5[3:] = x5[:2]
        xz[0] = x_b
        cross5(x5, u5, xz[1])
        if twist_rot is not None:
            np.einsum("abf,bif->aif", twist_rot[k], xz, out=rot[::2])
        else:
            rot[::2] = xz

        if opts.stretch:
            if ortho and simple_ortho:
                a_now = length0 * sin_view
            elif ortho:
                diff = proj.project_t(head + length0 * d_hat) - proj.project_t(head)
                a_now = np.sqrt(_dot_t(diff, diff))
            else:
                rel_tail = length0 * d_hat
                rel_tail += rel
                diff = proj.offset_t(rel_tail) - off_head
                a_now = np.sqrt(_dot_t(diff, diff))
            if np.count_nonzero(a_now) == f_count:  # a_now >= 0
                k_fac = seg_len_k[k] / a_now
            else:
                k_fac = seg_len_k[k] / np.where(a_now > 0, a_now, 1.0)
            k_fac = np.minimum(np.maximum(k_fac, lo, out=k_fac), hi, out=k_fac)
            if np.count_nonzero(parallel):
                k_fac[parallel] = 1.0
        else:
            k_fac = np.ones(f_count)
        stretch_k[k] = k_fac
        cross = 1.0 / np.sqrt(k_fac) if opts.volume else np.ones(f_count)

        # Pose column j = (M R e_j) * scale_j * post_j must have length (cross, k, cross);
        # M u = d_hat / |u_raw| by construction.
        pose = pose_k[k]
        np.einsum("jif,jf->if", m, rot[0], out=pxz[0])
        np.einsum("jif,jf->if", m, rot[2], out=pxz[1])
        fxz = cross / np.sqrt(np.einsum("bif,bif->bf", pxz, pxz))
        np.multiply(pxz, fxz[:, None], out=pose[::2])
        np.multiply(d_hat, k_fac, out=pose[1])
        scl = scale_k[k]
        scl[::2] = fxz
        np.multiply(k_fac, u_norm, out=scl[1])
        if post is not None:
            scl /= post
        head_k[k] = head
        posed[b] = (pose, head_k[k])

    off_line = np.setdiff1d(np.arange(b_count), line_idx)
    scales = np.empty((f_count, b_count, 3))
    scales[:, line_idx] = scale_k.transpose(2, 0, 1)
    scales[:, off_line] = 1.0
    # Bones hanging off the line follow through the hierarchy; their pose scale
    # divides out what they inherit so every one keeps its rest length (a parent's
    # stretch is not carried to its children). Parents come first in rig order.
    if opts.stretch:
        on_line = set(bones)
        for c in range(b_count):
            if c in on_line or int(rest.parents[c]) not in posed:
                continue
            mc, head_c, _, post_c = _inherited(rest, c, posed, f_count, full[c])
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

    stretch = np.ascontiguousarray(stretch_k.T)
    target = stretch * rest.lengths[line_idx]
    all_lengths = np.broadcast_to(rest.lengths, (f_count, b_count)).copy()
    all_lengths[:, line_idx] = target
    theta_out = np.ascontiguousarray(np.arctan2(cs_k[:, 1], cs_k[:, 0]).T)
    degenerate = np.ascontiguousarray(bad_k.T)
    # Element (i, j) of each local rotation is rot_k[:, j, i]: quaternions (4, K, F),
    # sign-continuous over frames.
    line_q = _quat_from_elements([rot_k[:, j, i] for i in range(3) for j in range(3)])
    if f_count > 1:
        dots = np.einsum("ckf,ckf->kf", line_q[:, :, 1:], line_q[:, :, :-1])
        if np.count_nonzero(dots < 0):
            line_q[:, :, 1:] *= np.cumprod(np.where(dots < 0, -1.0, 1.0), axis=1)
    rotations = np.empty((f_count, b_count, 4))
    rotations[:, line_idx] = line_q.transpose(2, 1, 0)
    rotations[:, off_line] = (1.0, 0.0, 0.0, 0.0)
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
        _line_pose3=(pose_k,),
        _line_heads=(head_k,),
    )
