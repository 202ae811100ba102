"""The user's animation survives everything we do (hardening: data safety).

A rig carries animation of its own: an assigned action with Bézier keys, custom
handles and mixed interpolation, an NLA track with a strip of another action
(blend, influence, repeat, scale), and a fake-user action nobody plays. After a
conversion (file), a bake (live), and UI operations followed by undo, every one of
those actions, keys and strips is identical; the only additions allowed are ours (a
new action, and a muted track keeping the previous action).

A failing batch leaves no partial outputs; Ctrl-C sent to a running ``stc convert``
batch leaves the finished outputs whole (they reopen), no temp files, and exit 130.
"""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import bpy
import numpy as np
import pytest
from rigs import straight_chain
from space_time_sketch.addon.batch.convert import ConvertOptions, convert_file, convert_files
from space_time_sketch.addon.bridge import compat, keys

STC = Path(sys.executable).with_name("stc")
LINE = ("bone.000", "bone.005")
TMP_GLOB = ".*.stc-tmp-*.blend"

_KEY_FLOATS = ("co", "handle_left", "handle_right")
_KEY_ENUMS = ("interpolation", "easing", "handle_left_type", "handle_right_type")
_STRIP_PROPS = (
    "name",
    "frame_start",
    "frame_end",
    "action_frame_start",
    "action_frame_end",
    "blend_type",
    "blend_in",
    "blend_out",
    "influence",
    "extrapolation",
    "repeat",
    "scale",
    "mute",
    "use_reverse",
    "use_animated_influence",
)


# -- building and comparing animation ----------------------------------------------------
def _keys(fc: Any, co: list[float], interp: list[str]) -> None:
    kp = fc.keyframe_points
    n = len(co) // 2
    kp.add(n)
    kp.foreach_set("co", co)
    for k, mode in zip(kp, interp, strict=True):
        k.interpolation = mode
        k.handle_left_type = k.handle_right_type = "FREE"
        k.handle_left = (k.co[0] - 1.0, k.co[1] + 0.25)
        k.handle_right = (k.co[0] + 1.5, k.co[1] - 0.5)
    kp[-1].easing = "EASE_IN_OUT"
    fc.update()


def _action(name: str, ob: bpy.types.Object, bone: str, base: float) -> tuple[Any, Any]:
    act = bpy.data.actions.new(name)
    slot = act.slots.new(id_type="OBJECT", name=ob.name)
    cb = compat.ensure_channelbag(act, slot)
    path = f'pose.bones["{bone}"].rotation_euler'
    for i in range(3):
        _keys(
            compat.new_fcurve(cb, path, i, bone),
            [1.0, base + i, 7.0, base - 0.5, 13.0, base + 0.75, 20.0, 0.0],
            ["BEZIER", "CONSTANT", "LINEAR", "BEZIER"],
        )
    _keys(compat.new_fcurve(cb, "location", 2), [1.0, 0.0, 9.0, 0.3], ["BEZIER", "SINE"])
    return act, slot


def add_user_animation(ob: bpy.types.Object) -> None:
    """An assigned action, an NLA track with a strip, and an unplayed fake-user action."""
    ad = ob.animation_data_create()
    walk, slot = _action("UserWalk", ob, "bone.001", 0.1)
    ad.action, ad.action_slot = walk, slot
    jump, jslot = _action("UserJump", ob, "bone.003", -0.2)
    track = ad.nla_tracks.new()
    track.name = "Jumps"
    strip = track.strips.new("jump", 30, jump)
    strip.action_slot = jslot
    strip.blend_type, strip.influence, strip.repeat = "ADD", 0.5, 2.0
    strip.scale = 1.5
    strip.blend_in = 2.0
    idle, _ = _action("UserIdle", ob, "bone.002", 0.3)
    idle.use_fake_user = True


