"""Picking a body line by clicking bones in the 3D viewport: first bone, then last bone.

:class:`STC_OT_pick_body_line` is modal: the status bar says what to click, a
left click on a bone takes it, Esc or a right click cancels and changes
nothing. The picked line goes where the button said (:data:`PICK_TARGETS`):
the New Shot picker, the active shot's driven line, its active secondary line,
or a new secondary line. Everything but the event loop is in plain methods
(:meth:`~STC_OT_pick_body_line.start`, :meth:`~STC_OT_pick_body_line.modal`)
so it runs headless with synthetic events.
"""

from __future__ import annotations

from typing import Any, ClassVar

import bpy

from ..addon.errors import SketchError
from ..addon.sketch import body_lines, shots, solving
from ..stc_core.errors import StcError

__all__ = ["PICK_TARGETS", "STC_OT_pick_body_line", "region_under"]

#: Where a picked body line goes: (identifier, label, description).
PICK_TARGETS = (
    ("NEW_SHOT", "New Shot", "The body line the next New Shot drives"),
    ("SHOT", "Shot", "The active shot's selected driven body line"),
    ("SECONDARY", "Secondary Line", "The active shot's selected secondary line"),
    ("NEW_SECONDARY", "New Secondary Line", "A new secondary line of the active shot"),
)
_WHAT = {
    "NEW_SHOT": "the body line",
    "SHOT": "the shot's body line",
    "SECONDARY": "the secondary line",
    "NEW_SECONDARY": "the new secondary line",
}


def region_under(
    context: bpy.types.Context, window_xy: tuple[int, int]
) -> tuple[bpy.types.Region, Any] | None:
    """The 3D view's main region under a window position, with its view (None elsewhere)."""
    screen = context.window.screen if context.window is not None else context.screen
    if screen is None:
        return None
    x, y = window_xy
    for area in screen.areas:
        if area.type != "VIEW_3D":
            continue
        for region in area.regions:
            if (
                region.type == "WINDOW"
                and region.x <= x < region.x + region.width
                and region.y <= y < region.y + region.height
            ):
                return region, area.spaces.active.region_3d
    return None


class STC_OT_pick_body_line(bpy.types.Operator):
    """Click the first bone, then the last bone of the body line in the viewport (Esc cancels)"""

    bl_idname = "stc.pick_body_line"
    bl_label = "Pick Body Line"
    # Undo, but no redo panel: redoing would run exec, which has no clicks to replay.
    bl_options: ClassVar[set[str]] = {"UNDO"}

    target: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="For",
        items=PICK_TARGETS,
        default="NEW_SHOT",
        # Each button says what it picks for: never the last call's choice.
        options={"SKIP_SAVE"},
    )
    axis: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Plane",
        default="VIEW",
        description="A new secondary line's plane (see Add Secondary Line)",
        options={"HIDDEN", "SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.window is not None and context.mode in {"OBJECT", "POSE"}

    # -- the steps, callable without an event loop ------------------------------------
    def start(self, context: bpy.types.Context) -> str:
        """Check the target is there and return the first prompt (raises SketchError)."""
        shot = shots.active_shot(context.scene)
        if shot is None:
            if self.target != "NEW_SHOT":
                raise SketchError("add a shot first")
        elif self.target == "SHOT" and not 0 <= shot.binding_index < len(shot.bindings):
            raise SketchError(f"{shot.name}: select the body line to change in its list")
        elif self.target == "SECONDARY" and not 0 <= shot.secondary_index < len(shot.secondaries):
            raise SketchError(f"{shot.name}: select the secondary line to change in its list")
        self.first: tuple[str, str] | None = None
        self.prompt = f"Click the first bone of {_WHAT[self.target]} (Esc to cancel)"
        return self.prompt

    def _say(self, context: bpy.types.Context, text: str | None) -> None:
        self.prompt = text or ""
        if context.workspace is not None:
            context.workspace.status_text_set(text)

    def modal(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        if event.type in {"ESC", "RIGHTMOUSE"} and event.value == "PRESS":
            self._say(context, None)
            self.report({"INFO"}, f"Picking {_WHAT[self.target]} cancelled: nothing changed")
            return {"CANCELLED"}
        if event.type != "LEFTMOUSE" or event.value != "PRESS":
            return {"PASS_THROUGH"}  # navigate the view meanwhile
        under = region_under(context, (event.mouse_x, event.mouse_y))
        if under is None:
            return {"PASS_THROUGH"}
        region, rv3d = under
        xy = (event.mouse_x - region.x, event.mouse_y - region.y)
        arm = bpy.data.objects.get(self.first[0]) if self.first is not None else None
        hit = body_lines.bone_at(context, region, rv3d, xy, arm)
        if hit is None:
            where = f"a bone of {arm.name}" if arm is not None else "a bone"
            self.report({"WARNING"}, f"No bone there: click {where} (Esc to cancel)")
            return {"RUNNING_MODAL"}
        ob, bone = hit
        if self.first is None:
            self.first = (ob.name, bone)
            self._say(context, f"{bone} of {ob.name}: now click the last bone (Esc to cancel)")
            return {"RUNNING_MODAL"}
        try:
            text = self.apply(context, ob, (self.first[1], bone), rv3d)
        except StcError as exc:
            self.report({"WARNING"}, f"{exc}: click the last bone again (Esc to cancel)")
            return {"RUNNING_MODAL"}
        self._say(context, None)
        self.report({"INFO"}, text)
        return {"FINISHED"}

    def apply(
        self, context: bpy.types.Context, ob: bpy.types.Object, line: tuple[str, str], rv3d: Any
    ) -> str:
        """Write the picked line to the target; the status-bar message. Raises SketchError."""
        body_lines.check_body_line(ob, *line)
        scene = context.scene
        a, b = line
        if self.target == "NEW_SHOT":
            st = scene.stc
            st.armature, st.from_bone, st.to_bone = ob, a, b
            return f"New shots drive {a} -> {b} of {ob.name}"
        shot = shots.active_shot(scene)
        assert shot is not None  # start() checked
        if self.target == "NEW_SECONDARY":
            from .sketch import add_secondary_line  # lazy: sketch's add_secondary invokes this

            rotation = getattr(rv3d, "view_rotation", None) if self.axis == "VIEW" else None
            return add_secondary_line(context, ob, line, self.axis, rotation)
        item: Any = (
            shot.bindings[shot.binding_index]
            if self.target == "SHOT"
            else shot.secondaries[shot.secondary_index]
        )
        with solving.suspended():
            item.armature, item.from_bone, item.to_bone = ob, a, b
        if shot.strokes:
            solving.resolve_shot(scene, shot)
        return f"{shot.name}: {_WHAT[self.target].removeprefix('the ')} is {a} -> {b} of {ob.name}"

    # -- Blender's entry points ---------------------------------------------------------
    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        try:
            prompt = self.start(context)
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self._say(context, prompt)
        context.window_manager.modal_handler_add(self)
        return {"RUNNING_MODAL"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        # Run without a mouse (a script, or no window events): there is nothing to click.
        self.report(
            {"ERROR"},
            "Pick Body Line needs clicks in the 3D viewport: run it from its button "
            "(or set From/To by name)",
        )
        return {"CANCELLED"}

    def cancel(self, context: bpy.types.Context) -> None:
        self._say(context, None)


CLASSES: tuple[type, ...] = (STC_OT_pick_body_line,)
