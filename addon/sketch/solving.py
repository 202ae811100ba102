"""Solving a sketched shot and writing its keys.

:func:`solve_sketch` builds the shot's :class:`~stc_core.shot.model.Shot` with
the core's one builder (:func:`~stc_core.shot.build.build_shot`) for each
binding and matches it with the core's solve steps; nothing is written.
:func:`resolve_shot` solves and rewrites only our own action on each bound
armature (:func:`keys.write_pose_action`, replace semantics; the user's action
is kept by ``keys``), then caches the solve for the overlay.

Within :func:`suspended`, property edits do not re-solve (batch edits).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from collections.abc import Callable, Iterator

import bpy

from ...stc_core import solve
from ...stc_core.dloa.classify import AUTO, MODE_SPECS
from ...stc_core.dloa.surface import drawn_frame_range
from ...stc_core.errors import StcError
from ...stc_core.matching.body_line import body_line_path
from ...stc_core.shot.build import build_shot
from ...stc_core.shot.common import PRIMARY
from ...stc_core.shot.model import EvaluatedShot, scaled_stroke
from ...stc_core.shot.twist import TwistCan, TwistLayer
from ...stc_core.strokes.record import StrokeFile
from ...stc_core.strokes.stroke import Stroke
from ..bridge import keys
from ..errors import SketchError
from .body_lines import check_body_line
from .cache import Solved, cached, forget, store
from .canvas import shot_strokes, shot_view
from .inputs import NewStroke, secondary_lines, shot_stroke_file, stroke_params
from .properties import STC_Shot

__all__ = [
    "bake_settings",
    "binding_id",
    "clear_keys",
    "drawn_frame_end",
    "is_suspended",
    "key_frame_from_curve",
    "on_motion_change",
    "refresh_cache",
    "resolve_shot",
    "solve_sketch",
    "suspended",
]

Report = Callable[[set[str], str], object]
"""An operator's ``self.report``."""

# -- suspending update callbacks --------------------------------------------------
_suspend_depth = 0


@contextlib.contextmanager
def suspended() -> Iterator[None]:
    """Within this block, property update callbacks do not re-solve (batch edits)."""
    global _suspend_depth
    _suspend_depth += 1
    try:
        yield
    finally:
        _suspend_depth -= 1


def is_suspended() -> bool:
    return _suspend_depth > 0


# -- solving -----------------------------------------------------------------------
def binding_id(shot: STC_Shot) -> str:
    """The ``keys`` binding id of the actions a shot writes (one action per armature)."""
    return f"stc-shot-{shot.uid}"


def bake_settings(shot: STC_Shot) -> solve.BakeSettings:
    """The shot's frame range and solve options."""
    return solve.BakeSettings(
        frames=(shot.frame_start, shot.frame_end),
        mode=shot.mode,
        parameterisation=shot.parameterisation,
        stretch=shot.stretch,
        volume=shot.volume,
    )


