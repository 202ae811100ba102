"""Application handlers: auto mode (pick up strokes as they are drawn) and cache upkeep.

Auto mode: a ``depsgraph_update_post`` handler notices geometry updates of a
shot's sketch object and (re)starts a short timer; only when the sketch has
been quiet for :data:`DEBOUNCE_SECONDS` does :func:`process_new_strokes` look
for strokes without the ``_stc_seen`` mark (the handler also fires while the
pen is still down). The picked-up stroke becomes the shot's next role
(``scene.stc.next_role``), the shot is re-solved and its keys rewritten, and an
undo step is pushed.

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
from . import cache, pickup, solving
from .properties import STC_Shot

__all__ = ["DEBOUNCE_SECONDS", "process_new_strokes"]

#: Quiet time after the last sketch update before new strokes are picked up.
DEBOUNCE_SECONDS = 0.35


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


@persistent
def _on_depsgraph(scene: bpy.types.Scene, depsgraph: bpy.types.Depsgraph) -> None:
    watched = _watched_data(scene)
    if not watched:
        return
    for update in depsgraph.updates:
        idb = update.id
        if update.is_updated_geometry and getattr(idb, "name", None) in watched:
            # Restart the quiet-time timer on every update while drawing.
            if bpy.app.timers.is_registered(_timer):
                bpy.app.timers.unregister(_timer)
            bpy.app.timers.register(_timer, first_interval=DEBOUNCE_SECONDS)
            return


def _refresh(*_args: object) -> None:
    cache.clear_cache()
    for scene in bpy.data.scenes:
        solving.refresh_cache(scene)


@persistent
def _on_load(*args: object) -> None:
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
    for name, fn in HANDLERS:
        lst = getattr(bpy.app.handlers, name)
        if fn not in lst:
            lst.append(fn)


def unregister() -> None:
    for name, fn in reversed(HANDLERS):
        lst = getattr(bpy.app.handlers, name)
        while fn in lst:
            lst.remove(fn)
    if bpy.app.timers.is_registered(_timer):
        bpy.app.timers.unregister(_timer)
    cache.clear_cache()
