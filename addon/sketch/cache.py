"""The solve cache the viewport overlay draws from, one entry per shot.

An entry is current while the shot's :func:`signature` (every input of its
solve) is unchanged; the cache is dropped on undo, redo and file load.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import dataclass

import bpy

from ...stc_core.matching.view import View
from ...stc_core.solve import Solution
from ...stc_core.strokes.record import StrokeFile
from ...stc_core.strokes.stroke import Stroke
from . import timing
from .properties import STC_FollowThrough, STC_Shot

__all__ = [
    "CacheEntry",
    "Solved",
    "cached",
    "clear_cache",
    "signature",
    "store",
    "timing_changed",
]


@dataclass(frozen=True, eq=False)
class Solved:
    """One solved body line: the armature it keys, the solution, the view it was drawn in."""

    armature: bpy.types.Object
    solution: Solution
    view: View


@dataclass(frozen=True, eq=False)
class CacheEntry:
    """What the overlay draws for one shot: every solved body line, and the STC."""

    signature: tuple[Hashable, ...]
    solved: tuple[Solved, ...]
    stroke_file: StrokeFile
    skipped: tuple[tuple[int, str], ...] = ()
    timing: tuple[Hashable, ...] = ()

    @property
    def stc(self) -> Stroke | None:
        """The space-time curve the shot was solved from."""
        return next((r.stroke for r in self.stroke_file.strokes if r.role == "stc"), None)

    @property
    def solutions(self) -> tuple[Solution, ...]:
        return tuple(s.solution for s in self.solved)

    @property
    def view(self) -> View:
        """The view of the main line (the first solved)."""
        return self.solved[0].view


_cache: dict[tuple[str, int], CacheEntry] = {}
#: The time curve each shot's last solve failed with (by the same key).
_failed_timing: dict[tuple[str, int], tuple[Hashable, ...]] = {}


def clear_cache() -> None:
    """Forget every cached solution (after undo, redo or loading a file)."""
    _cache.clear()
    _failed_timing.clear()


def forget(scene: bpy.types.Scene, shot: STC_Shot) -> None:
    """Drop the cached solve of one shot (its solve failed, or it was deleted).

    The time curve it failed with is kept: editing that curve re-solves the shot
    (see :func:`timing_changed`).
    """
    _cache.pop((scene.name, shot.uid), None)
    _failed_timing[(scene.name, shot.uid)] = timing.fingerprint(shot)


def signature(shot: STC_Shot) -> tuple[Hashable, ...]:
    """Every input of the shot's solve, to tell whether a cached solve is current."""
    refs = tuple(
        (r.uid, r.role, r.frame, r.line, round(r.angle, 9), round(r.cycles, 9), round(r.width, 9))
        for r in shot.strokes
    )
    binds = tuple(
        (b.armature.name if b.armature else "", b.from_bone, b.to_bone) for b in shot.bindings
    )
    secs = tuple(
        (
            s.name,
            s.armature.name if s.armature else "",
            s.from_bone,
            s.to_bone,
            s.snap,
            tuple(s.plane_origin),
            tuple(s.plane_u),
            tuple(s.plane_v),
        )
        for s in shot.secondaries
    )
    cans = tuple((round(c.u, 9), round(c.angle, 9)) for c in shot.cans)
    follow = tuple(_follow_through(x.follow_through) for x in (shot, *shot.secondaries))
    render = shot.id_data.render  # a dynamics layer simulates in seconds
    return (
        shot.mode,
        shot.parameterisation,
        shot.play_as_drawn,
        shot.stretch,
        timing.fingerprint(shot),
        shot.volume,
        shot.frame_start,
        shot.frame_end,
        shot.view,
        shot.camera.name if shot.camera else "",
        tuple(shot.plane_origin),
        tuple(shot.plane_u),
        tuple(shot.plane_v),
        refs,
        binds,
        secs,
        cans,
        follow,
        render.fps / render.fps_base,
    )


def _follow_through(box: STC_FollowThrough) -> tuple[Hashable, ...]:
    if not box.enabled:
        return (False,)
    springs = tuple(round(x, 9) for x in (box.frequency, box.damping, box.falloff))
    return (True, *springs, box.pin_keys, box.anchor)


def cached(scene: bpy.types.Scene, shot: STC_Shot) -> CacheEntry | None:
    """The cached solve of *shot* if it is current, else None (never solves)."""
    entry = _cache.get((scene.name, shot.uid))
    if entry is None or entry.signature != signature(shot):
        return None
    return entry


def store(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    solved: list[Solved],
    sf: StrokeFile,
    skipped: Mapping[int, str] | None = None,
) -> None:
    """Cache a fresh solve of *shot* (*sf* is the strokes it was solved from).

    *skipped*: strokes left out of it, by uid, with the reason.
    """
    left_out = tuple(sorted((skipped or {}).items()))
    _failed_timing.pop((scene.name, shot.uid), None)
    _cache[(scene.name, shot.uid)] = CacheEntry(
        signature(shot), tuple(solved), sf, left_out, timing.fingerprint(shot)
    )


def timing_changed(scene: bpy.types.Scene, shot: STC_Shot) -> bool:
    """True if the shot's time curve was edited (in the Graph Editor) since its last solve.

    Since its last successful solve, or since a failed one: a curve refused
    (going back, say) and then mended re-solves the shot too.
    """
    key = (scene.name, shot.uid)
    entry = _cache.get(key)
    seen = entry.timing if entry is not None else _failed_timing.get(key)
    return seen is not None and seen != timing.fingerprint(shot)
