"""The N-panel tab "Space-Time": shots, body lines, strokes and their timing, options."""

from __future__ import annotations

from typing import ClassVar

import bpy

from ..addon.sketch import shots, timing
from ..addon.sketch.properties import (
    STC_Binding,
    STC_Can,
    STC_FollowThrough,
    STC_SecondaryLine,
    STC_Shot,
    STC_StrokeRef,
)
from ..stc_core.strokes.roles import TIMED_ROLES

ROLE_ICONS = {
    "stc": "CURVE_PATH",
    "key": "KEYFRAME",
    "wave": "MOD_WAVE",
    "twist": "MESH_CYLINDER",
    "secondary": "CON_TRACKTO",
}


class STC_UL_shots(bpy.types.UIList):
    """The scene's shots."""

    bl_idname = "STC_UL_shots"

    def draw_item(
        self,
        context: bpy.types.Context,
        layout: bpy.types.UILayout,
        data: object,
        item: STC_Shot,
        icon: int,
        active_data: object,
        active_propname: str,
        index: int = 0,
    ) -> None:
        row = layout.row(align=True)
        row.prop(item, "name", text="", emboss=False, icon="OUTLINER_OB_GREASEPENCIL")
        row.label(text=item.kind)


class STC_UL_strokes(bpy.types.UIList):
    """A shot's strokes: role, and the frame of key lines (editable: the key timings)."""

    bl_idname = "STC_UL_strokes"

    def draw_item(
        self,
        context: bpy.types.Context,
        layout: bpy.types.UILayout,
        data: object,
        item: STC_StrokeRef,
        icon: int,
        active_data: object,
        active_propname: str,
        index: int = 0,
    ) -> None:
        row = layout.row(align=True)
        label = item.bl_rna.properties["role"].enum_items[item.role].name
        # Counted as the animator counts them (Key Line 2), never by the stroke's id.
        strokes = getattr(data, "strokes", ())
        n = sum(1 for r in list(strokes)[: index + 1] if r.role == item.role) or 1
        text = label if item.role == "stc" else f"{label} {n}"
        row.label(text=text, icon=ROLE_ICONS.get(item.role, "DOT"))
        if item.role in TIMED_ROLES:
            row.prop(item, "frame", text="")
        if item.role == "twist":
            row.prop(item, "angle", text="")
        elif item.role == "wave":
            row.prop(item, "cycles", text="")
            row.prop(item, "width", text="")


class STC_UL_bindings(bpy.types.UIList):
    """The body lines a shot drives."""

    bl_idname = "STC_UL_bindings"

    def draw_item(
        self,
        context: bpy.types.Context,
        layout: bpy.types.UILayout,
        data: object,
        item: STC_Binding,
        icon: int,
        active_data: object,
        active_propname: str,
        index: int = 0,
    ) -> None:
        name = item.armature.name if item.armature is not None else "?"
        layout.label(text=f"{name}: {item.from_bone} -> {item.to_bone}", icon="BONE_DATA")


class STC_UL_secondaries(bpy.types.UIList):
    """A shot's secondary lines."""

    bl_idname = "STC_UL_secondaries"

    def draw_item(
        self,
        context: bpy.types.Context,
        layout: bpy.types.UILayout,
        data: object,
        item: STC_SecondaryLine,
        icon: int,
        active_data: object,
        active_propname: str,
        index: int = 0,
    ) -> None:
        arm = item.armature.name if item.armature is not None else "?"
        layout.label(
            text=f"{item.name}: {arm} {item.from_bone} -> {item.to_bone}", icon="CON_TRACKTO"
        )


