"""Application handlers: auto mode (pick up strokes as they are drawn) and cache upkeep.

Auto mode: a stroke is picked up once it is finished, i.e. when the Draw
tool's operator (``GREASE_PENCIL_OT_brush_stroke``, registered when the pen is
lifted) is new at the top of the window manager's operator history. While the
pen is down, however long it rests, the stroke is not touched. Each finished
stroke is acted on once: undo clears the operator history, so the restored,
unseen stroke is not picked up again. The picked-up stroke becomes the shot's
next role (``scene.stc.next_role``), the shot is re-solved and its keys
rewritten, and an undo step is pushed.

A shot's time curve edited in the Graph Editor (:mod:`.timing`) re-solves the
shot on the next tick, as a key line's dragged marker moves its key.

``load_post``, ``undo_post`` and ``redo_post`` drop the cached solves (they
describe data that no longer exists) and solve again, without writing keys, so
the overlay shows the reopened or restored shot.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable

import bpy
import numpy as np
from bpy.app.handlers import persistent

from ...stc_core.errors import StcError
from ..bridge import gpencil_io
from . import cache, markers, pickup, solving
from .properties import STC_Shot

__all__ = ["DRAW_OPERATOR", "last_draw_stroke", "process_new_strokes", "retimed_shots"]

#: The Draw tool's operator: registered in ``WindowManager.operators`` when a stroke ends.
DRAW_OPERATOR = "GREASE_PENCIL_OT_brush_stroke"

#: The finished Draw-tool stroke already acted on (its operator's address), if any.
_handled_stroke: int | None = None


def last_draw_stroke() -> int | None:
    """The newest finished Draw-tool stroke: its operator's address, or None.

    Only the top of the operator history counts: once anything else ran after
    the stroke, the stroke has been dealt with (or was not meant for us).
    """
    wm = bpy.context.window_manager
    if wm is None or not len(wm.operators):
        return None
    last = wm.operators[-1]
    return int(last.as_pointer()) if last.bl_idname == DRAW_OPERATOR else None


def _watched_data(scene: bpy.types.Scene) -> set[str]:
    if not hasattr(scene, "stc") or not scene.stc.auto_mode:
        return set()
    sketches = [s.sketch for s in scene.stc.shots]
    sketches += [sec.sketch for s in scene.stc.shots for sec in s.secondaries]
    return {ob.data.name for ob in sketches if ob is not None}


def _target(scene: bpy.types.Scene, shot: STC_Shot) -> tuple[bpy.types.Object, str] | None:
    """(sketch, layer) the next stroke is expected on: the active secondary's for 'secondary'."""
    if scene.stc.next_role == "secondary":
        if not 0 <= shot.secondary_index < len(shot.secondaries):
            return None
        sec = shot.secondaries[shot.secondary_index]
        return (sec.sketch, sec.layer) if sec.sketch is not None else None
    return (shot.sketch, shot.layer) if shot.sketch is not None else None


def _has_unseen(sketch: bpy.types.Object, layer_name: str) -> bool:
    layer = sketch.data.layers.get(layer_name)
    fr = layer.current_frame() if layer is not None else None
    if fr is None:
        return False
    A = fr.drawing.attributes
    n = A.domain_size("CURVE")
    if n == 0:
        return False
    attr = A.get(gpencil_io.SEEN_ATTRIBUTE)
    if attr is None:
        return True
    seen = np.empty(n, dtype=np.int32)
    attr.data.foreach_get("value", seen)
    return bool(np.any(seen == 0))


def process_new_strokes(scene: bpy.types.Scene) -> int:
    """Pick up the newest unseen stroke of every auto-mode shot of *scene*; re-solve.

    Returns how many shots took a stroke. Errors (a stroke too short...) go to
    the shot's status; the strokes are then marked seen so they are not retried.
    """
    if not hasattr(scene, "stc") or not scene.stc.auto_mode:
        return 0
    taken = 0
    for shot in scene.stc.shots:
        target = _target(scene, shot)
        if target is None or not _has_unseen(*target):
            continue
        try:
            pickup.pick_up_stroke(scene, shot, scene.stc.next_role)
        except StcError as exc:
            shot.status = str(exc)
            with contextlib.suppress(StcError):
                gpencil_io.mark_seen(target[0], layer=target[1])
            continue
        solving.resolve_shot(scene, shot, reuse=True)
        taken += 1
    return taken


def _timer() -> None:
    scene = bpy.context.scene
    if scene is None:
        return None
    if process_new_strokes(scene):
        wm = bpy.context.window_manager
        window = wm.windows[0] if wm is not None and wm.windows else None
        try:
            if window is not None:
                with bpy.context.temp_override(window=window):
                    bpy.ops.ed.undo_push(message="Space-Time: use stroke")
            else:
                bpy.ops.ed.undo_push(message="Space-Time: use stroke")
        except RuntimeError:
            pass
    return None


def _follow_timer() -> None:
    scene = bpy.context.scene
    if scene is not None:
        markers.follow_markers(scene)
    return None


def retimed_shots(scene: bpy.types.Scene) -> list[STC_Shot]:
    """The solved shots of *scene* whose time curve was edited since their last solve."""
    if not hasattr(scene, "stc"):
        return []
    return [s for s in scene.stc.shots if s.strokes and cache.timing_changed(scene, s)]


def _retime_timer() -> None:
    scene = bpy.context.scene
    if scene is not None:
        for shot in retimed_shots(scene):
            solving.resolve_shot(scene, shot)
    return None


@persistent
def _on_depsgraph(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph) -> None:
    global _handled_stroke
    # A key line's marker was dragged: move the key (on the next tick, not inside the handler).
    if markers.markers_moved(scene) and not bpy.app.timers.is_registered(_follow_timer):
        bpy.app.timers.register(_follow_timer, first_interval=0.0)
    # A time curve edited in the Graph Editor: re-solve its shot, on the next tick.
    if retimed_shots(scene) and not bpy.app.timers.is_registered(_retime_timer):
        bpy.app.timers.register(_retime_timer, first_interval=0.0)
    if not _watched_data(scene):
        return
    stroke = last_draw_stroke()
    if stroke is None or stroke == _handled_stroke:
        return
    _handled_stroke = stroke
    # Data cannot be written from inside a depsgraph handler: act on the next tick.
    if not bpy.app.timers.is_registered(_timer):
        bpy.app.timers.register(_timer, first_interval=0.0)


def _refresh(*_args: object) -> None:
    cache.clear_cache()
    for scene in bpy.data.scenes:
        solving.refresh_cache(scene)


@persistent
def _on_load(*args: object) -> None:
    global _handled_stroke
    _handled_stroke = last_draw_stroke()
    _refresh()


@persistent
def _on_undo(*args: object) -> None:
    _refresh()


HANDLERS: tuple[tuple[str, Callable[..., None]], ...] = (
    ("depsgraph_update_post", _on_depsgraph),
    ("load_post", _on_load),
    ("undo_post", _on_undo),
    ("redo_post", _on_undo),
)


def register() -> None:
    global _handled_stroke
    # A stroke finished before the add-on was enabled is not picked up.
    _handled_stroke = last_draw_stroke()
    for name, fn in HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn not in lst:
            lst.append(fn)


def unregister() -> None:
    for name, fn in reversed(HANDLERS):
        lst = getattr(bpy.app.handlers, name)
        while fn in lst:
            lst.remove(fn)
    for timer in (_timer, _follow_timer, _retime_timer):
        if bpy.app.timers.is_registered(timer):
            bpy.app.timers.unregister(timer)
    cache.clear_cache()
