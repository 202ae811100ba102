"""Over-sketched keys (paper §5.1) drawn as a user draws them: untimed, between frames,
from the other end, over a line that turns."""

from __future__ import annotations

import json

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.path import DEFAULT_B
from space_time_sketch.stc_core.dloa.polar import resample_line
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io.stroke_json import loads_stroke_json
from space_time_sketch.stc_core.matching.rig import make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.shot.build import build_shot
from space_time_sketch.stc_core.shot.keys import KeyLayer
from space_time_sketch.stc_core.shot.model import Shot, StcBase
from space_time_sketch.stc_core.solve import BakeSettings, Solution, solve_shot
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
FRONT_VIEW = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
RIG = make_chain_rest_pose([[0.0, 0.0, z] for z in np.linspace(0.0, 1.2, 7)])
LINE = ("bone.000", "bone.005")


def _wavy_stc() -> Stroke:
    x = np.linspace(0.0, 8.0, 161)
    return Stroke(np.stack([x, 0.5 * np.sin(x)], -1), times=x / 4.0)


def _bent_key(x0: float = 3.4) -> Stroke:
    """A key drawn along the path, tail to head, bent upright half way: unlike the base."""
    s = np.linspace(0.0, 1.0, 30)
    return Stroke(np.stack([x0 + 0.8 * np.clip(2 * s, 0, 1), 0.9 * np.clip(2 * s - 1, 0, 1)], -1))


def _body(sol: Solution, frame: int) -> np.ndarray:
    """Joints (K+1, 2) of the matched body line in the front plane at frame index ``frame``."""
    pose = sol.match.line_pose[frame]
    heads = pose[:, :3, 3]
    last = sol.match.line_bones[-1]
    tail = heads[-1] + pose[-1, :3, 1] * RIG.lengths[last]
    return np.vstack([heads, tail])[:, [0, 2]]


def _shape_error(points: np.ndarray, key: Stroke, s: np.ndarray) -> float:
    """Largest distance, after the best translation, from points at s to the key at s,
    over the key's length."""
    k = resample_line(key.points, 401)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(k, axis=0), axis=1))])
    at = np.stack([np.interp(s * arc[-1], arc, k[:, 0]), np.interp(s * arc[-1], arc, k[:, 1])], -1)
    d = points - at
    d -= d.mean(axis=0)
    return float(np.linalg.norm(d, axis=1).max() / arc[-1])


# -- (a) an untimed key in a file gets t* from where it was drawn -----------------------------
def _doc(strokes: list[dict]) -> str:
    plane = {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1]}
    return json.dumps({"format": "stc-stroke", "version": 1, "plane": plane, "strokes": strokes})


@pytest.mark.parametrize("u_star", [0.3, 0.5, 0.8])
def test_an_untimed_key_in_a_stroke_file_is_placed_where_it_was_drawn(u_star: float) -> None:
    x = np.linspace(0.0, 8.0, 81)
    stc = {"points": np.stack([x, 0 * x], -1).tolist(), "t": (x / 8).tolist()}
    key = {"points": [[8 * u_star - 0.3, 0.0], [8 * u_star + 0.3, 0.4]], "role": "key"}
    shot = build_shot(loads_stroke_json(_doc([stc, key]), "keys.json"))
    placed = shot.placed()
    layer = placed.layers[0]
    assert isinstance(layer, KeyLayer)
    # Path following: t* centres the window on u*, w(0.5, t*) = u* (eq. 5).
    t_star = (u_star - DEFAULT_B / 2) / (1 - DEFAULT_B)
    assert_allclose(layer.times, [t_star], atol=2e-3)
    # The final line at t* is the key, where it was drawn.
    line = placed.evaluate().dloas["primary"].evaluate(np.linspace(0, 1, 65), layer.times)[0]
    assert_allclose(line, resample_line(np.array(key["points"]), 65), atol=1e-9)


