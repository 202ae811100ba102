"""Solving a sketched shot and writing its keys.

:func:`solve_sketch` builds the shot's :class:`~stc_core.shot.model.Shot` with
the core's one builder (:func:`~stc_core.shot.build.build_shot`) for each
binding and matches it with the core's solve steps; nothing is written.
:func:`resolve_shot` solves and rewrites, in place, the shot's own action on
each bound armature, played by the shot's NLA strip over its frame range
(:mod:`..bridge.shot_strips`): shots on one rig compose and the animator's
active action keeps playing. The solve is then cached for the overlay.

The space-time curve is retimed by the shot's time curve (:mod:`.timing`) before
the solve; a bake shows its progress (:func:`progress`: one step per body line
solved and per armature keyed), ended on an error too.

Within :func:`suspended`, property edits do not re-solve (batch edits).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
from collections.abc import Callable, Iterator
from typing import Any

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
from ..bridge import compat, keys, rig_io, shot_strips
from ..errors import SketchError
from .body_lines import check_body_line
from .cache import Solved, cached, forget, store
from .canvas import shot_strokes, shot_view
from .inputs import (
    NewStroke,
    dynamics_layers,
    secondary_lines,
    shot_stroke_file,
    skipped_text,
    stroke_params,
)
from .markers import place_markers
from .properties import STC_Shot
from .timing import follow_frame_range

__all__ = [
    "bake_settings",
    "binding_id",
    "clear_keys",
    "drawn_frame_end",
    "is_suspended",
    "key_frame_from_curve",
    "kind_label",
    "on_motion_change",
    "progress",
    "refresh_cache",
    "resolve_shot",
    "shot_armatures",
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


# -- progress of a bake --------------------------------------------------------------
def _window_manager() -> Any:
    """The window manager whose progress cursor shows a bake (None without a window)."""
    return bpy.context.window_manager


@contextlib.contextmanager
def progress(total: int) -> Iterator[Callable[[], None]]:
    """``wm.progress_begin``/``update``/``end`` around a bake of *total* steps.

    Yields a function to call after each step. The progress is ended however the
    block exits, an error included, so the cursor never stays a counter.
    """
    wm = _window_manager()
    if wm is None:
        yield lambda: None
        return
    done = [0]

    def step() -> None:
        done[0] += 1
        wm.progress_update(min(done[0], total))

    wm.progress_begin(0, max(total, 1))
    try:
        yield step
    finally:
        wm.progress_end()


# -- solving -----------------------------------------------------------------------
def binding_id(shot: STC_Shot) -> str:
    """The ``keys`` binding id of the actions a shot writes (one action per armature)."""
    return f"stc-shot-{shot.uid}"


def bake_settings(shot: STC_Shot, scene: bpy.types.Scene) -> solve.BakeSettings:
    """The shot's frame range and solve options, at the scene's frame rate (a dynamics
    layer simulates in seconds)."""
    return solve.BakeSettings(
        frames=(shot.frame_start, shot.frame_end),
        fps=scene.render.fps / scene.render.fps_base,
        mode=shot.mode,
        parameterisation=shot.parameterisation,
        stretch=shot.stretch,
        volume=shot.volume,
    )


def solve_sketch(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    extra: NewStroke | None = None,
    skipped: dict[int, str] | None = None,
    step: Callable[[], None] | None = None,
) -> tuple[list[Solved], StrokeFile]:
    """Solve every body line of *shot* (see :func:`.inputs.shot_stroke_file` for *extra*).

    For each binding the shot is built for that body line's drawn length
    (eq. 6; twist cans are placed on that line, the shot's cans on the curve,
    ``shot.cans``, join them; each body line whose Follow-through box is on
    gets a dynamics layer on top, :func:`.inputs.dynamics_layers`, simulated
    over the shot's seconds at the scene's fps), then prepared, evaluated and matched as
    :func:`stc_core.solve.solve_shot` does: a camera shot in the camera's
    isotropic screen space, its ``dloa_points`` mapped back to the frame.
    Secondary lines are matched on their own planes, to their own armatures,
    against the first binding's evaluated shot; on a camera shot they snap to
    the main line lifted to that binding's depth. A line's root is placed only
    when the hierarchy does not carry it (:func:`stc_core.solve.carried_by_hierarchy`).
    Nothing is written. Raises :class:`StcError` subclasses. A stroke that cannot
    be read is left out, its uid and the reason put in *skipped*: it affects only
    itself. *step* is called after each body line is matched (a bake's progress).
    """
    if not shot.bindings:
        raise SketchError(f"{shot.name}: no body line: add one under Driven Body Lines")
    skipped = {} if skipped is None else skipped
    strokes = shot_strokes(scene, shot, skipped)
    sf = shot_stroke_file(scene, shot, extra, strokes, skipped)
    targets = secondary_lines(scene, shot, extra, strokes, skipped)
    view = shot_view(scene, shot)
    # Camera strokes are analysed in the camera's isotropic screen space.
    screen, scale = solve.screen_space(view)
    drawn = solve.scaled_stroke_file(sf, scale)
    settings = bake_settings(shot, scene)
    params = stroke_params(shot)
    # Cans placed on the curve (``stc.place_can``), listed in the panel.
    cans_u = tuple(TwistCan(None, c.angle, u=c.u) for c in shot.cans)
    # Follow-through boxes: on top of each body line's stack.
    dynamics = dynamics_layers(shot, {t.line.name for t in targets})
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
        if dynamics:
            built = dataclasses.replace(built, layers=(*built.layers, *dynamics))
        prepared = solve.prepare_shot(built, length, shot.mode, shot.parameterisation)
        root = path.plane_point(rest)
        if prepared.camera is not None:
            # Secondary lines snap to the main line on the plane through the body's
            # root facing the camera, where the matcher puts it.
            prepared.check_camera_snapping(screen.forward)
        lift = functools.partial(screen.unproject_to_plane, plane_point=root)
        evaluated = solve.evaluate_shot(prepared, lift, settings.duration(prepared.fps))
        first = first or evaluated
        sol = solve.match_line(evaluated, PRIMARY, rest, bones, screen, settings)
        sol = dataclasses.replace(sol, dloa_points=sol.dloa_points / scale)
        solved.append(Solved(b.armature, sol, view))
        if step is not None:
            step()
    assert first is not None  # there is at least one binding
    for target in targets:
        rest = check_body_line(target.armature, *target.bones)
        assert target.armature is not None  # checked above
        # A line hanging off bones already posed is carried there by the hierarchy,
        # and matched on top of its posed parent, as Blender evaluates it.
        same_rig = [done.solution for done in solved if done.armature == target.armature]
        moved = {rest.index(n) for sol in same_rig for n in sol.bone_names}
        top = body_line_path(rest, *target.bones).top_bone
        carried = solve.carried_by_hierarchy(rest, top, moved)
        parent_pose = None
        if carried:
            parent_pose = solve.posed_rig(rest, same_rig)[:, int(rest.parents[top])]
        sol = solve.match_line(
            first,
            target.line.name,
            rest,
            target.bones,
            target.view,
            settings,
            not carried,
            parent_pose=parent_pose,
        )
        solved.append(Solved(target.armature, sol, target.view))
        if step is not None:
            step()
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


def resolve_shot(
    scene: bpy.types.Scene,
    shot: STC_Shot,
    report: Report | None = None,
    *,
    reuse: bool = False,
) -> bool:
    """Re-solve *shot* and rewrite its keys on every bound armature.

    With *reuse*, a cached solve that is current (every input unchanged, e.g.
    the check :func:`.pickup.pick_up_stroke` just made) is written instead of
    solving again. On failure nothing is written; the reason goes to
    ``shot.status`` and to ``report({'ERROR'}, reason)`` when *report* is
    given. Strokes left out of the solve are named in the status, and reported
    as a warning. Returns success.
    """
    skipped: dict[int, str] = {}
    # One step per body line solved, one per armature keyed.
    lines = len(shot.bindings) + len(shot.secondaries)
    try:
        with progress(lines + len(shot_armatures(shot))) as step:
            if shot.play_as_drawn:
                end = drawn_frame_end(scene, shot)
                if end != shot.frame_end:
                    with suspended():
                        shot.frame_end = end
                    reuse = False  # a cached solve is for the old frame range
            # The time curve's keys follow a changed frame range (the read stretches alike).
            with suspended():
                follow_frame_range(shot)
            entry = cached(scene, shot) if reuse else None
            if entry is not None:
                solved, sf = list(entry.solved), entry.stroke_file
                skipped.update(entry.skipped)
                for _ in range(lines):
                    step()
            else:
                solved, sf = solve_sketch(scene, shot, skipped=skipped, step=step)
            covered = _write_keys(shot, solved, step)
    except StcError as exc:
        forget(scene, shot)
        with suspended():
            shot.status = str(exc)
        if report is not None:
            report({"ERROR"}, str(exc))
        return False
    store(scene, shot, solved, sf, skipped)
    place_markers(scene, shot)
    left_out = skipped_text(shot, skipped)
    with suspended():
        shot.kind = solved[0].solution.kind
        shot.status = f"{kind_label(shot.kind)}: keyed {_count(len(solved), 'body line')}"
        if left_out:
            shot.status += f"; {left_out}"
        if covered:
            shot.status += f"; {', '.join(covered)}"
        for b in shot.bindings:
            b.status = "ok"
    if left_out and report is not None:
        report({"WARNING"}, f"{shot.name}: {left_out}")
    return True


def kind_label(kind: str) -> str:
    """What the solve made of the strokes, as the panel's Mode menu names it."""
    spec = MODE_SPECS.get(kind)
    return spec.label if spec is not None else kind.replace("_", " ").capitalize()


def _count(n: int, what: str) -> str:
    return f"{n} {what}" if n == 1 else f"{n} {what}s"


def _write_keys(shot: STC_Shot, solved: list[Solved], step: Callable[[], None]) -> list[str]:
    """Rewrite the shot's strip on each solved armature; what the animator's action covers."""
    covered: list[str] = []
    by_armature: dict[str, list[solve.Solution]] = {}
    obs: dict[str, bpy.types.Object] = {}
    for item in solved:
        by_armature.setdefault(item.armature.name, []).append(item.solution)
        obs[item.armature.name] = item.armature
    for name, sols in by_armature.items():
        ob = obs[name]
        rest = rig_io.rest_pose_from_armature(ob)
        channels = solve.key_channels(rest, sols, shot.key_mode)
        shot_strips.write_shot_strip(
            ob,
            channels,
            binding=binding_id(shot),
            action_name=f"STC {shot.name}",
            track_name=f"STC: {shot.name}",
            blend_type=shot.blend_type,
        )
        covered.extend(_covered_by_active_action(ob, solve.merge_solutions(sols)[0]))
        step()
    return covered


def _covered_by_active_action(ob: bpy.types.Object, bones: list[str]) -> list[str]:
    """The animator's active action also keys some of *bones*: it plays over the shot there."""
    ad = ob.animation_data
    act = ad.action if ad is not None else None
    if act is None or keys.is_stc_action(act):
        return []
    paths = {fc.data_path for fc in compat.action_fcurves(act)}
    hit = [b for b in bones if any(p.startswith(bone_path(b)) for p in paths)]
    if not hit:
        return []
    return [f"{ob.name}'s action {act.name!r} also keys {', '.join(hit)} and plays over the shot"]


def bone_path(bone: str) -> str:
    """The data path prefix of a pose bone's channels."""
    return f'pose.bones["{bpy.utils.escape_identifier(bone)}"]'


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
        skipped: dict[int, str] = {}
        try:
            solved, sf = solve_sketch(scene, shot, skipped=skipped)
        except StcError:
            continue
        store(scene, shot, solved, sf, skipped)
        n += 1
    return n


# -- clearing ---------------------------------------------------------------------------
def shot_armatures(shot: STC_Shot) -> list[bpy.types.Object]:
    """The armatures the shot keys: its body lines' and secondary lines', each once."""
    obs = [b.armature for b in shot.bindings] + [s.armature for s in shot.secondaries]
    out: list[bpy.types.Object] = []
    for ob in obs:
        if ob is not None and ob not in out:
            out.append(ob)
    return out


def clear_keys(shot: STC_Shot) -> int:
    """Remove the shot's strips and actions from its armatures (and an old-style active action,
    giving back the action it replaced).

    Returns how many armatures were cleared.
    """
    bid = binding_id(shot)
    done = 0
    for ob in shot_armatures(shot):
        if shot_strips.remove_shot_strips(ob, bid):
            done += 1
            continue
        # An active action written for the shot by an earlier version of the add-on.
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
