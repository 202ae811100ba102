"""The degenerate-input catalogue, Blender side: a clear error and NOTHING written.

Through ``stc convert`` (the console script beside ``sys.executable``): exit code 2,
one ``stc: error:`` line per failed input naming the file, field, bone, camera or
action; no output and no temp file; the rig file byte for byte as it was. Through
the Python API ``space_time_sketch.bake`` on a live rig: an ``StcError`` naming the
culprit, no new action, no changed key, strip or pose channel, no new object.

Rigs: a chain with user animation; an armature with no bones; a chain whose assigned
action is linked from a library .blend; a chain that is itself linked from a
library; a chain whose NLA is in tweak mode. A zero-length bone cannot exist in
Blender (leaving edit mode deletes it), so that case is only in the core catalogue.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import bpy
import pytest
from rigs import straight_chain
from space_time_sketch.stc_core.errors import StcError
from test_data_safety import add_user_animation, snapshot, write_stroke

STC = Path(sys.executable).with_name("stc")
LINE = "bone.000:bone.005"
TMP_GLOB = ".*.stc-tmp-*.blend"
GOOD_PTS = [[0, 0], [0.5, 0.2], [1.0, 0.0], [1.5, 0.2], [2.0, 0.0]]


def _run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [str(STC), *args], capture_output=True, text=True, check=False, timeout=300
    )


def _errors(proc: subprocess.CompletedProcess[str]) -> list[str]:
    return [ln for ln in proc.stderr.splitlines() if ln.startswith("stc: error:")]


# -- rig files -----------------------------------------------------------------------------
def _save(path: Path) -> Path:
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    return path


def _library(folder: Path) -> Path:
    """A library .blend holding a chain rig with its action (fake user)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = straight_chain(bpy.context.scene, n=6, name="LibChain")
    add_user_animation(ob)
    ob.animation_data.action.name = "LibAction"
    return _save(folder / "library.blend")


