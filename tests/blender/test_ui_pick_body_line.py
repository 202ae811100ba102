"""A body line picked by clicking bones (first, then last; Esc cancels), and each shot and each
secondary line with its own From/To, never the New Shot picker's (§7)."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import bpy
import pytest
from bpy_extras import view3d_utils
from rigs import straight_chain
from space_time_sketch.addon.bridge import compat
from space_time_sketch.addon.sketch import cache
from space_time_sketch.operators.pick_body_line import STC_OT_pick_body_line
from space_time_sketch.operators.sketch import STC_OT_add_secondary
from test_ui_support import (
    ctx,
    pose_key_values,
    scene_with_rig,
    stc_shot,
)


class _Pick:
    """The pick operator's own steps on a stand-in instance (headless: no event loop)."""

    start = STC_OT_pick_body_line.start
    modal = STC_OT_pick_body_line.modal
    apply = STC_OT_pick_body_line.apply
    _say = STC_OT_pick_body_line._say

    def __init__(self, target: str, axis: str = "VIEW") -> None:
        self.target, self.axis = target, axis
        self.reports: list[tuple[str, str]] = []

    def report(self, kind: set[str], text: str) -> None:
        self.reports.append((next(iter(kind)), text))


def _view() -> tuple[Any, Any, Any, Any]:
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    rv3d = area.spaces.active.region_3d
    rv3d.view_perspective = "CAMERA"
    return win, area, region, rv3d


def _click_on(ob: Any, bone: str, region: Any, rv3d: Any) -> SimpleNamespace:
    """A left click on the middle of *bone* as drawn in the view (window coordinates)."""
    pb = ob.pose.bones[bone]
    mid = ob.matrix_world @ ((pb.head + pb.tail) / 2)
    x, y = view3d_utils.location_3d_to_region_2d(region, rv3d, mid)
    return _event("LEFTMOUSE", region.x + round(x), region.y + round(y))


def _event(kind: str, x: int = 0, y: int = 0) -> SimpleNamespace:
    return SimpleNamespace(type=kind, value="PRESS", mouse_x=x, mouse_y=y)


def _solved_shot(scene: bpy.types.Scene) -> tuple[Any, Any]:
    arm, _cam, shot = stc_shot(scene)  # bone.000 to bone.007: the whole chain
    return arm, shot


