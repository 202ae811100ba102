"""Solve control channels against an *evaluated* pose: constraints in the loop.

Matching (paper §6, :mod:`.matcher`) poses the deformation chain directly. On a
rig whose deformation bones follow controls through constraints (Copy
Rotation curls, Stretch To tweaks, Copy Transforms, Child Of, Armature...),
the keys go to the controls, and only the pose the rig evaluates counts. This
module finds control channels whose evaluated deformation pose equals the
matched one, without modelling the constraints: an *evaluator* (Blender's
depsgraph on the bpy side, any function in tests) maps control channels to
deformation-bone matrices, and the solve iterates

    x <- x + J^+ (y* - y(x))

(a chord / Gauss-Newton step with the Jacobian J of the evaluated features at
the rest pose, measured once by finite differences). Per frame the unknowns x
are each control's rotation (a local rotation vector, 3; steps compose on the
right) and log uniform scale (1, with stretch), plus the placement control's
location (3); the features y are each deformation bone's rotation error in
its own frame (3) and log length (1), plus the top bone's head (3). Bone-local
errors against local control steps keep J nearly constant as the whole line
turns; the head is corrected by the placement alone. Roll errors weigh little in
the step: a rig whose roll cannot follow the matched twist exactly (Stretch To
tweak chains) still gets directions and lengths exact instead of a compromise.
Every frame is solved at once: one evaluation of all frames per iteration. For
rotations about one axis (a planar DLOA) composed local rotations add, so J is
exact and the iteration converges in a few steps; out of plane it converges
linearly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .._typing import FloatArray
from ..errors import MatchError


def _rotation() -> Any:
    """SciPy's rotation class, imported when a generated rig is first solved."""
    from scipy.spatial.transform import Rotation  # lazy: scipy.spatial costs ~0.15 s at start-up

    return Rotation


#: Evaluated matrices of the deformation line for control channels:
#: ``evaluate(frame_index (N,), quaternions (N, R, 4), scales (N, R, 3),
#: placement offset (N, 3), helper offsets (N, H, 3))`` -> armature-space
#: matrices ``(N, K, 4, 4)``. Offsets are added to the bones' own locations.
Evaluator = Callable[
    [NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray], FloatArray
]

#: Finite-difference step for the Jacobian (radians, log scale, fraction of length).
_STEP = 1e-3
#: Relative weight of helper controls in the minimum-norm step.
_HELPER_WEIGHT = 0.05
#: Relative weight of each bone's roll error (about its own Y axis) in the pose
#: step: where a rig's roll cannot follow the matched twist exactly (a Stretch To
#: swings its owner from the copied roll), directions and lengths come first.
_ROLL_WEIGHT = 0.01
#: Singular values below this fraction of the largest count as rank-deficient.
_RANK_TOL = 1e-4


def _rank(m: FloatArray) -> int:
    if m.size == 0:
        return 0
    sv = np.linalg.svd(m, compute_uv=False)
    return int(np.sum(sv > _RANK_TOL * max(float(sv[0]), 1e-300)))


def _select_helpers(
    jac: FloatArray, required: NDArray[np.bool_], helper_cols: list[NDArray[np.int64]]
) -> NDArray[np.bool_]:
    """Each helper whose columns raise the rank of the required columns' Jacobian."""
    cols = required.copy()
    rank = _rank(jac[:, cols])
    used = np.zeros(len(helper_cols), dtype=bool)
    for h, hc in enumerate(helper_cols):
        trial = cols.copy()
        trial[hc] = True
        r = _rank(jac[:, trial])
        if r > rank:
            cols, rank, used[h] = trial, r, True
    return used


@dataclass(frozen=True)
class EvaluatedSolveOptions:
    """Stopping rule: every joint within ``joint_tol`` × body length and every
    bone direction within ``angle_tol`` radians, or ``max_iterations``."""

    stretch: bool = True
    place: bool = True
    joint_tol: float = 2e-4
    angle_tol: float = 2e-4
    max_iterations: int = 30


