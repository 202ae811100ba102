"""PropertyGroups that keep sketched shots in the .blend file.

A *shot* (:class:`STC_Shot`) is what the user sketched for one animation: the
Grease Pencil object holding the strokes, the view they were drawn in (a camera
or a plane), the frame range, the solve options and the *bindings* — the body
lines of one or more armatures that play it. Strokes are not copied: each
:class:`STC_StrokeRef` names a curve of the shot's GP drawing through a
per-curve integer attribute (:data:`.canvas.ID_ATTRIBUTE`) that Blender keeps
with the curve when other strokes are added or deleted, so the shot stays
editable after saving and reopening.

Everything hangs off ``Scene.stc`` (:class:`STC_SceneSettings`). Editing a
property that changes the motion calls the function given to :func:`attach`
(:func:`.solving.on_motion_change`: re-solve the shot and rewrite our own
action). The enum items and defaults come from the core's tables of roles,
modes and layer kinds. Each group's ``TYPE_CHECKING`` block gives its
attributes' Python types to the type checker (Blender builds them at run time).
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Any, Generic, Protocol, TypeVar

import bpy

from ...stc_core.dloa.classify import AUTO, MODE_SPECS
from ...stc_core.errors import StcError
from ...stc_core.shot.dynamics import ANCHORS, MAX_DAMPING, MAX_FALLOFF
from ...stc_core.shot.layer import LAYER_KINDS
from ...stc_core.shot.retime import RETIME_PRESETS
from ...stc_core.strokes.roles import ROLE_SPECS, ROLES
from ...stc_core.strokes.stroke import PARAMETERISATIONS
from ..bridge import compat

T_co = TypeVar("T_co", covariant=True)

ROLE_ITEMS = tuple((r.name, r.label, r.description) for r in ROLE_SPECS.values())
MODE_ITEMS = tuple((m.name, m.label, m.description) for m in MODE_SPECS.values())
#: Panel label and tooltip of each parameterisation of the space-time curve (§4).
_PARAMETERISATION_TEXT = {
    "uniform": ("Uniform", "Squash and stretch from drawing speed: faster drawing, longer body"),
    "time": ("Time", "Follow the pen's timing: the body covers equal drawing time"),
    "arc_length": ("Arc Length", "No stretch: the body keeps its length along the curve"),
}
PARAMETERISATION_ITEMS = tuple(
    (p, *_PARAMETERISATION_TEXT.get(p, (p.replace("_", " ").title(), p))) for p in PARAMETERISATIONS
)
KEY_MODE_ITEMS = (
    ("every-frame", "Every Frame", "A key on every frame of every keyed channel"),
    ("sparse", "Sparse", "Bézier keys within 0.5% of the body length of the every-frame motion"),
)
BLEND_ITEMS = (
    ("REPLACE", "Replace", "The shot's strip replaces what the tracks below it play"),
    ("COMBINE", "Combine", "The shot's strip adds to what the tracks below it play"),
)
VIEW_ITEMS = (
    ("CAMERA", "Camera", "Strokes are drawn through the scene camera"),
    ("PLANE", "Plane", "Strokes are drawn on a plane through the body line's root"),
)
NEXT_ROLE_ITEMS = tuple((r.name, r.short_label, r.prompt) for r in ROLE_SPECS.values())
#: Parameters of a new stroke (edited in the panel afterwards), from the layer kinds.
_RETIME_LABELS = {
    "linear": ("As Drawn", "The curve plays at the speed it was drawn"),
    "ease_in": ("Ease In", "Slow start, then the drawing catches up"),
    "ease_out": ("Ease Out", "The drawing plays fast, then slows to the end"),
    "ease_in_out": ("Ease In and Out", "Slow start and slow end"),
}
#: Timing items, one per core time-curve preset.
RETIME_ITEMS = tuple((p, *_RETIME_LABELS[p]) for p in RETIME_PRESETS)
DEFAULT_CAN_ANGLE = float(LAYER_KINDS["twist"].defaults["angle"])
DEFAULT_WAVE_CYCLES = float(LAYER_KINDS["wave"].defaults["cycles"])
DEFAULT_WAVE_WIDTH = float(LAYER_KINDS["wave"].defaults["width"])
_DYNAMICS = LAYER_KINDS["dynamics"].defaults
DEFAULT_FREQUENCY = float(_DYNAMICS["frequency"])
DEFAULT_DAMPING = float(_DYNAMICS["damping"])
DEFAULT_FALLOFF = float(_DYNAMICS["falloff"])
DEFAULT_PIN_KEYS = bool(_DYNAMICS["pin_keys"])
DEFAULT_ANCHOR = str(_DYNAMICS["anchor"]).upper()
_ANCHOR_LABELS = {
    "root": ("Root", "The line's start (s = 0) stays on the drawn line; the far end swings"),
    "tip": (
        "Tip",
        "The line's end (s = 1) stays on the drawn line: a line drawn from the "
        "tail to the head whips its tail",
    ),
}
#: Anchor items, one per core anchor (identifier: the core's name in capitals).
ANCHOR_ITEMS = tuple((a.upper(), *_ANCHOR_LABELS[a]) for a in ANCHORS)
#: Hard limits of the panel's follow-through frequency (Hz): the core takes any positive one.
FREQUENCY_RANGE = (0.05, 1000.0)
#: The smallest falloff the panel offers (the core takes any positive ratio).
MIN_FALLOFF = 0.01

if TYPE_CHECKING:

    class Collection(Protocol, Generic[T_co]):
        """What a ``CollectionProperty`` of items ``T_co`` offers (``bpy_prop_collection``)."""

        def add(self) -> T_co: ...
        def remove(self, index: int) -> None: ...
        def get(self, key: str) -> T_co | None: ...
        def __len__(self) -> int: ...
        def __getitem__(self, index: int) -> T_co: ...
        def __iter__(self) -> Iterator[T_co]: ...


MotionChanged = Callable[[bpy.types.Scene, "STC_Shot"], None]
_on_motion_change: list[MotionChanged] = []


def _is_armature(self: Any, ob: bpy.types.Object) -> bool:
    return ob.type == "ARMATURE"


def _is_camera(self: Any, ob: bpy.types.Object) -> bool:
    return ob.type == "CAMERA"


def _is_sketch(self: Any, ob: bpy.types.Object) -> bool:
    return ob.type == compat.GP_OBJECT_TYPE


def _shot_of(owner: Any) -> STC_Shot:
    """The STC_Shot that owns a property (the shot itself, or its stroke/binding item)."""
    path = owner.path_from_id()
    # e.g. 'stc.shots[0].strokes[2].frame' -> 'stc.shots[0]'
    head = path.split(".strokes[")[0].split(".bindings[")[0].split(".secondaries[")[0]
    head = head.split(".cans[")[0].split(".follow_through")[0]
    shot: STC_Shot = owner.id_data.path_resolve(head)
    return shot


def _changed(self: Any, context: bpy.types.Context) -> None:
    """A motion input changed: hand the shot to the function given to :func:`attach`."""
    for fn in _on_motion_change:
        fn(self.id_data, _shot_of(self))


def _spring_changed(self: Any, context: bpy.types.Context) -> None:
    """A Follow-through parameter changed: it moves the line only while its box is on."""
    if self.enabled:
        _changed(self, context)


def _retime_changed(self: Any, context: bpy.types.Context) -> None:
    """A timing preset was chosen: write it as the shot's time curve, then re-solve."""
    from . import timing  # lazy: timing reads the shot's properties defined here

    with contextlib.suppress(StcError):  # no sketch or frame range: the solve says why
        timing.write_preset(self, self.retime)
    _changed(self, context)


