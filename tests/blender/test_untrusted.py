"""Rig files we did not write are converted without running any of their code.

The rig holds a text block that registers on load (auto-run) and a driver whose
expression needs Python; each would leave a marker file if it ever ran.
"""

from __future__ import annotations

import json
from pathlib import Path

import bpy
from rigs import make_rig
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file


def _hostile_rig(tmp: Path) -> tuple[Path, Path, Path]:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = make_rig(bpy.context.scene, "straight_chain")
    text_marker = tmp / "text_block_ran"
    driver_marker = tmp / "driver_ran"
    txt = bpy.data.texts.new("autorun.py")
    txt.write(
        "import bpy, pathlib\n"
        f"pathlib.Path({str(text_marker)!r}).write_text('ran')\n"
        "def _h(*a):\n"
        f"    pathlib.Path({str(text_marker)!r}).write_text('handler')\n"
        "bpy.app.handlers.frame_change_pre.append(_h)\n"
    )
    txt.use_module = True  # "Register": runs when the file loads with auto-run on.
    # A driver that can only be evaluated by Python, with a side effect.
    ob["drv_target"] = 0.0
    fc = ob.driver_add('["drv_target"]')
    fc.driver.type = "SCRIPTED"
    fc.driver.expression = (
        f"__import__('pathlib').Path({str(driver_marker)!r}).write_text('ran') and 0.0"
    )
    path = tmp / "hostile.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    return path, text_marker, driver_marker


def _stroke(tmp: Path) -> Path:
    n = 120
    pts = [[0.01 * i * 30, 0.3 * (i / n) ** 2] for i in range(n)]
    data = {
        "format": "stc-stroke",
        "version": 1,
        "plane": {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1]},
        "strokes": [{"points": pts, "t": [i / 60 for i in range(n)]}],
    }
    p = tmp / "s.json"
    p.write_text(json.dumps(data))
    return p


def test_conversion_runs_no_code_from_the_rig(tmp_path: Path) -> None:
    rig, text_marker, driver_marker = _hostile_rig(tmp_path)
    # The markers really would be written if the code ran (sanity check of the test).
    assert not text_marker.exists()
    assert not driver_marker.exists()

    out = tmp_path / "out.blend"
    result = convert_file(
        _stroke(tmp_path),
        out,
        ConvertOptions(rig=rig, line=("bone.000", "bone.011"), frames=(1, 12)),
    )
    assert result.ok
    for f in range(1, 13):
        bpy.context.scene.frame_set(f)
    assert not text_marker.exists(), "the rig's text block ran"
    assert not driver_marker.exists(), "the rig's Python driver ran"
    assert not bpy.app.handlers.frame_change_pre, "a handler from the rig was registered"
