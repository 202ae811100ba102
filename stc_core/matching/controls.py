"""Body lines named by the controls an animator sees, resolved to the bones that deform.

On a generated rig (Rigify) the animator keys *controls*; the deformation bones
(``DEF-``) follow through mechanism bones (``ORG-``, ``MCH-``) and constraints.
The paper's body line β (§6) is what renders, so it is the chain of
deformation bones; the keys go to the controls that drive it.

This module reads a :class:`RigGraph` (plain arrays: parents, deform and
visibility flags, constraints with their bone targets and influence) and
resolves a control pick to a :class:`ControlLine`:

* the *controls* are the visible, non-deforming bones on the bone-tree path
  between the two picked controls (``spine_fk.*`` hang off ``MCH-`` bones, so
  the path goes through mechanism bones and is not a parent chain); a control
  that is only the common ancestor of both halves (a torso) is not rotated;
* each picked control drives the deformation bone nearest downstream of it in
  the *drive graph* (parent -> child, constraint target -> owner, only
  constraints with a non-zero influence), ties broken by how well the rest
  segments coincide;
* the deformation line is the bone-tree path between those two bones;
* the *placement* control (moved so the line's root lies on the DLOA when the
  line's root is placed, eq. 6 setting) is the root-most control above the line.

:func:`check_constraints` refuses constraints the solve cannot honour (an IK
chain at full influence on a line bone) before anything is written.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from .._typing import BoolArray, FloatArray
from ..errors import MatchError
from .body_line import BodyLine, body_line_path
from .rig import RestPose

#: Constraint types whose effect the solve honours (it evaluates them; see
#: :mod:`.evaluated`). These are what generated Rigify rigs use on spines,
#: tails, necks and limbs in FK.
SUPPORTED_CONSTRAINTS: frozenset[str] = frozenset(
    {
        "COPY_ROTATION",
        "COPY_TRANSFORMS",
        "COPY_LOCATION",
        "COPY_SCALE",
        "STRETCH_TO",
        "DAMPED_TRACK",
        "CHILD_OF",
        "ARMATURE",
        "LIMIT_ROTATION",
        "LIMIT_LOCATION",
        "LIMIT_SCALE",
        "LIMIT_DISTANCE",
        "MAINTAIN_VOLUME",
        "TRANSFORM",
    }
)
#: Influence below which a constraint is treated as off.
INFLUENCE_EPS = 1e-6
#: Constraints that only aim their owner at the target (turn it, do not carry it):
#: a control that reaches a deformation bone only through one of these moves
#: that bone's tail, it does not drive the bone (a neck stretches the chest's tip).
AIM_CONSTRAINTS: frozenset[str] = frozenset(
    {"STRETCH_TO", "DAMPED_TRACK", "TRACK_TO", "LOCKED_TRACK"}
)


@dataclass(frozen=True)
class Constraint:
    """One bone constraint as the solve needs it.

    ``target`` is the bone of the same armature it reads (``subtarget``), or
    None (another object or no target); ``influence`` is the evaluated value
    (after drivers).
    """

    bone: str
    name: str
    type: str
    influence: float
    target: str | None = None
    mix_mode: str = ""
    owner_space: str = "WORLD"
    target_space: str = "WORLD"


def replaces_parent(c: Constraint) -> bool:
    """Whether constraint *c* sets its owner's whole matrix, so the parent no longer moves it.

    A Copy Transforms at full influence replacing in world (or pose) space, or an
    Armature constraint at full influence (Rigify's deformation bones follow
    their ``ORG-``/tweak bones this way, parented to a bone they ignore).

    Examples
    --------
    >>> replaces_parent(Constraint("DEF-a", "Copy", "COPY_TRANSFORMS", 1.0, "ORG-a", "REPLACE"))
    True
    >>> replaces_parent(Constraint("DEF-a", "Copy", "COPY_TRANSFORMS", 0.5, "ORG-a", "REPLACE"))
    False
    """
    if c.influence < 1.0 - INFLUENCE_EPS:
        return False
    if c.type == "ARMATURE":
        return True
    world = ("WORLD", "POSE")
    return (
        c.type == "COPY_TRANSFORMS"
        and c.mix_mode == "REPLACE"
        and c.owner_space in world
        and c.target_space in world
    )


@dataclass(frozen=True, eq=False)
class RigGraph:
    """What drives what in an armature, in :class:`RestPose` bone order.

    Attributes
    ----------
    rest : RestPose
        The armature's rest pose (names, parents, heads, tails).
    deform : ndarray of bool, shape (B,)
        ``Bone.use_deform``.
    visible : ndarray of bool, shape (B,)
        Whether the animator sees the bone (not hidden, in a visible bone
        collection).
    constraints : tuple of Constraint
        Every bone constraint of the armature.
    """

    rest: RestPose
    deform: BoolArray
    visible: BoolArray
    constraints: tuple[Constraint, ...] = ()

    def __post_init__(self) -> None:
        n = self.rest.n_bones
        for field, arr in (("deform", self.deform), ("visible", self.visible)):
            if np.shape(arr) != (n,):
                raise MatchError(f"rig graph: {field}: expected {n} values, got {np.shape(arr)}")
        for c in self.constraints:
            self.rest.index(c.bone)

    def is_control(self, i: int) -> bool:
        """A bone the animator keys: visible and not deforming."""
        return bool(self.visible[i]) and not bool(self.deform[i])

    def inputs(self, i: int) -> tuple[int, ...]:
        """Bones that bone *i* reads: its parent and its active constraints' target bones."""
        return self._inputs[i]

    def _read_bones(self, aims: bool) -> tuple[tuple[int, ...], ...]:
        key = f"_inputs_cache_{aims}"
        cached: tuple[tuple[int, ...], ...] | None = self.__dict__.get(key)
        if cached is None:
            ins: list[list[int]] = [[] for _ in range(self.rest.n_bones)]
            replaced = {c.bone for c in self.constraints if replaces_parent(c)}
            for i, p in enumerate(self.rest.parents.tolist()):
                if p >= 0 and self.rest.names[i] not in replaced:
                    ins[i].append(int(p))
            names = set(self.rest.names)
            for c in self.constraints:
                if c.target is None or c.target not in names or c.influence <= INFLUENCE_EPS:
                    continue
                if aims or c.type not in AIM_CONSTRAINTS:
                    ins[self.rest.index(c.bone)].append(self.rest.index(c.target))
            cached = tuple(tuple(x) for x in ins)
            object.__setattr__(self, key, cached)
        return cached

    @property
    def _inputs(self) -> tuple[tuple[int, ...], ...]:
        return self._read_bones(aims=True)

    def outputs(self, aims: bool = True) -> tuple[tuple[int, ...], ...]:
        """Per bone, the bones that read it (children and constrained owners).

        With ``aims=False`` an owner that only aims at the bone (Stretch To,
        Damped Track...) is left out: it is turned by the bone, not carried.
        """
        outs: list[list[int]] = [[] for _ in range(self.rest.n_bones)]
        for i, ins in enumerate(self._read_bones(aims)):
            for j in ins:
                outs[j].append(i)
        return tuple(tuple(x) for x in outs)

    def upstream(self, bones: Iterable[int]) -> set[int]:
        """Every bone that moves any of *bones* (inclusive), through the drive graph."""
        seen = set(bones)
        todo = list(seen)
        while todo:
            for j in self._inputs[todo.pop()]:
                if j not in seen:
                    seen.add(j)
                    todo.append(j)
        return seen

    def constraints_of(self, bone: int) -> tuple[Constraint, ...]:
        name = self.rest.names[bone]
        return tuple(c for c in self.constraints if c.bone == name)