class STC_StrokeRef(bpy.types.PropertyGroup):
    """One stroke of a shot: which GP curve, what it means, and when."""

    uid: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Stroke Id", description="Value of the curve's id attribute in the sketch", default=0
    )
    role: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Role", items=ROLE_ITEMS, default=ROLES[0], update=_changed
    )
    frame: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Frame", description="Frame of a key line", default=1, update=_changed
    )
    gp_frame: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Drawing Frame", description="Grease Pencil keyframe the stroke was drawn in"
    )
    angle: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Angle",
        description="Twist angle of a twist can",
        subtype="ANGLE",
        default=DEFAULT_CAN_ANGLE,
        update=_changed,
    )
    line: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Line", description="The secondary line a secondary key belongs to"
    )
    cycles: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Cycles",
        description="How many times a wave runs through the line in the shot",
        default=DEFAULT_WAVE_CYCLES,
        soft_min=-10.0,
        soft_max=10.0,
        update=_changed,
    )
    width: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Width",
        description="Part of the wave stroke the line covers at once",
        default=DEFAULT_WAVE_WIDTH,
        min=0.01,
        max=1.0,
        update=_changed,
    )

    if TYPE_CHECKING:
        uid: int  # type: ignore[no-redef]
        role: str  # type: ignore[no-redef]
        frame: int  # type: ignore[no-redef]
        gp_frame: int  # type: ignore[no-redef]
        angle: float  # type: ignore[no-redef]
        line: str  # type: ignore[no-redef]
        cycles: float  # type: ignore[no-redef]
        width: float  # type: ignore[no-redef]


