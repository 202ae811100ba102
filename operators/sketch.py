"""Sketching operators (paper §7.1): shots, strokes, bindings, bake and clear.

Each operator is thin: it checks the request, calls the :mod:`addon.sketch` modules
and reports a count or the reason it could not run; on an error nothing is
changed and ``{'CANCELLED'}`` is returned.
"""

from __future__ import annotations

from typing import ClassVar

import bpy
import numpy as np
from bpy_extras import view3d_utils

from ..addon.bridge import compat
from ..addon.errors import SketchError
from ..addon.sketch import body_lines, cache, canvas, inputs, pickup, preferences, shots, solving
from ..addon.sketch.properties import DEFAULT_CAN_ANGLE, STC_Shot
from ..stc_core.errors import StcError
from ..stc_core.matching.view import CameraView, PlaneView
from ..stc_core.shot.model import Shot, StcBase
from ..stc_core.strokes.roles import ROLE_SPECS

#: A click farther than this from the curve (as a fraction of its length) is not on it.
CAN_CLICK_TOLERANCE = 0.05
#: Cans closer than this in u are one can (u is stored in single precision).
CAN_SAME_U = 1e-6

_UNDO: set[str] = {"REGISTER", "UNDO"}


def _shot(context: bpy.types.Context) -> STC_Shot | None:
    return shots.active_shot(context.scene)


def _polled_shot(context: bpy.types.Context) -> STC_Shot:
    """The active shot, in ``execute``: the operator's ``poll`` made sure there is one."""
    shot = _shot(context)
    assert shot is not None
    return shot


def _armature_and_line(context: bpy.types.Context) -> tuple[bpy.types.Object, tuple[str, str]]:
    """The armature and body line the user means: selected pose bones, else the picker."""
    st = context.scene.stc
    ob = context.active_object
    if (
        ob is not None
        and ob.type == "ARMATURE"
        and context.mode == "POSE"
        and any(compat.bone_select_get(ob, pb.name) for pb in ob.pose.bones)
    ):
        return ob, body_lines.body_line_from_selection(ob)
    arm = st.armature
    if arm is None and ob is not None and ob.type == "ARMATURE":
        arm = ob
    if arm is None:
        raise SketchError("no armature: pick one in the Space-Time panel")
    if not st.from_bone or not st.to_bone:
        raise SketchError(
            f"{arm.name}: choose the body line (From/To bones, or select bones in pose mode)"
        )
    return arm, (st.from_bone, st.to_bone)


