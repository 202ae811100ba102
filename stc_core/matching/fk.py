"""Forward kinematics that follows Blender's pose evaluation exactly.

Port of Blender's ``BKE_pose_where_is_bone`` without constraints: for each
bone the *parent transform* (``BKE_bone_parent_transform_calc_from_matrices``
in ``blenkernel/intern/armature.cc``) is computed from the parent's pose
matrix, then applied to the bone's channel matrix
(``BKE_bone_parent_transform_apply``)::

    chan       = T(loc) @ R(quat) @ S(scale)         (loc ignored on connected bones)
    pose[:3,:] = rotscale @ chan,  translation = loc_mat @ chan.translation
    pose cols X, Y, Z *= post_scale

``rotscale``/``loc_mat``/``post_scale`` depend on ``use_inherit_rotation`` and
the six ``inherit_scale`` modes exactly as in Blender's source (FULL, FIX_SHEAR,
ALIGNED, AVERAGE, NONE, NONE_LEGACY). Not modelled: constraints, IK, drivers,
B-Bone segments, ``use_local_location = False`` and cyclic root offsets;
constrained rigs are solved against Blender's evaluated pose instead
(:mod:`.evaluated`).

Matrices are numpy arrays acting on column vectors; Blender's ``mat[i]`` is
column ``i`` here (``m[..., :, i]``). Everything is vectorised over frames and
loops over bones only.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..errors import MatchError
from . import quaternion as quat
from .rig import RestPose

_FLT_EPSILON = 1.1920929e-07


@dataclass(frozen=True)
class ParentTransform:
    """Blender's ``BoneParentTransform`` for one bone over F frames.

    Attributes
    ----------
    rotscale : ndarray, shape (F, 4, 4)
        Parent effect on the rotation and scale channels.
    loc : ndarray, shape (F, 4, 4)
        Parent effect on the location channel.
    post_scale : ndarray, shape (F, 3)
        Scale put on the bone's own X, Y, Z axes afterwards (ALIGNED), else 1.
    """

    rotscale: FloatArray
    loc: FloatArray
    post_scale: FloatArray


# -- Blender matrix helpers, vectorised over leading axes ---------------------


def _normalize(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``normalize_v3_v3``: unit vectors and lengths; tiny vectors become zero."""
    d2 = np.sum(v * v, axis=-1)
    ok = d2 > 1e-35
    d = np.sqrt(np.where(ok, d2, 1.0))
    out = np.where(ok[..., None], v / d[..., None], 0.0)
    return out, np.where(ok, d, 0.0)


def _orthogonalize_stable_y(m: FloatArray, normalize: bool) -> FloatArray:
    """``orthogonalize_m4_stable(m, 1, normalize)`` on the 3×3 part of (..., 4, 4) matrices."""
    out = m.copy()
    v1 = m[..., :3, 1]
    v2 = m[..., :3, 0]
    v3 = m[..., :3, 2]
    len_sq_v1 = np.sum(v1 * v1, axis=-1)
    has = len_sq_v1 > 0
    safe = np.where(has, len_sq_v1, 1.0)
    v2 = np.where(has[..., None], v2 - v1 * (np.sum(v2 * v1, axis=-1) / safe)[..., None], v2)
    v3 = np.where(has[..., None], v3 - v1 * (np.sum(v3 * v1, axis=-1) / safe)[..., None], v3)
    if normalize:
        v1 = np.where(has[..., None], v1 / np.sqrt(safe)[..., None], v1)

    norm_v2, length_v2 = _normalize(v2)
    norm_v3, length_v3 = _normalize(v3)
    cos_angle = np.sum(norm_v2 * norm_v3, axis=-1)
    abs_cos = np.abs(cos_angle)
    fix = (abs_cos > 1e-4) & (abs_cos < 1.0 - _FLT_EPSILON)
    if np.any(fix):
        angle = np.arccos(np.clip(cos_angle, -1.0, 1.0))
        target = angle + (np.pi / 2 - angle) / 2
        n2 = norm_v2 - norm_v3 * cos_angle[..., None]
        n2_len = np.linalg.norm(n2, axis=-1)
        n2 = n2 * (np.sin(target) / np.where(n2_len > 0, n2_len, 1.0))[..., None]
        n2 = n2 + norm_v3 * np.cos(target)[..., None]
        tmp = np.cross(n2, norm_v3)
        n3, _ = _normalize(np.cross(tmp, n2))
        if not normalize:
            fac = np.sqrt(np.sin(angle))
            v2 = np.where(fix[..., None], n2 * (length_v2 * fac)[..., None], v2)
            v3 = np.where(fix[..., None], n3 * (length_v3 * fac)[..., None], v3)
        norm_v2 = np.where(fix[..., None], n2, norm_v2)
        norm_v3 = np.where(fix[..., None], n3, norm_v3)
    if normalize:
        v2, v3 = norm_v2, norm_v3
    out[..., :3, 0] = v2
    out[..., :3, 1] = v1
    out[..., :3, 2] = v3
    return out