class STC_Binding(bpy.types.PropertyGroup):
    """A body line of an armature that plays the shot."""

    armature: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Armature", type=bpy.types.Object, poll=_is_armature, update=_changed
    )
    from_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="From", description="First bone of the body line", update=_changed
    )
    to_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="To", description="Last bone of the body line", update=_changed
    )
    status: bpy.props.StringProperty(name="Status")  # type: ignore[valid-type]

    if TYPE_CHECKING:
        armature: bpy.types.Object | None  # type: ignore[no-redef]
        from_bone: str  # type: ignore[no-redef]
        to_bone: str  # type: ignore[no-redef]
        status: str  # type: ignore[no-redef]


class STC_FollowThrough(bpy.types.PropertyGroup):
    """Follow-through of one body line: a dynamics layer on top of its layers.

    The line's segment angles follow the line below on damped springs, so the
    shape lags, overshoots and settles (see :mod:`stc_core.shot.dynamics`).
    """

    enabled: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Follow-through",
        default=False,
        update=_changed,
        description="Let the line of action lag, overshoot and settle like an elastic band "
        "(a dynamics layer on top of this body line's layers)",
    )
    frequency: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Frequency (Hz)",
        description="Natural frequency of the line's springs at its anchored end, in Hz: "
        "higher is stiffer, closer to the drawn line",
        default=DEFAULT_FREQUENCY,
        min=FREQUENCY_RANGE[0],
        max=FREQUENCY_RANGE[1],
        soft_min=0.25,
        soft_max=10.0,
        update=_spring_changed,
    )
    damping: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Damping (ζ)",
        description="Damping ratio ζ of the springs: 0 swings on, 1 and more settles "
        "without overshoot",
        default=DEFAULT_DAMPING,
        min=0.0,
        max=MAX_DAMPING,
        soft_max=2.0,
        update=_spring_changed,
    )
    falloff: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Falloff",
        description="Ratio of the springs' frequencies from the anchored end to the far end: "
        "1 is uniform, above 1 the far end is looser, as a tail is",
        default=DEFAULT_FALLOFF,
        min=MIN_FALLOFF,
        max=MAX_FALLOFF,
        soft_min=0.25,
        soft_max=8.0,
        update=_spring_changed,
    )
    pin_keys: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Pin Keys",
        default=DEFAULT_PIN_KEYS,
        update=_spring_changed,
        description="Meet every key of the layers below exactly: the line swings through "
        "each key and overshoots after the last one",
    )
    anchor: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Anchor",
        items=ANCHOR_ITEMS,
        default=DEFAULT_ANCHOR,
        update=_spring_changed,
        description="The end of the line that stays on the drawn line; the falloff runs from it",
    )

    if TYPE_CHECKING:
        enabled: bool  # type: ignore[no-redef]
        frequency: float  # type: ignore[no-redef]
        damping: float  # type: ignore[no-redef]
        falloff: float  # type: ignore[no-redef]
        pin_keys: bool  # type: ignore[no-redef]
        anchor: str  # type: ignore[no-redef]