@dataclass(frozen=True, eq=False)
class ControlLine:
    """A body line picked by its end controls, resolved to deformation bones.

    Attributes
    ----------
    picked : (str, str)
        The two controls the animator picked.
    controls : tuple of str
        Controls whose rotation (and scale) the solve keys, path order.
    deform_line : BodyLine
        The chain of deformation bones that must follow the DLOA.
    placement : str or None
        The control whose location places the line's root on the DLOA.
    helpers : tuple of str
        Other controls that move a joint of the deformation line and hang
        below the line's controls (tweaks); the solve keys one only where the
        line's controls cannot reach the shape alone.
    """

    picked: tuple[str, str]
    controls: tuple[str, ...]
    deform_line: BodyLine
    placement: str | None
    helpers: tuple[str, ...] = ()

    @property
    def deform_ends(self) -> tuple[str, str]:
        """First and last deformation bone of the line."""
        return self.deform_line.names[0], self.deform_line.names[-1]


def _downstream_distances(outputs: Sequence[Sequence[int]], start: int) -> dict[int, int]:
    dist = {start: 0}
    q = deque([start])
    while q:
        i = q.popleft()
        for j in outputs[i]:
            if j not in dist:
                dist[j] = dist[i] + 1
                q.append(j)
    return dist


def _coincidence(rest: RestPose, a: int, b: int) -> float:
    """How far bone b's rest segment is from a's, either way round (0 = the same)."""
    ha, ta, hb, tb = rest.heads[a], rest.tails[a], rest.heads[b], rest.tails[b]
    same = np.linalg.norm(ha - hb) + np.linalg.norm(ta - tb)
    flipped = np.linalg.norm(ha - tb) + np.linalg.norm(ta - hb)
    return float(min(same, flipped))


