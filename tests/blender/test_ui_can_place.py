"""Placing a twist can by clicking on the space-time curve (paper Fig. 10)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import cache, inputs, keymap, solving
from space_time_sketch.operators.sketch import can_u_at
from space_time_sketch.stc_core.errors import StcError
from test_ui_support import ctx, stc_shot


def _through_camera(scene: bpy.types.Scene, cam: bpy.types.Object) -> Any:
    """A context whose 3D-view region looks through *cam*, the region the size of the frame."""
    r = scene.render
    w, h = (
        r.resolution_x * r.resolution_percentage // 100,
        r.resolution_y * r.resolution_percentage // 100,
    )
    depsgraph = bpy.context.evaluated_depsgraph_get()
    view = cam.matrix_world.normalized().inverted()
    win = cam.calc_matrix_camera(
        depsgraph, x=w, y=h, scale_x=r.pixel_aspect_x, scale_y=r.pixel_aspect_y
    )
    rv3d = SimpleNamespace(
        view_matrix=view,
        perspective_matrix=win @ view,
        is_perspective=cam.data.type == "PERSP",
        view_perspective="CAMERA",
    )
    return SimpleNamespace(
        scene=scene, region=SimpleNamespace(type="WINDOW", width=w, height=h), region_data=rv3d
    ), (w, h)


@pytest.mark.parametrize("u0", [0.15, 0.5, 0.83])
def test_a_click_on_the_curve_gives_the_can_its_curve_parameter(
    empty_scene: bpy.types.Scene, registered: None, u0: float
) -> None:
    _arm, cam, shot = stc_shot(empty_scene)
    context, (w, h) = _through_camera(empty_scene, cam)
    stc = next(r for r in inputs.shot_stroke_file(empty_scene, shot).strokes if r.role == "stc")
    point = stc.stroke.curve(stc.parameterisation).evaluate(u0)
    assert can_u_at(context, shot, (point[0] * w, point[1] * h)) == pytest.approx(u0, abs=2e-3)
    with pytest.raises(StcError, match="click on the space-time curve"):
        can_u_at(context, shot, (point[0] * w, point[1] * h + 0.3 * h))


def test_the_operator_keeps_one_can_per_place(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    _arm, _cam, shot = stc_shot(empty_scene)
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.4, angle=0.5) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.7, angle=-1.0) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.4, angle=0.25) == {"FINISHED"}
        with pytest.raises(RuntimeError, match="click on the space-time curve"):
            bpy.ops.stc.place_can("EXEC_DEFAULT")  # no click, no can
    cans = [(c.u, c.angle) for c in shot.cans]
    np.testing.assert_allclose(cans, [[0.4, 0.25], [0.7, -1.0]], atol=1e-6)


def test_cans_placed_on_the_curve_twist_the_body_along_its_length(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """Two cans at different places of the curve: γ differs along the body (Fig. 10)."""
    _arm, _cam, shot = stc_shot(empty_scene)
    assert not np.any(cache.cached(empty_scene, shot).solutions[0].twist)
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.45, angle=0.0) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.55, angle=1.5) == {"FINISHED"}
    twist = cache.cached(empty_scene, shot).solutions[0].twist  # (frames, s)
    assert np.ptp(twist, axis=1).max() == pytest.approx(1.5, abs=1e-6)
    assert twist.min() == pytest.approx(0.0, abs=1e-9) and twist.max() == pytest.approx(1.5)


def _twist(scene: bpy.types.Scene, shot: Any) -> np.ndarray:
    entry = cache.cached(scene, shot)
    assert entry is not None, shot.status
    return entry.solutions[0].twist  # (frames, s)


def test_the_panel_list_edits_and_deletes_cans(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """Editing a listed can's twist re-solves; deleting cans takes their twist away."""
    _arm, _cam, shot = stc_shot(empty_scene)
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.45, angle=0.0) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.55, angle=1.5) == {"FINISHED"}
    assert _twist(empty_scene, shot).max() == pytest.approx(1.5, abs=1e-6)
    shot.cans[1].angle = -0.75  # as the list's angle field does
    twist = _twist(empty_scene, shot)
    assert twist.min() == pytest.approx(-0.75, abs=1e-6) and twist.max() == pytest.approx(
        0.0, abs=1e-9
    )
    with ctx(empty_scene):
        shot.can_index = 0
        assert bpy.ops.stc.remove_can() == {"FINISHED"}
        assert [c.u for c in shot.cans] == [pytest.approx(0.55)]
        # One can alone: a constant twist along the curve, hence everywhere on the body.
        np.testing.assert_allclose(_twist(empty_scene, shot), -0.75, atol=1e-6)
        assert bpy.ops.stc.remove_can() == {"FINISHED"}
        assert len(shot.cans) == 0
        assert not bpy.ops.stc.remove_can.poll()
    assert not np.any(_twist(empty_scene, shot))