class STC_SecondaryLine(bpy.types.PropertyGroup):
    """A secondary body line keyed from another view, on its own plane and sketch (§5.1, §7.1)."""

    armature: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Armature", type=bpy.types.Object, poll=_is_armature, update=_changed
    )
    from_bone: bpy.props.StringProperty(name="From", update=_changed)  # type: ignore[valid-type]
    to_bone: bpy.props.StringProperty(name="To", update=_changed)  # type: ignore[valid-type]
    sketch: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Sketch",
        type=bpy.types.Object,
        poll=_is_sketch,
        description="Grease Pencil object holding this line's key strokes",
    )
    layer: bpy.props.StringProperty(name="Layer", default="STC")  # type: ignore[valid-type]
    plane_origin: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane Origin", size=3, subtype="TRANSLATION"
    )
    plane_u: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane U", size=3, default=(0.0, 1.0, 0.0)
    )
    plane_v: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane V", size=3, default=(0.0, 0.0, 1.0)
    )
    snap: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Snap Root",
        default=True,
        update=_changed,
        description="Snap the line's root to where its plane cuts the main line of action",
    )
    follow_through: bpy.props.PointerProperty(type=STC_FollowThrough)  # type: ignore[valid-type]

    if TYPE_CHECKING:
        name: str
        armature: bpy.types.Object | None  # type: ignore[no-redef]
        from_bone: str  # type: ignore[no-redef]
        to_bone: str  # type: ignore[no-redef]
        sketch: bpy.types.Object | None  # type: ignore[no-redef]
        layer: str  # type: ignore[no-redef]
        plane_origin: Sequence[float]  # type: ignore[no-redef]
        plane_u: Sequence[float]  # type: ignore[no-redef]
        plane_v: Sequence[float]  # type: ignore[no-redef]
        snap: bool  # type: ignore[no-redef]
        follow_through: STC_FollowThrough  # type: ignore[no-redef]


class STC_Can(bpy.types.PropertyGroup):
    """A twist can placed on the space-time curve (§5.3, Fig. 10): its parameter u and twist."""

    u: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Curve Parameter",
        description="Where on the space-time curve the can sits (0 = start, 1 = end)",
        min=0.0,
        max=1.0,
        update=_changed,
    )
    angle: bpy.props.FloatProperty(  # type: ignore[valid-type]
        name="Twist",
        description="Twist about the line where the body passes the can",
        subtype="ANGLE",
        default=DEFAULT_CAN_ANGLE,
        update=_changed,
    )

    if TYPE_CHECKING:
        u: float  # type: ignore[no-redef]
        angle: float  # type: ignore[no-redef]


