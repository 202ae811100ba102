"""Body lines picked on controls, and control channels solved against an evaluated pose.

The evaluator here is a small pure model of a Rigify-like tail: controls in a
parent chain, each copying its parent's local rotation before its own (Copy
Rotation, mix mode BEFORE, local space: the curl), and deformation bones that
follow the controls. The solve must find control channels whose *evaluated*
deformation line equals a target pose made from known channels.
"""

from __future__ import annotations

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation
from space_time_sketch.stc_core.errors import MatchError
from space_time_sketch.stc_core.matching.controls import (
    Constraint,
    RigGraph,
    check_constraints,
    forced_root_placement,
    line_is_constrained,
    resolve_control_line,
    search_order,
)
from space_time_sketch.stc_core.matching.evaluated import (
    EvaluatedSolveOptions,
    joint_errors,
    solve_evaluated,
)
from space_time_sketch.stc_core.matching.rig import rest_pose_from_bones

N = 4
LENGTH = 0.25


def _tail_graph(ik_influence: float = 0.0) -> RigGraph:
    """Controls ctl.0..3 along +Y, mechanism bones ORG-*, deformation bones DEF-*."""
    names, parents, heads, tails = [], [], [], []
    for i in range(N):
        names.append(f"ctl.{i}")
        parents.append(i - 1)
        heads.append([0.0, i * LENGTH, 0.0])
        tails.append([0.0, (i + 1) * LENGTH, 0.0])
    for i in range(N):
        names.append(f"ORG-{i}")
        parents.append(i)
        heads.append(heads[i])
        tails.append(tails[i])
    for i in range(N):
        names.append(f"DEF-{i}")
        parents.append(-1 if i == 0 else 2 * N + i - 1)
        heads.append(heads[i])
        tails.append(tails[i])
    names.append("MCH-ik")
    parents.append(-1)
    heads.append([1.0, 0.0, 0.0])
    tails.append([1.0, 0.2, 0.0])
    rest = rest_pose_from_bones(names, parents, heads, tails)
    deform = np.array([n.startswith("DEF-") for n in names])
    visible = np.array([n.startswith("ctl.") for n in names])
    cons = [
        Constraint(f"ctl.{i}", "curl", "COPY_ROTATION", 1.0, f"ctl.{i - 1}") for i in range(1, N)
    ]
    cons += [Constraint(f"DEF-{i}", "copy", "COPY_TRANSFORMS", 1.0, f"ORG-{i}") for i in range(N)]
    cons.append(Constraint("ORG-2", "ik blend", "COPY_TRANSFORMS", ik_influence, "MCH-ik"))
    cons.append(Constraint("MCH-ik", "IK", "IK", 1.0, None))
    return RigGraph(rest, deform, visible, tuple(cons))


def test_controls_resolve_to_their_deformation_chain() -> None:
    graph = _tail_graph()
    line = resolve_control_line(graph, "ctl.3", "ctl.0")
    assert line.controls == ("ctl.3", "ctl.2", "ctl.1", "ctl.0")
    assert line.deform_line.names == ("DEF-3", "DEF-2", "DEF-1", "DEF-0")
    assert line.placement == "ctl.0"
    assert line_is_constrained(graph, line.deform_line.bones)
    check_constraints(graph, line)  # the IK blend is off: nothing to refuse


def test_ik_at_influence_refused_naming_bone_and_constraint() -> None:
    graph = _tail_graph(ik_influence=1.0)
    line = resolve_control_line(graph, "ctl.0", "ctl.3")
    with pytest.raises(MatchError, match=r"ctl\.0:ctl\.3: bone 'MCH-ik' has an IK chain 'IK'"):
        check_constraints(graph, line)


def test_no_chain_names_bones_and_chains_that_work() -> None:
    graph = _tail_graph()
    with pytest.raises(MatchError, match=r"bone 'MCH-ik' drives no deformation bone") as e:
        resolve_control_line(graph, "ctl.0", "MCH-ik")
    assert "ctl.0" in str(e.value) and "ctl.3" in str(e.value)