class STC_OT_new_shot(bpy.types.Operator):
    """New shot for the chosen body line, with a sketch object to draw the space-time curve in"""

    bl_idname = "stc.new_shot"
    bl_label = "New Shot"
    bl_options: ClassVar[set[str]] = _UNDO

    view: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="View",
        items=(
            ("CAMERA", "Camera", "Draw through the scene camera"),
            ("PLANE", "Plane", "Draw on a plane through the body line's root facing the view"),
        ),
        default="CAMERA",
        # Each call says what it means: a button never inherits the last call's choice.
        options={"SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and context.mode in {"OBJECT", "POSE"}

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            arm, line = _armature_and_line(context)
            rv3d = context.region_data
            rotation = getattr(rv3d, "view_rotation", None) if self.view == "PLANE" else None
            shot = shots.new_shot(context.scene, arm, line, view=self.view, view_rotation=rotation)
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if preferences.get("auto_mode"):
            context.scene.stc.auto_mode = True
        self.report({"INFO"}, f"{shot.name}: {line[0]} -> {line[1]} of {arm.name}")
        return {"FINISHED"}


class STC_OT_bones_from_selection(bpy.types.Operator):
    """Set the body line from the selected pose bones of the active armature"""

    bl_idname = "stc.bones_from_selection"
    bl_label = "From Selection"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        ob = context.active_object
        return context.scene is not None and ob is not None and ob.type == "ARMATURE"

    def execute(self, context: bpy.types.Context) -> set[str]:
        ob = context.active_object
        try:
            a, b = body_lines.body_line_from_selection(ob)
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        st = context.scene.stc
        st.armature = ob
        st.from_bone, st.to_bone = a, b
        self.report({"INFO"}, f"Body line {a} -> {b}")
        return {"FINISHED"}


#: The 3D views *Draw* turned to a shot's camera: area address -> (perspective, scene camera).
_views_before_draw: dict[int, tuple[str, bpy.types.Object | None]] = {}


def _view3d_of(context: bpy.types.Context) -> tuple[bpy.types.Area | None, object | None]:
    """The 3D view area the operator runs in (or the window's first), and its region data."""
    area = context.area if context.area is not None and context.area.type == "VIEW_3D" else None
    if area is None and context.window is not None:
        area = next((a for a in context.window.screen.areas if a.type == "VIEW_3D"), None)
    if area is None:
        return None, None
    return area, area.spaces.active.region_3d


class STC_OT_draw(bpy.types.Operator):
    """Draw on the shot's sketch (through its camera, or on its plane); again to stop drawing"""

    bl_idname = "stc.draw"
    bl_label = "Draw"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and shot.sketch is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        sketch = shot.sketch
        assert sketch is not None  # poll
        if sketch.name not in context.view_layer.objects:
            self.report({"ERROR"}, f"{shot.name}: its drawing is not in the current view layer")
            return {"CANCELLED"}
        area, rv3d = _view3d_of(context)
        if shots.is_drawing(context, shot):
            bpy.ops.object.mode_set(mode="OBJECT")
            # Back to the view the animator had before drawing through the shot's camera.
            before = _views_before_draw.pop(area.as_pointer(), None) if area else None
            if before is not None and rv3d is not None:
                rv3d.view_perspective = before[0]  # type: ignore[attr-defined]
                context.scene.camera = before[1]
            self.report({"INFO"}, f"{shot.name}: stopped drawing")
            return {"FINISHED"}
        if context.mode != "OBJECT":
            bpy.ops.object.mode_set(mode="OBJECT")
        for ob in context.view_layer.objects:
            ob.select_set(False)
        sketch.select_set(True)
        context.view_layer.objects.active = sketch
        layer = sketch.data.layers.get(shot.layer)
        if layer is not None:
            sketch.data.layers.active = layer
        ts = context.scene.tool_settings
        ts.gpencil_stroke_placement_view3d = "ORIGIN"
        # Camera shots draw facing the view; plane shots on the object's X-Z plane.
        ts.gpencil_sculpt.lock_axis = "VIEW" if shot.view == "CAMERA" else "AXIS_Y"
        if shot.view == "CAMERA" and shot.camera is not None and area and rv3d is not None:
            # A stroke is read back through the shot's camera: draw through it too.
            key = area.as_pointer()
            if key not in _views_before_draw:
                perspective = rv3d.view_perspective  # type: ignore[attr-defined]
                _views_before_draw[key] = (perspective, context.scene.camera)
            context.scene.camera = shot.camera
            rv3d.view_perspective = "CAMERA"  # type: ignore[attr-defined]
        try:
            with context.temp_override(active_object=sketch, object=sketch):
                bpy.ops.object.mode_set(mode="PAINT_GREASE_PENCIL")
        except (RuntimeError, TypeError) as exc:
            self.report({"WARNING"}, f"could not enter Draw mode: {exc}")
        return {"FINISHED"}


class STC_OT_use_last_stroke(bpy.types.Operator):
    """Use the last stroke drawn on the sketch as the space-time curve or a key line"""

    bl_idname = "stc.use_last_stroke"
    bl_label = "Use Last Stroke"
    bl_options: ClassVar[set[str]] = _UNDO

    role: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="As",
        items=(
            ("NEXT", "Panel Choice", "What the panel's 'Next stroke' says"),
            *((r.name, r.label, r.prompt) for r in ROLE_SPECS.values()),
        ),
        default="NEXT",
        # Each call says what it means: a button never inherits the last call's choice.
        options={"SKIP_SAVE"},
    )
    timing: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Key Timing",
        items=(
            ("FRAME", "Current Frame", "A key line sits at the current frame"),
            (
                "CURVE",
                "From Curve",
                "A key line drawn over the curve takes the time of the nearest curve point",
            ),
        ),
        default="FRAME",
        # Each call says what it means: a button never inherits the last call's choice.
        options={"SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and shot.sketch is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        scene = context.scene
        shot = _polled_shot(context)
        role = scene.stc.next_role if self.role == "NEXT" else self.role
        try:
            ref = pickup.pick_up_stroke(scene, shot, role, timing=self.timing)
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if not solving.resolve_shot(scene, shot, self.report, reuse=True):
            return {"CANCELLED"}
        self.report({"INFO"}, f"{shot.name}: {inputs.stroke_name(shot, ref)}; {shot.status}")
        return {"FINISHED"}


class STC_OT_remove_stroke(bpy.types.Operator):
    """Remove the selected stroke from the shot and delete it from the sketch"""

    bl_idname = "stc.remove_stroke"
    bl_label = "Remove Stroke"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and 0 <= shot.stroke_index < len(shot.strokes)

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        pickup.remove_stroke(context.scene, shot, shot.stroke_index)
        if shot.strokes:
            solving.resolve_shot(context.scene, shot, self.report)
        return {"FINISHED"}


class STC_OT_bake(bpy.types.Operator):
    """Solve the shot again and rewrite its keys on every bound body line"""

    bl_idname = "stc.bake"
    bl_label = "Bake"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and len(shot.strokes) > 0 and len(shot.bindings) > 0

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        if not solving.resolve_shot(context.scene, shot, self.report):
            return {"CANCELLED"}
        self.report({"INFO"}, f"{shot.name}: {shot.status}")
        screen = context.screen
        if context.scene.stc.play_after_bake and screen is not None:
            if screen.is_animation_playing:
                bpy.ops.screen.animation_cancel(restore_frame=False)
            context.scene.frame_set(shot.frame_start)
            bpy.ops.screen.animation_play()
        return {"FINISHED"}


class STC_OT_clear(bpy.types.Operator):
    """Remove the shot's keys from its armatures and give back the actions they replaced"""

    bl_idname = "stc.clear"
    bl_label = "Clear Keys"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and len(shot.bindings) > 0

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        names = [ob.name for ob in solving.shot_armatures(shot)]
        solving.clear_keys(shot)
        self.report({"INFO"}, f"{shot.name}: cleared its keys on {', '.join(names) or 'no rig'}")
        return {"FINISHED"}


class STC_OT_add_binding(bpy.types.Operator):
    """Apply the shot to another body line or armature (the picker's, or the selected bones)"""

    bl_idname = "stc.add_binding"
    bl_label = "Add Body Line"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _shot(context) is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        try:
            arm, (a, b) = _armature_and_line(context)
            body_lines.check_body_line(arm, a, b)
            if any(x.armature == arm and (x.from_bone, x.to_bone) == (a, b) for x in shot.bindings):
                raise SketchError(f"{shot.name}: already drives {a} -> {b}")
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        if shot.strokes:
            # Try before changing anything: the new line must solve too.
            with solving.suspended():
                item = shot.bindings.add()
                item.armature, item.from_bone, item.to_bone = arm, a, b
            try:
                solving.solve_sketch(context.scene, shot)
            except StcError as exc:
                with solving.suspended():
                    shot.bindings.remove(len(shot.bindings) - 1)
                self.report({"ERROR"}, str(exc))
                return {"CANCELLED"}
            solving.resolve_shot(context.scene, shot, self.report)
        else:
            with solving.suspended():
                item = shot.bindings.add()
                item.armature, item.from_bone, item.to_bone = arm, a, b
        shot.binding_index = len(shot.bindings) - 1
        self.report({"INFO"}, f"{shot.name}: now drives {a} -> {b} of {arm.name}")
        return {"FINISHED"}


class STC_OT_remove_binding(bpy.types.Operator):
    """Stop driving the selected body line (its keys are cleared first)"""

    bl_idname = "stc.remove_binding"
    bl_label = "Remove Body Line"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and 0 <= shot.binding_index < len(shot.bindings)

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        solving.clear_keys(shot)
        with solving.suspended():
            shot.bindings.remove(shot.binding_index)
            shot.binding_index = min(shot.binding_index, len(shot.bindings) - 1)
        if shot.strokes and shot.bindings:
            solving.resolve_shot(context.scene, shot, self.report)
        return {"FINISHED"}


_AXIS_ITEMS = (
    ("VIEW", "Current View", "Facing the 3D viewport (Right view without one)"),
    ("RIGHT", "Right", "Facing the Right view"),
    ("LEFT", "Left", "Facing the Left view"),
    ("FRONT", "Front", "Facing the Front view"),
    ("TOP", "Top", "Facing the Top view"),
)


def _secondary_bones(
    context: bpy.types.Context, armature: str, from_bone: str, to_bone: str
) -> tuple[bpy.types.Object, tuple[str, str]]:
    """A new secondary line's own bones: given by name, else the selected pose bones.

    Never the New Shot picker's From/To: a secondary line is not the shot's body line.
    """
    if from_bone or to_bone:
        ob = bpy.data.objects.get(armature) if armature else context.active_object
        if ob is None or ob.type != "ARMATURE":
            raise SketchError(f"no armature named {armature!r} for the secondary line")
        return ob, (from_bone, to_bone)
    ob = context.active_object
    if (
        ob is not None
        and ob.type == "ARMATURE"
        and any(compat.bone_select_get(ob, pb.name) for pb in ob.pose.bones)
    ):
        return ob, body_lines.body_line_from_selection(ob)
    raise SketchError(
        "choose the secondary line's bones: select them in pose mode, or click them "
        "(Add Secondary Line from the panel)"
    )


def add_secondary_line(
    context: bpy.types.Context,
    arm: bpy.types.Object,
    line: tuple[str, str],
    axis: str,
    view_rotation: object | None,
) -> str:
    """Add a secondary line to the active shot; the message for the status bar."""
    shot = _polled_shot(context)
    if axis == "VIEW":
        axis = "RIGHT"
    sec = shots.add_secondary(
        context.scene, shot, arm, line, view_rotation=view_rotation, axis=axis
    )
    return f"{sec.name}: {line[0]} -> {line[1]}; draw its key lines, then Use Secondary Key"


class STC_OT_add_secondary(bpy.types.Operator):
    """Add a secondary body line keyed from another view: the selected bones, else click them"""

    bl_idname = "stc.add_secondary"
    bl_label = "Add Secondary Line"
    bl_options: ClassVar[set[str]] = _UNDO

    axis: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Plane",
        items=_AXIS_ITEMS,
        default="VIEW",
        # Each call says what it means: a button never inherits the last call's choice.
        options={"SKIP_SAVE"},
    )
    armature: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Armature",
        description="Armature of the line (default the active one)",
        options={"SKIP_SAVE"},
    )
    from_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="From", description="First bone of the line", options={"SKIP_SAVE"}
    )
    to_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="To", description="Last bone of the line", options={"SKIP_SAVE"}
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _shot(context) is not None and context.mode in {"OBJECT", "POSE"}

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        try:
            _secondary_bones(context, self.armature, self.from_bone, self.to_bone)
        except StcError:
            # Nothing selected: the animator clicks the line's first and last bone. The
            # pick adds the line and pushes its own undo step; this call changed nothing.
            try:
                bpy.ops.stc.pick_body_line("INVOKE_DEFAULT", target="NEW_SECONDARY", axis=self.axis)
            except RuntimeError as exc:  # the pick could not start: it said why
                self.report({"ERROR"}, str(exc).removeprefix("Error: ").strip())
            return {"CANCELLED"}
        return self.execute(context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        try:
            arm, line = _secondary_bones(context, self.armature, self.from_bone, self.to_bone)
            rotation = getattr(context.region_data, "view_rotation", None)
            text = add_secondary_line(
                context, arm, line, self.axis, rotation if self.axis == "VIEW" else None
            )
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, text)
        return {"FINISHED"}