def _fcurve_data(fc: Any) -> dict[str, Any]:
    kp = fc.keyframe_points
    n = len(kp)
    out: dict[str, Any] = {
        "n": n,
        "extrapolation": fc.extrapolation,
        "mute": fc.mute,
        "modifiers": len(fc.modifiers),
        "group": fc.group.name if fc.group else None,
    }
    for prop in _KEY_FLOATS:
        buf = np.empty(2 * n, np.float32)
        kp.foreach_get(prop, buf)
        out[prop] = buf.tolist()
    for prop in _KEY_ENUMS:
        buf_i = np.empty(n, np.int32)
        kp.foreach_get(prop, buf_i)
        out[prop] = buf_i.tolist()
    return out


def action_data(act: Any) -> dict[str, Any]:
    """Everything a user would miss from an action: slots, curves, every key's numbers."""
    return {
        "library": act.library.filepath if act.library else None,
        "slots": [s.identifier for s in act.slots],
        "curves": {
            f"{fc.data_path}[{fc.array_index}]": _fcurve_data(fc)
            for fc in compat.action_fcurves(act)
        },
        "props": {k: act[k] for k in act.keys()},  # noqa: SIM118 (an ID is not iterable)
    }


def track_data(track: Any) -> dict[str, Any]:
    return {
        "mute": track.mute,
        "is_solo": track.is_solo,
        "lock": track.lock,
        "strips": [
            {
                **{p: getattr(s, p) for p in _STRIP_PROPS},
                "action": s.action.name if s.action else None,
                "slot": s.action_slot.identifier if s.action_slot else None,
            }
            for s in track.strips
        ],
    }


def snapshot() -> dict[str, Any]:
    """The animation state of the whole open file."""
    objects = {}
    for ob in bpy.data.objects:
        ad = ob.animation_data
        entry: dict[str, Any] = {"type": ob.type}
        if ad is not None:
            entry.update(
                action=ad.action.name if ad.action else None,
                slot=ad.action_slot.identifier if ad.action_slot else None,
                tracks={t.name: track_data(t) for t in ad.nla_tracks},
                tweak=ad.use_tweak_mode,
            )
        if ob.type == "ARMATURE":
            entry["pose"] = {
                pb.name: (
                    pb.rotation_mode,
                    tuple(pb.rotation_quaternion),
                    tuple(pb.rotation_euler),
                    tuple(pb.location),
                    tuple(pb.scale),
                )
                for pb in ob.pose.bones
            }
        objects[ob.name] = entry
    return {
        "actions": {a.name: {**action_data(a), "fake": a.use_fake_user} for a in bpy.data.actions},
        "objects": objects,
    }


def assert_user_animation_kept(
    before: dict[str, Any], after: dict[str, Any], ob_name: str, shot_tracks: Sequence[str] = ()
) -> None:
    """Every action and track from *before* is in *after*, identical; additions are ours.

    *shot_tracks*: new tracks that play a sketched shot's strip (they are not muted).
    """
    for name, data in before["actions"].items():
        assert name in after["actions"], f"action {name!r} lost"
        got = dict(after["actions"][name])
        if data["fake"] is False:  # the previously assigned one may gain a fake user
            got["fake"] = False
        assert got == data, f"action {name!r} changed"
    b_ob, a_ob = before["objects"][ob_name], after["objects"][ob_name]
    for name, data in b_ob["tracks"].items():
        assert a_ob["tracks"].get(name) == data, f"NLA track {name!r} changed"
    new_tracks = set(a_ob["tracks"]) - set(b_ob["tracks"]) - set(shot_tracks)
    assert all(t.startswith(keys.PREVIOUS_TRACK_PREFIX) for t in new_tracks), new_tracks
    for t in new_tracks:
        assert a_ob["tracks"][t]["mute"], f"{t}: the kept action must not play"
    previous = b_ob["action"]
    if previous is not None and a_ob["action"] != previous:
        # The action that played is kept on a muted track and with a fake user.
        kept = [t for t in new_tracks if a_ob["tracks"][t]["strips"][0]["action"] == previous]
        assert kept, f"previous action {previous!r} not kept on the NLA"
        assert after["actions"][previous]["fake"]