def test_cans_are_part_of_the_cached_solve(empty_scene: bpy.types.Scene, registered: None) -> None:
    """A can edited without a re-solve makes the cached solve stale; the refresh includes it."""
    _arm, _cam, shot = stc_shot(empty_scene)
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.5, angle=0.5) == {"FINISHED"}
    np.testing.assert_allclose(_twist(empty_scene, shot), 0.5, atol=1e-6)
    with solving.suspended():
        shot.cans[0].angle = 1.25
    assert cache.cached(empty_scene, shot) is None
    assert solving.refresh_cache(empty_scene) == 1
    np.testing.assert_allclose(_twist(empty_scene, shot), 1.25, atol=1e-6)
    with solving.suspended():
        shot.cans[0].u = 0.25
    assert cache.cached(empty_scene, shot) is None


def test_place_can_is_started_from_the_viewport_keymap(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """The entry is in the 3D View's main region; a panel (sidebar) region is refused."""
    items = [(km, kmi) for km, kmi in keymap.registered_items() if kmi.idname == "stc.place_can"]
    if bpy.context.window_manager.keyconfigs.addon is not None:
        assert len(items) == 1
        km, kmi = items[0]
        assert (km.name, km.space_type, km.region_type) == ("3D View", "VIEW_3D", "WINDOW")
        assert (kmi.type, kmi.ctrl, kmi.alt) == ("T", True, True)
    _arm, cam, shot = stc_shot(empty_scene)
    context, (w, h) = _through_camera(empty_scene, cam)
    context.region.type = "UI"
    with pytest.raises(StcError, match="from the 3D viewport"):
        can_u_at(context, shot, (0.5 * w, 0.5 * h))
    assert len(shot.cans) == 0


class _Row:
    """A layout row that records the properties drawn into it."""

    def __init__(self) -> None:
        self.props: list[tuple[object, str]] = []

    def row(self, **kwargs: object) -> _Row:
        return self

    def label(self, **kwargs: object) -> None:
        pass

    def prop(self, data: Any, name: str, **kwargs: object) -> None:
        assert name in data.bl_rna.properties, name
        self.props.append((data, name))


def test_a_can_is_moved_and_turned_in_the_list_and_the_shot_re_solves(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    """The cans list shows u and the twist as fields; editing u moves the can along the
    curve: the solve is then that of a can placed there (no placing again)."""
    from space_time_sketch.panels.main_panel import STC_UL_cans

    _arm, _cam, shot = stc_shot(empty_scene)
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.45, angle=0.0) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.55, angle=1.5) == {"FINISHED"}
    row = _Row()
    can = shot.cans[1]
    STC_UL_cans.draw_item(None, bpy.context, row, shot, can, 0, shot, "can_index")
    assert [name for data, name in row.props if data == can] == ["u", "angle"]
    before = cache.cached(empty_scene, shot).solutions[0].twist.copy()
    can.u = 0.75  # as the list's field sets it
    moved = cache.cached(empty_scene, shot).solutions[0].twist
    assert np.abs(moved - before).max() > 0.1  # re-solved
    can.angle = 0.5
    turned = cache.cached(empty_scene, shot).solutions[0].twist
    assert turned.max() == pytest.approx(0.5, abs=1e-6)
    # The same as placing the cans there from the start.
    turned = turned.copy()
    shot.cans.clear()
    with ctx(empty_scene):
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.45, angle=0.0) == {"FINISHED"}
        assert bpy.ops.stc.place_can("EXEC_DEFAULT", u=0.75, angle=0.5) == {"FINISHED"}
    placed = cache.cached(empty_scene, shot).solutions[0].twist
    np.testing.assert_allclose(placed, turned, atol=1e-9)
