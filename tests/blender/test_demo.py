"""``stc demo`` writes the rigs and one keyed .blend per bundled shot, and says only that."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

import bpy
from space_time_sketch.addon.batch.demo import LAMP_RIG_FILE, RIG_FILE, demo_plan
from space_time_sketch.addon.bridge import compat, keys

STC = Path(sys.executable).with_name("stc")


def test_demo_writes_keyed_blend_files(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    proc = subprocess.run(
        [str(STC), "demo", "--output-dir", str(out), "--no-preview"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    # Only the demo's own lines: the two rigs, then one line per shot with what it wrote.
    assert proc.stderr == ""
    lines = proc.stdout.splitlines()
    plan = demo_plan()
    assert len(lines) == 2 + len(plan), proc.stdout
    shot_line = re.compile(
        r"^(\w+) +(\S+\.blend)(?: \(([a-z]+), (\d+) bones, frames \d+-\d+, .* s\))?$"
    )
    matches = [shot_line.match(line) for line in lines]
    assert all(matches), lines
    labels = [m.group(1) for m in matches if m]
    assert labels == ["rig", "rig"] + [Path(n).stem for n, _, _ in plan]
    listed = [Path(m.group(2)) for m in matches if m]
    expected = [out / RIG_FILE, out / LAMP_RIG_FILE] + [
        out / f"{stem}.blend" for _, stem, _ in plan
    ]
    assert listed == expected
    for path in expected[2:]:
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
        lamp = path.name.startswith("lamp_")
        rig = bpy.data.objects["Lamp" if lamp else "Dragon"]
        act = rig.animation_data.action
        assert keys.is_stc_action(act), path.name
        paths = {fc.data_path for fc in compat.action_fcurves(act)}
        assert 'pose.bones["head"].rotation_quaternion' in paths
        assert f'pose.bones["{"base" if lamp else "tail.007"}"].scale' in paths
        scene = bpy.context.scene
        assert scene.frame_end > scene.frame_start
        assert not list(out.glob(".*stc-tmp*"))
