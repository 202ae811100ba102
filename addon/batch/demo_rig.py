"""The bundled demo characters: a dragon and a lamp, rigs and low-poly skins built in code.

The dragon lies in the XZ plane (Blender's front view looks along +Y at it),
faces +X, stands on z = 0 and is 4 m long from tail tip to snout, so a stroke
drawn in the front view drives it directly. Bones are named like Rigify's:

- ``spine`` (hips) … ``spine.003`` (chest), ``spine.004`` … ``spine.006`` (neck),
  ``head`` — one connected chain of 8 bones;
- ``tail`` … ``tail.007`` hanging from the hips, running backwards (-X) to the tip;
- ``wing.L`` … ``wing.L.002`` and ``wing.R`` … off the chest, rising and sweeping back;
- ``thigh.L``/``shin.L`` (hind legs, off the hips) and ``front_thigh.L``/``front_shin.L``
  (front legs, off the chest), and their ``.R`` mirrors.

The lamp (the paper's pilot study, Table 2, task 3) stands on z = 0 in the same
plane, 1 m tall: ``base`` (a short upright bone in a wide foot), ``arm`` and
``arm.001`` (the two arm bones, bent like a desk lamp's), ``head`` (the shade,
leaning forward to +X). Its body line runs from the base to the head.

Body bones are rolled so that their local X axis is ±Y: rotating about local X
bends them in the XZ plane. The skin is one mesh of tapered boxes, one box per
bone, each box's vertices fully weighted to its bone (rigid skinning keeps the
weights obvious), deformed by an Armature modifier.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import bpy
import numpy as np
from mathutils import Matrix, Vector
from numpy.typing import ArrayLike

from ...stc_core._typing import FloatArray
from ..bridge.keys import write_pose_action
from ..errors import DemoRigError
from ..preview import render as preview

__all__ = [
    "DEMO_BONES",
    "LAMP_BONES",
    "DemoBone",
    "DemoRigError",
    "body_line_ends",
    "bone_path",
    "build_character",
    "build_dragon",
    "build_lamp",
    "demo_camera",
    "lamp_body_line",
    "render_contact_sheet_demo",
    "skin_of",
    "write_wave_action",
]


@dataclass(frozen=True)
class DemoBone:
    """One bone of the demo rig and the box of skin around it.

    ``radius`` is (at head, at tail). ``plate`` bones (wing membranes) get a flat
    box hanging from the bone towards -Z instead of a box centred on it.
    """

    name: str
    head: tuple[float, float, float]
    tail: tuple[float, float, float]
    parent: str | None
    connect: bool
    radius: tuple[float, float]
    roll_up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    plate: bool = False


def _chain(
    base: str,
    points: Iterable[tuple[float, float, float]],
    radii: Iterable[float],
    parent: str | None,
    *,
    names: Iterable[str] | None = None,
    roll_up: tuple[float, float, float] = (0.0, 0.0, 1.0),
    plate: bool = False,
) -> list[DemoBone]:
    """Connected bones through *points*, named ``base``, ``base.001``, … unless *names* given."""
    pts = list(points)
    rs = list(radii)
    n = len(pts) - 1
    labels = list(names) if names is not None else [base] + [f"{base}.{i:03d}" for i in range(1, n)]
    bones: list[DemoBone] = []
    for i in range(n):
        bones.append(
            DemoBone(
                name=labels[i],
                head=pts[i],
                tail=pts[i + 1],
                parent=parent if i == 0 else labels[i - 1],
                connect=i > 0,
                radius=(rs[i], rs[i + 1]),
                roll_up=roll_up,
                plate=plate,
            )
        )
    return bones


def _demo_bones() -> tuple[DemoBone, ...]:
    hips = (0.0, 0.0, 0.70)
    spine_pts = [
        hips,
        (0.30, 0.0, 0.74),
        (0.60, 0.0, 0.78),
        (0.90, 0.0, 0.82),
        (1.20, 0.0, 0.88),  # chest tail = neck base
        (1.42, 0.0, 1.05),
        (1.62, 0.0, 1.25),
        (1.82, 0.0, 1.42),
        (2.22, 0.0, 1.38),  # snout
    ]
    spine_names = [
        "spine",
        "spine.001",
        "spine.002",
        "spine.003",
        "spine.004",
        "spine.005",
        "spine.006",
        "head",
    ]
    bones = _chain(
        "spine",
        spine_pts,
        [0.20, 0.22, 0.24, 0.24, 0.22, 0.14, 0.12, 0.11, 0.04],
        None,
        names=spine_names,
    )
    # Tail: 8 bones from the hips back to x = -1.78, sagging a little.
    s = np.linspace(0.0, 1.0, 9)
    tail_pts = [(float(-1.78 * t), 0.0, float(0.70 - 0.22 * np.sin(np.pi / 2 * t))) for t in s]
    tail_r = [float(r) for r in np.linspace(0.19, 0.02, 9)]
    bones += _chain("tail", tail_pts, tail_r, "spine")
    for side, sy in (("L", 1.0), ("R", -1.0)):
        wing_pts = [
            (1.05, 0.15 * sy, 0.95),
            (0.85, 0.45 * sy, 1.35),
            (0.45, 0.75 * sy, 1.75),
            (-0.15, 0.95 * sy, 1.95),
        ]
        bones += _chain(
            f"wing.{side}",
            wing_pts,
            [0.45, 0.55, 0.45, 0.05],
            "spine.003",
            roll_up=(-1.0, 0.0, 0.0),
            plate=True,
        )
        for prefix, parent, x0 in (("", "spine", 0.05), ("front_", "spine.003", 1.05)):
            leg_pts = [
                (x0, 0.22 * sy, 0.70),
                (x0 + 0.10, 0.22 * sy, 0.38),
                (x0 - 0.03, 0.22 * sy, 0.05),
            ]
            bones += _chain(
                "",
                leg_pts,
                [0.08, 0.07, 0.05],
                parent,
                names=[f"{prefix}thigh.{side}", f"{prefix}shin.{side}"],
                roll_up=(1.0, 0.0, 0.0),
            )
    return tuple(bones)


#: Every bone of the demo dragon, parents before children.
DEMO_BONES: tuple[DemoBone, ...] = _demo_bones()

_BODY_RGBA = (0.30, 0.55, 0.25, 1.0)
_WING_RGBA = (0.60, 0.22, 0.15, 1.0)


def _lamp_bones() -> tuple[DemoBone, ...]:
    pts = [
        (0.0, 0.0, 0.04),
        (0.0, 0.0, 0.12),
        (0.14, 0.0, 0.50),
        (-0.02, 0.0, 0.86),
        (0.2, 0.0, 0.96),
    ]
    names = ["base", "arm", "arm.001", "head"]
    return tuple(_chain("base", pts, [0.2, 0.2, 0.035, 0.035, 0.16], None, names=names))


#: Every bone of the demo lamp, parents before children.
LAMP_BONES: tuple[DemoBone, ...] = _lamp_bones()

_LAMP_RGBA = (0.80, 0.78, 0.70, 1.0)
_SHADE_RGBA = (0.85, 0.45, 0.10, 1.0)


def lamp_body_line() -> tuple[str, str]:
    """The lamp's body line ``(from_bone, to_bone)``: base to head.

    Examples
    --------
    >>> lamp_body_line()
    ('base', 'head')
    """
    return ("base", "head")


def body_line_ends() -> dict[str, tuple[str, str]]:
    """Named body lines of the dragon as ``(from_bone, to_bone)``.

    The path between the two bones goes through their common ancestor (see
    :func:`bone_path`); ``"spine"`` runs from the tail tip up to the hips and on to
    the head.

    Examples
    --------
    >>> body_line_ends()["spine"]
    ('tail.007', 'head')
    """
    return {
        "spine": ("tail.007", "head"),
        "torso": ("spine", "head"),
        "neck": ("spine.004", "head"),
        "tail": ("tail", "tail.007"),
        "wing.L": ("wing.L", "wing.L.002"),
        "wing.R": ("wing.R", "wing.R.002"),
        "leg.L": ("thigh.L", "shin.L"),
        "leg.R": ("thigh.R", "shin.R"),
        "front_leg.L": ("front_thigh.L", "front_shin.L"),
        "front_leg.R": ("front_thigh.R", "front_shin.R"),
    }


def bone_path(parents: Mapping[str, str | None], from_bone: str, to_bone: str) -> list[str]:
    """The bones from *from_bone* to *to_bone* through their common ancestor (both included).

    Parameters
    ----------
    parents : mapping
        Bone name -> parent name (None for roots).

    Examples
    --------
    >>> tree = {"hips": None, "tail": "hips", "tip": "tail", "neck": "hips", "head": "neck"}
    >>> bone_path(tree, "tip", "head")
    ['tip', 'tail', 'hips', 'neck', 'head']
    """
    for name in (from_bone, to_bone):
        if name not in parents:
            raise DemoRigError(f"no bone named {name!r}")

    def up(b: str) -> list[str]:
        out = [b]
        while (p := parents[out[-1]]) is not None:
            out.append(p)
        return out

    up_a, up_b = up(from_bone), up(to_bone)
    in_b = set(up_b)
    top = next((x for x in up_a if x in in_b), None)
    if top is None:
        raise DemoRigError(f"bones {from_bone!r} and {to_bone!r} are in different trees")
    return up_a[: up_a.index(top) + 1] + up_b[: up_b.index(top)][::-1]


def _unit(v: FloatArray) -> FloatArray:
    return np.asarray(v / np.linalg.norm(v, axis=-1, keepdims=True), dtype=np.float64)


def _skin_geometry(
    bones: tuple[DemoBone, ...],
) -> tuple[FloatArray, list[tuple[int, int, int, int]], list[int]]:
    """Vertices (8 per bone: head ring then tail ring), quads, material index per quad."""
    head = np.array([b.head for b in bones], dtype=np.float64)
    tail = np.array([b.tail for b in bones], dtype=np.float64)
    rad = np.array([b.radius for b in bones], dtype=np.float64)
    plate = np.array([b.plate for b in bones])
    d = _unit(tail - head)
    # u: "down-ish" for plates (membranes hang below the wing bones), in the XZ plane for the body.
    ref = np.where(plate[:, None], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0])
    u = np.where(
        plate[:, None],
        _unit(ref - np.sum(ref * d, axis=1, keepdims=True) * d),
        _unit(np.cross(d, ref)),
    )
    v = np.cross(d, u)  # (u, v, d) right-handed: corners below go counter-clockwise about d
    # Corner (a, b) offsets in units of the radius: a box, or a thin plate from the bone to -u.
    box = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float64)
    flat = np.array([[0, -0.04], [1, -0.04], [1, 0.04], [0, 0.04]], dtype=np.float64)
    ab = np.where(plate[:, None, None], flat, box)  # (B, 4, 2)
    # Body boxes reach a little past both bone ends (equally, so each box stays centred on
    # its bone) and overlap their neighbours: bent joints show no gaps.
    reach = np.where(plate, 0.0, 0.3 * rad.mean(axis=1))[:, None] * d
    rings = []
    for end, r in ((head - reach, rad[:, 0]), (tail + reach, rad[:, 1])):
        off = ab[..., 0:1] * u[:, None] + ab[..., 1:2] * v[:, None]  # (B, 4, 3)
        rings.append(end[:, None] + r[:, None, None] * off)
    verts = np.concatenate(rings, axis=1).reshape(-1, 3)  # bone k: 8k..8k+7
    faces: list[tuple[int, int, int, int]] = []
    mats: list[int] = []
    for k, b in enumerate(bones):
        o = 8 * k
        faces += [(o + i, o + (i + 1) % 4, o + 4 + (i + 1) % 4, o + 4 + i) for i in range(4)]
        faces += [(o + 3, o + 2, o + 1, o), (o + 4, o + 5, o + 6, o + 7)]
        mats += [int(b.plate)] * 6
    return verts, faces, mats


def _material(name: str, rgba: tuple[float, float, float, float]) -> bpy.types.Material:
    mat = bpy.data.materials.new(name)
    mat.diffuse_color = rgba  # Workbench's MATERIAL colour
    tree = mat.node_tree  # present by default on 5.x, None on 4.5 (Cycles then uses diffuse_color)
    if tree is not None:
        bsdf = tree.nodes.get("Principled BSDF")
        if bsdf is not None:
            bsdf.inputs["Base Color"].default_value = rgba
    return mat


def _check_object_mode() -> None:
    edit = bpy.context.edit_object
    if edit is not None or bpy.context.mode != "OBJECT":
        raise DemoRigError(
            f"the demo dragon is built in Object Mode; current mode is {bpy.context.mode}"
        )


def build_dragon(scene: bpy.types.Scene, name: str = "Dragon") -> bpy.types.Object:
    """Build the demo dragon in *scene*: an armature object with its skin mesh as a child.

    Parameters
    ----------
    scene : bpy.types.Scene
        Must be the window's scene (edit bones are made through Edit Mode).
    name : str
        Armature object name; the skin is ``f"{name} Skin"`` (Blender adds ``.001``
        suffixes if the names are taken).

    Returns
    -------
    bpy.types.Object
        The armature object, in Object Mode, active and selected.

    Raises
    ------
    DemoRigError
        If Blender is not in Object Mode or *scene* is not the context's scene.
    """
    materials = ((f"{name} Body", _BODY_RGBA), (f"{name} Wing", _WING_RGBA))
    return build_character(scene, name, DEMO_BONES, materials)


def build_lamp(scene: bpy.types.Scene, name: str = "Lamp") -> bpy.types.Object:
    """Build the demo lamp (base, two arm bones, head) in *scene*, as :func:`build_dragon`."""
    materials = ((f"{name} Body", _LAMP_RGBA), (f"{name} Shade", _SHADE_RGBA))
    return build_character(scene, name, LAMP_BONES, materials, accent=("head",))


def build_character(
    scene: bpy.types.Scene,
    name: str,
    bones: tuple[DemoBone, ...],
    materials: tuple[tuple[str, tuple[float, float, float, float]], ...],
    accent: tuple[str, ...] = (),
) -> bpy.types.Object:
    """An armature of *bones* in *scene* and its skin of boxes, one per bone.

    Plate bones (and the bones named in *accent*) take the second material.
    """
    _check_object_mode()
    if scene != bpy.context.scene:
        raise DemoRigError(f"scene {scene.name!r} is not the active scene")
    view_layer = bpy.context.view_layer
    arm = bpy.data.armatures.new(name)
    rig = bpy.data.objects.new(name, arm)
    scene.collection.objects.link(rig)
    for other in view_layer.objects:
        other.select_set(False)
    view_layer.objects.active = rig
    rig.select_set(True)
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        ebones = arm.edit_bones
        for spec in bones:
            eb = ebones.new(spec.name)
            eb.head = spec.head
            eb.tail = spec.tail
            eb.align_roll(spec.roll_up)  # Z axis towards roll_up: bends about local X
            if spec.parent is not None:
                eb.parent = ebones[spec.parent]
                eb.use_connect = spec.connect
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
    rig.show_in_front = True

    verts, faces, mats = _skin_geometry(bones)
    for k, spec in enumerate(bones):
        if spec.name in accent:
            mats[6 * k : 6 * k + 6] = [1] * 6
    me = bpy.data.meshes.new(f"{name} Skin")
    me.from_pydata(verts.tolist(), [], faces)
    me.polygons.foreach_set("material_index", mats)
    for mat_name, rgba in materials:
        me.materials.append(_material(mat_name, rgba))
    me.update()
    skin = bpy.data.objects.new(f"{name} Skin", me)
    scene.collection.objects.link(skin)
    skin.parent = rig
    for k, spec in enumerate(bones):
        skin.vertex_groups.new(name=spec.name).add(list(range(8 * k, 8 * k + 8)), 1.0, "REPLACE")
    mod = skin.modifiers.new("Armature", "ARMATURE")
    mod.object = rig
    skin.hide_select = True  # clicks in the viewport should pick the rig
    return rig


def skin_of(rig: bpy.types.Object) -> bpy.types.Object:
    """The mesh child of *rig* deformed by it (the dragon's skin)."""
    for child in rig.children:
        if child.type == "MESH" and any(
            m.type == "ARMATURE" and m.object == rig for m in child.modifiers
        ):
            return child
    raise DemoRigError(f"object {rig.name!r} has no skin mesh deformed by it")


def _world_points(ob: bpy.types.Object) -> FloatArray:
    """Points bounding *ob* in world space: bone ends for armatures, bound-box corners of meshes."""
    mw = np.array(ob.matrix_world, dtype=np.float64)
    if ob.type == "ARMATURE":
        n = len(ob.data.bones)
        ends = np.empty((2 * n, 3), dtype=np.float32)
        ob.data.bones.foreach_get("head_local", ends[:n].ravel())
        ob.data.bones.foreach_get("tail_local", ends[n:].ravel())
        local = ends.astype(np.float64)
    else:
        local = np.array([tuple(c) for c in ob.bound_box], dtype=np.float64)
    pts = local @ mw[:3, :3].T + mw[:3, 3]
    kids = [_world_points(c) for c in ob.children if c.type in {"MESH", "ARMATURE"}]
    return np.concatenate([pts, *kids]) if kids else pts


def demo_camera(
    scene: bpy.types.Scene,
    target_ob: bpy.types.Object,
    *,
    points: ArrayLike | None = None,
    margin: float = 1.15,
    make_active: bool = True,
) -> bpy.types.Object:
    """An orthographic camera on -Y looking along +Y, framing *target_ob* in the XZ plane.

    Parameters
    ----------
    scene : bpy.types.Scene
        The camera is linked to its master collection; its render aspect sets the framing.
    target_ob : bpy.types.Object
        Framed with its mesh/armature children (bone ends, bound boxes at rest).
    points : array_like, optional
        Extra (N, 3) world points to keep in the frame (e.g. a stroke on the XZ plane).
    margin : float
        Frame size relative to the tight fit (> 0).
    make_active : bool
        Make it the scene camera.

    Returns
    -------
    bpy.types.Object
        The camera object, named ``f"{target_ob.name} Camera"``.
    """
    if target_ob is None or not hasattr(target_ob, "matrix_world"):
        raise DemoRigError(f"cannot frame {target_ob!r}: not an object")
    if not (np.isfinite(margin) and margin > 0):
        raise DemoRigError(f"margin must be a finite number > 0, got {margin!r}")
    pts = _world_points(target_ob)
    if points is not None:
        extra = np.asarray(points, dtype=np.float64)
        if extra.ndim != 2 or extra.shape[1] != 3 or not np.all(np.isfinite(extra)):
            raise DemoRigError(f"points must be a finite (N, 3) array, got shape {extra.shape}")
        pts = np.concatenate([pts, extra])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2.0
    r = scene.render
    aspect = (r.resolution_x * r.pixel_aspect_x) / max(r.resolution_y * r.pixel_aspect_y, 1e-9)
    w, h = max(hi[0] - lo[0], 1e-3), max(hi[2] - lo[2], 1e-3)

    cam_data = bpy.data.cameras.new(f"{target_ob.name} Camera")
    cam_data.type = "ORTHO"
    # ortho_scale spans the wider side of the frame (sensor_fit AUTO).
    if aspect >= 1.0:
        cam_data.ortho_scale = margin * max(w, h * aspect)
    else:
        cam_data.ortho_scale = margin * max(w / aspect, h)
    depth = float(hi[1] - lo[1])
    distance = depth + 10.0
    cam_data.clip_start = 0.1
    cam_data.clip_end = 2.0 * distance + 10.0
    cam = bpy.data.objects.new(f"{target_ob.name} Camera", cam_data)
    scene.collection.objects.link(cam)
    # Rotate X by 90°: the camera's -Z (view axis) becomes +Y, its +Y (up) becomes +Z.
    loc = Vector((float(centre[0]), float(lo[1] - distance), float(centre[2])))
    cam.matrix_world = Matrix.Translation(loc) @ Matrix.Rotation(np.pi / 2, 4, "X")
    if make_active:
        scene.camera = cam
    return cam


def write_wave_action(
    rig: bpy.types.Object, frames: ArrayLike, amplitude: float = 0.25, period: float = 24.0
) -> bpy.types.Action:
    """Key a travelling sine wave along the dragon's spine and tail (rotation about local X).

    A quick procedural motion for smoke tests and the demo sheet, written with the
    project's key writer (:func:`.keys.write_pose_action`).
    """
    names = [b.name for b in DEMO_BONES if b.name.startswith(("spine", "tail", "head"))]
    f = np.asarray(frames, dtype=np.float64)
    phase = 2.0 * np.pi * f[:, None] / period + 0.6 * np.arange(len(names))[None, :]
    ang = amplitude * np.sin(phase)
    quat = np.zeros((len(f), len(names), 4))
    quat[..., 0] = np.cos(ang / 2.0)
    quat[..., 1] = np.sin(ang / 2.0)
    return write_pose_action(rig, names, f, quat, action_name="Dragon wave", binding="demo-wave")


def render_contact_sheet_demo(
    scene: bpy.types.Scene,
    path_png: str,
    *,
    n_frames: int = 8,
    size: tuple[int, int] = (160, 120),
    columns: int = 4,
) -> bpy.types.Object:
    """Build the dragon and a camera in *scene*, key a wave, render a contact sheet to *path_png*.

    Returns the dragon (left in the scene with its camera and action, for inspection).
    """
    rig = build_dragon(scene)
    cam = demo_camera(scene, rig)
    keyed = np.arange(1, 25)
    write_wave_action(rig, keyed)
    picks = np.linspace(1, 24, n_frames).round().astype(int).tolist()
    images = preview.render_frames(scene, cam, picks, size=size)
    preview.write_contact_sheet(images, path_png, columns=columns, labels=[str(f) for f in picks])
    return rig