class STC_UL_cans(bpy.types.UIList):
    """A shot's twist cans on the space-time curve: where each sits (u) and its twist, both
    editable in the list."""

    bl_idname = "STC_UL_cans"

    def draw_item(
        self,
        context: bpy.types.Context,
        layout: bpy.types.UILayout,
        data: object,
        item: STC_Can,
        icon: int,
        active_data: object,
        active_propname: str,
        index: int = 0,
    ) -> None:
        # Both editable in place: moving a can along the curve re-solves like placing it.
        row = layout.row(align=True)
        row.label(text="", icon=ROLE_ICONS["twist"])
        row.prop(item, "u", text="u", slider=True)
        row.prop(item, "angle", text="")


def _bone_fields(layout: bpy.types.UILayout, owner: object, target: str) -> None:
    """Armature, From and To of one body line (*owner*'s own), and the button to click them."""
    layout.prop(owner, "armature")
    arm = getattr(owner, "armature", None)
    if arm is not None:
        layout.prop_search(owner, "from_bone", arm.data, "bones", text="From")
        layout.prop_search(owner, "to_bone", arm.data, "bones", text="To")
    layout.operator("stc.pick_body_line", text="Click Bones", icon="EYEDROPPER").target = target


def _follow_through_box(layout: bpy.types.UILayout, box: STC_FollowThrough, line: str) -> None:
    """One body line's Follow-through box: the toggle, then the spring's parameters."""
    col = layout.box().column(align=True)
    col.prop(box, "enabled", text=f"Follow-through: {line}")
    sub = col.column(align=True)
    sub.active = box.enabled  # greyed while off; still editable, ready for when it is on
    sub.prop(box, "frequency")
    sub.prop(box, "damping")
    sub.prop(box, "falloff")
    sub.prop(box, "pin_keys", toggle=True)
    sub.row(align=True).prop(box, "anchor", expand=True)


class STC_PT_main(bpy.types.Panel):
    bl_label = "Space-Time Sketch"
    bl_idname = "STC_PT_main"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Space-Time"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        st = getattr(context.scene, "stc", None)
        if st is None:
            layout.operator("stc.import_strokes", icon="IMPORT")
            return
        box = layout.box()
        box.label(text="Body Line of a New Shot", icon="BONE_DATA")
        _bone_fields(box, st, "NEW_SHOT")
        box.operator("stc.bones_from_selection", icon="RESTRICT_SELECT_OFF")
        row = box.row(align=True)
        row.operator("stc.new_shot", text="New Shot (Camera)", icon="CAMERA_DATA").view = "CAMERA"
        row.operator("stc.new_shot", text="New Shot (Plane)", icon="MESH_PLANE").view = "PLANE"

        layout.template_list("STC_UL_shots", "", st, "shots", st, "shot_index", rows=2)
        row = layout.row(align=True)
        row.operator("stc.import_strokes", icon="IMPORT", text="Import")
        row.operator("stc.delete_shot", icon="X", text="Delete")