class STC_OT_remove_secondary(bpy.types.Operator):
    """Remove the active secondary line and its key strokes (its sketch object stays)"""

    bl_idname = "stc.remove_secondary"
    bl_label = "Remove Secondary Line"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and 0 <= shot.secondary_index < len(shot.secondaries)

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        sec = shot.secondaries[shot.secondary_index]
        name = sec.name
        solving.clear_keys(shot)
        with solving.suspended():
            for i in reversed(range(len(shot.strokes))):
                ref = shot.strokes[i]
                if ref.role == "secondary" and ref.line == name:
                    pickup.remove_stroke(context.scene, shot, i)
            shot.secondaries.remove(shot.secondary_index)
            shot.secondary_index = min(shot.secondary_index, len(shot.secondaries) - 1)
        if shot.strokes:
            solving.resolve_shot(context.scene, shot, self.report)
        return {"FINISHED"}


class STC_OT_delete_shot(bpy.types.Operator):
    """Delete the active shot (its sketch object and keys stay)"""

    bl_idname = "stc.delete_shot"
    bl_label = "Delete Shot"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _shot(context) is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        st = context.scene.stc
        with solving.suspended():
            st.shots.remove(st.shot_index)
            st.shot_index = max(0, min(st.shot_index, len(st.shots) - 1))
        cache.clear_cache()
        return {"FINISHED"}


