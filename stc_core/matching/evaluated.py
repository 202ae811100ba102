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
are each control's rotation vector (local, 3) and log uniform scale (1, with
stretch), plus the placement control's location (3); the features y are each
deformation bone's armature-space rotation (3) and log length (1), plus the
top bone's head (3). Every frame is solved at once: one evaluation of all
frames per iteration. For rotations about one axis (a planar DLOA) composed
local rotations add, so J is exact and the iteration converges in a few steps;
out of plane it converges linearly.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .._typing import FloatArray
from ..errors import MatchError

#: Evaluated matrices of the deformation line for control channels:
#: ``evaluate(frame_index (N,), quaternions (N, R, 4), scales (N, R, 3),
#: locations (N, 3))`` -> armature-space matrices ``(N, K, 4, 4)``.
Evaluator = Callable[[np.ndarray, FloatArray, FloatArray, FloatArray], FloatArray]

#: Finite-difference step for the Jacobian (radians, log scale, fraction of length).
_STEP = 1e-3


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
    ``location`` (F, 3) for the placement control; ``joint_error`` is the worst
    joint distance over body length, ``angle_error`` the worst bone direction
    error (radians), both on the last evaluation.
    """

    rotations: FloatArray
    scales: FloatArray
    location: FloatArray
    joint_error: float
    angle_error: float
    iterations: int
    evaluations: int


def _to_xyzw(q: FloatArray) -> FloatArray:
    return np.asarray(q[..., [1, 2, 3, 0]])


def _to_wxyz(q: FloatArray) -> FloatArray:
    return np.asarray(q[..., [3, 0, 1, 2]])


def channels(x: FloatArray, n_rot: int) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Quaternions (N, R, 4), scales (N, R, 3), location (N, 3) from unknowns x (N, 4R + 3)."""
    n = x.shape[0]
    rv = x[:, : 3 * n_rot].reshape(n, n_rot, 3)
    quat = _to_wxyz(Rotation.from_rotvec(rv.reshape(-1, 3)).as_quat().reshape(n, n_rot, 4))
    quat = np.where(quat[..., :1] < 0.0, -quat, quat)
    ls = x[:, 3 * n_rot : 4 * n_rot]
    scale = np.repeat(np.exp(ls)[..., None], 3, axis=-1)
    loc = x[:, 4 * n_rot :]
    return quat, scale, np.array(loc)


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

    Rotation errors are armature-space rotation vectors of ``R* R^T``; lengths
    are log ratios of the Y axes; the error of bone *top*'s head is divided by
    *scale_len*.
    """
    n, k = evaluated.shape[:2]
    re, le = _unit_axes(evaluated)
    rt, lt = _unit_axes(target)
    err = rt @ np.swapaxes(re, -1, -2)
    rv = Rotation.from_matrix(err.reshape(-1, 3, 3)).as_rotvec().reshape(n, k * 3)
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

    Raises
    ------
    MatchError
        If the controls do not move the deformation line at all (the Jacobian
        is zero) or the solve does not reach the tolerance.
    """
    opts = options or EvaluatedSolveOptions()
    tgt = np.asarray(target, dtype=np.float64)
    f = tgt.shape[0]
    body = float(np.sum(rest_lengths))
    nx = 4 * n_controls + 3
    active = np.ones(nx, dtype=bool)
    if not opts.stretch:
        active[3 * n_controls : 4 * n_controls] = False
    if not opts.place:
        active[4 * n_controls :] = False
    step = np.where(np.arange(nx) >= 4 * n_controls, _STEP * body, _STEP)

    # Jacobian at the rest pose of the controls, on the first frame.
    cols = np.flatnonzero(active)
    probes = np.zeros((1 + cols.size, nx))
    probes[np.arange(1, 1 + cols.size), cols] = step[cols]
    q, s, loc = channels(probes, n_controls)
    mats = evaluate(np.zeros(probes.shape[0], dtype=np.int64), q, s, loc)
    base = mats[:1]
    dy = np.stack([residual(base, mats[i : i + 1], body, top)[0] for i in range(1, mats.shape[0])])
    jac = (dy / step[cols][:, None]).T  # (ny, n_active)
    if not np.any(np.abs(jac) > 1e-9):
        raise MatchError("the picked controls do not move the body line's deformation bones")
    if not opts.place:
        jac[-3:] = 0.0
    pinv = np.linalg.pinv(jac, rcond=1e-6)
    evaluations = mats.shape[0]

    x = np.zeros((f, nx))
    frames = np.arange(f)
    worst_d = worst_a = np.inf
    it = 0
    for it in range(1, opts.max_iterations + 1):
        q, s, loc = channels(x, n_controls)
        ev = evaluate(frames, q, s, loc)
        evaluations += f
        dist, ang = joint_errors(ev, tgt, rest_lengths)
        worst_d, worst_a = float(dist.max()) / body, float(ang.max())
        if worst_d <= opts.joint_tol and worst_a <= opts.angle_tol:
            break
        if it == opts.max_iterations:
            break
        r = residual(ev, tgt, body, top)
        if not opts.place:
            r[:, -3:] = 0.0
        x[:, cols] += r @ pinv.T
    q, s, loc = channels(x, n_controls)
    if not (worst_d <= 10 * opts.joint_tol and worst_a <= 10 * opts.angle_tol):
        raise MatchError(
            f"the evaluated pose does not follow the line: joints {100 * worst_d:.2f} % of "
            f"body length and directions {np.degrees(worst_a):.2f}° off after {it} iterations "
            "(the controls cannot reach this shape; pick the chain's FK controls)"
        )
    return EvaluatedSolution(q, s, loc, worst_d, worst_a, it, evaluations)
