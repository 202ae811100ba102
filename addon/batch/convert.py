"""File-level conversion: stroke files + a rig .blend -> .blend files with a keyed action.

Safety rules (issue "Headless conversion", §4):

* the rig file is opened with scripts disabled (no auto-run Python, no Python
  drivers);
* every input is read and validated before the rig is opened;
* the output is written to a temp file in the output folder, then renamed, so a
  failure or Ctrl-C never leaves a partial ``.blend``;
* an existing output is not overwritten unless ``force`` is set.
"""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import bpy
import numpy as np

from ...stc_core.dloa.classify import AUTO, MODES
from ...stc_core.errors import StcError
from ...stc_core.shot.model import Shot
from ...stc_core.solve import display_strokes, load_shot, merge_solutions
from ..bridge import compat, gpencil_io
from ..errors import ConvertError
from ..preview import solution as solution_preview
from .bake import KEY_MODES, OUTPUTS, solve, view_for, write_solutions


@dataclass(frozen=True)
class ConvertOptions:
    """What ``stc convert`` was asked to do, for every input of a batch."""

    rig: Path
    line: tuple[str, str]
    armature: str | None = None
    camera: str | None = None
    frames: tuple[int, int] | None = None
    fps: float | None = None
    mode: str = AUTO
    stretch: bool = True
    volume: bool = True
    force: bool = False
    previews: tuple[Path, ...] = ()
    key_mode: str = "every-frame"
    output_as: str = "action"

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            choices = ", ".join(MODES)
            raise ConvertError(f"--mode: unknown mode {self.mode!r} (choose from {choices})")
        if self.frames is not None and not self.frames[0] < self.frames[1]:
            raise ConvertError(f"--frames: start must be before end, got {self.frames}")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise ConvertError(f"--fps: must be a positive number, got {self.fps}")
        if self.key_mode not in KEY_MODES:
            choices = ", ".join(KEY_MODES)
            raise ConvertError(
                f"--keys: unknown key mode {self.key_mode!r} (choose from {choices})"
            )
        if self.output_as not in OUTPUTS:
            choices = ", ".join(OUTPUTS)
            raise ConvertError(
                f"--output-as: unknown output {self.output_as!r} (choose from {choices})"
            )
        for p in self.previews:
            if p.suffix.lower() not in (".png", ".gif"):
                raise ConvertError(f"--preview: {p}: must end in .png or .gif")


@dataclass
class ConvertResult:
    """Summary of one input of a batch (``stc convert --json`` prints these)."""

    input: str
    output: str | None
    ok: bool
    error: str | None = None
    kind: str | None = None
    frames: list[int] = field(default_factory=list)
    bones: list[str] = field(default_factory=list)
    keys: int = 0
    previews: list[str] = field(default_factory=list)
    seconds: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return dict(self.__dict__)


def _temp_path(out: Path) -> Path:
    return out.with_name(f".{out.stem}.stc-tmp-{os.getpid()}.blend")


def save_atomic(out: Path) -> None:
    """Save the open file as a copy at *out*: to a temp file beside it, then renamed.

    A failure or Ctrl-C leaves either the old *out* or the new one, never half a
    file, and no temp file.
    """
    tmp = _temp_path(out)
    try:
        bpy.ops.wm.save_as_mainfile(filepath=str(tmp), check_existing=False, copy=True)
        os.replace(tmp, out)
    finally:
        if tmp.exists():
            tmp.unlink()


def _open_rig(rig: Path) -> None:
    if not rig.is_file():
        raise ConvertError(f"{rig}: rig file not found")
    if rig.suffix.lower() != ".blend":
        raise ConvertError(f"{rig}: rig must be a .blend file")
    # Never run code from a file we did not write: no auto-run scripts, no Python drivers.
    bpy.context.preferences.filepaths.use_scripts_auto_execute = False
    try:
        bpy.ops.wm.open_mainfile(filepath=str(rig), load_ui=False, use_scripts=False)
    except RuntimeError as exc:
        raise ConvertError(f"{rig}: cannot be opened as a .blend file ({exc})") from None


def find_armature(name: str | None, rig: Path) -> bpy.types.Object:
    """The armature to drive: by name, or the only armature of the file."""
    if name is not None:
        ob = bpy.data.objects.get(name)
        if ob is None:
            raise ConvertError(f"{rig}: no object named {name!r}")
        if ob.type != "ARMATURE":
            raise ConvertError(f"{rig}: object {name!r} is a {ob.type.lower()}, not an armature")
        return ob
    arms = [ob for ob in bpy.data.objects if ob.type == "ARMATURE"]
    if not arms:
        raise ConvertError(f"{rig}: no armature object in the file")
    if len(arms) > 1:
        names = ", ".join(sorted(ob.name for ob in arms))
        raise ConvertError(f"{rig}: several armatures ({names}); choose one with --armature")
    return arms[0]