def can_u_at(context: bpy.types.Context, shot: STC_Shot, region_xy: tuple[float, float]) -> float:
    """The STC parameter u under a click in the 3D viewport (a can along the curve, §5.3).

    The click's ray is cut with the shot's drawing plane (or, for a camera
    shot seen through its camera, projected into the camera's frame); u is the
    parameter of the curve point nearest to it, in the curve's own
    parameterisation. Raises :class:`SketchError` when the click is not on the
    curve.
    """
    scene = context.scene
    region, rv3d = context.region, context.region_data
    if region is None or rv3d is None or region.type != "WINDOW":
        # A sidebar button would hand over the sidebar's mouse position.
        raise SketchError(
            "place a can from the 3D viewport: Ctrl Alt T with the mouse over the curve"
        )
    origin = np.array(view3d_utils.region_2d_to_origin_3d(region, rv3d, region_xy))
    ray = np.array(view3d_utils.region_2d_to_vector_3d(region, rv3d, region_xy))
    view = canvas.shot_view(scene, shot)
    if isinstance(view, PlaneView):
        n = view.forward
        if abs(float(ray @ n)) < 1e-9:
            raise SketchError(f"{shot.name}: the view is edge-on to its sketch")
        hit = origin + ray * float((view.origin - origin) @ n) / float(ray @ n)
    else:
        if rv3d.view_perspective != "CAMERA":
            raise SketchError(
                f"{shot.name}: drawn through a camera: look through it to place a can"
            )
        hit = origin + ray
    point = view.project(hit[None])[0]
    sf = inputs.shot_stroke_file(scene, shot)
    stc = next((r for r in sf.strokes if r.role == "stc"), None)
    if stc is None:
        raise SketchError(f"{shot.name}: no space-time curve to place a can on")
    placement = {"plane": sf.plane} if sf.plane is not None else {"camera": sf.camera}
    model = Shot(StcBase(stc.stroke, parameterisation=stc.parameterisation), **placement)
    if isinstance(view, CameraView):  # nearest as seen on screen, not in the normalised frame
        model = model.scaled_drawing(view.screen_view().scale)
        point = view.screen_view().to_screen(point)
    assert isinstance(model.base, StcBase)
    curve = model.base.stroke
    u = model.can_u(point)
    if np.linalg.norm(curve.curve(stc.parameterisation).evaluate(u) - point) > (
        CAN_CLICK_TOLERANCE * curve.length
    ):
        raise SketchError(f"{shot.name}: click on the space-time curve")
    return u


