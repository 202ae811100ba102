"""A shot's timing as an ordinary F-curve the animator edits in the Graph Editor (§6).

The time curve from shot time to stroke time lives on the shot's sketch object
as the custom property ``"Stroke Time"``: its F-curve gives, at each frame of
the shot, how far through the drawing (0 = where the pen started, 1 = where
it was lifted) the body is. A timing preset (:data:`RETIME_PRESETS`) writes
that curve as one Bézier segment that draws the preset exactly
(:data:`~stc_core.shot.retime.PRESET_HANDLES`); after that the animator shapes
it like any other F-curve, and the solve reads it, frame by frame, before
solving (:func:`time_curve`). A shot with no such F-curve (a file from before)
plays its ``retime`` preset.

The keys are written for the shot's frame range, kept in ``shot.timing_frames``;
when the range changes the keys are stretched with it (:func:`follow_frame_range`),
and until then the curve is read stretched the same way.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ...stc_core.shot.retime import PRESET_HANDLES, RETIME_PRESETS, TimeCurve
from ..bridge import compat
from ..errors import SketchError

if TYPE_CHECKING:
    from .properties import STC_Shot

__all__ = [
    "TIME_PROPERTY",
    "fingerprint",
    "follow_frame_range",
    "time_curve",
    "time_fcurve",
    "write_preset",
]

#: The sketch object's custom property whose F-curve is the shot's time curve.
TIME_PROPERTY = "Stroke Time"
_DATA_PATH = f'["{TIME_PROPERTY}"]'
FCurve = Any


def time_fcurve(shot: STC_Shot) -> FCurve | None:
    """The F-curve of the shot's time curve on its sketch object, or None."""
    ob = shot.sketch
    ad = ob.animation_data if ob is not None else None
    act = ad.action if ad is not None else None
    if act is None:
        return None
    return next((fc for fc in compat.action_fcurves(act) if fc.data_path == _DATA_PATH), None)


def _range(shot: STC_Shot) -> tuple[int, int]:
    return int(shot.frame_start), int(shot.frame_end)


def _written_range(shot: STC_Shot) -> tuple[int, int]:
    start, end = (int(v) for v in shot.timing_frames)
    return (start, end) if end > start else _range(shot)


def write_preset(shot: STC_Shot, preset: str) -> FCurve:
    """Write the time curve of *preset* over the shot's frames; returns the F-curve.

    Any keys the animator had on the curve are replaced. Raises
    :class:`SketchError` without a sketch object or a frame range.
    """
    if preset not in PRESET_HANDLES:
        raise SketchError(f"{shot.name}: unknown timing {preset!r}")
    ob = shot.sketch
    if ob is None:
        raise SketchError(f"{shot.name}: its drawing object is missing")
    start, end = _range(shot)
    if not start < end:
        raise SketchError(f"{shot.name}: start frame {start} must be before end frame {end}")
    if TIME_PROPERTY not in ob:
        ob[TIME_PROPERTY] = 0.0
        ob.id_properties_ui(TIME_PROPERTY).update(
            min=0.0,
            max=1.0,
            description="How far through the drawing the body is at this frame "
            "(0: where the pen started, 1: where it was lifted)",
        )
    fc = time_fcurve(shot)
    if fc is None:
        ob.keyframe_insert(_DATA_PATH, frame=start)
        fc = time_fcurve(shot)
        assert fc is not None  # just keyed
    points = fc.keyframe_points
    while len(points) > 2:
        points.remove(points[-1], fast=True)
    if len(points) < 2:
        points.add(2 - len(points))
    h1, h2 = PRESET_HANDLES[preset]
    third = (end - start) / 3.0
    first, last = points[0], points[1]
    for kp, frame, value in ((first, start, 0.0), (last, end, 1.0)):
        kp.interpolation = "BEZIER"
        # Free handles stay where the preset puts them (auto handles would be recomputed).
        kp.handle_left_type = kp.handle_right_type = "FREE"
        kp.co = (frame, value)
    first.handle_left, first.handle_right = (start - third, -h1), (start + third, h1)
    last.handle_left, last.handle_right = (end - third, h2), (end + third, 2.0 - h2)
    fc.extrapolation = "CONSTANT"
    fc.update()
    shot.timing_frames = (start, end)
    return fc


def follow_frame_range(shot: STC_Shot) -> bool:
    """Stretch the time curve's keys from the range they were written for to the shot's.

    Returns True when keys moved.
    """
    fc = time_fcurve(shot)
    old, new = _written_range(shot), _range(shot)
    if fc is None or old == new or not new[0] < new[1]:
        return False
    scale = (new[1] - new[0]) / (old[1] - old[0])
    for kp in fc.keyframe_points:
        for name in ("co", "handle_left", "handle_right"):
            x, y = getattr(kp, name)
            setattr(kp, name, (new[0] + (x - old[0]) * scale, y))
    fc.update()
    shot.timing_frames = new
    return True


def time_curve(shot: STC_Shot) -> TimeCurve | None:
    """The shot's time curve, read at each of its frames; None when it plays as drawn.

    Raises :class:`SketchError` naming the shot and frame when the curve goes
    back or leaves [0, 1].
    """
    start, end = _range(shot)
    if not start < end:
        raise SketchError(f"{shot.name}: start frame {start} must be before end frame {end}")
    frames = np.arange(start, end + 1, dtype=np.float64)
    fc = time_fcurve(shot)
    try:
        if fc is None:
            if shot.retime == RETIME_PRESETS[0]:
                return None
            return TimeCurve.preset(shot.retime, frames)
        w0, w1 = _written_range(shot)
        # Read where the keys are: stretched as follow_frame_range will stretch them.
        at = w0 + (frames - start) * (w1 - w0) / (end - start)
        return TimeCurve(frames, [fc.evaluate(float(f)) for f in at])
    except SketchError:
        raise
    except ValueError as exc:  # the core's StcError: a curve that goes back or strays
        raise SketchError(
            f"{shot.name}: {exc}; reshape '{TIME_PROPERTY}' in the Graph Editor"
        ) from None


def fingerprint(shot: STC_Shot) -> tuple[object, ...]:
    """Everything the time curve depends on, to tell a cached solve is still current."""
    fc = time_fcurve(shot)
    if fc is None:
        return (shot.retime,)
    n = len(fc.keyframe_points)
    out: list[object] = [tuple(shot.timing_frames), fc.extrapolation, fc.mute, n]
    for name in ("co", "handle_left", "handle_right"):
        values = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get(name, values)
        out.append(values.tobytes())
    ips = [kp.interpolation for kp in fc.keyframe_points]
    out.append(tuple(ips))
    out.append(len(fc.modifiers))
    return tuple(out)