# -- fixtures ------------------------------------------------------------------------------
def _stroke_doc(n: int = 160, seed: int = 0) -> dict[str, Any]:
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    pts = np.c_[2.5 * u, 0.3 * np.sin(2 * np.pi * u)] + rng.normal(0, 1e-4, (n, 2))
    return {
        "format": "stc-stroke",
        "version": 1,
        "plane": {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1]},
        "fps": 24,
        "frame_range": [1, 24],
        "strokes": [{"points": pts.tolist(), "t": (2 * u).tolist()}],
    }


def write_stroke(path: Path, **changes: Any) -> Path:
    doc = _stroke_doc()
    doc.update(changes)
    path.write_text(json.dumps(doc))
    return path


def save_rig(path: Path, animated: bool = True) -> Path:
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = straight_chain(bpy.context.scene, n=6)
    if animated:
        add_user_animation(ob)
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)
    return path


@pytest.fixture(scope="module")
def rig_file(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    """A rig .blend with user animation, and the snapshot of that file as saved."""
    path = save_rig(tmp_path_factory.mktemp("rig") / "rig.blend")
    bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
    return path, snapshot()


# -- conversion and bake -------------------------------------------------------------------
def test_conversion_keeps_every_user_action_key_and_strip(
    tmp_path: Path, rig_file: tuple[Path, dict[str, Any]]
) -> None:
    rig, before = rig_file
    rig_bytes = rig.read_bytes()
    out = tmp_path / "out.blend"
    res = convert_file(write_stroke(tmp_path / "s.json"), out, ConvertOptions(rig=rig, line=LINE))
    assert res.ok
    bpy.ops.wm.open_mainfile(filepath=str(out), load_ui=False, use_scripts=False)
    after = snapshot()
    assert_user_animation_kept(before, after, "Chain")
    assert keys.is_stc_action(bpy.data.objects["Chain"].animation_data.action)
    assert rig.read_bytes() == rig_bytes, "the rig file was modified"


def test_live_bake_twice_keeps_every_user_action_key_and_strip(
    tmp_path: Path, rig_file: tuple[Path, dict[str, Any]]
) -> None:
    import space_time_sketch

    rig, before = rig_file
    bpy.ops.wm.open_mainfile(filepath=str(rig), load_ui=False, use_scripts=False)
    ob = bpy.data.objects["Chain"]
    stroke = write_stroke(tmp_path / "s.json")
    first = space_time_sketch.bake(stroke, ob, LINE)
    second = space_time_sketch.bake(stroke, ob, LINE)  # re-bake replaces ours in place
    assert first == second
    assert_user_animation_kept(before, snapshot(), "Chain")


# -- UI operators and undo -----------------------------------------------------------------
def test_ui_operations_then_undo_restore_the_user_animation(
    empty_scene: bpy.types.Scene, registered: None
) -> None:
    from space_time_sketch.addon.sketch import shots
    from test_ui_support import arc_stroke_2d, ctx, draw_into_shot, scene_with_rig

    arm, _cam = scene_with_rig(empty_scene, n_bones=6)
    add_user_animation(arm)
    st = empty_scene.stc
    st.armature = arm
    st.from_bone, st.to_bone = arm.data.bones[0].name, arm.data.bones[-1].name
    bpy.ops.ed.undo_push(message="baseline")
    before = snapshot()

    steps = 0
    with ctx(empty_scene, arm):
        assert bpy.ops.stc.new_shot("EXEC_DEFAULT", True, view="CAMERA") == {"FINISHED"}
    steps += 1
    shot = shots.active_shot(bpy.context.scene)
    pts, t = arc_stroke_2d()
    draw_into_shot(bpy.context.scene, shot, pts, t)
    bpy.ops.ed.undo_push(message="drew")
    steps += 1
    with ctx(bpy.context.scene):
        assert bpy.ops.stc.use_last_stroke("EXEC_DEFAULT", True, role="stc") == {"FINISHED"}
        steps += 1
        assert bpy.ops.stc.bake("EXEC_DEFAULT", True) == {"FINISHED"}
        steps += 1
    during = snapshot()
    # We did write keys, on the shot's own strip; the animator's action still plays.
    track = f"STC: {shots.active_shot(bpy.context.scene).name}"
    assert during["objects"]["Chain"]["action"] == "UserWalk"
    assert not during["objects"]["Chain"]["tracks"][track]["mute"]
    assert_user_animation_kept(before, during, "Chain", shot_tracks=[track])

    for _ in range(steps):
        bpy.ops.ed.undo()
    restored = snapshot()
    # Undo is exact: not even our additions are left.
    assert restored == before


# -- batches -------------------------------------------------------------------------------
def test_failing_batch_leaves_no_partial_outputs(
    tmp_path: Path, rig_file: tuple[Path, dict[str, Any]]
) -> None:
    rig, _ = rig_file
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    inputs = [
        write_stroke(tmp_path / "no_camera.json", plane=None, camera="NoSuchCam"),
        write_stroke(tmp_path / "one_point.json", strokes=[{"points": [[0, 0]]}]),
    ]
    doc = json.loads(inputs[0].read_text())
    del doc["plane"]
    inputs[0].write_text(json.dumps(doc))
    results = convert_files(inputs, ConvertOptions(rig=rig, line=LINE), output_dir=out_dir)
    assert [r.ok for r in results] == [False, False]
    assert "NoSuchCam" in (results[0].error or "") and "one_point.json" in (results[1].error or "")
    assert list(out_dir.iterdir()) == []


def test_failed_preview_leaves_no_blend(
    tmp_path: Path, rig_file: tuple[Path, dict[str, Any]]
) -> None:
    """A preview that cannot be written fails the input, and its .blend is not left."""
    rig, _ = rig_file
    out = tmp_path / "a.blend"
    with pytest.raises(Exception, match="folder does not exist"):
        convert_file(
            write_stroke(tmp_path / "s.json"),
            out,
            ConvertOptions(rig=rig, line=LINE, previews=(tmp_path / "missing" / "p.png",)),
        )
    assert list(tmp_path.glob("*.blend")) == [] and not list(tmp_path.glob(TMP_GLOB))


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_ctrl_c_stops_a_batch_and_keeps_finished_outputs_whole(
    tmp_path: Path, rig_file: tuple[Path, dict[str, Any]]
) -> None:
    rig, before = rig_file
    src = tmp_path / "in"
    src.mkdir()
    n = 40
    inputs = [write_stroke(src / f"s{i:02d}.json") for i in range(n)]
    out_dir = tmp_path / "out"
    out_dir.mkdir()
    proc = subprocess.Popen(
        [
            str(STC),
            "convert",
            *map(str, inputs),
            "--rig",
            str(rig),
            "--line",
            ":".join(LINE),
            "--output-dir",
            str(out_dir),
            "--frames",
            "1:600",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        # As from a terminal: this test process (it imported bpy) ignores SIGINT, and an
        # ignored signal stays ignored in a child (stc then rightly keeps ignoring it).
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.monotonic() + 120  # a hang guard only
        while not list(out_dir.glob("*.blend")) and proc.poll() is None:
            assert time.monotonic() < deadline, "no output appeared"
            time.sleep(0.005)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    assert "interrupted" in err
    done = sorted(out_dir.glob("*.blend"))
    assert 1 <= len(done) < n, "the batch was not stopped"
    assert not list(out_dir.glob(TMP_GLOB)), "temp file left behind"
    assert sorted(p.name for p in out_dir.iterdir()) == [p.name for p in done]
    for path in done:  # every finished output is a whole .blend with our keys
        bpy.ops.wm.open_mainfile(filepath=str(path), load_ui=False, use_scripts=False)
        assert keys.is_stc_action(bpy.data.objects["Chain"].animation_data.action)
        assert_user_animation_kept(before, snapshot(), "Chain")