class STC_OT_place_can(bpy.types.Operator):
    """Place a twist can on the space-time curve where you click (paper Fig. 10)"""

    bl_idname = "stc.place_can"
    bl_label = "Place Twist Can"
    bl_options: ClassVar[set[str]] = _UNDO

    angle: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Twist",
        subtype="ANGLE",
        default=DEFAULT_CAN_ANGLE,
        description="Twist about the line at the can",
        options={"SKIP_SAVE"},
    )
    u: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Curve Parameter",
        min=-1.0,
        max=1.0,
        default=-1.0,
        options={"HIDDEN", "SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return _shot(context) is not None

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        try:
            self.u = can_u_at(
                context, _polled_shot(context), (event.mouse_region_x, event.mouse_region_y)
            )
        except StcError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        return self.execute(context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        if not 0.0 <= self.u <= 1.0:
            self.report({"ERROR"}, f"{shot.name}: click on the space-time curve to place a can")
            return {"CANCELLED"}
        before = [(c.u, c.angle) for c in shot.cans]
        # One can per place: a click on an existing can sets its twist.
        cans = sorted(
            [c for c in before if abs(c[0] - self.u) > CAN_SAME_U] + [(self.u, self.angle)]
        )
        _set_cans(shot, cans)
        if not solving.resolve_shot(context.scene, shot, self.report):
            _set_cans(shot, before)  # the solve said why; nothing changes
            return {"CANCELLED"}
        self.report(
            {"INFO"},
            f"{shot.name}: twist can {100 * self.u:.0f}% along the curve ({len(cans)} on it)",
        )
        return {"FINISHED"}


def _set_cans(shot: STC_Shot, cans: list[tuple[float, float]]) -> None:
    """Replace the shot's cans on the curve by (u, angle) pairs, without re-solving."""
    with solving.suspended():
        shot.cans.clear()
        for u, angle in cans:
            can = shot.cans.add()
            can.u, can.angle = u, angle
        shot.can_index = min(shot.can_index, len(shot.cans) - 1)


class STC_OT_remove_can(bpy.types.Operator):
    """Remove the selected twist can from the space-time curve"""

    bl_idname = "stc.remove_can"
    bl_label = "Remove Twist Can"
    bl_options: ClassVar[set[str]] = _UNDO

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        shot = _shot(context)
        return shot is not None and 0 <= shot.can_index < len(shot.cans)

    def execute(self, context: bpy.types.Context) -> set[str]:
        shot = _polled_shot(context)
        with solving.suspended():
            shot.cans.remove(shot.can_index)
            shot.can_index = min(shot.can_index, len(shot.cans) - 1)
        if shot.strokes:
            solving.resolve_shot(context.scene, shot, self.report)
        return {"FINISHED"}


CLASSES: tuple[type, ...] = (
    STC_OT_new_shot,
    STC_OT_bones_from_selection,
    STC_OT_draw,
    STC_OT_use_last_stroke,
    STC_OT_remove_stroke,
    STC_OT_bake,
    STC_OT_clear,
    STC_OT_add_binding,
    STC_OT_remove_binding,
    STC_OT_add_secondary,
    STC_OT_remove_secondary,
    STC_OT_delete_shot,
    STC_OT_place_can,
    STC_OT_remove_can,
)