class STC_Shot(bpy.types.PropertyGroup):
    """A sketched shot: strokes, view, timing, options and the body lines it drives."""

    uid: bpy.props.IntProperty(name="Shot Id")  # type: ignore[valid-type]
    sketch: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Sketch",
        type=bpy.types.Object,
        poll=_is_sketch,
        description="Grease Pencil object holding the shot's strokes",
    )
    layer: bpy.props.StringProperty(name="Layer", default="STC")  # type: ignore[valid-type]
    view: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="View", items=VIEW_ITEMS, default="CAMERA", update=_changed
    )
    camera: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Camera", type=bpy.types.Object, poll=_is_camera, update=_changed
    )
    plane_origin: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane Origin", size=3, subtype="TRANSLATION"
    )
    plane_u: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane U", size=3, default=(1.0, 0.0, 0.0)
    )
    plane_v: bpy.props.FloatVectorProperty(  # type: ignore[valid-type]
        name="Plane V", size=3, default=(0.0, 0.0, 1.0)
    )
    frame_start: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Start", default=1, update=_changed
    )
    frame_end: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="End", default=48, update=_changed
    )
    mode: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Mode", items=MODE_ITEMS, default=AUTO, update=_changed
    )
    parameterisation: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Parameterisation",
        items=PARAMETERISATION_ITEMS,
        default="uniform",
        update=_changed,
        description="How the space-time curve is read: speed, timing or length",
    )
    play_as_drawn: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Play as Drawn",
        default=False,
        update=_changed,
        description="End frame from the drawing: the curve's drawing time x the scene's fps",
    )
    stretch: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Squash and Stretch", default=True, update=_changed
    )
    retime: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Timing",
        description="Write this preset as the shot's time curve (the sketch's 'Stroke Time' "
        "F-curve: edit it in the Graph Editor), read before solving",
        items=RETIME_ITEMS,
        default=RETIME_PRESETS[0],
        update=_retime_changed,
    )
    timing_frames: bpy.props.IntVectorProperty(  # type: ignore[valid-type]
        name="Timing Frames",
        size=2,
        default=(0, 0),
        description="Frame range the time curve's keys were written for",
        options={"HIDDEN"},
    )
    volume: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Keep Volume", default=True, update=_changed
    )
    key_mode: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Keys", items=KEY_MODE_ITEMS, default="every-frame", update=_changed
    )
    blend_type: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Blend", items=BLEND_ITEMS, default="REPLACE", update=_changed
    )
    strokes: bpy.props.CollectionProperty(type=STC_StrokeRef)  # type: ignore[valid-type]
    stroke_index: bpy.props.IntProperty(name="Active Stroke")  # type: ignore[valid-type]
    secondaries: bpy.props.CollectionProperty(type=STC_SecondaryLine)  # type: ignore[valid-type]
    secondary_index: bpy.props.IntProperty(name="Active Secondary Line")  # type: ignore[valid-type]
    bindings: bpy.props.CollectionProperty(type=STC_Binding)  # type: ignore[valid-type]
    binding_index: bpy.props.IntProperty(name="Active Binding")  # type: ignore[valid-type]
    cans: bpy.props.CollectionProperty(type=STC_Can)  # type: ignore[valid-type]
    can_index: bpy.props.IntProperty(name="Active Can")  # type: ignore[valid-type]
    follow_through: bpy.props.PointerProperty(  # type: ignore[valid-type]
        type=STC_FollowThrough, name="Follow-through", description="Of the main line of action"
    )
    kind: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Kind", description="What the last solve made of the strokes"
    )
    status: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="Status", description="Result or error of the last solve"
    )

    if TYPE_CHECKING:
        name: str
        uid: int  # type: ignore[no-redef]
        sketch: bpy.types.Object | None  # type: ignore[no-redef]
        layer: str  # type: ignore[no-redef]
        view: str  # type: ignore[no-redef]
        camera: bpy.types.Object | None  # type: ignore[no-redef]
        plane_origin: Sequence[float]  # type: ignore[no-redef]
        plane_u: Sequence[float]  # type: ignore[no-redef]
        plane_v: Sequence[float]  # type: ignore[no-redef]
        frame_start: int  # type: ignore[no-redef]
        frame_end: int  # type: ignore[no-redef]
        mode: str  # type: ignore[no-redef]
        stretch: bool  # type: ignore[no-redef]
        retime: str  # type: ignore[no-redef]
        timing_frames: Sequence[int]  # type: ignore[no-redef]
        volume: bool  # type: ignore[no-redef]
        key_mode: str  # type: ignore[no-redef]
        blend_type: str  # type: ignore[no-redef]
        strokes: Collection[STC_StrokeRef]  # type: ignore[no-redef]
        stroke_index: int  # type: ignore[no-redef]
        secondaries: Collection[STC_SecondaryLine]  # type: ignore[no-redef]
        secondary_index: int  # type: ignore[no-redef]
        bindings: Collection[STC_Binding]  # type: ignore[no-redef]
        binding_index: int  # type: ignore[no-redef]
        cans: Collection[STC_Can]  # type: ignore[no-redef]
        can_index: int  # type: ignore[no-redef]
        follow_through: STC_FollowThrough  # type: ignore[no-redef]
        kind: str  # type: ignore[no-redef]
        status: str  # type: ignore[no-redef]


