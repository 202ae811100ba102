"""The shot model (paper §5): base + layer stack, key timing, secondary lines, re-drawing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_allclose
from space_time_sketch.stc_core.dloa.keyframed import KeyframedDloa
from space_time_sketch.stc_core.dloa.polar import polar_integrate, resample_line
from space_time_sketch.stc_core.errors import ShotError
from space_time_sketch.stc_core.io._common import package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.shot.build import build_shot
from space_time_sketch.stc_core.shot.keys import Keyframe, KeyLayer, SketchedKey, key_polar
from space_time_sketch.stc_core.shot.model import KeyframedBase, Shot, StcBase, snap_roots
from space_time_sketch.stc_core.shot.secondary import SecondaryLine
from space_time_sketch.stc_core.shot.twist import TwistCan, TwistLayer
from space_time_sketch.stc_core.shot.wave import WaveLayer
from space_time_sketch.stc_core.strokes.record import Plane
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = Plane((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
T = np.linspace(0.0, 1.0, 25)


def _stc(seed: int = 0, n: int = 120) -> Stroke:
    r = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    c = r.uniform(0.3, 0.8, size=2)
    return Stroke(np.stack([8.0 * u, c[0] * np.sin(2 * np.pi * u * (1 + c[1]))], -1))


def _straight_stc(length: float = 8.0) -> Stroke:
    return Stroke(np.stack([np.linspace(0.0, length, 81), np.zeros(81)], -1))


def _key(x0: float, seed: int = 1) -> Stroke:
    r = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 20)
    a = r.uniform(0.3, 1.0)
    return Stroke(np.stack([x0 + 1.5 * s, a * np.sin(np.pi * s) + 0.2 * s], -1))


def _wave() -> Stroke:
    x = np.linspace(0.0, 2.0, 81)
    return Stroke(np.stack([x, 0.15 * np.sin(2 * np.pi * x)], -1))


def _path_shot(stc: Stroke | None = None, **kw) -> Shot:
    base = StcBase(stc if stc is not None else _stc(), mode="path", b=0.2)
    return Shot(base, plane=FRONT, **kw)


# -- evaluation -----------------------------------------------------------------------------------
def test_base_only_shot_evaluates_to_the_base_on_its_grid():
    shot = _path_shot()
    base, _ = shot.base_dloa()
    final = shot.evaluate().dloas["primary"]
    s = np.linspace(0.0, 1.0, shot.n_segments + 1)
    assert_allclose(final.evaluate(s, T), base.evaluate(s, T), atol=1e-12)


def test_keyframed_base_from_a_stroke_file_matches_the_keyframed_dloa():
    sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    shot = build_shot(sf)
    assert isinstance(shot.base, KeyframedBase)
    times = [r.time for r in sf.strokes]
    ref = KeyframedDloa(times, [r.stroke.points for r in sf.strokes], n_points=65)
    final = shot.evaluate().dloas["primary"]
    assert_allclose(final.evaluate(ref.s_grid, T), ref.lines(T), atol=1e-12)


def test_shot_names_every_body_line_and_its_twist():
    sec = SecondaryLine("wing", (Keyframe(_key(0.0), 0.2),), Plane((1, 0, 0), (0, 1, 0), (0, 0, 1)))
    shot = _path_shot(
        secondaries=(sec,),
        layers=(TwistLayer((TwistCan(0.5, 0.7, t=0.5),), "wing"),),
        bindings={"primary": ("tail", "head"), "wing": ("wing.L", "wing_tip.L")},
    )
    ev = shot.evaluate()
    assert set(ev.dloas) == set(ev.twist) == {"primary", "wing"}
    assert_allclose(ev.twist["wing"].evaluate_at(0.5, 0.5), 0.7, atol=1e-12)
    assert_allclose(ev.twist["primary"].evaluate([0.0, 1.0], T), 0.0, atol=0)


# -- over-sketch timing (u* -> t*) ----------------------------------------------------------------
@pytest.mark.parametrize(("b", "mid_x"), [(0.2, 3.0), (0.25, 5.5), (0.1, 1.2)])
def test_key_time_centres_the_window_on_the_key(b, mid_x):
    """Straight arc-length STC of length 8: the key's midpoint at x gives u* = x / 8 and the
    time whose window is centred there, t* = (u* - b/2) / (1 - b)."""
    shot = Shot(StcBase(_straight_stc(), "path", b=b, parameterisation="arc_length"), camera="C")
    key = Stroke([[mid_x - 0.5, 0.3], [mid_x, 0.6], [mid_x + 0.5, 0.3]])
    t_star = shot.key_time(key)
    assert_allclose(t_star, (mid_x / 8.0 - b / 2) / (1 - b), atol=1e-12)
    centre = shot.base_dloa()[0].evaluate_at(0.5, t_star)
    assert_allclose(centre, [mid_x, 0.0], atol=1e-9)


def test_key_time_of_a_keyframed_base_is_the_best_match():
    sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    shot = build_shot(sf)
    base = shot.base_dloa()[0]
    target_t = 0.37
    line = base.evaluate(np.linspace(0.0, 1.0, 21), [target_t])[0]
    t_star = shot.key_time(Stroke(line))
    assert abs(t_star - target_t) <= 1.0 / 1000  # the search grid step


def test_inserting_a_key_sketched_over_the_stc_reaches_it_at_its_time():
    shot = _path_shot()
    key = _key(3.0)
    new = shot.insert_key(key, name="k")
    (layer,) = new.layers
    assert isinstance(layer, KeyLayer)
    tk = layer.keys[0].time
    assert tk == shot.key_time(key)
    line = new.evaluate().dloas["primary"].lines(np.array([tk]))[0]
    assert_allclose(line, resample_line(key.points, new.n_segments + 1), atol=1e-12)


def test_inserting_keys_keeps_them_in_one_time_ordered_layer_below_the_waves():
    shot = _path_shot(layers=(WaveLayer(_wave()),))
    shot = shot.insert_key(_key(5.0), 0.6).insert_key(_key(1.0), 0.2).insert_key(_key(3.0), 0.4)
    assert isinstance(shot.layers[0], KeyLayer)
    assert isinstance(shot.layers[1], WaveLayer)
    assert [k.time for k in shot.layers[0].keys] == [0.2, 0.4, 0.6]


def test_moving_a_key_returns_a_new_shot_with_the_key_reached_at_the_new_time():
    shot = _path_shot().insert_key(_key(1.0), 0.2).insert_key(_key(4.0), 0.6)
    moved = shot.move_key(1, 0.45)
    assert [k.time for k in shot.layers[0].keys] == [0.2, 0.6]  # the original is unchanged
    assert [k.time for k in moved.layers[0].keys] == [0.2, 0.45]
    line = moved.evaluate().dloas["primary"].lines(np.array([0.45]))[0]
    assert_allclose(line, resample_line(_key(4.0).points, moved.n_segments + 1), atol=1e-12)


@pytest.mark.parametrize(
    ("index", "time", "match"),
    [
        (1, 0.1, "order"),
        (0, 0.7, "order"),
        (0, 0.0, r"\(0, 1\)"),
        (1, 1.0, r"\(0, 1\)"),
        (1, float("nan"), "finite"),
        (2, 0.5, "no key"),
        (True, 0.5, "no key"),
    ],
)
def test_moving_a_key_validates_time_and_order(index, time, match):
    shot = _path_shot().insert_key(_key(1.0), 0.2).insert_key(_key(4.0), 0.6)
    with pytest.raises(ShotError, match=match):
        shot.move_key(index, time)


def test_moving_a_key_moves_the_cans_placed_on_it():
    shot = _path_shot().insert_key(_key(1.0), 0.3, name="up")
    shot = dataclasses.replace(
        shot, layers=(*shot.layers, TwistLayer((TwistCan(1.0, 0.9, key="up"),)))
    )
    moved = shot.move_key(0, 0.55)
    assert_allclose(moved.evaluate().twist["primary"].evaluate_at(1.0, 0.55), 0.9, atol=1e-12)


# -- non-destructive editing ----------------------------------------------------------------------
def test_redrawing_the_base_keeps_the_absolute_and_relative_layers():
    wave = WaveLayer(_wave(), cycles=2.0, width=0.3)
    twist = TwistLayer((TwistCan(0.2, 0.4, t=0.1), TwistCan(0.9, -0.3, t=0.8)))
    shot = _path_shot(layers=(wave, twist)).insert_key(_key(3.0), 0.4)
    redrawn = shot.with_base_stroke(_stc(seed=7))
    assert redrawn.layers == shot.layers
    assert redrawn.base.stroke == _stc(seed=7)

    final = redrawn.evaluate().dloas["primary"]
    n = redrawn.n_segments
    s_mid = (np.arange(n) + 0.5) / n
    # Absolute: at its time the key's shape replaces the (new) base; the wave, above it in
    # the stack, still adds its offsets there.
    key = key_polar(_key(3.0), n)
    at_key = final.psi(np.array([0.4]))
    dtheta = at_key.theta - key.theta - wave.offsets(s_mid, 0.4)
    assert_allclose(np.angle(np.exp(1j * dtheta)), 0.0, atol=1e-12)
    assert_allclose(at_key.lengths, key.lengths, atol=1e-12)
    assert_allclose(at_key.root, key.root, atol=1e-12)
    # Relative: outside the key's interval the wave adds the same offsets to the new base.
    lo, hi = redrawn.layers[0].intervals()[0]
    t = np.concatenate([np.linspace(0.0, lo, 5), np.linspace(hi, 1.0, 5)])
    new_base = redrawn.base_dloa()[0].polar(t, n)
    assert_allclose(
        final.psi(t).theta - new_base.theta, wave.offsets(s_mid, t[:, None]), atol=1e-12
    )
    # Twist is untouched.
    g = redrawn.evaluate().twist["primary"]
    assert_allclose(g.evaluate_at([0.2, 0.9], [0.1, 0.8]), [0.4, -0.3], atol=1e-12)


def test_a_key_layer_above_a_wave_reaches_the_key_exactly():
    key = SketchedKey(_key(3.0), 0.4)
    shot = _path_shot(layers=(WaveLayer(_wave()), KeyLayer((key,))))
    line = shot.with_base_stroke(_stc(seed=3)).evaluate().dloas["primary"].lines(np.array([0.4]))
    assert_allclose(line[0], resample_line(_key(3.0).points, shot.n_segments + 1), atol=1e-12)


def test_redrawing_needs_an_stc_base():
    sf = read_stroke_file(package_data_path("strokes", "keys.json"))
    with pytest.raises(ShotError, match="keyframed"):
        build_shot(sf).with_base_stroke(_stc())


# -- secondary lines ------------------------------------------------------------------------------
def _plane(normal_angle: float, tilt: float, x: float) -> Plane:
    """A plane through (x, 0, 0.3), its normal in the XY plane at ``normal_angle`` from +X,
    tilted by ``tilt`` about its in-plane horizontal axis."""
    n = np.array([np.cos(normal_angle), np.sin(normal_angle), 0.0])
    u = np.array([-np.sin(normal_angle), np.cos(normal_angle), 0.0])
    v = np.array([0.0, 0.0, 1.0])
    v = np.cos(tilt) * v + np.sin(tilt) * n
    return Plane((x, 0.0, 0.3), tuple(1.5 * u), tuple(0.7 * v))


def _wing_keys() -> tuple[Keyframe, ...]:
    a = Stroke([[0.0, 0.0], [0.5, 0.3], [1.0, 0.4]])
    b = Stroke([[0.0, 0.0], [0.5, -0.2], [0.9, -0.6]])
    return (Keyframe(a, 0.0), Keyframe(b, 0.25))


def _spanning_base() -> KeyframedBase:
    """A primary line over x in [0, 8] that waves up and down: every plane above cuts it."""
    x = np.linspace(0.0, 8.0, 40)
    return KeyframedBase(
        tuple(
            Keyframe(Stroke(np.stack([x, a * np.sin(x)], -1)), t)
            for t, a in ((0.0, 0.5), (0.4, -0.8), (1.0, 1.0))
        )
    )


def _point_polyline_distance(p: np.ndarray, poly: np.ndarray) -> float:
    a, b = poly[:-1], poly[1:]
    d = b - a
    x = np.clip(np.einsum("ij,ij->i", p - a, d) / np.einsum("ij,ij->i", d, d), 0.0, 1.0)
    return float(np.linalg.norm(a + x[:, None] * d - p, axis=-1).min())


@pytest.mark.parametrize(
    ("angle", "tilt", "x", "period"),
    [(0.0, 0.0, 2.5, None), (0.4, 0.2, 3.7, 0.5), (-0.7, -0.3, 5.1, 0.3), (1.2, 0.5, 4.2, None)],
)
def test_secondary_root_lies_on_the_primary_dloa_and_on_its_plane(angle, tilt, x, period):
    plane = _plane(angle, tilt, x)
    sec = SecondaryLine("wing", _wing_keys(), plane, period=period)
    shot = Shot(_spanning_base(), plane=FRONT, secondaries=(sec,))
    ev = shot.evaluate()
    primary, wing = ev.dloas["primary"], ev.dloas["wing"]
    t = np.linspace(0.0, 1.0, 41)
    roots, snapped = wing.roots(t)
    root2d = wing.evaluate(np.array([0.0]), t)[:, 0]
    assert_allclose(root2d, roots, atol=1e-12)
    root3d = plane.to_world(root2d)
    normal = np.asarray(plane.normal)
    primary3d = FRONT.to_world(primary.evaluate(primary.s_grid, t))
    assert snapped.all()
    for f in range(t.size):
        assert _point_polyline_distance(root3d[f], primary3d[f]) < 1e-9
    assert np.abs((root3d - np.asarray(plane.origin)) @ normal).max() < 1e-9


def test_secondary_shape_is_its_keys_translated_to_the_snapped_root():
    plane = _plane(0.3, 0.0, 3.0)
    sec = SecondaryLine("wing", _wing_keys(), plane)
    wing = _path_shot(secondaries=(sec,)).evaluate().dloas["wing"]
    line = wing.lines(np.array([0.25]))[0]
    key = resample_line(_wing_keys()[1].stroke.points, 65)
    assert_allclose(line - line[0], key - key[0], atol=1e-12)


def test_snap_falls_back_to_the_nearest_point_projected_when_the_plane_misses():
    far = Plane((100.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0))
    lines = np.array([[[0.0, 0.0], [1.0, 2.0], [2.0, 0.0]]])
    roots, ok = snap_roots(lines, FRONT, far, np.zeros((1, 2)))
    assert not ok[0]
    # Nearest parent point (2, 0, 0) projected onto x = 100: (100, 0, 0) -> (0, 0) on `far`.
    assert_allclose(far.to_world(roots), [[100.0, 0.0, 0.0]], atol=1e-12)


def test_unsnapped_secondary_line_is_its_own_keyframed_line():
    sec = SecondaryLine("wing", _wing_keys(), _plane(0.0, 0.0, 3.0), snap=False)
    wing = Shot(StcBase(_stc(), "path", b=0.2), camera="Cam", secondaries=(sec,)).evaluate()
    line = wing.dloas["wing"].lines(np.array([0.0]))[0]
    assert_allclose(line, resample_line(_wing_keys()[0].stroke.points, 65), atol=1e-12)


# -- validation -----------------------------------------------------------------------------------
def _sec(name: str = "wing", parent: str = "primary") -> SecondaryLine:
    return SecondaryLine(name, _wing_keys(), _plane(0.0, 0.0, 3.0), parent)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"layers": (WaveLayer(_wave(), body_line="tail"),)}, "unknown body line"),
        ({"bindings": {"tail": ("a", "b")}}, "unknown body line"),
        ({"bindings": {"primary": ("a", "")}}, "from_bone"),
        ({"bindings": {"primary": "ab"}}, "from_bone"),
        ({"secondaries": (_sec(), _sec())}, "two body lines"),
        ({"secondaries": (_sec("a", "b"), _sec("b"))}, "parent"),
        ({"n_segments": 0}, "n_segments"),
        ({"fps": -1.0}, "fps"),
        ({"frame_range": (10, 1)}, "frame_range"),
        ({"layers": (TwistLayer((TwistCan(0.5, 1.0, key="nope"),)),)}, "no key"),
    ],
)
def test_inconsistent_shots_are_refused(kwargs, match):
    with pytest.raises(ShotError, match=match):
        _path_shot(**kwargs)


def test_a_can_on_an_ambiguous_key_name_is_refused():
    shot = _path_shot().insert_key(_key(1.0), 0.2, name="up").insert_key(_key(4.0), 0.6, name="up")
    with pytest.raises(ShotError, match="no key named 'up'"):
        dataclasses.replace(
            shot, layers=(*shot.layers, TwistLayer((TwistCan(1.0, 0.5, key="up"),)))
        )


def test_snapping_in_a_camera_shot_needs_the_body_depth():
    shot = Shot(StcBase(_stc(), "path"), camera="Cam", secondaries=(_sec(),))
    with pytest.raises(ShotError, match=r"'wing'.*camera 'Cam' needs the body's depth"):
        shot.evaluate()


DEPTH = np.array([0.0, 2.0, 0.0])


def test_snapping_in_a_camera_shot_lifts_the_main_line_with_the_given_depth():
    """Lifted onto a plane facing the camera (here y = 2), the main line is cut by the wing's."""
    shot = Shot(_spanning_base(), camera="Cam", secondaries=(_sec(),))
    lift = FRONT.to_world  # an orthographic camera looking along +Y, the body at y = 0
    ev = shot.evaluate(lambda lines: lift(lines) + DEPTH)
    plane = _sec().plane
    t = np.linspace(0.0, 1.0, 21)
    roots, snapped = ev.dloas["wing"].roots(t)
    assert snapped.all()
    root3d = plane.to_world(roots)
    assert_allclose((root3d - plane.origin) @ np.asarray(plane.normal), 0.0, atol=1e-12)
    main = ev.dloas["primary"].evaluate(np.linspace(0.0, 1.0, 65), t)
    for f in range(t.size):
        lifted = lift(main[f]) + DEPTH
        assert _point_polyline_distance(root3d[f], lifted) < 1e-9


