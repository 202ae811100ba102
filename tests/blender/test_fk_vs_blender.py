"""stc_core.fk.pose_matrices equals Blender's own pose evaluation (PoseBone.matrix).

Random quaternions, non-uniform scales and locations are set on every bone of
third-party (Rigify metarigs) and our own rigs, under every ``inherit_scale``
mode and with some ``use_inherit_rotation = False`` bones; Blender evaluates the
pose and the numpy FK must give the same armature-space matrices to 1e-4.
"""

from __future__ import annotations

import bpy
import numpy as np
import pytest
from rigs import INHERIT_SCALE_MODES, make_rig
from space_time_sketch.addon.bridge.keys import write_pose_action
from space_time_sketch.addon.bridge.rig_io import rest_pose_from_armature
from space_time_sketch.stc_core.matching.fk import pose_matrices

TOL = 1e-4
N_POSES = 3
RIGS = ("straight_chain", "offset_chain", "midroot", "cat", "basic_quadruped", "human")
# Each mode on every bone, then all modes mixed along the chains.
SCALE_SETUPS = (*INHERIT_SCALE_MODES, "MIXED")


def _prepare(ob: bpy.types.Object, setup: str, no_inherit_rotation: bool) -> None:
    for i, b in enumerate(ob.data.bones):
        b.inherit_scale = (
            INHERIT_SCALE_MODES[i % len(INHERIT_SCALE_MODES)] if setup == "MIXED" else setup
        )
        b.use_inherit_rotation = not (no_inherit_rotation and i % 4 == 2)
    for pb in ob.pose.bones:
        pb.rotation_mode = "QUATERNION"
        # The numpy FK does not model constraints; metarigs carry none, but be sure.
        while pb.constraints:
            pb.constraints.remove(pb.constraints[0])
    ob.location = (0.3, -1.0, 0.2)
    ob.rotation_euler = (0.1, 0.2, -0.4)


def _random_pose(rng: np.random.Generator, n: int) -> tuple[np.ndarray, ...]:
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    s = rng.uniform(0.5, 1.6, size=(n, 3))
    loc = rng.normal(scale=0.2, size=(n, 3))
    # Blender stores float32: give both sides exactly the same numbers.
    return tuple(a.astype(np.float32).astype(np.float64) for a in (q, s, loc))


def _blender_pose(ob: bpy.types.Object, q: np.ndarray, s: np.ndarray, loc: np.ndarray):
    """Set the pose on the names in armature.bones order and read PoseBone.matrix back."""
    pbs = ob.pose.bones
    pbs.foreach_set("rotation_quaternion", q.astype(np.float32).ravel())
    pbs.foreach_set("scale", s.astype(np.float32).ravel())
    pbs.foreach_set("location", loc.astype(np.float32).ravel())
    ob.update_tag(refresh={"DATA"})  # foreach_set does not tag the pose for evaluation
    bpy.context.view_layer.update()
    m = np.empty(len(pbs) * 16, dtype=np.float32)
    pbs.foreach_get("matrix", m)
    return m.reshape(len(pbs), 4, 4).transpose(0, 2, 1).astype(np.float64)


def _report(rest, err: np.ndarray, setup: str) -> str:
    """The worst bones, with what FK needs to know about them."""
    worst = np.argsort(err)[::-1][:5]
    lines = [f"inherit_scale setup {setup}: max error {err.max():.3g}"]
    for i in worst:
        if err[i] <= TOL:
            break
        p = int(rest.parents[i])
        lines.append(
            f"  {rest.names[i]}: err {err[i]:.3g}, inherit_scale {rest.inherit_scale[i]}, "
            f"connected {bool(rest.connected[i])}, inherit_rotation "
            f"{bool(rest.inherit_rotation[i])}, parent "
            f"{rest.names[p] if p >= 0 else None} ({rest.inherit_scale[p] if p >= 0 else '-'})"
        )
    return "\n".join(lines)


@pytest.mark.parametrize("setup", SCALE_SETUPS)
@pytest.mark.parametrize("rig", RIGS)
def test_fk_matches_blender(empty_scene: bpy.types.Scene, rig: str, setup: str) -> None:
    ob = make_rig(empty_scene, rig)
    _prepare(ob, setup, no_inherit_rotation=setup in ("FULL", "MIXED"))
    rest = rest_pose_from_armature(ob)
    # rest.names may be reordered; pose bones follow armature.bones order.
    pose_names = [pb.name for pb in ob.pose.bones]
    to_rest = np.array([pose_names.index(n) for n in rest.names])
    rng = np.random.default_rng(1234)
    n = len(pose_names)
    qs, ss, ls, got = [], [], [], []
    for _ in range(N_POSES):
        q, s, loc = _random_pose(rng, n)
        got.append(_blender_pose(ob, q, s, loc)[to_rest])
        qs.append(q[to_rest])
        ss.append(s[to_rest])
        ls.append(loc[to_rest])
    fk = pose_matrices(rest, np.stack(qs), np.stack(ss), np.stack(ls))
    blender = np.stack(got)
    err = np.abs(fk - blender).reshape(N_POSES, n, 16).max(axis=(0, 2))
    assert err.max() <= TOL, _report(rest, err, setup)


def test_rest_pose_reproduced_exactly(empty_scene: bpy.types.Scene) -> None:
    """At the identity pose Blender's PoseBone.matrix is matrix_local; FK must give it too.

    Blender builds ``matrix_local = parent.matrix_local @ offset`` in float32, so
    the rotations of deep bones are orthonormal only to ~1e-5; an FK that inverts
    the parent's rest matrix by transposing its rotation is off by that much.
    """
    for rig in ("basic_quadruped", "cat"):
        bpy.ops.wm.read_homefile(use_empty=True)
        ob = make_rig(bpy.context.scene, rig)
        rest = rest_pose_from_armature(ob)
        n = rest.n_bones
        q = np.zeros((1, n, 4))
        q[..., 0] = 1.0
        fk = pose_matrices(rest, q)[0]
        err = np.abs(fk - rest.matrices).reshape(n, 16).max(axis=1)
        assert err.max() <= 1e-6, _report(rest, err, f"{rig} rest pose")


def test_fk_matches_keys_evaluated_by_frame_set(empty_scene: bpy.types.Scene) -> None:
    """The whole loop: keys written by keys.py, evaluated by Blender, predicted by fk."""
    ob = make_rig(empty_scene, "midroot")
    _prepare(ob, "MIXED", no_inherit_rotation=True)
    rest = rest_pose_from_armature(ob)
    rng = np.random.default_rng(99)
    frames = np.array([1.0, 2.0, 3.0, 4.0])
    q = rng.normal(size=(4, rest.n_bones, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    s = rng.uniform(0.6, 1.4, size=(4, rest.n_bones, 3))
    write_pose_action(ob, list(rest.names), frames, q, s)
    fk = pose_matrices(rest, q, s)
    for k, f in enumerate(frames):
        empty_scene.frame_set(int(f))
        got = np.array([np.array(ob.pose.bones[nm].matrix) for nm in rest.names])
        err = np.abs(fk[k] - got).reshape(rest.n_bones, 16).max(axis=1)
        assert err.max() <= TOL, _report(rest, err, f"MIXED via keys, frame {f}")