def _linked_action_rig(folder: Path, lib: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = straight_chain(bpy.context.scene, n=6)
    with bpy.data.libraries.load(str(lib), link=True) as (_src, dst):
        dst.actions = ["LibAction"]
    act = dst.actions[0]
    assert act.library is not None
    ad = ob.animation_data_create()
    ad.action = act
    ad.action_slot = act.slots[0]
    return _save(folder / "linked_action.blend")


def _linked_rig(folder: Path, lib: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(lib), link=True) as (_src, dst):
        dst.objects = ["LibChain"]
    ob = dst.objects[0]
    bpy.context.scene.collection.objects.link(ob)
    assert ob.library is not None
    return _save(folder / "linked_rig.blend")


def _no_bones_rig(folder: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = bpy.data.objects.new("Empty Rig", bpy.data.armatures.new("Empty Rig"))
    bpy.context.scene.collection.objects.link(ob)
    return _save(folder / "no_bones.blend")


def _tweak_rig(folder: Path) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = straight_chain(bpy.context.scene, n=6)
    add_user_animation(ob)
    ad = ob.animation_data
    ad.action = None
    track = ad.nla_tracks["Jumps"]
    track.strips[0].select = True
    ad.nla_tracks.active = track
    ad.use_tweak_mode = True
    return _save(folder / "tweak.blend")


@pytest.fixture(scope="module")
def rigs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    folder = tmp_path_factory.mktemp("rigs")
    lib = _library(folder)
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = straight_chain(bpy.context.scene, n=6)
    add_user_animation(ob)
    # Two more bones: a body line along the front view's axis (Y).
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    for i, (h, t) in enumerate((((1, 0, 0), (1, 0.5, 0)), ((1, 0.5, 0), (1, 1.0, 0)))):
        eb = ob.data.edit_bones.new(f"depth.{i}")
        eb.head, eb.tail = h, t
        if i:
            eb.parent = ob.data.edit_bones["depth.0"]
            eb.use_connect = True
    # ... and a bone with no parent: a line from it to the chain is not a path.
    eb = ob.data.edit_bones.new("loose")
    eb.head, eb.tail = (3, 0, 0), (3, 0, 1)
    bpy.ops.object.mode_set(mode="OBJECT")
    return {
        "chain": _save(folder / "chain.blend"),
        "library": lib,
        "linked_action": _linked_action_rig(folder, lib),
        "linked_rig": _linked_rig(folder, lib),
        "no_bones": _no_bones_rig(folder),
        "tweak": _tweak_rig(folder),
    }


@pytest.fixture
def strokes(tmp_path: Path) -> dict[str, Path]:
    """Degenerate stroke files (and a good one), by case name."""
    d = tmp_path / "in"
    d.mkdir()
    huge = [[0.0, 0.0], [1e300, 0.2], [2.0, 0.0]]
    cases: dict[str, dict[str, Any]] = {
        "one_point": {"strokes": [{"points": [[0, 0]]}]},
        "two_same": {"strokes": [{"points": [[1, 1], [1, 1]]}]},
        "only_dups": {"strokes": [{"points": [[2, 3]] * 300}]},
        "times_back": {"strokes": [{"points": GOOD_PTS, "t": [0, 0.1, 0.05, 0.2, 0.3]}]},
        "huge": {"strokes": [{"points": huge}]},
    }
    out = {name: write_stroke(d / f"{name}.json", **doc) for name, doc in cases.items()}
    out["inf"] = d / "inf.json"
    out["inf"].write_text(write_stroke(d / "x.json").read_text().replace("0.0,", "1e999,", 1))
    out["nan"] = d / "nan.json"
    out["nan"].write_text(out["one_point"].read_text().replace("[[0, 0]]", "[[0, NaN], [1, 1]]"))
    cam = json.loads(write_stroke(d / "y.json").read_text())
    del cam["plane"]
    cam["camera"] = "ShotCam"
    out["no_camera"] = d / "no_camera.json"
    out["no_camera"].write_text(json.dumps(cam))
    out["good"] = write_stroke(d / "good.json")
    for p in (d / "x.json", d / "y.json"):
        p.unlink()
    return out


# (case, substrings its error line must hold)
STROKE_CASES: list[tuple[str, tuple[str, ...]]] = [
    ("one_point", ("one_point.json", "strokes[0]", "2 distinct points")),
    ("two_same", ("two_same.json", "strokes[0]", "2 distinct points")),
    ("only_dups", ("only_dups.json", "strokes[0]", "300 sample(s)")),
    ("times_back", ("times_back.json", "strokes[0].t[2]", "decrease")),
    ("huge", ("huge.json", "strokes[0]", "point 1", "beyond")),
    ("inf", ("inf.json", "must be a finite number")),
    ("nan", ("nan.json", "NaN")),
    ("no_camera", ("ShotCam",)),
]


def test_cli_batch_of_degenerate_strokes_writes_nothing(
    tmp_path: Path, rigs: dict[str, Path], strokes: dict[str, Path]
) -> None:
    rig = rigs["chain"]
    rig_bytes = rig.read_bytes()
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    names = [c for c, _ in STROKE_CASES]
    proc = _run(
        "convert",
        *(str(strokes[c]) for c in names),
        str(strokes["good"]),
        "--rig",
        str(rig),
        "--line",
        LINE,
        "--output-dir",
        str(out_dir),
        "--json",
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    results = json.loads(proc.stdout)["results"]
    assert [r["ok"] for r in results] == [False] * len(names) + [True]
    errors = _errors(proc)
    assert len(errors) == len(names)
    for (case, parts), res, line in zip(STROKE_CASES, results, errors, strict=False):
        for part in parts:
            assert part in res["error"], f"{case}: {part!r} not in {res['error']}"
        assert res["error"] in line
    # Only the good input has an output; nothing else, no temp file; rig untouched.
    assert sorted(p.name for p in out_dir.iterdir()) == ["good.blend"]
    assert rig.read_bytes() == rig_bytes


# (case, rig, --line, what the one error line must name)
CLI_RIG_CASES: list[tuple[str, str, str, tuple[str, ...]]] = [
    ("armature with no bones", "no_bones", LINE, ("Empty Rig", "no bones")),
    ("linked action", "linked_action", LINE, ("LibAction", "linked")),
    ("linked rig", "linked_rig", LINE, ("LibChain", "linked")),
    ("NLA in tweak mode", "tweak", LINE, ("Chain", "tweak mode")),
    ("body line not a path", "chain", "bone.000:loose", ("bone.000", "loose", "not connected")),
    (
        "body line along the view axis",
        "chain",
        "depth.0:depth.1",
        ("depth.0:depth.1", "view direction"),
    ),
    ("unknown bone", "chain", "bone.000:tail.9", ("tail.9",)),
]


@pytest.mark.parametrize(
    ("case", "rig", "line", "parts"), CLI_RIG_CASES, ids=[c[0] for c in CLI_RIG_CASES]
)
def test_cli_degenerate_rig_writes_nothing(
    tmp_path: Path,
    rigs: dict[str, Path],
    strokes: dict[str, Path],
    case: str,
    rig: str,
    line: str,
    parts: tuple[str, ...],
) -> None:
    rig_path = rigs[rig]
    rig_bytes = rig_path.read_bytes()
    out = tmp_path / "o.blend"
    proc = _run(
        "convert",
        str(strokes["good"]),
        "--rig",
        str(rig_path),
        "--line",
        line,
        "--output",
        str(out),
    )
    assert proc.returncode == 2, proc.stderr[-2000:]
    (err,) = _errors(proc)
    for part in parts:
        assert part in err, f"{case}: {part!r} not in {err}"
    assert not out.exists() and not list(tmp_path.glob(TMP_GLOB))
    assert rig_path.read_bytes() == rig_bytes


# -- the Python API on live rigs -----------------------------------------------------------
# (case, rig, body line, stroke case, what the error must name)
BAKE_CASES: list[tuple[str, str, tuple[str, str], str, tuple[str, ...]]] = [
    ("one point", "chain", ("bone.000", "bone.005"), "one_point", ("one_point.json",)),
    ("enormous coordinates", "chain", ("bone.000", "bone.005"), "huge", ("huge.json", "point 1")),
    ("missing camera", "chain", ("bone.000", "bone.005"), "no_camera", ("ShotCam",)),
    ("unknown bone", "chain", ("bone.000", "nope"), "good", ("nope",)),
    ("not a path", "chain", ("bone.000", "loose"), "good", ("loose", "not connected")),
    ("along the view axis", "chain", ("depth.0", "depth.1"), "good", ("depth.0:depth.1",)),
    ("no bones", "no_bones", ("bone.000", "bone.005"), "good", ("Empty Rig", "no bones")),
    ("linked action", "linked_action", ("bone.000", "bone.005"), "good", ("LibAction",)),
    ("linked rig", "linked_rig", ("bone.000", "bone.005"), "good", ("LibChain",)),
    ("NLA in tweak mode", "tweak", ("bone.000", "bone.005"), "good", ("tweak mode",)),
]


@pytest.mark.parametrize(
    ("case", "rig", "line", "stroke", "parts"), BAKE_CASES, ids=[c[0] for c in BAKE_CASES]
)
def test_bake_degenerate_changes_nothing(
    rigs: dict[str, Path],
    strokes: dict[str, Path],
    case: str,
    rig: str,
    line: tuple[str, str],
    stroke: str,
    parts: tuple[str, ...],
) -> None:
    import space_time_sketch

    bpy.ops.wm.open_mainfile(filepath=str(rigs[rig]), load_ui=False, use_scripts=False)
    ob = next(o for o in bpy.data.objects if o.type == "ARMATURE")
    before = snapshot()
    n_objects, n_actions = len(bpy.data.objects), len(bpy.data.actions)
    with pytest.raises(StcError) as info:
        space_time_sketch.bake(strokes[stroke], ob, line)
    for part in parts:
        assert part in str(info.value), f"{case}: {part!r} not in {info.value}"
    assert len(bpy.data.objects) == n_objects and len(bpy.data.actions) == n_actions
    assert snapshot() == before