def _graph(bones: list[tuple[str, str | None, float, float]], cons: list[Constraint]) -> RigGraph:
    """A rig graph from (name, parent, head y, tail y) on the Y axis; ``ctl``/``tweak``
    names are visible controls, ``DEF-`` names deform."""
    names = [b[0] for b in bones]
    parents = [-1 if b[1] is None else names.index(b[1]) for b in bones]
    heads = [[0.0, b[2], 0.0] for b in bones]
    tails = [[0.0, b[3], 0.0] for b in bones]
    rest = rest_pose_from_bones(names, parents, heads, tails)
    deform = np.array([n.startswith("DEF-") for n in names])
    visible = np.array([n.startswith(("ctl", "tweak")) for n in names])
    return RigGraph(rest, deform, visible, tuple(cons))


def _copy(owner: str, target: str) -> Constraint:
    return Constraint(owner, "Copy Transforms", "COPY_TRANSFORMS", 1.0, target, "REPLACE")


def _stretch(owner: str, target: str) -> Constraint:
    return Constraint(owner, "Stretch To", "STRETCH_TO", 1.0, target)


def test_a_neck_drives_its_own_bone_not_the_chest_it_stretches() -> None:
    """Rigify's neck carries the tweak the chest's deformation bone stretches to;
    the neck drives the neck's deformation bone (which it carries), not the chest's.
    (Bones as in a generated Rigify neck: ``ORG-`` bones copy their tweaks, the
    head hangs on a follow bone ``MCH-ROT-head``.)"""
    bones: list[tuple[str, str | None, float, float]] = [
        ("ctl_torso", None, 0.0, 0.5),
        ("ctl_chest", "ctl_torso", 0.0, 1.0),
        ("ORG-chest", "ctl_chest", 0.0, 1.0),
        ("ctl_neck", "ctl_chest", 1.0, 1.5),
        ("tweak_neck", "ctl_neck", 1.0, 1.1),
        ("ORG-neck", "ctl_chest", 1.0, 1.5),
        ("MCH-ROT-head", "ctl_neck", 1.5, 2.0),
        ("ctl_head", "MCH-ROT-head", 1.5, 2.0),
        ("ORG-head", "ORG-neck", 1.5, 2.0),
        ("DEF-chest", None, 0.0, 1.0),
        ("DEF-neck", "DEF-chest", 1.0, 1.5),
        ("DEF-head", "DEF-neck", 1.5, 2.0),
    ]
    cons = [
        _copy("DEF-chest", "ORG-chest"),
        _stretch("DEF-chest", "tweak_neck"),
        _copy("ORG-neck", "tweak_neck"),
        _stretch("ORG-neck", "ctl_head"),
        _copy("ORG-head", "ctl_head"),
        *(_copy(f"DEF-{n}", f"ORG-{n}") for n in ("neck", "head")),
    ]
    line = resolve_control_line(_graph(bones, cons), "ctl_neck", "ctl_head")
    assert line.deform_line.names == ("DEF-neck", "DEF-head")
    assert line.controls == ("ctl_neck", "ctl_head")


