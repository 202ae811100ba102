"""File-level conversion: stroke files + a rig .blend -> .blend files with a keyed action.

Safety rules:

* the rig file is opened with scripts disabled (no auto-run Python, no Python
  drivers), and the preference that says so is restored afterwards;
* every input is read and validated before the rig is opened;
* the output is written to a temp file in the output folder, then renamed, so a
  failure or Ctrl-C never leaves a partial ``.blend``;
* an existing output is not overwritten unless ``force`` is set;
* :func:`convert_file` called from someone's Blender session converts in a
  separate process (:mod:`.worker`), so the open file is never replaced; the
  ``stc`` command and its workers own their session and convert in place
  (:func:`convert_here`).
"""

from __future__ import annotations

import contextlib
import difflib
import math
import os
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from ...stc_core.dloa.classify import AUTO, MODES
from ...stc_core.dloa.surface import PLAY_AS_DRAWN
from ...stc_core.io.manifest import parse_dynamics
from ...stc_core.io.shot_json import write_shot_file
from ...stc_core.keys import KEY_MODES, KEY_OUTPUTS
from ...stc_core.shot.build import with_dynamics
from ...stc_core.shot.dynamics import DynamicsLayer
from ...stc_core.shot.model import Shot
from ...stc_core.solve import Solution, display_strokes, load_shot, shot_frames
from ...stc_core.strokes.stroke import PARAMETERISATIONS
from ..bridge import compat, gpencil_io
from ..errors import (
    ConvertError,
    PreviewError,
    PreviewRenderError,
    StcError,
    WorkerError,
    input_error,
)
from ..preview import solution as solution_preview
from . import exits, session, worker
from .bake import scene_fps, solve, view_for, write_solutions
from .plan import batch_outputs, previews_for
from .results import ConvertResult