def solve_sketch(
    scene: bpy.types.Scene, shot: STC_Shot, extra: NewStroke | None = None
) -> tuple[list[Solved], StrokeFile]:
    """Solve every body line of *shot* (see :func:`.inputs.shot_stroke_file` for *extra*).

    For each binding the shot is built for that body line's drawn length
    (eq. 6; twist cans are placed on that line, the shot's cans on the curve,
    ``shot.cans``, join them), then prepared, evaluated and matched as
    :func:`stc_core.solve.solve_shot` does: a camera shot in the camera's
    isotropic screen space, its ``dloa_points`` mapped back to the frame.
    Secondary lines are matched on their own planes, to their own armatures,
    against the first binding's evaluated shot; on a camera shot they snap to
    the main line lifted to that binding's depth. A line's root is placed only
    when the hierarchy does not carry it (:func:`stc_core.solve.carried_by_hierarchy`).
    Nothing is written. Raises :class:`StcError` subclasses.
    """
    if not shot.bindings:
        raise SketchError(f"{shot.name}: no body line: add a binding")
    strokes = shot_strokes(scene, shot)
    sf = shot_stroke_file(scene, shot, extra, strokes)
    targets = secondary_lines(scene, shot, extra, strokes)
    view = shot_view(scene, shot)
    # Camera strokes are analysed in the camera's isotropic screen space.
    screen, scale = solve.screen_space(view)
    drawn = solve.scaled_stroke_file(sf, scale)
    settings = bake_settings(shot)
    params = stroke_params(shot)
    # Cans placed on the curve (``stc.place_can``), listed in the panel.
    cans_u = tuple(TwistCan(None, c.angle, u=c.u) for c in shot.cans)
    solved: list[Solved] = []
    first: EvaluatedShot | None = None
    for b in shot.bindings:
        rest = check_body_line(b.armature, b.from_bone, b.to_bone)
        assert b.armature is not None  # checked above
        bones = (b.from_bone, b.to_bone)
        length = solve.drawn_body_length(rest, bones, screen)
        path = body_line_path(rest, *bones)
        built = build_shot(
            drawn,
            mode=shot.mode,
            body_length=length,
            params=params,
            secondaries=[t.line for t in targets],
            twist_strokes=True,
            s_grid=solve.frame_grid(settings, path.n_bones)[2],
        )
        if cans_u:
            built = dataclasses.replace(built, layers=(*built.layers, TwistLayer(cans_u)))
        prepared = solve.prepare_shot(built, length, shot.mode, shot.parameterisation)
        root = path.plane_point(rest)
        if prepared.camera is not None:
            # Secondary lines snap to the main line on the plane through the body's
            # root facing the camera, where the matcher puts it.
            prepared.check_camera_snapping(screen.forward)
        lift = functools.partial(screen.unproject_to_plane, plane_point=root)
        evaluated = solve.evaluate_shot(prepared, lift)
        first = first or evaluated
        sol = solve.match_line(evaluated, PRIMARY, rest, bones, screen, settings)
        sol = dataclasses.replace(sol, dloa_points=sol.dloa_points / scale)
        solved.append(Solved(b.armature, sol, view))
    assert first is not None  # there is at least one binding
    for target in targets:
        rest = check_body_line(target.armature, *target.bones)
        assert target.armature is not None  # checked above
        # A line hanging off bones already posed is carried there by the hierarchy.
        moved = {
            rest.index(n)
            for done in solved
            if done.armature == target.armature
            for n in done.solution.bone_names
        }
        top = body_line_path(rest, *target.bones).top_bone
        place = not solve.carried_by_hierarchy(rest, top, moved)
        sol = solve.match_line(
            first, target.line.name, rest, target.bones, target.view, settings, place
        )
        solved.append(Solved(target.armature, sol, target.view))
    return solved, sf


def key_frame_from_curve(scene: bpy.types.Scene, shot: STC_Shot, stroke: Stroke) -> int:
    """The frame of a key line drawn over the STC: the time of the nearest curve point (§5.1)."""
    sf = shot_stroke_file(scene, shot)
    stcs = tuple(r for r in sf.strokes if r.role == "stc")
    if not stcs:
        raise SketchError(f"{shot.name}: no space-time curve to time the key line from")
    b = shot.bindings[0]
    rest = check_body_line(b.armature, b.from_bone, b.to_bone)
    # Timed in the camera's isotropic screen space, as the shot is solved.
    screen, scale = solve.screen_space(shot_view(scene, shot))
    line = body_line_path(rest, b.from_bone, b.to_bone)
    length = solve.projected_body_length(rest, line, screen)
    # Only the curve times the key, so a mode that ignores it (keys) classifies it.
    mode = shot.mode if MODE_SPECS[shot.mode].from_stc else AUTO
    curve_only = solve.scaled_stroke_file(dataclasses.replace(sf, strokes=stcs), scale)
    model = build_shot(curve_only, mode=mode, body_length=length)
    t_star = model.key_time(scaled_stroke(stroke, scale))
    return round(shot.frame_start + t_star * (shot.frame_end - shot.frame_start))