@dataclass(frozen=True, eq=False)
class EvaluatedSolution:
    """Control channels per frame and how well the evaluated pose matches.

    ``rotations`` (F, R, 4) quaternions w-first, ``scales`` (F, R, 3),
    ``location`` (F, 3) the placement control's offset, ``helper_locations``
    (F, H, 3) the helpers' offsets; ``joint_error`` is the worst joint distance
    over body length, ``angle_error`` the worst bone direction error (radians),
    both on the last evaluation; ``used`` (H,) marks the helpers the solve moves.
    """

    rotations: FloatArray
    scales: FloatArray
    location: FloatArray
    helper_locations: FloatArray
    joint_error: float
    angle_error: float
    iterations: int
    evaluations: int
    used: NDArray[np.bool_]


def _to_xyzw(q: FloatArray) -> FloatArray:
    return np.asarray(q[..., [1, 2, 3, 0]])


def _to_wxyz(q: FloatArray) -> FloatArray:
    return np.asarray(q[..., [3, 0, 1, 2]])


def channels(
    x: FloatArray, n_rot: int, n_helpers: int = 0
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Quaternions (N, R, 4), scales (N, R, 3), placement offset (N, 3) and helper
    offsets (N, H, 3) from unknowns x (N, 4R + 3 + 3H)."""
    n = x.shape[0]
    rv = x[:, : 3 * n_rot].reshape(n, n_rot, 3)
    quat = _to_wxyz(_rotation().from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(n, n_rot, 4))
    quat = np.where(quat[..., :1] < 0.0, -quat, quat)
    ls = x[:, 3 * n_rot : 4 * n_rot]
    scale = np.repeat(np.exp(ls)[..., None], 3, axis=-1)
    loc = np.array(x[:, 4 * n_rot : 4 * n_rot + 3])
    helpers = np.array(x[:, 4 * n_rot + 3 :]).reshape(n, n_helpers, 3)
    return quat, scale, loc, helpers


def _unit_axes(m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Rotation part (orthonormalised from X/Y columns, Y kept) and Y-axis length."""
    y = m[..., :3, 1]
    ylen = np.linalg.norm(y, axis=-1)
    yu = y / np.maximum(ylen, 1e-300)[..., None]
    x = m[..., :3, 0]
    x = x - np.sum(x * yu, axis=-1)[..., None] * yu
    xu = x / np.maximum(np.linalg.norm(x, axis=-1), 1e-300)[..., None]
    zu = np.cross(xu, yu)
    return np.stack([xu, yu, zu], axis=-1), ylen


def residual(
    evaluated: FloatArray, target: FloatArray, scale_len: float, top: int = 0
) -> FloatArray:
    """Feature residual y* - y per frame, shape (N, 4K + 3).

    Rotation errors are bone-local rotation vectors of ``R^T R*``; lengths
    are log ratios of the Y axes; the error of bone *top*'s head is divided by
    *scale_len*.
    """
    n, k = evaluated.shape[:2]
    re, le = _unit_axes(evaluated)
    rt, lt = _unit_axes(target)
    err = np.swapaxes(re, -1, -2) @ rt
    rv = _rotation().from_matrix(err.reshape(-1, 3, 3)).as_rotvec().reshape(n, k * 3)
    dl = np.log(np.maximum(lt, 1e-300) / np.maximum(le, 1e-300))
    dh = (target[:, top, :3, 3] - evaluated[:, top, :3, 3]) / scale_len
    return np.concatenate([rv, dl, dh], axis=1)


def joint_errors(
    evaluated: FloatArray, target: FloatArray, rest_lengths: FloatArray
) -> tuple[FloatArray, FloatArray]:
    """Per frame, the worst joint distance (armature units) and bone direction error (rad).

    Joints are every bone's head and tail (head + Y axis × rest length).
    """

    def joints(m: FloatArray) -> FloatArray:
        heads = m[..., :3, 3]
        tails = heads + m[..., :3, 1] * rest_lengths[None, :, None]
        return np.concatenate([heads, tails], axis=1)

    dist = np.linalg.norm(joints(evaluated) - joints(target), axis=-1).max(axis=1)
    ye = evaluated[..., :3, 1] / np.linalg.norm(evaluated[..., :3, 1], axis=-1)[..., None]
    yt = target[..., :3, 1] / np.linalg.norm(target[..., :3, 1], axis=-1)[..., None]
    ang = np.arccos(np.clip(np.sum(ye * yt, axis=-1), -1.0, 1.0)).max(axis=1)
    return dist, ang


def solve_evaluated(
    evaluate: Evaluator,
    target: FloatArray,
    n_controls: int,
    rest_lengths: FloatArray,
    top: int = 0,
    options: EvaluatedSolveOptions | None = None,
    n_helpers: int = 0,
) -> EvaluatedSolution:
    """Control channels whose evaluated deformation line equals *target* every frame.

    Parameters
    ----------
    evaluate : Evaluator
        Maps control channels to the deformation line's evaluated matrices.
    target : ndarray, shape (F, K, 4, 4)
        Matched armature-space matrices of the deformation line, path order.
    n_controls : int
        Number R of rotated controls.
    rest_lengths : ndarray, shape (K,)
        Rest lengths of the deformation bones (joint errors, body length).
    top : int
        Position on the line of the bone whose head the placement control places.
    options : EvaluatedSolveOptions, optional
    n_helpers : int
        Number H of helper controls (tweaks a deformation joint hangs on) that
        may be moved (location) where the rotated controls cannot reach the
        shape alone: a helper is used only if it raises the rank of the
        Jacobian, and then moves only for what the others cannot reach.

    Raises
    ------
    MatchError
        If the controls do not move the deformation line at all (the Jacobian
        is zero) or the solve does not reach the tolerance.
    """
    opts = options or EvaluatedSolveOptions()
    tgt = np.asarray(target, dtype=np.float64)
    f, k = tgt.shape[:2]
    r_count, h_count = n_controls, n_helpers
    body = float(np.sum(rest_lengths))
    n_place = 4 * r_count
    nx = n_place + 3 + 3 * h_count
    pose_dofs = np.arange(4 * r_count if opts.stretch else 3 * r_count)
    helper_dofs = np.arange(n_place + 3, nx)
    loc_dofs = np.arange(n_place, n_place + 3) if opts.place else np.arange(0)
    cols = np.concatenate([pose_dofs, helper_dofs, loc_dofs])
    step = np.where(cols >= n_place, _STEP * body, _STEP)

    # Jacobian at the controls' own channels, on the first frame.
    probes = np.zeros((1 + cols.size, nx))
    probes[np.arange(1, 1 + cols.size), cols] = step
    mats = evaluate(np.zeros(probes.shape[0], dtype=np.int64), *channels(probes, r_count, h_count))
    evaluations = mats.shape[0]
    dy = residual(np.repeat(mats[:1], cols.size, axis=0), mats[1:], body, top)
    jac = (dy / step[:, None]).T  # (features, dofs)
    if not np.any(np.abs(jac) > 1e-9):
        raise MatchError("the picked controls do not move the body line's deformation bones")
    # Two blocks: rotations and lengths from the controls' rotations and scales (and
    # helpers), the top head from the placement. Rotation errors are bone-local,
    # controls turn locally, so this block barely changes as the whole line turns.
    n_pose = pose_dofs.size + helper_dofs.size
    j_pose = jac[: 4 * k, :n_pose].copy()
    # Helpers are chosen for directions and lengths, not roll (local Y of each bone).
    swing = np.ones(4 * k, dtype=bool)
    swing[1 : 3 * k : 3] = False
    required = np.arange(n_pose) < pose_dofs.size
    helper_cols = [pose_dofs.size + 3 * h + np.arange(3) for h in range(h_count)]
    used = _select_helpers(j_pose[swing], required, helper_cols)
    dof_w = np.where(required, 1.0, 0.0)
    for h in np.flatnonzero(used):
        dof_w[helper_cols[h]] = _HELPER_WEIGHT
    feat_w = np.where(swing, 1.0, _ROLL_WEIGHT)

    def weighted_pinv(j: FloatArray) -> FloatArray:
        """Minimum-norm step over weighted dofs for weighted feature errors."""
        w = np.linalg.pinv(feat_w[:, None] * j * dof_w[None, :], rcond=1e-6)
        return np.asarray(dof_w[:, None] * w * feat_w[None, :])

    pinv_pose = np.repeat(weighted_pinv(j_pose)[None], f, axis=0)
    pose_cols = np.concatenate([pose_dofs, helper_dofs])
    pose_step = step[: pose_cols.size]
    pinv_loc = np.linalg.pinv(jac[4 * k :, n_pose:], rcond=1e-6) if loc_dofs.size else None

    x = np.zeros((f, nx))
    # Per-frame damping: a step that makes a frame worse is undone and halved.
    alpha = np.ones(f)
    best_x = x.copy()
    best_e = np.full(f, np.inf)
    best_d = np.full(f, np.inf)
    best_a = np.full(f, np.inf)
    best_r = np.zeros((f, 4 * k + 3))
    stalled = np.zeros(f, dtype=np.int64)
    frames = np.arange(f)
    worst_d = worst_a = np.inf
    it = 0
    n_rv = 3 * r_count

    def perturbed(x0: FloatArray, j: int, h: float) -> FloatArray:
        xp = x0.copy()
        if j < n_rv:
            c = j // 3
            d = np.zeros(3)
            d[j % 3] = h
            rot = _rotation().from_rotvec(x0[3 * c : 3 * c + 3]) * _rotation().from_rotvec(d)
            xp[3 * c : 3 * c + 3] = rot.as_rotvec()
        else:
            xp[j] += h
        return xp

    for it in range(1, opts.max_iterations + 1):
        ev = evaluate(frames, *channels(x, r_count, h_count))
        evaluations += f
        dist, ang = joint_errors(ev, tgt, rest_lengths)
        e = (dist / body if opts.place else 0.0) + ang
        better = e < best_e
        best_x[better], best_e[better] = x[better], e[better]
        best_d[better], best_a[better] = dist[better] / body, ang[better]
        best_r[better] = residual(ev[better], tgt[better], body, top)
        alpha = np.where(better, np.minimum(1.0, 2.0 * alpha), 0.5 * alpha)
        worst_d, worst_a = float(best_d.max()), float(best_a.max())
        done = ((best_d <= opts.joint_tol) | (not opts.place)) & (best_a <= opts.angle_tol)
        if np.all(done):
            break
        if it == opts.max_iterations:
            break
        # Where the fixed Jacobian stops helping (constraints that turn with the pose),
        # measure it again at that frame's current channels.
        stalled = np.where(better | done, 0, stalled + 1)
        again = np.flatnonzero(stalled >= 2)
        if again.size:
            batch = np.concatenate(
                [
                    np.stack(
                        [best_x[fi]]
                        + [
                            perturbed(best_x[fi], j, h)
                            for j, h in zip(pose_cols, pose_step, strict=True)
                        ]
                    )
                    for fi in again
                ]
            )
            idx = np.repeat(again, 1 + pose_cols.size)
            mats = evaluate(idx, *channels(batch, r_count, h_count)).reshape(
                again.size, 1 + pose_cols.size, k, 4, 4
            )
            evaluations += batch.shape[0]
            for n, fi in enumerate(again):
                base_m = np.repeat(mats[n, :1], pose_cols.size, axis=0)
                jf = (residual(base_m, mats[n, 1:], body, top)[:, : 4 * k] / pose_step[:, None]).T
                pinv_pose[fi] = weighted_pinv(jf)
            stalled[again] = 0
            alpha[again] = 1.0
        x = best_x.copy()
        r = best_r * alpha[:, None]
        dx = np.einsum("fdk,fk->fd", pinv_pose, r[:, : 4 * k])
        cur = _rotation().from_rotvec(x[:, :n_rv].reshape(-1, 3))
        step_rot = _rotation().from_rotvec(dx[:, :n_rv].reshape(-1, 3))
        x[:, :n_rv] = (cur * step_rot).as_rotvec().reshape(f, -1)
        x[:, pose_dofs[n_rv:]] += dx[:, n_rv : pose_dofs.size]
        x[:, helper_dofs] += dx[:, pose_dofs.size :]
        if pinv_loc is not None:
            x[:, loc_dofs] += r[:, 4 * k :] @ pinv_loc.T
    x = best_x
    q, s, loc, hl = channels(x, r_count, h_count)
    ok_d = worst_d <= 10 * opts.joint_tol or not opts.place
    if not (ok_d and worst_a <= 10 * opts.angle_tol):
        raise MatchError(
            f"the evaluated pose does not follow the line: joints {100 * worst_d:.2f} % of "
            f"body length and directions {np.degrees(worst_a):.2f}° off after {it} iterations "
            "(the controls cannot reach this shape; pick the chain's FK controls)"
        )
    return EvaluatedSolution(q, s, loc, hl, worst_d, worst_a, it, evaluations, used)