def test_click_first_then_last_bone_sets_the_new_shot_line(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    win, area, region, rv3d = _view()
    op = _Pick("NEW_SHOT")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        assert op.start(bpy.context) == "Click the first bone of the body line (Esc to cancel)"
        # Empty space: the pick waits, and says what to click.
        assert op.modal(bpy.context, _event("LEFTMOUSE", region.x + 2, region.y + 2)) == {
            "RUNNING_MODAL"
        }
        assert op.reports[-1] == ("WARNING", "No bone there: click a bone (Esc to cancel)")
        # Moving the mouse or the view passes through.
        assert op.modal(bpy.context, _event("MOUSEMOVE")) == {"PASS_THROUGH"}
        assert op.modal(bpy.context, _click_on(arm, "bone.002", region, rv3d)) == {"RUNNING_MODAL"}
        assert op.prompt == "bone.002 of Chain: now click the last bone (Esc to cancel)"
        assert op.modal(bpy.context, _click_on(arm, "bone.006", region, rv3d)) == {"FINISHED"}
    st = scene.stc
    assert (st.armature, st.from_bone, st.to_bone) == (arm, "bone.002", "bone.006")
    assert op.prompt == ""  # the status bar is given back
    assert op.reports[-1] == ("INFO", "New shots drive bone.002 -> bone.006 of Chain")


@pytest.mark.parametrize("key", ["ESC", "RIGHTMOUSE"])
def test_esc_cancels_the_pick_and_changes_nothing(
    empty_scene: bpy.types.Scene, registered: None, key: str
) -> None:
    scene = empty_scene
    arm, shot = _solved_shot(scene)
    before = pose_key_values(arm)
    win, area, region, rv3d = _view()
    op = _Pick("SHOT")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        op.start(bpy.context)
        assert op.modal(bpy.context, _click_on(arm, "bone.003", region, rv3d)) == {"RUNNING_MODAL"}
        assert op.modal(bpy.context, _event(key)) == {"CANCELLED"}
    b = shot.bindings[0]
    assert (b.from_bone, b.to_bone) == ("bone.000", "bone.007")
    assert pose_key_values(arm).keys() == before.keys()
    assert op.prompt == "" and "cancelled: nothing changed" in op.reports[-1][1]


def test_picking_the_shots_line_re_solves_it_and_leaves_the_picker_alone(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _solved_shot(scene)
    win, area, region, rv3d = _view()
    op = _Pick("SHOT")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        op.start(bpy.context)
        op.modal(bpy.context, _click_on(arm, "bone.001", region, rv3d))
        assert op.modal(bpy.context, _click_on(arm, "bone.004", region, rv3d)) == {"FINISHED"}
    b = shot.bindings[0]
    assert (b.from_bone, b.to_bone) == ("bone.001", "bone.004")
    st = scene.stc
    assert (st.from_bone, st.to_bone) == ("bone.000", "bone.007")  # the New Shot picker
    # Re-solved on the picked line.
    solution = cache.cached(scene, shot).solutions[0]
    assert solution.bone_names[0] == "bone.001" and "bone.000" not in solution.bone_names
    assert "keyed" in shot.status, shot.status


def _wing(scene: bpy.types.Scene) -> Any:
    wing = straight_chain(scene, n=4, name="Wing")
    wing.location = (0.6, 0.0, 0.5)
    bpy.context.view_layer.update()
    return wing


def test_a_secondary_line_has_its_own_bones(empty_scene: bpy.types.Scene, registered: None) -> None:
    scene = empty_scene
    arm, shot = _solved_shot(scene)
    wing = _wing(scene)
    with ctx(scene, wing):
        assert bpy.ops.stc.add_secondary(
            axis="RIGHT", armature=wing.name, from_bone="bone.000", to_bone="bone.002"
        ) == {"FINISHED"}
    sec = shot.secondaries[0]
    assert (sec.armature, sec.from_bone, sec.to_bone) == (wing, "bone.000", "bone.002")
    # Its bones are its own: the shot's line and the New Shot picker are untouched.
    assert (shot.bindings[0].armature, shot.bindings[0].to_bone) == (arm, "bone.007")
    assert (scene.stc.armature, scene.stc.to_bone) == (arm, "bone.007")
    win, area, region, rv3d = _view()
    op = _Pick("SECONDARY")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        op.start(bpy.context)
        op.modal(bpy.context, _click_on(wing, "bone.001", region, rv3d))
        assert op.modal(bpy.context, _click_on(wing, "bone.003", region, rv3d)) == {"FINISHED"}
    assert (sec.from_bone, sec.to_bone) == ("bone.001", "bone.003")
    assert (shot.bindings[0].from_bone, shot.bindings[0].to_bone) == ("bone.000", "bone.007")


def test_add_secondary_never_takes_the_new_shot_pickers_bones(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _solved_shot(scene)
    for pb in arm.pose.bones:
        compat.bone_select_set(arm, pb.name, False)
    # The picker says bone.000 -> bone.007 (the shot's line); nothing is selected.
    with ctx(scene, arm), pytest.raises(RuntimeError, match="choose the secondary line's bones"):
        bpy.ops.stc.add_secondary(axis="RIGHT")
    assert len(shot.secondaries) == 0


def test_a_picked_new_secondary_line_is_added_to_the_shot(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    _arm, shot = _solved_shot(scene)
    wing = _wing(scene)
    win, area, region, rv3d = _view()
    op = _Pick("NEW_SECONDARY", axis="RIGHT")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        assert op.start(bpy.context).startswith("Click the first bone of the new secondary line")
        op.modal(bpy.context, _click_on(wing, "bone.000", region, rv3d))
        assert op.modal(bpy.context, _click_on(wing, "bone.003", region, rv3d)) == {"FINISHED"}
    sec = shot.secondaries[0]
    assert (sec.armature, sec.from_bone, sec.to_bone) == (wing, "bone.000", "bone.003")


def test_the_last_bone_must_be_on_the_first_bones_rig(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _shot = _solved_shot(scene)
    wing = _wing(scene)
    win, area, region, rv3d = _view()
    op = _Pick("NEW_SHOT")
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        op.start(bpy.context)
        op.modal(bpy.context, _click_on(wing, "bone.001", region, rv3d))
        # A bone of the other rig is not a bone of this line: the pick keeps waiting.
        assert op.modal(bpy.context, _click_on(arm, "bone.005", region, rv3d)) == {"RUNNING_MODAL"}
        assert op.reports[-1] == ("WARNING", "No bone there: click a bone of Wing (Esc to cancel)")


def test_without_a_mouse_the_pick_says_it_needs_clicks(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    win, area, region, _rv3d = _view()
    # From a script there is no event to invoke with: Blender runs exec, which says why.
    with bpy.context.temp_override(window=win, area=area, region=region):
        with pytest.raises(RuntimeError, match="needs clicks in the 3D viewport"):
            bpy.ops.stc.pick_body_line("INVOKE_DEFAULT", target="NEW_SHOT")
        with pytest.raises(RuntimeError, match="needs clicks in the 3D viewport"):
            bpy.ops.stc.pick_body_line(target="NEW_SHOT")


def test_add_secondary_with_nothing_selected_hands_over_to_the_pick(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, shot = _solved_shot(scene)
    for pb in arm.pose.bones:
        compat.bone_select_set(arm, pb.name, False)
    op = SimpleNamespace(axis="RIGHT", armature="", from_bone="", to_bone="", reports=[])
    op.report = lambda kind, text: op.reports.append(text)
    win, area, region, _rv3d = _view()
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        result = STC_OT_add_secondary.invoke(op, bpy.context, _event("LEFTMOUSE"))
    # Headless there is no event for the pick to start with: it says so, nothing is added.
    assert result == {"CANCELLED"}
    assert op.reports and "needs clicks in the 3D viewport" in op.reports[-1]
    assert len(shot.secondaries) == 0