def test_a_camera_shot_refuses_a_snapped_plane_facing_the_camera():
    facing = Plane((0.0, 1.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.05, 1.0))
    shot = Shot(
        _spanning_base(), camera="Cam", secondaries=(SecondaryLine("wing", _wing_keys(), facing),)
    )
    with pytest.raises(ShotError, match=r"'wing'.*from the plane of 'primary'"):
        shot.check_camera_snapping([0.0, 1.0, 0.0])
    shot.check_camera_snapping([1.0, 0.0, 0.0])


def test_bad_base_parameters_are_refused():
    with pytest.raises(ShotError, match="mode"):
        StcBase(_stc(), "spin")
    with pytest.raises(ValueError, match="b must be"):
        StcBase(_stc(), b=1.5)
    with pytest.raises(ShotError, match="increasing"):
        KeyframedBase((Keyframe(_key(0.0), 0.5), Keyframe(_key(1.0), 0.5)))


def test_layered_lines_are_finite_and_independent_of_the_frame_batch():
    shot = _path_shot(layers=(WaveLayer(_wave(), cycles=3.0),)).insert_key(_key(2.0), 0.3)
    d = shot.evaluate().dloas["primary"]
    many = d.lines(T)
    assert np.isfinite(many).all()
    assert_allclose(np.stack([d.lines(T[i : i + 1])[0] for i in range(T.size)]), many, atol=1e-12)
    p = d.psi(T)
    assert_allclose(polar_integrate(p.theta, p.lengths, p.root), many, atol=1e-12)


@pytest.mark.parametrize("tilt_deg", [0.0, 4.0, -9.5])
def test_a_snapped_secondary_plane_nearly_parallel_to_the_main_one_is_refused(tilt_deg):
    a = np.radians(tilt_deg)
    near_front = Plane((0.0, 1.0, 0.0), (np.cos(a), np.sin(a), 0.0), (0.0, 0.0, 1.0))
    sec = SecondaryLine("wing", _wing_keys(), near_front)
    with pytest.raises(ShotError, match=r"wing.*from the plane of 'primary'.*snapping off"):
        _path_shot(secondaries=(sec,))
    # Unsnapped, or cut at a real angle, the same line is accepted.
    _path_shot(secondaries=(dataclasses.replace(sec, snap=False),))
    b = np.radians(12.0)
    tilted = Plane((0.0, 1.0, 0.0), (np.cos(b), np.sin(b), 0.0), (0.0, 0.0, 1.0))
    _path_shot(secondaries=(dataclasses.replace(sec, plane=tilted),))
