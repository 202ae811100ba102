"""Test rigs: Rigify metarigs (third-party layouts) and small rigs built from edit bones.

Every builder links a new armature object into ``scene`` and returns it in
object mode, active and selected.
"""

from __future__ import annotations

import importlib
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import addon_utils
import bpy
from space_time_sketch.stc_core.matching.rig import INHERIT_SCALE_MODES as _CORE_MODES

RIGIFY_METARIGS: dict[str, str] = {
    "cat": "rigify.metarigs.Animals.cat",
    "basic_quadruped": "rigify.metarigs.Basic.basic_quadruped",
    "human": "rigify.metarigs.human",
}

# Blender's inherit-scale modes, as the core knows them.
INHERIT_SCALE_MODES: tuple[str, ...] = tuple(_CORE_MODES)


@dataclass(frozen=True)
class BoneSpec:
    """One edit bone: name, head, tail, roll (radians), parent name, use_connect."""

    name: str
    head: tuple[float, float, float]
    tail: tuple[float, float, float]
    roll: float = 0.0
    parent: str | None = None
    connect: bool = False


def _new_armature_object(scene: bpy.types.Scene, name: str) -> bpy.types.Object:
    arm = bpy.data.armatures.new(name)
    ob = bpy.data.objects.new(name, arm)
    scene.collection.objects.link(ob)
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    bpy.context.view_layer.objects.active = ob
    ob.select_set(True)
    return ob


def build_rig(scene: bpy.types.Scene, name: str, specs: Sequence[BoneSpec]) -> bpy.types.Object:
    """An armature object made of *specs* (parents must come before children)."""
    ob = _new_armature_object(scene, name)
    bpy.ops.object.mode_set(mode="EDIT")
    ebones = ob.data.edit_bones
    for s in specs:
        eb = ebones.new(s.name)
        eb.head = s.head
        eb.tail = s.tail
        eb.roll = s.roll
        if s.parent is not None:
            eb.parent = ebones[s.parent]
            eb.use_connect = s.connect
    bpy.ops.object.mode_set(mode="OBJECT")
    return ob


def straight_chain_specs(n: int = 12, length: float = 0.25) -> list[BoneSpec]:
    """*n* connected bones along +Z from the origin, rolls varying."""
    specs: list[BoneSpec] = []
    for i in range(n):
        specs.append(
            BoneSpec(
                name=f"bone.{i:03d}",
                head=(0.0, 0.0, i * length),
                tail=(0.0, 0.0, (i + 1) * length),
                roll=0.3 * i,
                parent=None if i == 0 else f"bone.{i - 1:03d}",
                connect=i > 0,
            )
        )
    return specs


def spine_specs(n: int, length: float, height: float = 1.0) -> list[BoneSpec]:
    """*n* connected bones ``spine.000``… along +X at *height* (a body for wings to hang off)."""
    return [
        BoneSpec(
            f"spine.{i:03d}",
            (i * length, 0.0, height),
            ((i + 1) * length, 0.0, height),
            parent=None if i == 0 else f"spine.{i - 1:03d}",
            connect=i > 0,
        )
        for i in range(n)
    ]


def offset_chain_specs() -> list[BoneSpec]:
    """A bent chain where every other bone is disconnected and offset from its parent's tail."""
    specs: list[BoneSpec] = []
    head = (0.0, 0.0, 0.0)
    dirs = [(0.0, 0.2, 0.3), (0.1, 0.3, 0.0), (0.0, 0.1, -0.25), (-0.2, 0.2, 0.1)]
    for i in range(8):
        d = dirs[i % len(dirs)]
        disconnected = i % 2 == 1
        if disconnected:
            # Offset the head away from the parent's tail.
            head = (head[0] + 0.05, head[1] - 0.04, head[2] + 0.07)
        tail = (head[0] + d[0], head[1] + d[1], head[2] + d[2])
        specs.append(
            BoneSpec(
                name=f"off.{i:03d}",
                head=head,
                tail=tail,
                roll=-0.5 + 0.25 * i,
                parent=None if i == 0 else f"off.{i - 1:03d}",
                connect=i > 0 and not disconnected,
            )
        )
        head = tail
    return specs