def _normalize_axes(m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``normalize_m4_ex``: unit X, Y, Z columns and their former lengths (..., 3)."""
    out = m.copy()
    cols, lengths = _normalize(np.swapaxes(m[..., :3, :3], -1, -2))
    out[..., :3, :3] = np.swapaxes(cols, -1, -2)
    return out, lengths


def _axis_lengths(m: FloatArray) -> FloatArray:
    """``mat4_to_size``: lengths of the X, Y, Z columns, shape (..., 3)."""
    return np.asarray(np.linalg.norm(m[..., :3, :3], axis=-2), dtype=np.float64)


def _volume_scale(m: FloatArray) -> FloatArray:
    """``mat4_to_volume_scale``: determinant of the 3×3 part."""
    return np.asarray(np.linalg.det(m[..., :3, :3]), dtype=np.float64)


def _size_fix_shear(m: FloatArray) -> FloatArray:
    """``mat4_to_size_fix_shear``: axis lengths corrected so their product is the volume."""
    size = _axis_lengths(m)
    volume = np.prod(size, axis=-1)
    nz = volume != 0.0
    fac = np.cbrt(np.abs(_volume_scale(m) / np.where(nz, volume, 1.0)))
    return np.asarray(np.where(nz[..., None], size * fac[..., None], size), dtype=np.float64)


def _rescale_axes(m: FloatArray, scale: FloatArray) -> FloatArray:
    """``rescale_m4``: multiply the X, Y, Z columns by ``scale`` (..., 3)."""
    out = m.copy()
    out[..., :3, :3] = m[..., :3, :3] * scale[..., None, :]
    return out


# -- the parent transform ------------------------------------------------------


def parent_transform(
    rest: RestPose, bone: int, parent_pose: FloatArray | None, frames: int
) -> ParentTransform:
    """Blender's parent transform of ``bone`` given its parent's pose matrices.

    Parameters
    ----------
    rest : RestPose
    bone : int
        Bone index.
    parent_pose : ndarray, shape (F, 4, 4), or None
        The parent's armature-space pose matrices; ignored (may be None) for roots.
    frames : int
        F, used for root bones.

    Returns
    -------
    ParentTransform
    """
    p = int(rest.parents[bone])
    offs = rest.offsets[bone]
    ones = np.ones((frames, 3))
    if p < 0 or parent_pose is None:
        m = np.broadcast_to(offs, (frames, 4, 4)).copy()
        return ParentTransform(m, m, ones)

    mode = rest.inherit_scale[bone]
    use_rotation = bool(rest.inherit_rotation[bone])
    full = use_rotation and mode == "FULL"
    post = ones
    if full:
        rotscale = parent_pose @ offs
        return ParentTransform(rotscale, rotscale, post)

    if use_rotation:
        tmat = parent_pose.copy()
        if mode in ("NONE", "AVERAGE"):
            tmat = _orthogonalize_stable_y(tmat, normalize=True)
        elif mode == "ALIGNED":
            tmat, post = _normalize_axes(_orthogonalize_stable_y(tmat, normalize=False))
        elif mode == "NONE_LEGACY":
            tmat, _ = _normalize_axes(tmat)
        # FIX_SHEAR keeps scale and shear here and fixes the shear below.
    else:
        tmat = np.broadcast_to(rest.matrices[p], (frames, 4, 4)).copy()
        if mode == "FULL":
            tmat = _rescale_axes(tmat, _axis_lengths(parent_pose))
        elif mode == "FIX_SHEAR":
            tmat = _rescale_axes(tmat, _size_fix_shear(parent_pose))
        elif mode == "ALIGNED":
            post = _size_fix_shear(parent_pose)
        # NONE, AVERAGE, NONE_LEGACY: keep unscaled.
    if mode == "AVERAGE":
        fac = np.cbrt(np.abs(_volume_scale(parent_pose)))
        tmat[:, :3, :3] *= fac[:, None, None]
    rotscale = tmat @ offs
    if mode == "FIX_SHEAR":
        rotscale = _orthogonalize_stable_y(rotscale, normalize=False)
    # HINGE / no-scale options do not change where the bone's location goes.
    loc = parent_pose @ offs
    return ParentTransform(rotscale, loc, post)


def apply_parent_transform(bpt: ParentTransform, chan: FloatArray) -> FloatArray:
    """``BKE_bone_parent_transform_apply``: pose matrices from channel matrices (F, 4, 4)."""
    out = bpt.rotscale @ chan
    out[:, :3, 3] = (bpt.loc[:, :3, :3] @ chan[:, :3, 3:4])[:, :, 0] + bpt.loc[:, :3, 3]
    if not np.all(bpt.post_scale == 1.0):
        out = _rescale_axes(out, bpt.post_scale)
    return out


def channel_matrices(
    rotations: FloatArray, scales: FloatArray, locations: FloatArray | None, connected: bool
) -> FloatArray:
    """``BKE_pchan_to_mat4``: ``T(loc) R(quat) S(scale)``, shape (F, 4, 4).

    Quaternions are normalised first; connected bones ignore their location.
    """
    f = rotations.shape[0]
    chan = np.zeros((f, 4, 4))
    chan[:, :3, :3] = quat.to_matrix(rotations) * scales[:, None, :]
    chan[:, 3, 3] = 1.0
    if locations is not None and not connected:
        chan[:, :3, 3] = locations
    return chan


def _frames_array(values: ArrayLike | None, name: str, shape: tuple[int, ...]) -> FloatArray:
    try:
        arr = np.asarray(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"pose: {name}: not numbers ({exc})") from None
    if arr.shape != shape:
        raise MatchError(f"pose: {name}: expected shape {shape}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise MatchError(f"pose: {name}: non-finite value")
    return arr


def pose_matrices(
    rest: RestPose,
    rotations: ArrayLike,
    scales: ArrayLike | None = None,
    locations: ArrayLike | None = None,
) -> FloatArray:
    """Armature-space pose matrices (``PoseBone.matrix``) of every bone and frame.

    Parameters
    ----------
    rest : RestPose
    rotations : array_like, shape (F, B, 4)
        ``PoseBone.rotation_quaternion`` (w, x, y, z) per frame and bone.
    scales : array_like, shape (F, B, 3), optional
        ``PoseBone.scale``; ones when omitted.
    locations : array_like, shape (F, B, 3), optional
        ``PoseBone.location``; zeros when omitted.

    Returns
    -------
    ndarray, shape (F, B, 4, 4)

    Examples
    --------
    >>> from .rig import make_chain_rest_pose
    >>> rp = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 2, 0]])
    >>> q = np.zeros((1, 2, 4)); q[..., 0] = 1
    >>> q[0, 0] = quat.from_axis_angle([0, 0, 1], np.pi / 2)   # bend the root 90° about Z
    >>> heads, tails = pose_heads_tails(rp, pose_matrices(rp, q))
    >>> np.round(tails[0, 1], 9).tolist()
    [-2.0, 0.0, 0.0]
    """
    b = rest.n_bones
    rot_in = np.asarray(rotations, dtype=np.float64)
    if rot_in.ndim != 3:
        raise MatchError(f"pose: rotations: expected shape (F, {b}, 4), got {rot_in.shape}")
    f = rot_in.shape[0]
    rot = _frames_array(rot_in, "rotations", (f, b, 4))
    scl = np.ones((f, b, 3)) if scales is None else _frames_array(scales, "scales", (f, b, 3))
    loc = None if locations is None else _frames_array(locations, "locations", (f, b, 3))
    # Channel matrices of every bone and frame at once (as channel_matrices does per
    # bone); only the hierarchy below is sequential.
    chan = np.zeros((f, b, 4, 4))
    chan[..., :3, :3] = quat.to_matrix(rot) * scl[..., None, :]
    chan[..., 3, 3] = 1.0
    if loc is not None:
        movable = ~np.asarray(rest.connected, dtype=bool)
        trans = chan[..., :3, 3]  # a view
        trans[:, movable] = loc[:, movable]
    # Roots and fully inheriting bones: Blender's FULL parent transform applied to the
    # channel is one 4×4 product, (parent @ offset) @ chan.
    offsets = rest.offsets
    out = np.empty((f, b, 4, 4))
    for i in range(b):
        p = int(rest.parents[i])
        if p < 0:
            np.matmul(offsets[i], chan[:, i], out=out[:, i])
        elif rest.inherit_scale[i] == "FULL" and bool(rest.inherit_rotation[i]):
            rotscale = (out[:, p].reshape(-1, 4) @ offsets[i]).reshape(f, 4, 4)
            np.matmul(rotscale, chan[:, i], out=out[:, i])
        else:
            bpt = parent_transform(rest, i, out[:, p], f)
            out[:, i] = apply_parent_transform(bpt, chan[:, i])
    return out


def pose_heads_tails(rest: RestPose, pose: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Pose heads and tails (``PoseBone.head``/``tail``), each shape (F, B, 3).

    ``tail = pose @ (0, rest_length, 0, 1)``, as Blender computes ``pose_tail``.
    """
    m = np.asarray(pose, dtype=np.float64)
    heads = m[..., :3, 3]
    tails = heads + m[..., :3, 1] * rest.lengths[:, None]
    return np.asarray(heads, dtype=np.float64), np.asarray(tails, dtype=np.float64)


def to_world(rest: RestPose, points: ArrayLike) -> FloatArray:
    """Armature-space points (..., 3) to world space with the object's ``matrix_world``."""
    p = np.asarray(points, dtype=np.float64)
    w = rest.world
    return np.asarray(p @ w[:3, :3].T + w[:3, 3], dtype=np.float64)
