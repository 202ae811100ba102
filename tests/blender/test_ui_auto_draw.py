"""Auto mode with Blender's real Draw tool: a stroke drawn by ``grease_pencil.brush_stroke``
in a headless 3D view is picked up once it is finished, once (§4).

The Draw tool's operator can be run from Python only where it has an ``exec``
callback: Blender 4.5 and 5.0 refuse ``EXEC_DEFAULT`` ("wm_operator_invoke:
invalid operator call 'GREASE_PENCIL_OT_brush_stroke'", the operator is modal
only), so there the test is skipped, saying so; auto mode is tested there with
a stand-in for the stroke's end (test_ui_session.py).
"""

from __future__ import annotations

from typing import Any

import bpy
import numpy as np
import pytest
from space_time_sketch.addon.sketch import handlers, shots
from test_ui_support import ctx, scene_with_rig


def _view() -> tuple[Any, Any, Any]:
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type == "VIEW_3D")
    region = next(r for r in area.regions if r.type == "WINDOW")
    return win, area, region


def _pen(region: Any, seed: int) -> list[dict[str, Any]]:
    """Mouse samples of an arc across the middle of the view, as the Draw tool records them."""
    n = 40
    u = np.linspace(0.0, 1.0, n)
    w, h = region.width, region.height
    x = w * (0.35 + 0.3 * u)
    y = h * (0.5 + (0.08 + 0.02 * seed) * np.sin(np.pi * u))
    return [
        {
            "name": "",
            "mouse": (float(x[i]), float(y[i])),
            "mouse_event": (float(x[i]), float(y[i])),
            "pressure": 1.0,
            "size": 10.0,
            "x_tilt": 0.0,
            "y_tilt": 0.0,
            "time": i / 120.0,
            "is_start": i == 0,
            "location": (0.0, 0.0, 0.0),
        }
        for i in range(n)
    ]


def _curves(sketch: Any) -> int:
    return int(sketch.data.layers["STC"].current_frame().drawing.attributes.domain_size("CURVE"))


def _draw(shot: Any, seed: int) -> set[str]:
    win, area, region = _view()
    sketch = shot.sketch
    with bpy.context.temp_override(
        window=win, area=area, region=region, active_object=sketch, object=sketch
    ):
        bpy.ops.wm.tool_set_by_id(name="builtin.brush")
        result: set[str] = bpy.ops.grease_pencil.brush_stroke(
            "EXEC_DEFAULT", True, stroke=_pen(region, seed), mode="NORMAL"
        )
    return result


def test_auto_mode_picks_up_a_stroke_of_the_real_draw_tool_once(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = "bone.000", "bone.007"
    with ctx(scene, arm):
        assert bpy.ops.stc.new_shot(view="CAMERA") == {"FINISHED"}
    shot = shots.active_shot(scene)
    st.auto_mode = True
    win, area, region = _view()
    with bpy.context.temp_override(window=win, area=area, region=region, scene=scene):
        assert bpy.ops.stc.draw() == {"FINISHED"}  # the panel's Draw button: Draw mode
    assert shot.sketch.mode == "PAINT_GREASE_PENCIL"
    result = _draw(shot, 0)
    if _curves(shot.sketch) == 0:
        pytest.skip(
            f"Blender {bpy.app.version_string}: grease_pencil.brush_stroke has no exec "
            f"(returned {result}; 'invalid operator call'): only modal, with real events"
        )
    assert bpy.context.window_manager.operators[-1].bl_idname == handlers.DRAW_OPERATOR
    bpy.context.view_layer.update()  # the depsgraph update after the stroke
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)
    handlers._timer()
    assert [r.role for r in shot.strokes] == ["stc"], shot.status
    assert "keyed 1 body line" in shot.status, shot.status  # picked up and solved
    first = shot.strokes[0].uid
    # The same finished stroke is never picked up again.
    for _ in range(2):
        scene.update_tag()
        bpy.context.view_layer.update()
        assert not bpy.app.timers.is_registered(handlers._timer)
    # The next stroke is: it replaces the curve.
    _draw(shot, 1)
    bpy.context.view_layer.update()
    assert bpy.app.timers.is_registered(handlers._timer)
    bpy.app.timers.unregister(handlers._timer)
    handlers._timer()
    assert [r.role for r in shot.strokes] == ["stc"] and shot.strokes[0].uid != first