def test_reversed_hip_fk_drives_the_bones_it_swings() -> None:
    """Hip FK controls pivot at the torso end of their bone (head at the
    deformation bone's tail); each carries the tweak at the far end and the one
    at its pivot, where the next deformation bone starts. A control drives the
    bone whose inputs it all moves, and a copied bone's parent link carries nothing."""
    bones: list[tuple[str, str | None, float, float]] = [
        ("ctl_torso", None, 2.0, 2.5),
        ("ctl_fk.1", "ctl_torso", 2.0, 3.0),
        ("MCH-fk.0", "ctl_fk.1", 1.0, 1.2),
        ("ctl_fk.0", "MCH-fk.0", 1.0, 2.0),
        ("tweak.0", "ctl_fk.0", 0.0, 0.2),
        ("tweak.1", "ctl_fk.0", 1.0, 1.2),
        ("MCH-pivot", "ctl_fk.1", 2.0, 2.2),
        ("tweak.2", "MCH-pivot", 2.0, 2.2),
        ("ctl_chest", "ctl_torso", 2.0, 3.0),
        ("tweak.3", "ctl_chest", 3.0, 3.2),
        ("DEF-0", None, 0.0, 1.0),
        ("DEF-1", "DEF-0", 1.0, 2.0),
        ("DEF-2", "DEF-1", 2.0, 3.0),
    ]
    cons = []
    for k in range(3):
        cons += [_copy(f"DEF-{k}", f"tweak.{k}"), _stretch(f"DEF-{k}", f"tweak.{k + 1}")]
    graph = _graph(bones, cons)
    line = resolve_control_line(graph, "ctl_fk.0", "ctl_fk.1")
    assert line.deform_line.names == ("DEF-0", "DEF-1")
    assert line.controls == ("ctl_fk.0", "ctl_fk.1")
    # The chest's bone hangs on the torso's pivot, not on the hips' controls.
    assert graph.rest.index("DEF-1") not in graph.inputs(graph.rest.index("DEF-2"))


def test_search_lists_controls_first_then_deform_then_mechanism() -> None:
    graph = _tail_graph()
    order = search_order(graph.rest.names, graph.deform.tolist(), graph.visible.tolist())
    groups = [0 if n.startswith("ctl.") else 1 if n.startswith("DEF-") else 2 for n in order]
    assert groups == sorted(groups)
    assert sorted(order) == sorted(graph.rest.names)
    assert order[:N] == [f"ctl.{i}" for i in range(N)]  # Blender's order kept in a group


def test_forced_root_placement_only_unconnects_the_top() -> None:
    rest = rest_pose_from_bones(
        ["a", "b"], [-1, 0], [[0, 0, 0], [0, 0, 1]], [[0, 0, 1], [0, 0, 2]], connected=[False, True]
    )
    from space_time_sketch.stc_core.matching.body_line import body_line_path

    line = body_line_path(rest, "b", "b")
    out = forced_root_placement(rest, line)
    assert out.connected.tolist() == [False, False]
    assert forced_root_placement(out, line) is out


# -- the evaluated solve on a pure curl model -------------------------------------


def _curl_evaluator(
    influence: float,
) -> tuple[object, NDArray[np.float64]]:
    """Evaluator of the curl model: local rotation of control i is its own basis after
    (influence ×) its parent's evaluated local rotation; the placement moves the root."""
    rest_len = np.full(N, LENGTH)

    def evaluate(idx, quats, scales, loc, helpers):
        n = len(idx)
        out = np.zeros((n, N, 4, 4))
        for s in range(n):
            world = np.eye(3)
            head = np.array(loc[s], dtype=float)
            prev_local = Rotation.identity()
            scale_acc = 1.0
            for i in range(N):
                own = Rotation.from_quat(np.r_[quats[s, i, 1:], quats[s, i, 0]])
                copied = Rotation.from_rotvec(influence * prev_local.as_rotvec())
                local = copied * own if i > 0 else own
                prev_local = local
                world = world @ local.as_matrix()
                scale_acc *= float(scales[s, i, 1])
                out[s, i, :3, :3] = world * scale_acc
                out[s, i, :3, 3] = head
                out[s, i, 3, 3] = 1.0
                head = head + world[:, 1] * LENGTH * scale_acc
        return out

    return evaluate, rest_len


