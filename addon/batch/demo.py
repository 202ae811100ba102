"""``stc demo``: a dragon built in code, the bundled strokes baked onto it, with previews.

Every step goes through the same code a user's conversion does: the dragon is
saved as a rig file, then each bundled stroke file is converted with
:func:`.convert.convert_here` (the demo owns its process: it builds files from
scratch).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import bpy

from ...stc_core.io._common import package_data_path
from . import demo_rig
from .convert import ConvertOptions, convert_here, save_atomic
from .results import ConvertResult

#: ``(shot name, its result or None for the rig, the files it wrote)``.
OnShot = Callable[[str, ConvertResult | None, list[Path]], None]

#: (bundled stroke file, body line of the dragon) for each demo shot.
DEMO_SHOTS: tuple[tuple[str, str], ...] = (
    ("path.json", "spine"),
    ("bounce.json", "spine"),
    ("roll.json", "spine"),
    ("refined.json", "spine"),
)
RIG_FILE = "dragon_rig.blend"


def build_demo_rig(path: Path) -> Path:
    """Build the dragon in a fresh file and save it (atomically) at *path*."""
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    dragon = demo_rig.build_dragon(scene)
    demo_rig.demo_camera(scene, dragon)
    save_atomic(path)
    return path


def run_demo(
    out_dir: Path, *, previews: bool = True, force: bool = True, on_shot: OnShot | None = None
) -> list[Path]:
    """Write the demo rig, one .blend per bundled shot and their previews; return the paths.

    *on_shot* is told about the rig, then about each shot as soon as it is written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rig = build_demo_rig(out_dir / RIG_FILE)
    if on_shot is not None:
        on_shot("rig", None, [rig])
    lines = demo_rig.body_line_ends()
    written = [rig]
    for stroke_name, line_name in DEMO_SHOTS:
        src = package_data_path("strokes", stroke_name)
        stem = f"dragon_{Path(stroke_name).stem}"
        shots = (out_dir / f"{stem}.png", out_dir / f"{stem}.gif") if previews else ()
        result = convert_here(
            src,
            out_dir / f"{stem}.blend",
            ConvertOptions(rig=rig, line=lines[line_name], force=force, previews=shots),
        )
        files = [Path(str(result.output)), *(Path(p) for p in result.previews)]
        written.extend(files)
        if on_shot is not None:
            on_shot(stroke_name, result, files)
    return written
