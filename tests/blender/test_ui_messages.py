"""Status-bar reports and the shot's status in the animator's words (§7): the shot, the stroke
by what it is and its order, frames as the timeline shows them; never ids, layers or paths."""

from __future__ import annotations

import contextlib
import re

import bpy
import numpy as np
import pytest
from rigs import straight_chain
from space_time_sketch.addon.sketch import shots
from test_ui_session import _set_times
from test_ui_support import arc_stroke_2d, ctx, draw_into_shot, key_stroke_2d, scene_with_rig

#: What an animator never needs to read: internal ids, layer names, data paths, role ids.
INTERNAL = {
    "the sketch layer": r"\bSTC\b",
    "a stroke by its index or id": r"\bstroke \d",
    "the sketch object": r"\bSketch\b",
    "a data path": r"\w/\w",
    "an id": r"\buid\b|\bid \d",
    "the binding": r"\bbinding",
    "the curve parameter": r"\bu = ",
    "a role id": r"\b(stc|secondary at|twist at|key at)\b|'(stc|key|wave|twist)'",
    "plural placeholders": r"\(s\)",
    "raw sample values": r"\d\.\d{5,}",
}
_REPORT = re.compile(r"^(Info|Warning|Error): (.*)$", re.MULTILINE)


def _internal_words(text: str) -> list[str]:
    return [what for what, pattern in INTERNAL.items() if re.search(pattern, text)]


def _press(scene: bpy.types.Scene, op: str, **kwargs: object) -> None:
    """A button as the panel runs it; an error report is a message too."""
    fn = getattr(bpy.ops.stc, op)
    with ctx(scene), contextlib.suppress(RuntimeError):
        fn(**kwargs)


class _Row:
    """Records the labels a list row draws."""

    def __init__(self) -> None:
        self.texts: list[str] = []

    def row(self, **kwargs: object) -> _Row:
        return self

    def label(self, text: str = "", **kwargs: object) -> None:
        self.texts.append(text)

    def prop(self, *args: object, **kwargs: object) -> None:
        pass


def _stroke_rows(shot: object) -> list[str]:
    """The strokes list's rows as the panel draws them."""
    from space_time_sketch.panels.main_panel import STC_UL_strokes

    row = _Row()
    for i, ref in enumerate(shot.strokes):  # type: ignore[attr-defined]
        STC_UL_strokes.draw_item(None, bpy.context, row, shot, ref, 0, shot, "stroke_index", i)
    return row.texts


def test_the_main_buttons_speak_the_animators_words(
    empty_scene: bpy.types.Scene, registered: None, capfd: pytest.CaptureFixture[str]
) -> None:
    scene = empty_scene
    arm, _cam = scene_with_rig(scene)
    st = scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = "bone.000", "bone.007"
    statuses: list[str] = []
    with ctx(scene, arm):
        bpy.ops.stc.new_shot(view="CAMERA")
    shot = shots.active_shot(scene)
    statuses.append(shot.status)
    _press(scene, "use_last_stroke", role="stc")  # nothing drawn yet
    draw_into_shot(scene, shot, *arc_stroke_2d())
    _press(scene, "use_last_stroke", role="stc")
    statuses.append(shot.status)
    scene.frame_set(20)
    pts, t = key_stroke_2d()
    curve = draw_into_shot(scene, shot, pts, t)
    _press(scene, "use_last_stroke", role="key")
    draw_into_shot(scene, shot, *key_stroke_2d(bend=-0.1))
    _press(scene, "use_last_stroke", role="key", timing="CURVE")
    _press(scene, "bake")
    # A broken key line: skipped, and named.
    bad = t.copy()
    bad[10] = bad[2]
    _set_times(shot.sketch, curve, bad.astype(np.float32))
    _press(scene, "bake")
    statuses.append(shot.status)
    _press(scene, "place_can", u=0.4)
    _press(scene, "add_binding")  # the same line again: refused
    wing = straight_chain(scene, n=4, name="Wing")
    _press(scene, "add_secondary", axis="RIGHT", armature=wing.name, from_bone="bone.000")
    _press(
        scene,
        "add_secondary",
        axis="RIGHT",
        armature=wing.name,
        from_bone="bone.000",
        to_bone="bone.003",
    )
    _press(scene, "use_last_stroke", role="secondary")  # nothing drawn on its plane
    rows = _stroke_rows(shot)
    assert rows == ["Space-Time Curve", "Key Line 1", "Key Line 2"], rows
    shot.stroke_index = 1
    _press(scene, "remove_stroke")
    statuses.append(shot.status)
    _press(scene, "clear")
    out = capfd.readouterr().out
    reports = [m.group(2) for m in _REPORT.finditer(out)]
    assert len(reports) >= 12, out  # every button above said something
    said = {text: _internal_words(text) for text in reports + statuses}
    assert {text: words for text, words in said.items() if words} == {}
    # The strokes are named by what they are, their order and their frame.
    assert any("key line 1 at frame 20" in r for r in reports), reports
    assert any(
        "skipped key line 1 at frame 20 (its timing goes back and forth)" in s for s in statuses
    ), statuses
    assert any("no new stroke at frame 20" in r for r in reports), reports
    assert any(r.startswith("Shot 1: cleared its keys on Chain") for r in reports), reports