@pytest.mark.parametrize("influence", [0.0, 0.5, 1.0])
def test_solve_reaches_a_pose_made_by_known_channels(influence: float) -> None:
    rng = np.random.default_rng(3)
    evaluate, rest_len = _curl_evaluator(influence)
    f = 6
    # Planar bends about Z plus a little out of plane, some stretch, a moved root.
    rv = np.zeros((f, N, 3))
    rv[..., 2] = rng.uniform(-0.9, 0.9, (f, N))
    rv[..., 0] = rng.uniform(-0.15, 0.15, (f, N))
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(f, N, 4)[..., [3, 0, 1, 2]]
    sc = np.repeat(np.exp(rng.uniform(-0.2, 0.2, (f, N, 1))), 3, axis=-1)
    loc = rng.uniform(-0.3, 0.3, (f, 3))
    target = evaluate(np.arange(f), q, sc, loc, np.zeros((f, 0, 3)))
    sol = solve_evaluated(evaluate, target, N, rest_len, 0, EvaluatedSolveOptions())
    got = evaluate(np.arange(f), sol.rotations, sol.scales, sol.location, np.zeros((f, 0, 3)))
    dist, ang = joint_errors(got, target, rest_len)
    assert float(dist.max()) <= 1e-3 * rest_len.sum()
    assert float(np.degrees(ang.max())) <= 0.05
    assert sol.joint_error <= 1e-3


def test_solve_refuses_controls_that_do_not_move_the_line() -> None:
    evaluate, rest_len = _curl_evaluator(1.0)
    f = 2
    target = evaluate(
        np.arange(f),
        np.tile([1.0, 0, 0, 0], (f, N, 1)),
        np.ones((f, N, 3)),
        np.zeros((f, 3)),
        np.zeros((f, 0, 3)),
    )

    def frozen(idx, quats, scales, loc, helpers):
        return np.repeat(target[:1], len(idx), axis=0)

    with pytest.raises(MatchError, match="do not move the body line"):
        solve_evaluated(frozen, target, N, rest_len)


def _swing_only(m: NDArray[np.float64]) -> NDArray[np.float64]:
    """*m* with each bone's roll dropped: the shortest rotation from +Y to its Y axis
    (what a Stretch To leaves of a bone it aims, here from a rest along +Y)."""
    out = m.copy()
    y = m[..., :3, 1] / np.linalg.norm(m[..., :3, 1], axis=-1)[..., None]
    axis = np.cross(np.array([0.0, 1.0, 0.0]), y)
    sin = np.linalg.norm(axis, axis=-1)
    angle = np.arctan2(sin, y[..., 1])
    rv = axis / np.maximum(sin, 1e-12)[..., None] * angle[..., None]
    rot = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(*m.shape[:-2], 3, 3)
    length = np.linalg.norm(m[..., :3, :3], axis=-2)[..., None, :]
    out[..., :3, :3] = rot * length
    return out


def test_solve_gets_directions_exact_where_the_roll_cannot_follow() -> None:
    """A rig whose deformation bones cannot take the matched roll (each bone only
    swings, as a Stretch To leaves it) against a target with twist: directions and
    joints are still reached; the unreachable roll does not pull them off."""
    rng = np.random.default_rng(5)
    curl, rest_len = _curl_evaluator(1.0)

    def swing(idx, quats, scales, loc, helpers):  # type: ignore[no-untyped-def]
        return _swing_only(curl(idx, quats, scales, loc, helpers))

    f = 4
    rv = np.zeros((f, N, 3))
    rv[..., 2] = rng.uniform(-0.8, 0.8, (f, N))
    rv[..., 0] = rng.uniform(-0.4, 0.4, (f, N))
    q = Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(f, N, 4)[..., [3, 0, 1, 2]]
    target = swing(np.arange(f), q, np.ones((f, N, 3)), np.zeros((f, 3)), np.zeros((f, 0, 3)))
    # Twist every target bone about its own axis by 0.1 rad: no channel makes that roll.
    roll = Rotation.from_rotvec([0.0, 0.1, 0.0]).as_matrix()
    target[..., :3, :3] = target[..., :3, :3] @ roll
    sol = solve_evaluated(swing, target, N, rest_len, 0, EvaluatedSolveOptions(place=False))
    got = swing(np.arange(f), sol.rotations, sol.scales, sol.location, np.zeros((f, 0, 3)))
    dist, ang = joint_errors(got, target, rest_len)
    assert float(dist.max()) <= 1e-3 * rest_len.sum()
    assert float(np.degrees(ang.max())) <= 0.05