@dataclass(frozen=True)
class ConvertOptions:
    """What ``stc convert`` was asked to do, for every input of a batch.

    ``frames`` is ``(start, end)``, ``"drawn"`` (play as drawn: the STC's
    drawing time × fps) or None (the file's range, else the rig scene's).
    ``parameterisation`` overrides the STC's (None: the file's own).
    ``dynamics`` (frequency Hz, damping ratio, falloff) puts a follow-through
    layer on top of the primary line's stack (None: the file's layers as they are).
    """

    rig: Path
    line: tuple[str, str]
    armature: str | None = None
    camera: str | None = None
    frames: tuple[int, int] | str | None = None
    fps: float | None = None
    mode: str = AUTO
    stretch: bool = True
    volume: bool = True
    force: bool = False
    previews: tuple[Path, ...] = ()
    key_mode: str = "every-frame"
    output_as: str = "action"
    camera_pinned: bool = False
    parameterisation: str | None = None
    dynamics: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            choices = ", ".join(MODES)
            raise ConvertError(f"--mode: unknown mode {self.mode!r} (choose from {choices})")
        if isinstance(self.frames, str):
            if self.frames != PLAY_AS_DRAWN:
                raise ConvertError(
                    f"--frames: expected START:END or {PLAY_AS_DRAWN!r}, got {self.frames!r}"
                )
        elif self.frames is not None and not self.frames[0] < self.frames[1]:
            raise ConvertError(f"--frames: start must be before end, got {self.frames}")
        if self.parameterisation is not None and self.parameterisation not in PARAMETERISATIONS:
            choices = ", ".join(PARAMETERISATIONS)
            raise ConvertError(
                f"--parameterisation: unknown parameterisation {self.parameterisation!r} "
                f"(choose from {choices})"
            )
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise ConvertError(f"--fps: must be a positive number, got {self.fps}")
        if self.key_mode not in KEY_MODES:
            choices = ", ".join(KEY_MODES)
            raise ConvertError(
                f"--keys: unknown key mode {self.key_mode!r} (choose from {choices})"
            )
        if self.output_as not in KEY_OUTPUTS:
            choices = ", ".join(KEY_OUTPUTS)
            raise ConvertError(
                f"--output-as: unknown output {self.output_as!r} (choose from {choices})"
            )
        for p in self.previews:
            if p.suffix.lower() not in (".png", ".gif"):
                raise ConvertError(f"--preview: {p}: must end in .png or .gif")
        if self.dynamics is not None:
            try:
                numbers = parse_dynamics(list(self.dynamics))
            except (TypeError, ValueError) as exc:
                raise ConvertError(str(exc)) from None
            object.__setattr__(self, "dynamics", numbers)

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON values, for a worker process (:meth:`from_dict` reads them back)."""
        d = {f: getattr(self, f) for f in self.__dataclass_fields__}
        d["rig"] = str(self.rig)
        d["previews"] = [str(p) for p in self.previews]
        d["dynamics"] = None if self.dynamics is None else list(self.dynamics)
        return d

    @staticmethod
    def _frames_from(value: Any) -> tuple[int, int] | str | None:
        if value is None or isinstance(value, str):
            return value
        return (int(value[0]), int(value[1]))

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> ConvertOptions:
        return cls(
            rig=Path(d["rig"]),
            line=(str(d["line"][0]), str(d["line"][1])),
            armature=d.get("armature"),
            camera=d.get("camera"),
            frames=cls._frames_from(d.get("frames")),
            fps=d.get("fps"),
            mode=d.get("mode", AUTO),
            stretch=bool(d.get("stretch", True)),
            volume=bool(d.get("volume", True)),
            force=bool(d.get("force", False)),
            previews=tuple(Path(p) for p in d.get("previews", ())),
            key_mode=d.get("key_mode", "every-frame"),
            output_as=d.get("output_as", "action"),
            camera_pinned=bool(d.get("camera_pinned", False)),
            parameterisation=d.get("parameterisation"),
            dynamics=None if d.get("dynamics") is None else tuple(d["dynamics"]),
        )


def _temp_path(out: Path) -> Path:
    return worker.temp_path(out, os.getpid())


def save_atomic(out: Path) -> None:
    """Save the open file as a copy at *out*: to a temp file beside it, then renamed.

    A failure or Ctrl-C leaves either the old *out* or the new one, never half a
    file, and no temp file.
    """
    tmp = _temp_path(out)
    try:
        compat.save_copy(str(tmp))
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


#: First bytes of a .blend: plain, gzip-compressed (Blender < 3.0), zstd-compressed.
BLEND_MAGIC: tuple[bytes, ...] = (b"BLENDER", b"\x1f\x8b", b"\x28\xb5\x2f\xfd")


def did_you_mean(name: str, candidates: Sequence[str]) -> str:
    """`` (did you mean 'head'?)`` for the closest of *candidates*, or ``""``.

    Examples
    --------
    >>> did_you_mean("Head", ["neck", "head", "tail"])
    " (did you mean 'head'?)"
    >>> did_you_mean("wing", ["neck", "head"])
    ''
    """
    folded = {c.casefold(): c for c in candidates}
    best = folded.get(name.casefold())
    if best is None:
        close = difflib.get_close_matches(name, list(candidates), n=1, cutoff=0.6)
        best = close[0] if close else None
    return f" (did you mean {best!r}?)" if best is not None else ""


def check_blend_file(path: Path, what: str = "rig") -> None:
    """Refuse a missing file, a wrong suffix or a file that is not a .blend, in one line."""
    if not path.is_file():
        raise ConvertError(f"{path}: {what} file not found")
    if path.suffix.lower() != ".blend":
        raise ConvertError(f"{path}: {what} must be a .blend file")
    try:
        with path.open("rb") as fh:
            head = fh.read(8)
    except OSError as exc:
        raise ConvertError(f"{path}: cannot read the {what} file ({exc.strerror})") from None
    if not head.startswith(BLEND_MAGIC):
        raise ConvertError(f"{path}: not a .blend file")


def _open_rig(rig: Path) -> None:
    """Open *rig* with scripts off; the caller restores the preference (:func:`convert_here`)."""
    check_blend_file(rig)
    # Never run code from a file we did not write: no auto-run scripts, no Python drivers.
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False
    try:
        bpy.ops.wm.open_mainfile(filepath=str(rig), load_ui=False, use_scripts=False)
    except RuntimeError:
        # Blender's own text (paths, C function names) is in the log, not in the message.
        raise ConvertError(f"{rig}: not a readable .blend file (damaged or truncated)") from None


def find_armature(name: str | None, rig: Path) -> bpy.types.Object:
    """The armature to drive: by name, or the only armature of the file.

    A linked armature with a library override in the file is the override: the
    linked original (same name, from its library) is not a candidate.
    """
    overridden = {
        ob.override_library.reference
        for ob in bpy.data.objects
        if ob.override_library is not None and ob.override_library.reference is not None
    }
    objects = [ob for ob in bpy.data.objects if ob not in overridden]
    arms = [ob for ob in objects if ob.type == "ARMATURE"]
    if name is not None:
        ob = next((o for o in objects if o.name == name), None)
        if ob is None:
            hint = did_you_mean(name, [a.name for a in arms])
            raise ConvertError(f"{rig}: no armature named {name!r}{hint}")
        if ob.type != "ARMATURE":
            raise ConvertError(f"{rig}: object {name!r} is a {ob.type.lower()}, not an armature")
        return ob
    if not arms:
        raise ConvertError(f"{rig}: no armature object in the file")
    if len(arms) > 1:
        names = ", ".join(sorted(ob.name for ob in arms))
        raise ConvertError(f"{rig}: several armatures ({names}); choose one with --armature")
    return arms[0]


def check_bones(arm: bpy.types.Object, line: tuple[str, str], rig: Path) -> None:
    """Both ends of the body line are bones of *arm*; else name the rig and the closest bone."""
    names = [b.name for b in arm.data.bones]
    if not names:
        raise ConvertError(f"{rig}: armature {arm.name!r} has no bones")
    for bone in line:
        if bone not in arm.data.bones:
            hint = did_you_mean(bone, names)
            raise ConvertError(f"{rig}: armature {arm.name!r} has no bone {bone!r}{hint}")


def find_camera(name: str, where: str) -> bpy.types.Object:
    ob = bpy.data.objects.get(name)
    if ob is None:
        cams = [c.name for c in bpy.data.objects if c.type == "CAMERA"]
        raise ConvertError(f"{where}: no camera named {name!r}{did_you_mean(name, cams)}")
    if ob.type != "CAMERA":
        raise ConvertError(f"{where}: object {name!r} is a {ob.type.lower()}, not a camera")
    return ob


def _apply_timing(scene: bpy.types.Scene, frames: tuple[int, int], fps: float | None) -> None:
    scene.frame_start, scene.frame_end = int(frames[0]), int(frames[1])
    if fps is not None:
        # Blender's frame rate is fps / fps_base with an integer fps.
        whole = max(1, round(fps))
        scene.render.fps = whole
        scene.render.fps_base = whole / fps
    # Only the frame number: Blender evaluates the animation when the file is opened,
    # so evaluating every bone here (frame_set) would be paid for nothing.
    scene.frame_current = int(frames[0])


def convert_file(
    input_path: str | Path,
    output_path: str | Path,
    options: ConvertOptions,
    *,
    shot: Shot | None = None,
) -> ConvertResult:
    """Convert one stroke or shot file into ``output_path`` (a new .blend).

    Called from a Blender session (a script, the Python console, an add-on),
    the conversion runs in a separate process (:mod:`.worker`): the open file,
    its unsaved changes and the preferences are left exactly as they were. The
    ``stc`` command, which owns its process, converts in place.

    Parameters
    ----------
    input_path, output_path : str or Path
        The stroke or shot file, and the ``.blend`` to write.
    options : ConvertOptions
        Rig, body line, frames, mode, previews...
    shot : Shot, optional
        An already loaded shot to convert instead of reading *input_path*
        (which then only names it in messages).

    Returns
    -------
    ConvertResult
        Kind, frames, bones, keys written, previews, seconds.

    Raises
    ------
    StcError
        Bad input (the message names the file, object or bone); nothing is written.
    """
    if session.owned():
        return convert_here(input_path, output_path, options, shot=shot)
    return _convert_isolated(input_path, output_path, options, shot=shot)


def _convert_isolated(
    input_path: str | Path, output_path: str | Path, options: ConvertOptions, *, shot: Shot | None
) -> ConvertResult:
    """Convert in a fresh worker process; re-raise its error as the same class of error."""
    with contextlib.ExitStack() as stack:
        src = str(input_path)
        if shot is not None:
            tmp = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="stc-shot-")))
            src = str(tmp / f"{Path(input_path).stem or 'shot'}.json")
            write_shot_file(shot, src)
        answer = worker.call_isolated(
            {"op": "convert", "input": src, "output": str(output_path), **options.to_dict()}
        )
    if "error" in answer:
        message = str(answer["error"])
        if shot is not None:
            message = message.replace(src, str(input_path))
        if answer.get("class") == "bad input":
            raise input_error(str(answer.get("type", "")), message)
        raise WorkerError(f"conversion of {input_path} failed: {message}")
    result = ConvertResult.from_dict(answer["result"])
    result.input = str(input_path)
    return result


def convert_here(
    input_path: str | Path,
    output_path: str | Path,
    options: ConvertOptions,
    *,
    shot: Shot | None = None,
) -> ConvertResult:
    """:func:`convert_file` in this process: opens the rig here, replacing the open file.

    Only for processes that own their session (``stc``, its workers); every
    preference changed on the way is restored.
    """
    prefs = bpy.context.preferences.filepaths
    auto_exec = prefs.use_scripts_auto_execute
    try:
        return _convert_here(input_path, output_path, options, shot=shot)
    finally:
        prefs.use_scripts_auto_execute = auto_exec


def _keys_only(sol: Solution) -> Solution:
    """*sol* with only what keying it reads: the DLOA samples, the twist and the
    matcher's per-frame evidence become zero-frame arrays.

    At 4000 frames × 256 bones they are about 0.4 GiB that only a preview reads;
    :func:`_convert_here` frees them before Blender's keys are made.
    """

    def none(a: np.ndarray) -> np.ndarray:
        # A fresh empty array: a slice would keep the whole buffer alive.
        return np.empty((0, *a.shape[1:]), dtype=a.dtype)

    m = sol.match
    match = replace(
        m,
        rotations=none(m.rotations),
        scales=none(m.scales),
        locations=none(m.locations),
        target_lengths=none(m.target_lengths),
        lengths=none(m.lengths),
        stretch=none(m.stretch),
        theta=none(m.theta),
        degenerate=none(m.degenerate),
        _line_pose3=(),
        _line_heads=(),
    )
    return replace(sol, dloa_points=none(sol.dloa_points), twist=none(sol.twist), match=match)


def _convert_here(
    input_path: str | Path,
    output_path: str | Path,
    options: ConvertOptions,
    *,
    shot: Shot | None = None,
) -> ConvertResult:
    t0 = time.perf_counter()
    src, out = Path(input_path), Path(output_path)
    if out.suffix.lower() != ".blend":
        raise ConvertError(f"{out}: output must end in .blend")
    if out.exists() and not options.force:
        raise ConvertError(f"{out}: already exists (use --force to overwrite)")
    if not out.parent.is_dir():
        raise ConvertError(f"{out.parent}: output folder does not exist")
    for p in options.previews:
        if not p.parent.is_dir():
            raise ConvertError(f"--preview: {p.parent}: folder does not exist")
    model = shot if shot is not None else load_shot(src)
    if options.dynamics is not None:
        f, d, k = options.dynamics
        try:
            model = with_dynamics(model, DynamicsLayer(frequency=f, damping=d, falloff=k))
        except StcError as exc:
            raise ConvertError(f"{src}: --dynamics: {exc}") from None
    sf = display_strokes(model, str(src))

    _open_rig(options.rig)
    scene = bpy.context.scene
    arm = find_armature(options.armature, options.rig)
    check_bones(arm, options.line, options.rig)
    cam_name = options.camera or model.camera
    camera = find_camera(cam_name, str(options.rig)) if cam_name else None
    fps = options.fps or model.fps or scene_fps(scene)
    try:
        frames = shot_frames(model, options.frames, (scene.frame_start, scene.frame_end), fps)
    except StcError as exc:
        raise ConvertError(f"{src}: {exc}") from None
    sols = solve(
        model,
        arm,
        options.line,
        camera=camera,
        frames=frames,
        scene=scene,
        camera_pinned=options.camera_pinned,
        mode=options.mode,
        stretch=options.stretch,
        volume=options.volume,
        parameterisation=options.parameterisation,
        # A dynamics layer simulates in the output scene's seconds (_apply_timing).
        fps=fps,
    )
    # The keyed bones in merge_solutions' order, without merging the channels here too.
    names = list(dict.fromkeys(n for s in sols for n in s.bone_names))
    kind, line_root = sols[0].kind, sols[0].line_root_world
    preview_sol = sols[0] if options.previews else None
    if preview_sol is None:
        sols = [_keys_only(s) for s in sols]

    # Before the keys: a camera view evaluates the depsgraph, which would copy them.
    view = view_for(model, scene, camera)
    # Everything is validated and solved: now change the (opened, unsaved) file.
    action = write_solutions(
        arm,
        sols,
        key_mode=options.key_mode,
        output=options.output_as,
        action_name=f"STC {model.name or src.stem}",
        binding=f"{options.line[0]}:{options.line[1]}",
    )
    depth = None
    if camera is not None:
        # Camera strokes are shown on the plane through the body line's root.
        eye = np.array(camera.matrix_world.translation, dtype=np.float64)
        depth = float((line_root - eye) @ view.forward)
    gpencil_io.write_stroke_file_object(scene, sf, camera=camera, depth=depth)
    if camera is not None:
        scene.camera = camera
    _apply_timing(scene, frames, options.fps or model.fps)
    # Blender holds the keys now; saving needs about as much again, so free ours first.
    del sols

    save_atomic(out)

    result = ConvertResult(
        input=str(src),
        output=str(out),
        ok=True,
        kind=kind,
        frames=[int(frames[0]), int(frames[1])],
        bones=list(names),
        keys=sum(len(fc.keyframe_points) for fc in compat.action_fcurves(action)),
        seconds=0.0,
    )
    written: list[Path] = []
    try:
        for p in options.previews:
            written.append(p)
            assert preview_sol is not None  # kept whole when previews are asked for
            try:
                solution_preview.write_solution_preview(scene, arm, preview_sol, view, p, sf)
            except PreviewError as exc:
                # The path was checked above: what fails now is our own data.
                raise PreviewRenderError(f"{p}: preview of {src} failed: {exc}") from exc
    except BaseException:
        # A failed input leaves no output: not the .blend, not half its previews.
        for p in [out, *written]:
            p.unlink(missing_ok=True)
        raise
    result.previews = [str(p) for p in options.previews]
    result.seconds = time.perf_counter() - t0
    return result


def check_rig_here(
    rig: Path, armature: str | None, lines: Sequence[tuple[str, str]], cameras: Sequence[str]
) -> dict[str, Any]:
    """Open *rig* once and check what a batch's shots ask of it.

    Returns ``{"rig": error or None, "lines": {"A:B": error}, "cameras": {name:
    error}}``: a rig-level error (missing file, not a .blend, unknown armature)
    fails every shot on the rig; a body line or camera error only the shots
    that use it. Every message names the rig file and the closest names.
    """
    prefs = bpy.context.preferences.filepaths
    auto_exec = prefs.use_scripts_auto_execute
    out: dict[str, Any] = {"rig": None, "lines": {}, "cameras": {}}
    try:
        _open_rig(rig)
        arm = find_armature(armature, rig)
    except ConvertError as exc:
        out["rig"] = str(exc)
        return out
    finally:
        prefs.use_scripts_auto_execute = auto_exec
    for line in lines:
        try:
            check_bones(arm, line, rig)
        except ConvertError as exc:
            out["lines"][":".join(line)] = str(exc)
    for cam in cameras:
        try:
            find_camera(cam, str(rig))
        except ConvertError as exc:
            out["cameras"][cam] = str(exc)
    return out


def isolated_rig_check(
    rig: Path, armature: str | None, lines: Sequence[tuple[str, str]], cameras: Sequence[str]
) -> dict[str, Any]:
    """:func:`check_rig_here` in a fresh worker process."""
    answer = worker.call_isolated(worker.rig_check_request(rig, armature, lines, cameras))
    if "error" in answer:
        raise WorkerError(f"checking {rig} failed: {answer['error']}")
    result: dict[str, Any] = answer["result"]
    return result


def answer_here(request: dict[str, Any]) -> dict[str, Any]:
    """Carry out one worker request in this process: ``{"result": ...}`` or ``{"error": ...}``."""
    try:
        if request.get("op") == "check_rig":
            lines = [(str(a), str(b)) for a, b in request["lines"]]
            result = check_rig_here(
                Path(request["rig"]), request.get("armature"), lines, request["cameras"]
            )
        elif request.get("op") == "convert":
            result = convert_request_here(request)
        else:
            raise WorkerError(f"unknown request {request.get('op')!r}")
    except Exception as exc:  # every shot's failure goes back to the parent, classified
        return {"error": str(exc), "class": exits.classify(exc)[1], "type": type(exc).__name__}
    return {"result": result}


def convert_request_here(request: dict[str, Any]) -> dict[str, Any]:
    """One ``{"op": "convert", "input", "output", **ConvertOptions.to_dict()}`` request, here."""
    options = ConvertOptions.from_dict(request)
    return convert_here(request["input"], request["output"], options).to_dict()


def convert_files(
    inputs: Sequence[str | Path],
    options: ConvertOptions,
    *,
    output: Path | None = None,
    output_dir: Path | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[ConvertResult]:
    """Convert a batch with one rig; a failing input is reported and the batch goes on.

    The rig is checked once (file, armature, body line, camera) before any input
    is converted: a rig error fails every input with that one message.
    """
    outs = batch_outputs(inputs, output=output, output_dir=output_dir)
    cameras = [options.camera] if options.camera else []
    if session.owned():
        check = check_rig_here(options.rig, options.armature, [options.line], cameras)
    else:  # from a user's session: open the rig in a worker, not here
        check = isolated_rig_check(options.rig, options.armature, [options.line], cameras)
    rig_error = check["rig"] or next(iter(check["lines"].values()), None)
    rig_error = rig_error or next(iter(check["cameras"].values()), None)
    results: list[ConvertResult] = []
    for i, (src, out) in enumerate(zip(inputs, outs, strict=True)):
        if progress is not None:
            progress(i, len(inputs), str(src))
        if rig_error is not None:
            results.append(ConvertResult.failed(src, rig_error, "bad input", rig_error=True))
            continue
        opts = replace(
            options, previews=previews_for(out, options.previews, single=output is not None)
        )
        try:
            results.append(convert_file(src, out, opts))
        except Exception as exc:  # the batch goes on; the class decides the exit code
            results.append(ConvertResult.failed(src, str(exc), exits.classify(exc)[1]))
    if progress is not None:
        progress(len(inputs), len(inputs), "")
    return results
