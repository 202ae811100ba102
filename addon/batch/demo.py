"""``stc demo``: a dragon and a lamp built in code, the bundled shots baked onto them.

Every step goes through the same code a user's conversion does: each character
is saved as a rig file, then each bundled stroke or shot file is converted with
:func:`.convert.convert_here` (the demo owns its process: it builds files from
scratch). Besides the basic strokes, the demo has the three target animations
of the paper's pilot study (Table 2): the dragon following a path with a lot
of twisting (``twist.json``), the dragon flying with flapping wings
(``flight.json``) and a lamp bouncing (``hops.json``). ``whip.json`` shows
follow-through (issue #18): the torso follows a path with a sharp turn and the
tail, a secondary line with a dynamics layer, whips after it.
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

#: (bundled stroke or shot file, body line of the dragon) for each dragon shot.
DEMO_SHOTS: tuple[tuple[str, str], ...] = (
    ("path.json", "spine"),
    ("bounce.json", "spine"),
    ("roll.json", "spine"),
    ("refined.json", "spine"),
    ("twist.json", "spine"),
    ("flight.json", "spine"),
    ("whip.json", "torso"),
)
#: The lamp's shots (its body line runs from the base to the head).
LAMP_SHOTS: tuple[str, ...] = ("hops.json",)
RIG_FILE = "dragon_rig.blend"
LAMP_RIG_FILE = "lamp_rig.blend"


def build_demo_rig(path: Path) -> Path:
    """Build the dragon in a fresh file and save it (atomically) at *path*."""
    return _save_character(path, demo_rig.build_dragon)


def build_lamp_rig(path: Path) -> Path:
    """Build the lamp in a fresh file and save it (atomically) at *path*."""
    return _save_character(path, demo_rig.build_lamp)


def _save_character(path: Path, build: Callable[[bpy.types.Scene], bpy.types.Object]) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    scene = bpy.context.scene
    character = build(scene)
    demo_rig.demo_camera(scene, character)
    save_atomic(path)
    return path


def demo_plan() -> list[tuple[str, str, tuple[str, str]]]:
    """Every demo shot as ``(stroke file, output stem, body line)``, dragon first."""
    lines = demo_rig.body_line_ends()
    plan = [(n, f"dragon_{Path(n).stem}", lines[line]) for n, line in DEMO_SHOTS]
    plan += [(n, f"lamp_{Path(n).stem}", demo_rig.lamp_body_line()) for n in LAMP_SHOTS]
    return plan


def run_demo(
    out_dir: Path, *, previews: bool = True, force: bool = True, on_shot: OnShot | None = None
) -> list[Path]:
    """Write the demo rig, one .blend per bundled shot and their previews; return the paths.

    *on_shot* is told about each rig (``"rig"``, None), then about each shot as soon
    as it is written.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    rigs = {
        "dragon": build_demo_rig(out_dir / RIG_FILE),
        "lamp": build_lamp_rig(out_dir / LAMP_RIG_FILE),
    }
    written = list(rigs.values())
    if on_shot is not None:
        for rig in written:
            on_shot("rig", None, [rig])
    for stroke_name, stem, line in demo_plan():
        src = package_data_path("strokes", stroke_name)
        rig = rigs[stem.split("_", 1)[0]]
        shots = (out_dir / f"{stem}.png", out_dir / f"{stem}.gif") if previews else ()
        result = convert_here(
            src,
            out_dir / f"{stem}.blend",
            ConvertOptions(rig=rig, line=line, force=force, previews=shots),
        )
        files = [Path(str(result.output)), *(Path(p) for p in result.previews)]
        written.extend(files)
        if on_shot is not None:
            on_shot(stroke_name, result, files)
    return written
