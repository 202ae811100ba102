"""The rest pose of an armature as plain arrays (what matching needs from a rig).

A :class:`RestPose` mirrors the Blender data the solver reads: per bone its
name, parent, ``head_local``/``tail_local``, ``matrix_local``, ``use_connect``,
``inherit_scale`` and ``use_inherit_rotation``, plus the object's
``matrix_world``. Everything is in armature space except ``world``. Bones are
ordered so that every parent comes before its children (Blender's
``armature.bones`` order satisfies this).

:func:`rest_pose_from_bones` builds one from heads, tails and rolls the way
Blender's edit mode does (``vec_roll_to_mat3``), and :func:`make_chain_rest_pose`
builds a simple chain through joint points; both are for tests and examples.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from .._typing import BoolArray, FloatArray, IntArray
from ..errors import MatchError

INHERIT_SCALE_MODES: tuple[str, ...] = (
    "FULL",
    "FIX_SHEAR",
    "ALIGNED",
    "AVERAGE",
    "NONE",
    "NONE_LEGACY",
)

# Blender stores rest matrices in float32: allow that much disagreement between
# matrix_local and head/tail before calling the rig inconsistent.
_CONSISTENCY_TOL = 1e-4


def _readonly(a: NDArray[np.generic]) -> NDArray[np.generic]:
    a.setflags(write=False)
    return a


def _float_array(values: ArrayLike, field: str, shape: tuple[int, ...]) -> FloatArray:
    try:
        arr = np.array(values, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise MatchError(f"rest pose: {field}: not numbers ({exc})") from None
    if arr.shape != shape:
        raise MatchError(f"rest pose: {field}: expected shape {shape}, got {arr.shape}")
    return arr


@dataclass(frozen=True, eq=False)
class RestPose:
    """Validated rest pose of an armature.

    Parameters
    ----------
    names : tuple of str
        B unique bone names, every parent before its children.
    parents : array_like of int, shape (B,)
        Parent index of each bone, -1 for roots.
    heads, tails : array_like, shape (B, 3)
        ``Bone.head_local`` / ``Bone.tail_local`` (armature space).
    matrices : array_like, shape (B, 4, 4)
        ``Bone.matrix_local``: rotation columns X, Y, Z of the bone, translation = head.
    connected : array_like of bool, shape (B,)
        ``Bone.use_connect``.
    inherit_scale : tuple of str
        ``Bone.inherit_scale`` per bone, one of :data:`INHERIT_SCALE_MODES`.
    inherit_rotation : array_like of bool, shape (B,)
        ``Bone.use_inherit_rotation``.
    world : array_like, shape (4, 4)
        The armature object's ``matrix_world``.

    Raises
    ------
    MatchError
        On wrong shapes, non-finite values, a parent after its child, an unknown
        inherit_scale mode or a matrix that disagrees with the head/tail. The
        message names the bone.

    Examples
    --------
    >>> rp = make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 0, 3]])
    >>> rp.names, rp.lengths.tolist(), rp.index("bone.001")
    (('bone.000', 'bone.001'), [1.0, 2.0], 1)
    """

    names: tuple[str, ...]
    parents: IntArray
    heads: FloatArray
    tails: FloatArray
    matrices: FloatArray
    connected: BoolArray
    inherit_scale: tuple[str, ...]
    inherit_rotation: BoolArray
    world: FloatArray

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        n = len(names)
        if n == 0:
            raise MatchError("rest pose: has no bones")
        seen: dict[str, int] = {}
        for i, name in enumerate(names):
            if name in seen:
                raise MatchError(f"rest pose: bone '{name}': name used twice ({seen[name]}, {i})")
            seen[name] = i

        try:
            parents_f = np.array(self.parents, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise MatchError(f"rest pose: parents: not integers ({exc})") from None
        if parents_f.shape != (n,):
            raise MatchError(f"rest pose: parents: expected {n} values, got {parents_f.shape}")
        if not np.all(np.isfinite(parents_f)) or np.any(parents_f != np.round(parents_f)):
            raise MatchError("rest pose: parents: not integers")
        parents = parents_f.astype(np.int64)
        for i in range(n):
            p = int(parents[i])
            if p < -1 or p >= i:
                what = "is not a bone" if (p < -1 or p >= n) else "comes after its child"
                raise MatchError(f"rest pose: bone '{names[i]}': parent index {p} {what}")

        heads = _float_array(self.heads, "heads", (n, 3))
        tails = _float_array(self.tails, "tails", (n, 3))
        mats = _float_array(self.matrices, "matrices", (n, 4, 4))
        world = _float_array(self.world, "world", (4, 4))
        for field, arr in (("head", heads), ("tail", tails), ("matrix_local", mats)):
            bad = np.flatnonzero(~np.isfinite(arr.reshape(n, -1)).all(axis=1))
            if bad.size:
                raise MatchError(f"rest pose: bone '{names[int(bad[0])]}': {field} not finite")
        if not np.all(np.isfinite(world)):
            raise MatchError("rest pose: world matrix not finite")
        if abs(np.linalg.det(world[:3, :3])) < 1e-12:
            raise MatchError("rest pose: world matrix is singular")

        connected = np.array(self.connected, dtype=bool).reshape(-1)
        inherit_rot = np.array(self.inherit_rotation, dtype=bool).reshape(-1)
        if connected.shape != (n,):
            raise MatchError(f"rest pose: connected: expected {n} values, got {connected.shape}")
        if inherit_rot.shape != (n,):
            raise MatchError(
                f"rest pose: inherit_rotation: expected {n} values, got {inherit_rot.shape}"
            )
        modes = tuple(str(m) for m in self.inherit_scale)
        if len(modes) != n:
            raise MatchError(f"rest pose: inherit_scale: expected {n} values, got {len(modes)}")
        for i, m in enumerate(modes):
            if m not in INHERIT_SCALE_MODES:
                raise MatchError(
                    f"rest pose: bone '{names[i]}': unknown inherit_scale '{m}' "
                    f"(expected one of {', '.join(INHERIT_SCALE_MODES)})"
                )
        for i in range(n):
            if connected[i] and parents[i] < 0:
                raise MatchError(f"rest pose: bone '{names[i]}': connected but has no parent")

        # matrix_local must be a rigid transform whose translation is the head and
        # whose Y axis points at the tail; catch transposed or mixed-up inputs.
        scale = max(1.0, float(np.abs(heads).max()), float(np.abs(tails).max()))
        rot = mats[:, :3, :3]
        ortho_err = np.abs(np.swapaxes(rot, 1, 2) @ rot - np.eye(3)).reshape(n, -1).max(axis=1)
        bottom_err = np.abs(mats[:, 3, :] - np.array([0.0, 0.0, 0.0, 1.0])).max(axis=1)
        head_err = np.abs(mats[:, :3, 3] - heads).max(axis=1) / scale
        length = np.linalg.norm(tails - heads, axis=1)
        y_dir = (tails - heads) / np.where(length > 0, length, 1.0)[:, None]
        y_err = np.where(length > 1e-6 * scale, np.abs(rot[:, :, 1] - y_dir).max(axis=1), 0.0)
        for err, what in (
            (bottom_err, "matrix_local is not affine (last row must be 0 0 0 1)"),
            (ortho_err, "matrix_local rotation is not orthonormal"),
            (head_err, "matrix_local translation is not the head"),
            (y_err, "matrix_local Y axis does not point from head to tail"),
        ):
            bad = np.flatnonzero(err > _CONSISTENCY_TOL)
            if bad.size:
                i = int(bad[0])
                raise MatchError(f"rest pose: bone '{names[i]}': {what} (error {err[i]:.3g})")

        object.__setattr__(self, "names", names)
        object.__setattr__(self, "parents", _readonly(parents))
        object.__setattr__(self, "heads", _readonly(heads))
        object.__setattr__(self, "tails", _readonly(tails))
        object.__setattr__(self, "matrices", _readonly(mats))
        object.__setattr__(self, "connected", _readonly(connected))
        object.__setattr__(self, "inherit_scale", modes)
        object.__setattr__(self, "inherit_rotation", _readonly(inherit_rot))
        object.__setattr__(self, "world", _readonly(world))

    # -- lookups ----------------------------------------------------------
    @property
    def n_bones(self) -> int:
        """Number of bones B."""
        return len(self.names)

    def __len__(self) -> int:
        return len(self.names)

    @cached_property
    def _index(self) -> dict[str, int]:
        return {name: i for i, name in enumerate(self.names)}

    def index(self, name: str) -> int:
        """Index of the bone called ``name``.

        Raises
        ------
        MatchError
            If there is no such bone.
        """
        try:
            return self._index[name]
        except KeyError:
            raise MatchError(f"rig has no bone '{name}'") from None

    @cached_property
    def lengths(self) -> FloatArray:
        """Rest length of each bone, shape (B,) (``Bone.length``)."""
        return np.asarray(_readonly(np.linalg.norm(self.tails - self.heads, axis=1)))

    @cached_property
    def children(self) -> tuple[tuple[int, ...], ...]:
        """Child indices of each bone."""
        kids: list[list[int]] = [[] for _ in self.names]
        for i, p in enumerate(self.parents.tolist()):
            if p >= 0:
                kids[p].append(i)
        return tuple(tuple(k) for k in kids)

    @cached_property
    def offsets(self) -> FloatArray:
        """``parent.matrix_local^-1 @ matrix_local`` (root: ``matrix_local``), shape (B, 4, 4).

        This is Blender's ``BKE_bone_offset_matrix_get`` (bone_mat with the head
        relative to the parent's tail plus the parent's length along Y).
        """
        out = self.matrices.copy()
        has = self.parents >= 0
        # A true inverse, not the transpose: Blender stores rest matrices in
        # float32, so deep bones' rotations are orthonormal only to ~1e-5.
        out[has] = np.linalg.inv(self.matrices[self.parents[has]]) @ self.matrices[has]
        return np.asarray(_readonly(out))

    def ancestors(self, i: int) -> tuple[int, ...]:
        """Indices from bone ``i`` up to its root, ``i`` first."""
        out = [i]
        while self.parents[out[-1]] >= 0:
            out.append(int(self.parents[out[-1]]))
        return tuple(out)

    @classmethod
    def chain(cls, joints: ArrayLike, **kwargs: object) -> RestPose:
        """Shortcut for :func:`make_chain_rest_pose`."""
        return make_chain_rest_pose(joints, **kwargs)  # type: ignore[arg-type]


# -- builders (tests, examples) ---------------------------------------------


def vec_roll_to_mat3(direction: ArrayLike, roll: float) -> FloatArray:
    """Bone rest rotation from a Y direction and a roll, as Blender's edit mode computes it.

    Port of ``vec_roll_to_mat3_normalized`` (Blender ``armature.cc``): the
    shortest rotation taking +Y to ``direction`` followed by ``roll`` radians
    about it.

    Examples
    --------
    >>> np.round(vec_roll_to_mat3([0, 0, 1], 0.0), 6).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]]
    """
    d = np.asarray(direction, dtype=np.float64).reshape(3)
    n = float(np.linalg.norm(d))
    if n == 0.0:
        return np.eye(3)
    x, y, z = d / n
    safe, critical = 6.1e-3, 2.5e-4
    theta = 1.0 + y
    theta_alt = x * x + z * z
    b = np.eye(3)
    if theta > safe or theta_alt > critical * critical:
        if theta <= safe:
            theta = theta_alt * 0.5 + theta_alt * theta_alt * 0.125
        # Columns X, Y, Z (Blender stores bMatrix[column][row]).
        b = np.array(
            [
                [1 - x * x / theta, x, -x * z / theta],
                [-x, y, -z],
                [-x * z / theta, z, 1 - z * z / theta],
            ]
        )
    else:
        b = np.diag([-1.0, -1.0, 1.0])
    axis = np.array([x, y, z])
    c, s = np.cos(roll), np.sin(roll)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    r = np.eye(3) * c + s * k + (1 - c) * np.outer(axis, axis)
    return np.asarray(r @ b, dtype=np.float64)


def rest_pose_from_bones(
    names: Sequence[str],
    parents: ArrayLike,
    heads: ArrayLike,
    tails: ArrayLike,
    rolls: ArrayLike | None = None,
    connected: ArrayLike | None = None,
    inherit_scale: Sequence[str] | str = "FULL",
    inherit_rotation: ArrayLike | None = None,
    world: ArrayLike | None = None,
) -> RestPose:
    """Build a :class:`RestPose` from edit-bone data (heads, tails, rolls).

    ``connected`` defaults to "head equals the parent's tail" per bone.

    Examples
    --------
    >>> rp = rest_pose_from_bones(["a", "b"], [-1, 0], [[0, 0, 0], [1, 0, 0]],
    ...                           [[0, 1, 0], [1, 2, 0]])
    >>> rp.connected.tolist(), rp.offsets[1][:3, 3].tolist()
    ([False, False], [1.0, 0.0, 0.0])
    """
    names_t = tuple(names)
    n = len(names_t)
    h = _float_array(heads, "heads", (n, 3))
    t = _float_array(tails, "tails", (n, 3))
    r = np.zeros(n) if rolls is None else _float_array(rolls, "rolls", (n,))
    par = np.asarray(parents, dtype=np.int64).reshape(-1)
    if par.shape != (n,):
        raise MatchError(f"rest pose: parents: expected {n} values, got {par.shape}")
    mats = np.tile(np.eye(4), (n, 1, 1))
    for i in range(n):
        mats[i, :3, :3] = vec_roll_to_mat3(t[i] - h[i], float(r[i]))
        mats[i, :3, 3] = h[i]
    if connected is None:
        conn = np.array(
            [par[i] >= 0 and bool(np.allclose(h[i], t[par[i]])) for i in range(n)], dtype=bool
        )
    else:
        conn = np.asarray(connected, dtype=bool)
    modes = (inherit_scale,) * n if isinstance(inherit_scale, str) else tuple(inherit_scale)
    inh = np.ones(n, dtype=bool) if inherit_rotation is None else np.asarray(inherit_rotation)
    return RestPose(
        names=names_t,
        parents=par,
        heads=h,
        tails=t,
        matrices=mats,
        connected=conn,
        inherit_scale=modes,
        inherit_rotation=inh,
        world=np.eye(4) if world is None else np.asarray(world, dtype=np.float64),
    )


def make_chain_rest_pose(
    joints: ArrayLike,
    rolls: ArrayLike | None = None,
    prefix: str = "bone",
    inherit_scale: Sequence[str] | str = "FULL",
    inherit_rotation: ArrayLike | None = None,
    world: ArrayLike | None = None,
) -> RestPose:
    """A connected chain of N bones through N+1 joint points, named ``prefix.000``...

    Examples
    --------
    >>> rp = make_chain_rest_pose([[0, 0, 0], [1, 0, 0], [1, 1, 0]])
    >>> rp.parents.tolist(), rp.connected.tolist()
    ([-1, 0], [False, True])
    """
    pts = np.asarray(joints, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or pts.shape[0] < 2:
        raise MatchError(f"chain: joints must be an (N+1)×3 array, got shape {pts.shape}")
    n = pts.shape[0] - 1
    names = [f"{prefix}.{i:03d}" for i in range(n)]
    parents = np.arange(n, dtype=np.int64) - 1
    conn = parents >= 0
    return rest_pose_from_bones(
        names,
        parents,
        pts[:-1],
        pts[1:],
        rolls=rolls,
        connected=conn,
        inherit_scale=inherit_scale,
        inherit_rotation=inherit_rotation,
        world=world,
    )