def drawn_frame_end(scene: bpy.types.Scene, shot: STC_Shot) -> int:
    """The end frame that plays *shot* as drawn: start + the curve's drawing time × fps."""
    sf = shot_stroke_file(scene, shot)
    stc = next((r.stroke for r in sf.strokes if r.role == "stc"), None)
    if stc is None or stc.duration is None:
        raise SketchError(f"{shot.name}: play as drawn needs a space-time curve with timing")
    fps = sf.fps or scene.render.fps / scene.render.fps_base
    return drawn_frame_range(stc.duration, float(fps), shot.frame_start)[1]


def resolve_shot(scene: bpy.types.Scene, shot: STC_Shot, report: Report | None = None) -> bool:
    """Re-solve *shot* and rewrite its keys on every bound armature.

    On failure nothing is written; the reason goes to ``shot.status`` and to
    ``report({'ERROR'}, reason)`` when *report* is given. Returns success.
    """
    try:
        if shot.play_as_drawn:
            end = drawn_frame_end(scene, shot)
            if end != shot.frame_end:
                with suspended():
                    shot.frame_end = end
        solved, sf = solve_sketch(scene, shot)
        by_armature: dict[str, list[solve.Solution]] = {}
        obs: dict[str, bpy.types.Object] = {}
        for item in solved:
            by_armature.setdefault(item.armature.name, []).append(item.solution)
            obs[item.armature.name] = item.armature
        for name, sols in by_armature.items():
            bones, frames, rot, scl, loc = solve.merge_solutions(sols)
            keys.write_pose_action(
                obs[name],
                bones,
                frames,
                rot,
                scl,
                locations=loc,
                action_name=f"STC {shot.name}",
                binding=binding_id(shot),
            )
    except StcError as exc:
        forget(scene, shot)
        with suspended():
            shot.status = str(exc)
        if report is not None:
            report({"ERROR"}, str(exc))
        return False
    store(scene, shot, solved, sf)
    with suspended():
        shot.kind = solved[0].solution.kind
        shot.status = f"{shot.kind}: keyed {len(solved)} body line(s)"
        for b in shot.bindings:
            b.status = "ok"
    return True


def on_motion_change(scene: bpy.types.Scene, shot: STC_Shot) -> None:
    """A motion input of *shot* changed: re-solve it and rewrite its keys (unless suspended)."""
    if is_suspended():
        return
    if shot.strokes:
        resolve_shot(scene, shot, report=None)


def refresh_cache(scene: bpy.types.Scene) -> int:
    """Solve (without writing keys) every shot of *scene* whose cached solve is stale.

    Run after loading a file, undo and redo, so the overlay has something to
    draw. Failures are left in ``shot.status``. Returns how many shots solved.
    """
    if not hasattr(scene, "stc"):
        return 0
    n = 0
    for shot in scene.stc.shots:
        if not shot.strokes or cached(scene, shot) is not None:
            continue
        try:
            solved, sf = solve_sketch(scene, shot)
        except StcError:
            continue
        store(scene, shot, solved, sf)
        n += 1
    return n


# -- clearing ---------------------------------------------------------------------------
def _armatures(shot: STC_Shot) -> list[bpy.types.Object]:
    obs = [b.armature for b in shot.bindings] + [s.armature for s in shot.secondaries]
    out: list[bpy.types.Object] = []
    for ob in obs:
        if ob is not None and ob not in out:
            out.append(ob)
    return out


def clear_keys(shot: STC_Shot) -> int:
    """Remove the shot's actions from its armatures, giving back the action they replaced.

    Returns how many armatures were cleared.
    """
    bid = binding_id(shot)
    done = 0
    for ob in _armatures(shot):
        ad = ob.animation_data
        if ad is None or not keys.is_stc_action(ad.action, bid):
            continue
        act = ad.action
        ad.action = None
        # Give back the action keys.write_pose_action parked on a muted track.
        for track in reversed(list(ad.nla_tracks)):
            if track.name.startswith(keys.PREVIOUS_TRACK_PREFIX) and track.strips:
                strip = track.strips[0]
                prev, slot = strip.action, strip.action_slot
                ad.nla_tracks.remove(track)
                ad.action = prev
                if slot is not None:
                    ad.action_slot = slot
                break
        if act.users == 0:
            bpy.data.actions.remove(act)
        done += 1
    return done
