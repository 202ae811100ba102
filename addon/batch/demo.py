"""``stc demo``: a dragon built in code, the bundled strokes baked onto it, with previews.

Every step goes through the same code a user's conversion does: the dragon is
saved as a rig file, then each bundled stroke file is converted with
:func:`.convert.convert_file`.
"""

from __future__ import annotations

from pathlib import Path

import bpy

from ...stc_core.io._common import package_data_path
from . import demo_rig
from .convert import ConvertOptions, convert_file, save_atomic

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


def run_demo(out_dir: Path, *, previews: bool = True, force: bool = True) -> list[Path]:
    """Write the demo rig, one .blend per bundled shot and their previews; return the paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rig = build_demo_rig(out_dir / RIG_FILE)
    lines = demo_rig.body_line_ends()
    written = [rig]
    for stroke_name, line_name in DEMO_SHOTS:
        src = package_data_path("strokes", stroke_name)
        stem = f"dragon_{Path(stroke_name).stem}"
        shots = (out_dir / f"{stem}.png", out_dir / f"{stem}.gif") if previews else ()
        result = convert_file(
            src,
            out_dir / f"{stem}.blend",
            ConvertOptions(rig=rig, line=lines[line_name], force=force, previews=shots),
        )
        written.append(Path(str(result.output)))
        written.extend(Path(p) for p in result.previews)
    return written