def driven_deform_bone(graph: RigGraph, control: int) -> int | None:
    """The deformation bone *control* drives.

    Bones the control carries (hierarchy, copy and child-of constraints) come
    first; only where it carries none is a bone it merely aims (a Stretch To
    target) taken. Among those: the one most of whose inputs the control
    moves (a tweak chain's bone whose head and aim target both hang on the
    control, not the next one that only starts at the control's pivot), then
    the nearest downstream, then the best coinciding.
    """
    if graph.deform[control]:
        return control
    rest = graph.rest
    for aims in (False, True):
        dist = _downstream_distances(graph.outputs(aims), control)
        below = set(dist)
        cands = []
        for i, d in dist.items():
            if not graph.deform[i]:
                continue
            ins = graph.inputs(i)
            inside = sum(j in below for j in ins) / max(len(ins), 1)
            cands.append((-inside, d, _coincidence(rest, control, i), i))
        if cands:
            return min(cands)[3]
    return None


def _deform_chain(graph: RigGraph, d: int) -> set[int]:
    """Deformation bones joined to *d* through deformation parents and children."""
    rest = graph.rest
    seen = {d}
    todo = [d]
    while todo:
        i = todo.pop()
        near = [int(rest.parents[i]), *rest.children[i]]
        for j in near:
            if j >= 0 and graph.deform[j] and j not in seen:
                seen.add(j)
                todo.append(j)
    return seen


def _line_suggestions(graph: RigGraph, near: int | None = None, limit: int = 12) -> str:
    """Controls that drive deformation bones (of *near*'s deformation chain if given)."""
    rest = graph.rest
    chain = _deform_chain(graph, near) if near is not None else None
    names: list[str] = []
    for i in range(rest.n_bones):
        if not graph.is_control(i):
            continue
        d = driven_deform_bone(graph, i)
        if d is None or (chain is not None and d not in chain):
            continue
        names.append(rest.names[i])
        if len(names) >= limit:
            break
    if not names:
        return "none: no control drives a deformation bone"
    where = f" on the chain of '{rest.names[near]}'" if near is not None else ""
    return f"any two of {', '.join(names)}{where}"


def resolve_control_line(graph: RigGraph, from_bone: str, to_bone: str) -> ControlLine:
    """Resolve a body line picked by two controls (or deformation bones).

    Raises
    ------
    MatchError
        If a bone is unknown, or no deformation bone is driven by one of the
        picked bones; the message names the bones and lists controls that work.

    Examples
    --------
    >>> from .rig import rest_pose_from_bones
    >>> rp = rest_pose_from_bones(
    ...     ["ctl.a", "ctl.b", "DEF-a", "DEF-b"], [-1, 0, -1, 2],
    ...     [[0, 0, 0], [0, 0, 1], [0, 0, 0], [0, 0, 1]],
    ...     [[0, 0, 1], [0, 0, 2], [0, 0, 1], [0, 0, 2]])
    >>> g = RigGraph(rp, np.array([0, 0, 1, 1], bool), np.array([1, 1, 0, 0], bool), (
    ...     Constraint("DEF-a", "Copy", "COPY_TRANSFORMS", 1.0, "ctl.a"),
    ...     Constraint("DEF-b", "Copy", "COPY_TRANSFORMS", 1.0, "ctl.b")))
    >>> cl = resolve_control_line(g, "ctl.a", "ctl.b")
    >>> cl.controls, cl.deform_ends, cl.placement
    (('ctl.a', 'ctl.b'), ('DEF-a', 'DEF-b'), 'ctl.a')
    """
    rest = graph.rest
    a, b = rest.index(from_bone), rest.index(to_bone)
    ends: list[int] = []
    for name, i in ((from_bone, a), (to_bone, b)):
        d = driven_deform_bone(graph, i)
        if d is None:
            raise MatchError(
                f"body line {from_bone}:{to_bone}: bone '{name}' drives no deformation bone; "
                f"chains that work: {_line_suggestions(graph)}"
            )
        ends.append(d)
    if ends[0] == ends[1] and a != b:
        raise MatchError(
            f"body line {from_bone}:{to_bone}: both controls drive the same deformation bone "
            f"'{rest.names[ends[0]]}'; pick controls further apart "
            f"(chains that work: {_line_suggestions(graph, ends[0])})"
        )
    try:
        deform_line: BodyLine | None = body_line_path(
            rest, rest.names[ends[0]], rest.names[ends[1]]
        )
    except MatchError:
        deform_line = None
    if deform_line is None or not all(graph.deform[i] for i in deform_line.bones):
        raise MatchError(
            f"body line {from_bone}:{to_bone}: their deformation bones "
            f"'{rest.names[ends[0]]}' and '{rest.names[ends[1]]}' are not one chain of "
            f"deformation bones; chains that work: {_line_suggestions(graph, ends[0])}"
        )
    tree = body_line_path(rest, from_bone, to_bone)
    interior_top = tree.top not in (0, tree.n_bones - 1)
    controls = tuple(
        rest.names[i]
        for k, i in enumerate(tree.bones)
        if graph.is_control(i) and not (interior_top and k == tree.top)
    )
    if not controls:
        controls = (from_bone,) if from_bone == to_bone else (from_bone, to_bone)
    placement = None
    for i in rest.ancestors(tree.top_bone):
        if graph.is_control(i):
            placement = rest.names[i]
    below: set[int] = set()
    outs = graph.outputs()
    for name in controls:
        below |= set(_downstream_distances(outs, rest.index(name)))
    taken = {*controls, placement}
    helpers = tuple(
        rest.names[i]
        for i in sorted(graph.upstream(deform_line.bones) & below)
        if graph.is_control(i) and rest.names[i] not in taken
    )
    return ControlLine((from_bone, to_bone), controls, deform_line, placement, helpers)