def test_an_untimed_key_without_an_stc_is_refused_naming_the_stroke() -> None:
    keys = [{"points": [[0, 0], [1, 0]], "role": "key", "time": 0.2}]
    keys.append({"points": [[0, 0], [0, 1]], "role": "key"})
    with pytest.raises(StrokeFileError, match=r"keys\.json: strokes\[1\]\.time: .*'stc'"):
        loads_stroke_json(_doc(keys), "keys.json")


# -- (b) the body takes the key's shape on the frame nearest t_k -------------------------------
@pytest.mark.parametrize("frames", [(1, 12), (1, 24), (1, 30)])
def test_the_body_takes_the_key_shape_on_the_frame_nearest_its_time(frames) -> None:
    key = _bent_key()
    shot = Shot(StcBase(_wavy_stc(), "path"), plane=FRONT).insert_key(key, 0.5)
    sol = solve_shot(shot, RIG, LINE, FRONT_VIEW, BakeSettings(frames=frames))[0]
    i = int(np.argmin(np.abs(sol.t - 0.5)))
    assert abs(sol.t[i] - 0.5) > 0.01  # t_k falls between frames
    assert _shape_error(_body(sol, i), key, sol.match.s_values) < 0.01


# -- (c) a key drawn head to tail does not flip the body ---------------------------------------
@pytest.mark.parametrize("t_key", [0.3, 0.62])
def test_a_key_drawn_from_the_other_end_is_reversed(t_key: float) -> None:
    stc = _wavy_stc()
    key = Stroke(resample_line(stc.points, 400)[120:170] + np.array([0.0, 0.3]))  # along the path
    back = Stroke(key.points[::-1])
    base = Shot(StcBase(stc, "path", b=0.15), plane=FRONT)
    fwd = base.insert_key(key, t_key).evaluate().dloas["primary"]
    rev = base.insert_key(back, t_key).evaluate().dloas["primary"]
    s = np.linspace(0.0, 1.0, 65)
    t = np.linspace(0.0, 1.0, 41)
    assert_allclose(rev.evaluate(s, t), fwd.evaluate(s, t), atol=1e-9)
    # The head (s = 1) stays ahead along the path, as in the base.
    at_key = fwd.evaluate(s, [t_key])[0]
    assert at_key[-1, 0] > at_key[0, 0]


# -- (d) no jumps within a blend ------------------------------------------------------------------
def _circling_base() -> Shot:
    a = np.linspace(0.0, 4.0 * np.pi, 400)
    return Shot(
        StcBase(Stroke(np.stack([2 * np.cos(a), 2 * np.sin(a)], -1)), "path", b=0.1), plane=FRONT
    )


def _max_steps(points: np.ndarray) -> np.ndarray:
    return np.linalg.norm(np.diff(points, axis=0), axis=-1).max(axis=-1)


@pytest.mark.parametrize("t_key", [0.5, 0.37])
def test_a_key_over_a_turning_line_blends_without_jumps(t_key: float) -> None:
    """The body turns twice over the shot: the key must follow its turns, not round them."""
    base = _circling_base()
    key = Stroke(np.stack([np.linspace(-0.5, 0.5, 20), np.full(20, 2.0)], -1))
    shot = base.insert_key(key, t_key)
    s = np.linspace(0.0, 1.0, 65)
    t = np.linspace(0.0, 1.0, 401)
    base_steps = _max_steps(base.evaluate().dloas["primary"].evaluate(s, t))
    final = shot.evaluate().dloas["primary"]
    steps = _max_steps(final.evaluate(s, t))
    lo, hi = shot.layers[0].intervals()[0]  # type: ignore[union-attr]
    inside = (t[1:] > lo) & (t[:-1] < hi)
    assert steps[inside].max() <= 3.0 * np.median(base_steps)
    # Frames evaluated alone or together give the same lines.
    some = t[::37]
    alone = np.stack([final.evaluate(s, [x])[0] for x in some])
    assert_allclose(alone, final.evaluate(s, some), atol=1e-9)