def find_camera(name: str, where: str) -> bpy.types.Object:
    ob = bpy.data.objects.get(name)
    if ob is None:
        raise ConvertError(f"{where}: no camera object named {name!r}")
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
    scene.frame_set(int(frames[0]))


def convert_file(
    input_path: str | Path,
    output_path: str | Path,
    options: ConvertOptions,
    *,
    shot: Shot | None = None,
) -> ConvertResult:
    """Convert one stroke file into ``output_path`` (a new .blend); see module docs."""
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
    sf = display_strokes(model, str(src))

    _open_rig(options.rig)
    scene = bpy.context.scene
    arm = find_armature(options.armature, options.rig)
    cam_name = options.camera or model.camera
    camera = find_camera(cam_name, str(options.rig)) if cam_name else None
    frames = options.frames or model.frame_range or (scene.frame_start, scene.frame_end)
    settings = {"mode": options.mode, "stretch": options.stretch, "volume": options.volume}
    sols = solve(model, arm, options.line, camera=camera, frames=frames, scene=scene, **settings)
    sol = sols[0]
    names = merge_solutions(sols)[0]

    # Everything is validated and solved: now change the (opened, unsaved) file.
    action = write_solutions(
        arm,
        sols,
        key_mode=options.key_mode,
        output=options.output_as,
        action_name=f"STC {model.name or src.stem}",
        binding=f"{options.line[0]}:{options.line[1]}",
    )
    view = view_for(model, scene, camera)
    depth = None
    if camera is not None:
        # Camera strokes are shown on the plane through the body line's root.
        eye = np.array(camera.matrix_world.translation, dtype=np.float64)
        depth = float((sol.line_root_world - eye) @ view.forward)
    gpencil_io.write_stroke_file_object(scene, sf, camera=camera, depth=depth)
    if camera is not None:
        scene.camera = camera
    _apply_timing(scene, frames, options.fps or model.fps)

    save_atomic(out)

    result = ConvertResult(
        input=str(src),
        output=str(out),
        ok=True,
        kind=sol.kind,
        frames=[int(frames[0]), int(frames[1])],
        bones=list(names),
        keys=sum(len(fc.keyframe_points) for fc in compat.action_fcurves(action)),
        seconds=0.0,
    )
    written: list[Path] = []
    try:
        for p in options.previews:
            written.append(p)
            solution_preview.write_solution_preview(scene, arm, sol, view, p, sf)
    except BaseException:
        # A failed input leaves no output: not the .blend, not half its previews.
        for p in [out, *written]:
            p.unlink(missing_ok=True)
        raise
    result.previews = [str(p) for p in options.previews]
    result.seconds = time.perf_counter() - t0
    return result


def convert_files(
    inputs: Sequence[str | Path],
    options: ConvertOptions,
    *,
    output: Path | None = None,
    output_dir: Path | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> list[ConvertResult]:
    """Convert a batch in this process; a failing input is reported and the batch goes on."""
    if (output is None) == (output_dir is None):
        raise ConvertError("give exactly one of --output or --output-dir")
    if output is not None and len(inputs) != 1:
        raise ConvertError("--output takes one input; use --output-dir for several")
    if output_dir is not None and not output_dir.is_dir():
        raise ConvertError(f"{output_dir}: output folder does not exist")
    stems = [Path(p).stem for p in inputs]
    if output_dir is not None and len(set(stems)) != len(stems):
        dup = next(s for s in stems if stems.count(s) > 1)
        raise ConvertError(f"two inputs would both write {dup}.blend in {output_dir}")
    results: list[ConvertResult] = []
    for i, src in enumerate(inputs):
        out = output if output is not None else output_dir / f"{Path(src).stem}.blend"  # type: ignore[operator]
        if progress is not None:
            progress(i, len(inputs), str(src))
        opts = options
        if options.previews and output_dir is not None:
            # In a batch each output gets its own previews, named after the input.
            stem = Path(src).stem
            opts = replace(
                options, previews=tuple(output_dir / f"{stem}{p.suffix}" for p in options.previews)
            )
        try:
            results.append(convert_file(src, out, opts))
        except StcError as exc:
            results.append(ConvertResult(input=str(src), output=None, ok=False, error=str(exc)))
    if progress is not None:
        progress(len(inputs), len(inputs), "")
    return results