def search_order(
    names: Sequence[str], deform: Sequence[bool], visible: Sequence[bool]
) -> list[str]:
    """Bone names for a From/To search: controls first, then deformation bones, then the rest.

    Controls are the bones an animator sees and keys (visible, not deforming);
    within each group Blender's order is kept.

    Examples
    --------
    >>> search_order(["MCH-a", "DEF-a", "tail"], [False, True, False], [False, False, True])
    ['tail', 'DEF-a', 'MCH-a']
    """
    rank = [0 if (v and not d) else 1 if d else 2 for d, v in zip(deform, visible, strict=True)]
    return [n for _, _, n in sorted(zip(rank, range(len(rank)), names, strict=True))]


def check_constraints(graph: RigGraph, line: ControlLine) -> None:
    """Refuse constraints on the bones that move the line which the solve cannot honour.

    Raises
    ------
    MatchError
        Naming the bone, the constraint and its type, with what to do (switch
        the chain to FK, pick another chain).
    """
    rest = graph.rest
    moving = graph.upstream(line.deform_line.bones)
    for i in sorted(moving):
        for c in graph.constraints_of(i):
            if c.influence <= INFLUENCE_EPS or c.type in SUPPORTED_CONSTRAINTS:
                continue
            what = "an IK chain" if c.type in ("IK", "SPLINE_IK") else "a constraint"
            raise MatchError(
                f"body line {line.picked[0]}:{line.picked[1]}: bone '{rest.names[i]}' has "
                f"{what} '{c.name}' ({c.type}) at influence {c.influence:.2f} that moves "
                f"the line's deformation bones, and the solve cannot honour it; switch the "
                f"chain to FK (e.g. the rig's IK/FK switch) or pick another chain"
            )


def line_is_constrained(graph: RigGraph, bones: Iterable[int]) -> bool:
    """Whether any active constraint moves *bones* (then the evaluated pose is solved)."""
    for i in graph.upstream(bones):
        if any(c.influence > INFLUENCE_EPS for c in graph.constraints_of(i)):
            return True
    return False


def forced_root_placement(rest: RestPose, line: BodyLine) -> RestPose:
    """*rest* with the line's top bone not connected, so matching places it on the DLOA.

    On a constrained rig the deformation bones' own hierarchy does not decide
    where they go (their constraints do); the placement control moves them.
    """
    top = line.top_bone
    if not rest.connected[top]:
        return rest
    connected = np.array(rest.connected, dtype=bool)
    connected[top] = False
    return RestPose(
        names=rest.names,
        parents=rest.parents,
        heads=rest.heads,
        tails=rest.tails,
        matrices=rest.matrices,
        connected=connected,
        inherit_scale=rest.inherit_scale,
        inherit_rotation=rest.inherit_rotation,
        world=rest.world,
    )


def rest_segments(rest: RestPose, bones: Sequence[int]) -> FloatArray:
    """Rest heads and tails of *bones*, shape (K, 2, 3) (armature space)."""
    idx = np.asarray(bones)
    return np.stack([rest.heads[idx], rest.tails[idx]], axis=1)
