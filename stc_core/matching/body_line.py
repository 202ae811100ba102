"""The body line: the chain of bones a DLOA drives (paper §6, "body line" β ⊆ Ω).

A body line is the path between two bones in the bone tree. It may go up from
``from_bone`` to a common ancestor and back down to ``to_bone`` (tail tip ->
hips -> head). Path order starts at ``from_bone``: the DLOA parameter s = 0 is
the from_bone end, s = 1 the to_bone end.

Each bone has a direction along the path: +1 when the path runs from its head
to its tail, -1 when it runs tail -> head (bones on the way *up* to the common
ancestor). The common ancestor (the *top* bone, closest to the root) is
included; when both neighbouring path bones hang from it, its direction is
chosen by which of its ends each one attaches to (the nearer one).

Bone k covers the DLOA interval ``[s[k], s[k+1]]``, with ``s`` the cumulative
*projected* rest length of the path bones (offsets between disconnected bones
take no DLOA length), normalised to [0, 1]. Projection is onto the plane
through the top bone's rest head facing the view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .._typing import FloatArray, IntArray
from ..errors import MatchError
from .fk import to_world
from .rig import RestPose
from .view import View


@dataclass(frozen=True, eq=False)
class BodyLine:
    """An ordered path of bones through the bone tree.

    Attributes
    ----------
    bones : tuple of int
        Rig bone indices in path order, ``from_bone`` first.
    names : tuple of str
        Their names.
    directions : ndarray of int, shape (K,)
        +1 where the path runs head -> tail, -1 where it runs tail -> head.
    top : int
        Position in :attr:`bones` of the bone closest to the root.
    """

    bones: tuple[int, ...]
    names: tuple[str, ...]
    directions: IntArray
    top: int

    @property
    def n_bones(self) -> int:
        """Number of bones K on the line."""
        return len(self.bones)

    @property
    def top_bone(self) -> int:
        """Rig index of the top-most bone."""
        return self.bones[self.top]

    def head_s_index(self, k: int) -> int:
        """Index into :meth:`s_values` of bone k's head (its pivot)."""
        return k if self.directions[k] > 0 else k + 1

    def tail_s_index(self, k: int) -> int:
        """Index into :meth:`s_values` of bone k's tail."""
        return k + 1 if self.directions[k] > 0 else k

    def joints(self, rest: RestPose) -> FloatArray:
        """Rest start/end point of each bone in path order, armature space, shape (K, 2, 3)."""
        idx = np.asarray(self.bones)
        heads = rest.heads[idx]
        tails = rest.tails[idx]
        fwd = (self.directions > 0)[:, None]
        start = np.where(fwd, heads, tails)
        end = np.where(fwd, tails, heads)
        return np.stack([start, end], axis=1)

    def plane_point(self, rest: RestPose) -> FloatArray:
        """World position of the top bone's rest head: the matching plane goes through it."""
        return to_world(rest, rest.heads[self.top_bone])

    def projected_lengths(self, rest: RestPose, view: View) -> FloatArray:
        """Rest length of each bone projected onto the matching plane (world units), (K,)."""
        ends = to_world(rest, self.joints(rest))
        on_plane = view.unproject_to_plane(view.project(ends), self.plane_point(rest))
        return np.asarray(
            np.linalg.norm(on_plane[:, 1] - on_plane[:, 0], axis=-1), dtype=np.float64
        )

    def s_values(self, rest: RestPose, view: View) -> FloatArray:
        """DLOA parameter of each path joint, shape (K+1,): bone k spans ``[s[k], s[k+1]]``.

        Raises
        ------
        MatchError
            If the whole line projects to (almost) a point: it is parallel to the view.
        """
        a = self.projected_lengths(rest, view)
        total = float(a.sum())
        scale = float(rest.lengths[np.asarray(self.bones)].sum())
        if not total > 1e-9 * max(scale, 1e-12):
            raise MatchError(
                f"body line {self.names[0]} -> {self.names[-1]}: projects to a point "
                "(parallel to the view or zero length)"
            )
        s = np.concatenate([[0.0], np.cumsum(a) / total])
        s[-1] = 1.0
        return s


def body_line_path(rest: RestPose, from_bone: str, to_bone: str) -> BodyLine:
    """The path from ``from_bone`` to ``to_bone`` through the bone tree.

    Raises
    ------
    MatchError
        If a bone is unknown or the two bones are in different bone trees.

    Examples
    --------
    >>> from .rig import rest_pose_from_bones
    >>> rp = rest_pose_from_bones(
    ...     ["hips", "tail", "spine", "head"], [-1, 0, 0, 2],
    ...     [[0, 0, 1], [0, 0, 1], [0, 0, 1.5], [0, 0, 2]],
    ...     [[0, 0, 1.5], [0, -1, 1], [0, 0, 2], [0, 0, 2.5]])
    >>> line = body_line_path(rp, "tail", "head")
    >>> line.names, line.directions.tolist(), line.names[line.top]
    (('tail', 'hips', 'spine', 'head'), [-1, 1, 1, 1], 'hips')
    """
    a = rest.index(from_bone)
    b = rest.index(to_bone)
    up_a = rest.ancestors(a)
    up_b = rest.ancestors(b)
    common = set(up_b)
    lca = next((x for x in up_a if x in common), None)
    if lca is None:
        raise MatchError(
            f"body line: bones '{from_bone}' and '{to_bone}' are not connected in the bone tree"
        )
    up = list(up_a[: up_a.index(lca)])
    down = list(reversed(up_b[: up_b.index(lca)]))
    if not up:
        top_dir = 1
    elif not down:
        top_dir = -1
    else:
        h, t = rest.heads[lca], rest.tails[lca]
        from_att = rest.heads[up[-1]]
        to_att = rest.heads[down[0]]
        plus = np.linalg.norm(from_att - h) + np.linalg.norm(to_att - t)
        minus = np.linalg.norm(from_att - t) + np.linalg.norm(to_att - h)
        top_dir = 1 if plus <= minus else -1
    bones = (*up, lca, *down)
    dirs = np.array([-1] * len(up) + [top_dir] + [1] * len(down), dtype=np.int64)
    dirs.setflags(write=False)
    return BodyLine(
        bones=tuple(int(x) for x in bones),
        names=tuple(rest.names[x] for x in bones),
        directions=dirs,
        top=len(up),
    )
