"""Twist cans at space-time positions along the STC (paper §5.3, Fig. 10)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.path import PathFollowingDloa
from space_time_sketch.stc_core.errors import ShotError, StrokeFileError
from space_time_sketch.stc_core.io.shot_json import dumps_shot_json, loads_shot_json
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.shot.keys import Keyframe
from space_time_sketch.stc_core.shot.model import KeyframedBase, Shot, StcBase
from space_time_sketch.stc_core.shot.twist import TwistCan, TwistLayer
from space_time_sketch.stc_core.solve import BakeSettings, solve_shot
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
B = 0.3


def _stc() -> Stroke:
    x = np.linspace(0.0, 10.0, 201)
    return Stroke(np.stack([x, 0.8 * np.sin(0.7 * x)], -1), times=np.sqrt(x))


def _shot(*cans: TwistCan) -> Shot:
    return Shot(StcBase(_stc(), "path", b=B), (TwistLayer(cans),), plane=FRONT)


def test_two_cans_along_the_curve_twist_the_body_differently_along_s() -> None:
    shot = _shot(TwistCan(None, 0.0, u=0.4), TwistCan(None, 1.5, u=0.6))
    gamma = shot.evaluate().twist["primary"]
    base, _ = shot.base_dloa()
    assert isinstance(base, PathFollowingDloa)
    s = np.linspace(0.0, 1.0, 201)
    # At t = 0.5 the window covers [0.35, 0.65]: both cans are on the body at once.
    g = gamma.evaluate(s, [0.5])[0]
    assert np.ptp(g) == pytest.approx(1.5, abs=1e-9)
    # The can at u maps to the (s, t) where the window passes there: w(s*, t) = u.
    for u, angle in ((0.4, 0.0), (0.6, 1.5)):
        t = np.linspace(0.0, 1.0, 101)
        s_star = (u - t * (1 - B)) / B
        on = (s_star >= 0.0) & (s_star <= 1.0)
        assert on.sum() > 20
        assert_allclose(gamma.evaluate_at(s_star[on], t[on]), angle, atol=1e-9)
        assert_allclose(base.window(s_star[on], t[on]), u, atol=1e-12)


def test_a_can_along_the_curve_travels_back_along_the_body() -> None:
    """As the body moves forward, the twisted place moves from its head to its tail."""
    shot = _shot(TwistCan(None, 0.0, u=0.3), TwistCan(None, 2.0, u=0.5), TwistCan(None, 0.0, u=0.7))
    gamma = shot.evaluate().twist["primary"]
    s = np.linspace(0.0, 1.0, 401)
    t = np.array([0.3, 0.45, 0.6])
    peak_s = s[np.argmax(gamma.evaluate(s, t), axis=1)]
    assert np.all(np.diff(peak_s) < 0)
    assert_allclose(peak_s, (0.5 - t * (1 - B)) / B, atol=2.0 / 400)


def test_cans_along_the_curve_add_to_cans_at_times() -> None:
    along = (TwistCan(None, 0.4, u=0.2), TwistCan(None, 0.4, u=0.8))
    timed = TwistCan(0.5, 1.0, t=0.5)
    both = _shot(*along, timed).evaluate().twist["primary"]
    s = np.linspace(0.0, 1.0, 33)
    t = np.linspace(0.0, 1.0, 17)
    alone = _shot(timed).evaluate().twist["primary"].evaluate(s, t)
    assert_allclose(both.evaluate(s, t), alone + 0.4, atol=1e-12)


def test_the_drawn_point_gives_the_can_its_u() -> None:
    shot = _shot(TwistCan(None, 0.0, u=0.5))
    curve = _stc().curve("uniform")
    for u in (0.1, 0.37, 0.9):
        tangent = curve.evaluate(u + 1e-4) - curve.evaluate(u - 1e-4)
        normal = np.array([-tangent[1], tangent[0]]) / np.linalg.norm(tangent)
        assert shot.can_u(curve.evaluate(u) + 0.05 * normal) == pytest.approx(u, abs=1e-3)


def test_cans_along_the_curve_round_trip_through_a_shot_file() -> None:
    shot = _shot(TwistCan(None, 0.3, u=0.25), TwistCan(0.5, 1.0, t=0.2))
    text = dumps_shot_json(shot)
    cans = json.loads(text)["layers"][0]["cans"]
    assert cans[0] == {"angle": 0.3, "u": 0.25}
    back = loads_shot_json(text, "twist.json")
    s = np.linspace(0.0, 1.0, 33)
    t = np.linspace(0.0, 1.0, 17)
    assert_allclose(
        back.evaluate().twist["primary"].evaluate(s, t),
        shot.evaluate().twist["primary"].evaluate(s, t),
        atol=1e-12,
    )


@pytest.mark.parametrize(
    ("can", "match"),
    [
        ({"angle": 1.0, "u": 0.5, "s": 0.2}, "takes no 's'"),
        ({"angle": 1.0, "u": 1.5}, r"u must lie in \[0, 1\]"),
        ({"angle": 1.0, "u": 0.5, "t": 0.2}, "exactly one of 't', 'key' and 'u'"),
        ({"angle": 1.0, "t": 0.2}, r"cans\[0\]\.s: is required"),
    ],
)
def test_bad_cans_along_the_curve_are_refused_naming_the_field(can, match) -> None:
    doc = json.loads(dumps_shot_json(_shot(TwistCan(None, 0.3, u=0.25))))
    doc["layers"][0]["cans"] = [can]
    with pytest.raises(StrokeFileError, match=rf"twist\.json: layers\[0\]\..*{match}"):
        loads_shot_json(json.dumps(doc), "twist.json")


def test_cans_along_the_curve_need_a_path_following_base() -> None:
    keys = KeyframedBase(
        (Keyframe(Stroke([[0, 0], [1, 0]]), 0.0), Keyframe(Stroke([[0, 0], [0, 1]]), 1.0))
    )
    shot = Shot(keys, (TwistLayer((TwistCan(None, 1.0, u=0.5),)),), plane=FRONT)
    with pytest.raises(ShotError, match=r"path-following STC base.*keyframed"):
        shot.evaluate()


def _posed_twist(cans: tuple[TwistCan, ...]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t per frame, s of each bone's tail, twist of each posed bone about the body line).

    The twist is read on the posed bones: the angle about a bone's posed Y axis from its X
    axis without cans to its X axis with them (X with its shear towards Y taken out).
    """
    joints = np.zeros((9, 3))
    joints[:, 2] = np.linspace(0.0, 1.5, 9)
    rig = make_chain_rest_pose(joints)
    view = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
    poses = []
    for layers in ((), (TwistLayer(cans),)):
        (sol,) = solve_shot(
            Shot(StcBase(_stc(), "path", b=B), layers, plane=FRONT),
            rig,
            (rig.names[0], rig.names[-1]),
            view,
            BakeSettings(frames=(1, 49)),
        )
        assert sol.line_pose is not None
        poses.append(sol.line_pose[..., :3, :2])
    (flat, twisted) = poses
    y = twisted[..., 1] / np.linalg.norm(twisted[..., 1], axis=-1, keepdims=True)
    assert_allclose(flat[..., 1] / np.linalg.norm(flat[..., 1], axis=-1, keepdims=True), y)

    def across(x: np.ndarray) -> np.ndarray:
        x = x - np.einsum("fkd,fkd->fk", x, y)[..., None] * y
        return x / np.linalg.norm(x, axis=-1, keepdims=True)

    x0, x1 = across(flat[..., 0]), across(twisted[..., 0])
    angle = np.arctan2(
        np.einsum("fkd,fkd->fk", np.cross(x0, x1), y), np.einsum("fkd,fkd->fk", x0, x1)
    )
    tails = sol.body_line.s_values(rig, view)[[sol.body_line.tail_s_index(k) for k in range(8)]]
    return sol.t, tails, angle


def test_posed_bones_twist_as_the_cans_say_at_their_space_time_place() -> None:
    """γ measured on the posed bones: 0 where the window has not reached the can at u = 0.4,
    1.5 past the can at u = 0.6, in between as the cans interpolate in u, with the can's u at
    the s where the window passes it (w(s, t) = t (1 - b) + s b): it varies along the body."""
    t, tails, angle = _posed_twist((TwistCan(None, 0.0, u=0.4), TwistCan(None, 1.5, u=0.6)))
    w = t[:, None] * (1 - B) + tails[None, :] * B
    assert_allclose(angle, 1.5 * np.clip((w - 0.4) / 0.2, 0.0, 1.0), atol=1e-9)
    mid = int(np.argmin(np.abs(t - 0.5)))  # both cans on the body at once
    assert np.ptp(angle[mid]) == pytest.approx(1.5, abs=1e-9)
    assert np.all(np.diff(angle[mid]) >= -1e-12)