def midroot_specs() -> list[BoneSpec]:
    """A root mid-body with chains running both ways and bones along every axis and diagonal.

    Includes bones pointing exactly along ±X, ±Y, ±Z (roll edge cases), one
    anti-parallel to its parent, diagonal bones, and disconnected side bones.
    """
    specs = [BoneSpec("root", (0.0, 0.0, 1.0), (0.0, 0.3, 1.0), roll=0.2)]
    forward = [
        (0.0, 0.3, 0.0),
        (0.0, 0.0, 0.3),
        (0.3, 0.0, 0.0),
        (0.0, 0.0, -0.3),
        (-0.3, 0.0, 0.0),
        (0.0, -0.3, 0.0),
        (0.2, 0.2, 0.2),
    ]
    backward = [
        (0.0, -0.3, 0.0),
        (0.0, -0.2, -0.2),
        (-0.2, 0.1, -0.2),
        (0.0, 0.0, -0.3),
        (0.0, 0.0, 0.3),
    ]  # last is anti-parallel to the one before
    parent, tip = "root", (0.0, 0.3, 1.0)
    for i, d in enumerate(forward):
        tail = (tip[0] + d[0], tip[1] + d[1], tip[2] + d[2])
        nm = f"fwd.{i:03d}"
        specs.append(BoneSpec(nm, tip, tail, roll=0.7 * i - 1.0, parent=parent, connect=True))
        parent, tip = nm, tail
    # The backward chain starts at the root's head, so it is disconnected from the root.
    parent, tip = "root", (0.0, 0.0, 1.0)
    for i, d in enumerate(backward):
        tail = (tip[0] + d[0], tip[1] + d[1], tip[2] + d[2])
        nm = f"back.{i:03d}"
        specs.append(BoneSpec(nm, tip, tail, roll=-0.4 * i, parent=parent, connect=i > 0))
        parent, tip = nm, tail
    # Disconnected side bones off the middle of both chains.
    specs.append(
        BoneSpec("side.L", (0.2, 0.5, 1.1), (0.5, 0.45, 1.0), roll=math.pi / 2, parent="fwd.001")
    )
    specs.append(
        BoneSpec(
            "side.R", (-0.2, -0.4, 0.9), (-0.2, -0.4, 0.6), roll=-math.pi / 3, parent="back.001"
        )
    )
    return specs


def straight_chain(scene: bpy.types.Scene, n: int = 12, name: str = "Chain") -> bpy.types.Object:
    """A straight connected chain of *n* bones."""
    return build_rig(scene, name, straight_chain_specs(n))


def offset_chain(scene: bpy.types.Scene, name: str = "Offsets") -> bpy.types.Object:
    """A chain with disconnected, offset bones."""
    return build_rig(scene, name, offset_chain_specs())


def midroot_rig(scene: bpy.types.Scene, name: str = "MidRoot") -> bpy.types.Object:
    """A rig whose root is mid-body, bones in every orientation."""
    return build_rig(scene, name, midroot_specs())


def rigify_metarig(scene: bpy.types.Scene, which: str) -> bpy.types.Object:
    """A Rigify metarig (``cat``, ``basic_quadruped`` or ``human``) built by Rigify itself."""
    addon_utils.enable("rigify", default_set=True)
    module = importlib.import_module(RIGIFY_METARIGS[which])
    ob = _new_armature_object(scene, f"metarig_{which}")
    module.create(ob)
    if ob.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    return ob


def generate_rigify_rig(which: str, path: Path) -> None:
    """Save to *path* a new file holding the rig Rigify generates from metarig *which*.

    The generated armature is named ``rig`` and left in object mode; the metarig
    is removed, so the file holds one armature.
    """
    bpy.ops.wm.read_homefile(use_empty=True)
    meta = rigify_metarig(bpy.context.scene, which)
    bpy.context.view_layer.objects.active = meta
    bpy.ops.pose.rigify_generate()
    bpy.data.objects.remove(meta)
    rig = next(ob for ob in bpy.data.objects if ob.type == "ARMATURE")
    rig.name = "rig"
    bpy.context.view_layer.objects.active = rig
    if rig.mode != "OBJECT":
        bpy.ops.object.mode_set(mode="OBJECT")
    bpy.ops.wm.save_as_mainfile(filepath=str(path), check_existing=False)


OWN_RIGS = {"straight_chain": straight_chain, "offset_chain": offset_chain, "midroot": midroot_rig}
ALL_RIG_NAMES: tuple[str, ...] = (*OWN_RIGS, *RIGIFY_METARIGS)


def make_rig(scene: bpy.types.Scene, which: str) -> bpy.types.Object:
    """Any test rig by name (see :data:`ALL_RIG_NAMES`)."""
    if which in OWN_RIGS:
        return OWN_RIGS[which](scene)
    return rigify_metarig(scene, which)


def front_ortho_camera(
    scene: bpy.types.Scene,
    ortho_scale: float,
    location: tuple[float, float, float],
    resolution: tuple[int, int] = (1920, 1080),
    pixel_aspect_x: float = 1.0,
) -> bpy.types.Object:
    """An orthographic scene camera named "Cam" looking along +Y (up +Z), like the front view."""
    data = bpy.data.cameras.new("Cam")
    data.type = "ORTHO"
    data.ortho_scale = ortho_scale
    ob = bpy.data.objects.new("Cam", data)
    scene.collection.objects.link(ob)
    ob.location = location
    ob.rotation_euler = (math.pi / 2, 0.0, 0.0)
    r = scene.render
    r.resolution_x, r.resolution_y = resolution
    r.resolution_percentage = 100
    r.pixel_aspect_x, r.pixel_aspect_y = pixel_aspect_x, 1.0
    scene.camera = ob
    bpy.context.view_layer.update()
    return ob
