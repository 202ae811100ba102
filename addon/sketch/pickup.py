"""Adopting strokes drawn in the viewport into a shot, and removing them.

A picked-up stroke is tried first (the shot must still solve with it), then
its curve is tagged with a new stroke id and a :class:`STC_StrokeRef` is added.
"""

from __future__ import annotations

import dataclasses

import bpy
import numpy as np

from ...stc_core.errors import StcError
from ...stc_core.strokes.roles import ROLES, TIMED_ROLES
from ..bridge import gpencil_io
from ..errors import SketchError
from .cache import store
from .canvas import (
    ID_ATTRIBUTE,
    canvas_of,
    curve_ints,
    gp_layer,
    primary_canvas,
    read_canvas,
    secondary_canvas,
    set_curve_id,
    unreadable_reason,
)
from .inputs import NewStroke, key_time
from .markers import place_markers
from .properties import DEFAULT_CAN_ANGLE, STC_Shot, STC_StrokeRef
from .solving import key_frame_from_curve, solve_sketch, suspended

__all__ = ["MIN_STROKE_POINTS", "pick_up_stroke", "remove_stroke"]

#: Fewest distinct 2D samples a picked-up stroke must have.
MIN_STROKE_POINTS = 3


def pick_up_stroke(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    role: str,
    frame: int | None = None,
    *,
    check: bool = True,
    timing: str = "FRAME",
) -> STC_StrokeRef:
    """Adopt the last stroke drawn on the shot's sketch (not seen yet) with *role*.

    The stroke is taken from the drawing shown at the current frame, on the
    shot's sketch, or for ``role='secondary'`` on the active secondary line's
    sketch. All unseen strokes there are marked seen. A new space-time curve
    replaces the old one (whose curve is deleted from the sketch). Key lines,
    secondary keys and twist cans get *frame* (default the current frame); with
    ``timing='CURVE'`` a key line drawn over the STC gets the frame of the
    nearest curve point instead (§5.1).

    Returns
    -------
    STC_StrokeRef
        The new stroke reference.

    Raises
    ------
    StcError
        No new stroke, it is too short, or (with *check*) the shot does not
        solve with it; nothing is changed then.
    """
    if role not in ROLES:
        # A script's mistake (the buttons only offer these): the table's names.
        raise SketchError(f"stroke role {role!r} cannot be sketched here (use {', '.join(ROLES)})")
    line = ""
    if role == "secondary":
        if not 0 <= shot.secondary_index < len(shot.secondaries):
            raise SketchError(f"{shot.name}: add a secondary line first")
        sec = shot.secondaries[shot.secondary_index]
        canvas, line = secondary_canvas(shot, sec), sec.name
    else:
        canvas = primary_canvas(scene, shot)
    errors: list[tuple[int, StcError]] = []
    got = read_canvas(canvas, None, only_unseen=True, errors=errors)
    assert canvas.sketch is not None  # read_canvas refuses a missing sketch
    last_bad = max(errors, key=lambda e: e[0], default=None)
    if got is not None and last_bad is not None and (not got[0] or got[0][-1][0] < last_bad[0]):
        # The newest stroke is the one meant; an older unreadable one does not block it.
        reason = unreadable_reason(last_bad[1])
        raise SketchError(f"{canvas.label}: the last stroke cannot be used ({reason})")
    if got is None or not got[0]:
        raise SketchError(
            f"{canvas.label}: no new stroke at frame {scene.frame_current}: draw one first"
        )
    pairs, drawing, fnum = got
    index, stroke = pairs[-1]
    # Named as the animator knows it, for any error the check raises about it.
    stroke = dataclasses.replace(stroke, label=f"{canvas.label}, the new stroke")
    if stroke.n_points < MIN_STROKE_POINTS or not stroke.curve("arc_length").length > 0:
        raise SketchError(
            f"{canvas.label}: the last stroke is too short ({stroke.n_points} distinct points)"
        )
    at = scene.frame_current if frame is None else int(frame)
    if role == "key" and timing == "CURVE":
        at = key_frame_from_curve(scene, shot, stroke)
    if role in TIMED_ROLES:
        key_time(shot, at)
    checked = None
    skipped: dict[int, str] = {}
    if check:
        new = NewStroke(role, stroke, at, line)
        checked = solve_sketch(scene, shot, extra=new, skipped=skipped)

    st = scene.stc
    uid = st.next_uid
    with suspended():
        # Tag the new curve first: removing an old curve shifts indices, not ids.
        set_curve_id(drawing, index, uid)
        gpencil_io.mark_seen(canvas.sketch, layer=canvas.layer, frame=fnum)
        if role == "stc":
            for i in reversed(range(len(shot.strokes))):
                if shot.strokes[i].role == "stc":
                    _remove_ref(scene, shot, i)
        # Attribute writes from Python do not tag the data-block: without this, undo
        # steps would not record the changed drawing.
        canvas.sketch.data.update_tag()
        st.next_uid = uid + 1
        ref = shot.strokes.add()
        ref.uid = uid
        ref.role = role
        ref.frame = at
        ref.gp_frame = fnum
        ref.line = line
        ref.angle = DEFAULT_CAN_ANGLE
        shot.stroke_index = len(shot.strokes) - 1
    if checked is not None:
        # The check solved the shot as it now is: keep it, so writing the keys needs no re-solve.
        store(scene, shot, *checked, skipped)
    return ref


def _remove_ref(scene: bpy.types.Scene, shot: STC_Shot, index: int) -> None:
    """Drop stroke reference *index* and delete its curve from its sketch."""
    ref = shot.strokes[index]
    try:
        canvas = canvas_of(scene, shot, ref)
        found = gpencil_io.drawing_at(gp_layer(canvas), ref.gp_frame)
    except StcError:
        found = None
    if found is not None:
        drawing = found[0]
        ids = curve_ints(drawing, ID_ATTRIBUTE)
        hit = np.flatnonzero(ids == ref.uid)
        if hit.size:
            drawing.remove_strokes(indices=[int(i) for i in hit])
            drawing.tag_positions_changed()
            assert canvas.sketch is not None  # gp_layer found its layer
            canvas.sketch.data.update_tag()
    shot.strokes.remove(index)
    shot.stroke_index = min(shot.stroke_index, len(shot.strokes) - 1)


def remove_stroke(scene: bpy.types.Scene, shot: STC_Shot, index: int) -> None:
    """Remove stroke *index* from the shot and its curve from the sketch."""
    if not 0 <= index < len(shot.strokes):
        raise SketchError(f"{shot.name}: it has {len(shot.strokes)} strokes, no stroke {index + 1}")
    with suspended():
        _remove_ref(scene, shot, index)
    place_markers(scene, shot)
