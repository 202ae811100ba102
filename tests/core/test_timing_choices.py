"""The parameterisation and "play as drawn" as solve choices (stc_core/solve.py).

A stroke drawn at 1 unit/s for the first half of its time and 3 units/s after
drives a four-bone chain along a path. The paper (§4) says the uniform
parameterisation turns drawing speed into squash and stretch and arc length
gives none; "play as drawn" makes the shot last as long as the drawing.
"""

from __future__ import annotations

import numpy as np
import pytest
from space_time_sketch.stc_core.dloa.surface import PLAY_AS_DRAWN, drawn_frame_range
from space_time_sketch.stc_core.errors import DloaError, StcError
from space_time_sketch.stc_core.matching.rig import RestPose, make_chain_rest_pose
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.shot.model import Keyframe, KeyframedBase, Shot, StcBase
from space_time_sketch.stc_core.solve import BakeSettings, prepare_shot, shot_frames, solve_shot
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import PARAMETERISATIONS, Stroke

FRONT = PlaneView([0, 0, 0], [1, 0, 0], [0, 0, 1])
FRONT_PLANE = Plane((0, 0, 0), (1, 0, 0), (0, 0, 1))
HZ = 120.0


def _chain() -> RestPose:
    j = np.zeros((5, 3))
    j[:, 2] = np.linspace(0.0, 1.5, 5)
    return make_chain_rest_pose(j)


def _stroke(speeds: tuple[float, float] = (1.0, 3.0), seconds: float = 6.0) -> Stroke:
    t = np.arange(int(seconds * HZ) + 1) / HZ
    v = np.where(t < 0.5 * seconds, speeds[0], speeds[1])
    s = np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) / HZ)])
    return Stroke(np.stack([s, 0.4 * np.sin(2 * np.pi * s / 4.0)], -1), times=t)


def _shot(stroke: Stroke, parameterisation: str = "uniform") -> Shot:
    base = StcBase(stroke, mode="path", body_length=0.5, parameterisation=parameterisation)  # type: ignore[arg-type]
    return Shot(base, plane=FRONT_PLANE, fps=24.0, frame_range=(1, 145))


def _slow_fast(shot: Shot, parameterisation: str | None) -> tuple[float, float]:
    """Mean length scale of the body in the slow half and in the fast half."""
    rig = _chain()
    settings = BakeSettings(frames=(1, 145), parameterisation=parameterisation)  # type: ignore[arg-type]
    (sol,) = solve_shot(shot, rig, (rig.names[0], rig.names[-1]), FRONT, settings)
    scales = np.asarray(sol.match.lengths / rig.lengths[None, :]).mean(axis=1)
    return float(scales[20:52].mean()), float(scales[92:124].mean())


def test_uniform_stretches_with_speed_and_arc_length_does_not() -> None:
    shot = _shot(_stroke())  # the shot's own parameterisation is uniform
    slow, fast = _slow_fast(shot, "uniform")
    assert fast / slow == pytest.approx(3.0, rel=0.05)
    slow, fast = _slow_fast(shot, "arc_length")
    assert fast / slow == pytest.approx(1.0, abs=0.02)
    # With no override the shot's own choice stands.
    own = _slow_fast(_shot(_stroke(), "arc_length"), None)
    assert own[1] / own[0] == pytest.approx(1.0, abs=0.02)


def test_time_parameterisation_has_no_speed_stretch_on_a_steady_timed_path() -> None:
    """Time and uniform agree when samples are evenly timed; with times the body's
    window covers equal time, so at 3x the speed the body covers 3x the curve."""
    slow, fast = _slow_fast(_shot(_stroke()), "time")
    assert fast / slow == pytest.approx(3.0, rel=0.05)


def test_every_parameterisation_is_accepted_and_others_are_refused() -> None:
    shot = _shot(_stroke())
    for p in PARAMETERISATIONS:
        prepared = prepare_shot(shot, 0.5, parameterisation=p)  # type: ignore[arg-type]
        assert isinstance(prepared.base, StcBase) and prepared.base.parameterisation == p
    with pytest.raises(DloaError, match="unknown parameterisation 'speed'"):
        BakeSettings(frames=(1, 2), parameterisation="speed")  # type: ignore[arg-type]


def test_time_parameterisation_of_an_untimed_stroke_names_the_stroke() -> None:
    stroke = Stroke([[0, 0], [1, 0.2], [2, 0]], label="path.json#0")
    with pytest.raises(StcError, match=r"path\.json#0: has no sample times"):
        prepare_shot(_shot(stroke), 0.5, parameterisation="time")


def test_play_as_drawn_lasts_the_drawing() -> None:
    stroke = _stroke(seconds=2.5)
    assert stroke.duration == pytest.approx(2.5)
    shot = _shot(stroke)
    # Starts where the shot does; end - start = duration x fps.
    assert shot_frames(shot, PLAY_AS_DRAWN, (10, 20), 24.0) == (1, 61)
    assert shot_frames(shot, PLAY_AS_DRAWN, (10, 20), 30.0) == (1, 76)
    no_range = Shot(shot.base, plane=FRONT_PLANE)
    assert shot_frames(no_range, PLAY_AS_DRAWN, (10, 20), 24.0) == (10, 70)
    # Explicit, the shot's own, the fallback: unchanged behaviour.
    assert shot_frames(shot, (5, 9), (10, 20), 24.0) == (5, 9)
    assert shot_frames(shot, None, (10, 20), 24.0) == (1, 145)
    assert shot_frames(no_range, None, (10, 20), 24.0) == (10, 20)
    with pytest.raises(DloaError, match="expected"):
        shot_frames(shot, "all", (10, 20), 24.0)


def test_play_as_drawn_needs_a_timed_curve() -> None:
    untimed = Shot(StcBase(Stroke([[0, 0], [1, 0.2], [2, 0]])), plane=FRONT_PLANE, name="hop")
    with pytest.raises(DloaError, match="hop: play as drawn: the space-time curve has no sample"):
        shot_frames(untimed, PLAY_AS_DRAWN, (1, 2), 24.0)
    key = Stroke([[0, 0], [0, 1]])
    keyed = Shot(
        KeyframedBase((Keyframe(key, 0.0), Keyframe(key, 1.0))), plane=FRONT_PLANE, name="k"
    )
    with pytest.raises(DloaError, match="k: play as drawn needs a space-time curve"):
        shot_frames(keyed, PLAY_AS_DRAWN, (1, 2), 24.0)
    with pytest.raises(DloaError, match="duration must be > 0"):
        drawn_frame_range(0.0, 24.0)
    with pytest.raises(DloaError, match="fps must be a positive"):
        drawn_frame_range(1.0, float("nan"))