class STC_PT_shot(bpy.types.Panel):
    bl_label = "Shot"
    bl_idname = "STC_PT_shot"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Space-Time"
    bl_parent_id = "STC_PT_main"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return shots.active_shot(context.scene) is not None

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        st = context.scene.stc
        shot = shots.active_shot(context.scene)
        assert shot is not None  # poll
        col = layout.column(align=True)
        drawing = shots.is_drawing(context, shot)
        col.operator("stc.draw", icon="GREASEPENCIL", text="Stop Drawing" if drawing else "Draw")
        row = col.row(align=True)
        row.prop(st, "next_role", expand=True)
        row = col.row(align=True)
        row.operator("stc.use_last_stroke", icon="STROKE").role = "NEXT"
        row.prop(st, "auto_mode", toggle=True)
        row = col.row(align=True)
        row.operator("stc.use_last_stroke", text="Re-draw Curve", icon="CURVE_PATH").role = "stc"
        op = row.operator("stc.use_last_stroke", text="Key from Curve", icon="KEYFRAME")
        op.role, op.timing = "key", "CURVE"
        if shot.status:
            layout.label(text=shot.status, icon="INFO")

        layout.label(text="Strokes and key timing")
        row = layout.row()
        row.template_list("STC_UL_strokes", "", shot, "strokes", shot, "stroke_index", rows=3)
        row.operator("stc.remove_stroke", icon="REMOVE", text="")

        col = layout.column(align=True)
        row = col.row(align=True)
        row.prop(shot, "frame_start")
        row.prop(shot, "frame_end")
        row.prop(shot, "play_as_drawn", text="", icon="TIME")
        col.prop(shot, "mode")
        col.prop(shot, "retime")
        if timing.time_fcurve(shot) is not None:
            col.label(text=f"Shape it: '{timing.TIME_PROPERTY}' in the Graph Editor", icon="GRAPH")
        col.prop(shot, "parameterisation")
        row = col.row(align=True)
        row.prop(shot, "stretch", toggle=True)
        row.prop(shot, "volume", toggle=True)
        row = col.row(align=True)
        row.prop(shot, "key_mode", text="")
        row.prop(shot, "blend_type", text="")
        col.prop(shot, "view")
        if shot.view == "CAMERA":
            col.prop(shot, "camera")

        layout.label(text="Twist cans on the curve (Ctrl Alt T over the curve)")
        row = layout.row()
        row.template_list("STC_UL_cans", "", shot, "cans", shot, "can_index", rows=2)
        row.operator("stc.remove_can", icon="REMOVE", text="")

        layout.label(text="Driven body lines")
        row = layout.row()
        row.template_list("STC_UL_bindings", "", shot, "bindings", shot, "binding_index", rows=2)
        sub = row.column(align=True)
        sub.operator("stc.add_binding", icon="ADD", text="")
        sub.operator("stc.remove_binding", icon="REMOVE", text="")
        if 0 <= shot.binding_index < len(shot.bindings):
            # This shot's own body line: editing it never changes another shot or line.
            _bone_fields(layout.box(), shot.bindings[shot.binding_index], "SHOT")

        layout.label(text="Secondary lines (keyed from another view)")
        row = layout.row()
        row.template_list(
            "STC_UL_secondaries", "", shot, "secondaries", shot, "secondary_index", rows=2
        )
        sub = row.column(align=True)
        sub.operator("stc.add_secondary", icon="ADD", text="")
        sub.operator("stc.remove_secondary", icon="REMOVE", text="")
        if 0 <= shot.secondary_index < len(shot.secondaries):
            sec = shot.secondaries[shot.secondary_index]
            _bone_fields(layout.box(), sec, "SECONDARY")
            row = layout.row(align=True)
            row.prop(sec, "snap", toggle=True)
            row.operator(
                "stc.use_last_stroke", text="Use Secondary Key", icon="KEYFRAME"
            ).role = "secondary"

        row = layout.row(align=True)
        row.operator("stc.bake", icon="ACTION")
        row.operator("stc.clear", icon="TRASH")
        layout.prop(st, "play_after_bake")
        row = layout.row(align=True)
        row.prop(st, "show_overlay", toggle=True, icon="OVERLAY")
        row.prop(st, "ghosts")


class STC_PT_follow_through(bpy.types.Panel):
    """Follow-through (a dynamics layer) of each body line of the active shot: the main line
    and every secondary line; every change re-solves the shot."""

    bl_label = "Follow-through"
    bl_idname = "STC_PT_follow_through"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "Space-Time"
    bl_parent_id = "STC_PT_shot"
    bl_options: ClassVar[set[str]] = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return shots.active_shot(context.scene) is not None

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        shot = shots.active_shot(context.scene)
        assert shot is not None  # poll
        _follow_through_box(layout, shot.follow_through, "Main Line")
        for sec in shot.secondaries:
            _follow_through_box(layout, sec.follow_through, sec.name)


CLASSES: tuple[type, ...] = (
    STC_UL_shots,
    STC_UL_strokes,
    STC_UL_bindings,
    STC_UL_secondaries,
    STC_UL_cans,
    STC_PT_main,
    STC_PT_shot,
    STC_PT_follow_through,
)