class STC_SceneSettings(bpy.types.PropertyGroup):
    """Scene-level state: the shots, the active one, and the body-line picker."""

    shots: bpy.props.CollectionProperty(type=STC_Shot)  # type: ignore[valid-type]
    shot_index: bpy.props.IntProperty(name="Active Shot")  # type: ignore[valid-type]
    next_uid: bpy.props.IntProperty(name="Next Id", default=1)  # type: ignore[valid-type]
    armature: bpy.props.PointerProperty(  # type: ignore[valid-type]
        name="Armature",
        type=bpy.types.Object,
        poll=_is_armature,
        description="Armature whose body line a new shot or binding drives",
    )
    from_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="From Bone", description="First bone of the body line"
    )
    to_bone: bpy.props.StringProperty(  # type: ignore[valid-type]
        name="To Bone", description="Last bone of the body line"
    )
    next_role: bpy.props.EnumProperty(  # type: ignore[valid-type]
        name="Next Stroke",
        items=NEXT_ROLE_ITEMS,
        default=ROLES[0],
        description="What the next picked-up stroke becomes",
    )
    auto_mode: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Auto",
        default=False,
        description="Pick up every new stroke of the sketch as soon as it is drawn",
    )
    play_after_bake: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Play After Bake",
        default=False,
        description="Play the shot from its first frame once Bake has written its keys",
    )
    show_overlay: bpy.props.BoolProperty(  # type: ignore[valid-type]
        name="Show Line of Action",
        default=True,
        description="Draw the dynamic line of action and the curve's marks in the viewport",
    )
    ghosts: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Ghosts",
        default=2,
        min=0,
        max=8,
        description="Lines of action shown at neighbouring frames, each side",
    )
    ghost_step: bpy.props.IntProperty(  # type: ignore[valid-type]
        name="Ghost Step", default=3, min=1, max=50, description="Frames between ghosts"
    )

    if TYPE_CHECKING:
        shots: Collection[STC_Shot]  # type: ignore[no-redef]
        shot_index: int  # type: ignore[no-redef]
        next_uid: int  # type: ignore[no-redef]
        armature: bpy.types.Object | None  # type: ignore[no-redef]
        from_bone: str  # type: ignore[no-redef]
        to_bone: str  # type: ignore[no-redef]
        next_role: str  # type: ignore[no-redef]
        auto_mode: bool  # type: ignore[no-redef]
        play_after_bake: bool  # type: ignore[no-redef]
        show_overlay: bool  # type: ignore[no-redef]
        ghosts: int  # type: ignore[no-redef]
        ghost_step: int  # type: ignore[no-redef]


CLASSES: tuple[type, ...] = (
    STC_StrokeRef,
    STC_FollowThrough,
    STC_Binding,
    STC_SecondaryLine,
    STC_Can,
    STC_Shot,
    STC_SceneSettings,
)


def attach(on_motion_change: MotionChanged) -> None:
    """Add ``Scene.stc``; *on_motion_change* (scene, shot) runs when a motion input changes.

    The classes are registered first, see :mod:`..registration`.
    """
    _on_motion_change[:] = [on_motion_change]
    bpy.types.Scene.stc = bpy.props.PointerProperty(type=STC_SceneSettings)


def detach() -> None:
    del bpy.types.Scene.stc
    _on_motion_change.clear()
