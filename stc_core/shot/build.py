"""The one shot builder: strokes with roles -> a :class:`~.model.Shot` (paper §4–5).

Stroke files, the Python API and the sketching UI all make their shot here:

- the STC (role ``stc``) is the base, synthesised in ``mode``; without one, or
  in a mode that does not use it (``keys``, see :data:`~.dloa.classify.MODE_SPECS`),
  the key lines are a keyframed base (§4.1);
- key lines over an STC are over-sketched keys (§5.1), their times clamped
  into (0, 1); a key with no time gets t* from the nearest STC point when the
  shot is evaluated (:meth:`~.model.Shot.placed`);
- wave strokes are wave layers (§5.2) with the stroke's :class:`StrokeParams`;
- twist strokes (with ``twist_strokes=True``) are cans (§5.3) at the line
  parameter s nearest to where the can was drawn, at its time; a plain stroke
  file has no angle for them, so they are refused otherwise;
- ``secondaries`` are already-built :class:`~.secondary.SecondaryLine` objects.

:func:`keyframe_by_keys` is the ``keys`` mode applied to a built shot.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from .._typing import FloatArray
from ..dloa.classify import AUTO, MODE_SPECS, MODES
from ..dloa.polar import resample_line
from ..errors import DloaError, ShotError
from ..strokes.record import StrokeFile
from ..strokes.roles import STROKE_FILE_ROLES
from .common import PRIMARY
from .dynamics import DynamicsLayer
from .keys import Keyframe, KeyLayer, SketchedKey
from .layer import Layer
from .model import KEY_TIME_MARGIN, Base, KeyframedBase, Shot, StcBase
from .secondary import SecondaryLine
from .twist import DEFAULT_CAN_ANGLE, TwistCan, TwistLayer
from .wave import DEFAULT_CYCLES, DEFAULT_WIDTH, WaveLayer

__all__ = ["CAN_GRID_POINTS", "StrokeParams", "build_shot", "keyframe_by_keys", "with_dynamics"]

#: Samples of s along the line where a twist can is placed, when no grid is given.
CAN_GRID_POINTS = 65


@dataclass(frozen=True)
class StrokeParams:
    """Refinement parameters of one stroke: a can's angle, a wave's cycles and width."""

    angle: float = DEFAULT_CAN_ANGLE
    cycles: float = DEFAULT_CYCLES
    width: float = DEFAULT_WIDTH


def build_shot(
    sf: StrokeFile,
    *,
    mode: str = AUTO,
    body_length: float | None = None,
    params: Mapping[str, StrokeParams] | None = None,
    secondaries: Sequence[SecondaryLine] = (),
    twist_strokes: bool = False,
    s_grid: FloatArray | None = None,
) -> Shot:
    """The shot of a stroke file (module docstring).

    Parameters
    ----------
    sf : StrokeFile
        The strokes with their roles, placement and timing.
    mode : str
        One of :data:`~.dloa.classify.MODES`.
    body_length : float, optional
        Projected rest length of the body line (eq. 6) for the STC base.
    params : mapping of str to StrokeParams, optional
        Parameters of waves and cans by stroke name (defaults otherwise).
    secondaries : sequence of SecondaryLine
        Secondary body lines of the shot.
    twist_strokes : bool
        Turn twist strokes into cans instead of refusing them.
    s_grid : ndarray, optional
        Line parameters a can may take (default :data:`CAN_GRID_POINTS` uniform samples).

    Raises
    ------
    ShotError
        An unknown mode, a role the file cannot use, two STCs, or no STC and no key.
    DloaError
        Mode ``keys`` over an STC with fewer than two key lines.

    Examples
    --------
    >>> from ..strokes.record import StrokeRecord
    >>> from ..strokes.stroke import Stroke
    >>> stc = StrokeRecord(Stroke([[0, 0], [1, 0], [2, 1]]))
    >>> key = StrokeRecord(Stroke([[0, 0], [0, 1]]), "key", 0.0)
    >>> shot = build_shot(StrokeFile((stc, key), camera="Camera"))
    >>> type(shot.base).__name__, [x.kind for x in shot.layers], shot.layers[0].keys[0].time
    ('StcBase', ['keys'], 0.001)
    """
    if mode not in MODES:
        raise ShotError(f"{sf.source}: unknown mode {mode!r} (choose from {', '.join(MODES)})")
    allowed = STROKE_FILE_ROLES | ({"twist"} if twist_strokes else set())
    other = sorted({r.role for r in sf.strokes} - allowed)
    if other:
        raise ShotError(f"{sf.source}: strokes with role(s) {other} need an stc-shot file")
    params = params or {}
    stcs = [r for r in sf.strokes if r.role == "stc"]
    keys = sorted((r for r in sf.strokes if r.role == "key"), key=lambda r: float(r.time or 0))
    if len(stcs) > 1:
        raise ShotError(f"{sf.source}: {len(stcs)} strokes have role 'stc'; a shot has one")
    layers: list[Layer] = []
    base: Base
    if stcs:
        r = stcs[0]
        stc_mode = mode if MODE_SPECS[mode].from_stc else AUTO
        base = StcBase(
            r.stroke,
            stc_mode,
            body_length=body_length,
            parameterisation=r.parameterisation,
            name=r.name,
        )
        if keys:
            # A key with no time is placed where it was drawn over the STC (Shot.placed).
            sk = tuple(
                SketchedKey(
                    k.stroke, None if k.time is None else _clamp_key_time(k.time), None, k.name
                )
                for k in keys
            )
            layers.append(KeyLayer(sk))
    elif keys:
        base = KeyframedBase(tuple(Keyframe(k.stroke, float(k.time or 0.0), k.name) for k in keys))
    else:
        raise ShotError(f"{sf.source}: needs a stroke with role 'stc' or 'key'")
    for r in sf.strokes:
        if r.role == "wave":
            p = params.get(r.name or "", StrokeParams())
            layers.append(
                WaveLayer(
                    r.stroke,
                    cycles=p.cycles,
                    width=p.width,
                    name=r.name,
                    parameterisation=r.parameterisation,
                )
            )
    shot = Shot(
        base,
        tuple(layers),
        tuple(secondaries),
        plane=sf.plane,
        camera=sf.camera,
        fps=sf.fps,
        frame_range=sf.frame_range,
        name=sf.name,
    )
    if stcs and not MODE_SPECS[mode].from_stc:
        shot = keyframe_by_keys(shot)
    twists = [r for r in sf.strokes if r.role == "twist"]
    if not twists:
        return shot
    grid = np.linspace(0.0, 1.0, CAN_GRID_POINTS) if s_grid is None else s_grid
    shaped = shot.evaluate().dloas[PRIMARY]
    cans = []
    for r in twists:
        tc = float(r.time or 0.0)
        on_line = shaped.evaluate(grid, np.array([tc]))[0]
        mid = resample_line(r.stroke.points, 3)[1]
        s_can = float(grid[np.argmin(np.linalg.norm(on_line - mid, axis=-1))])
        p = params.get(r.name or "", StrokeParams())
        cans.append(TwistCan(s_can, p.angle, t=tc, stroke=r.stroke))
    return dataclasses.replace(shot, layers=(*shot.layers, TwistLayer(tuple(cans))))


def keyframe_by_keys(shot: Shot) -> Shot:
    """The ``keys`` mode: a shot whose STC base is replaced by its primary over-sketched keys.

    Raises
    ------
    DloaError
        Fewer than two over-sketched keys on the primary line.
    """
    if not isinstance(shot.base, StcBase):
        return shot
    shot = shot.placed()
    key_layers = [x for x in shot.layers if isinstance(x, KeyLayer) and x.body_line == PRIMARY]
    timed = sorted(
        (
            (float(t), k)
            for layer in key_layers
            for t, k in zip(layer.times, layer.keys, strict=True)
        ),
        key=lambda x: x[0],
    )
    if len(timed) < 2:
        raise DloaError("mode 'keys' needs at least 2 key strokes")
    base = KeyframedBase(tuple(Keyframe(k.stroke, t, k.name) for t, k in timed))
    rest = tuple(x for x in shot.layers if x not in key_layers)
    return dataclasses.replace(shot, base=base, layers=rest)


def with_dynamics(shot: Shot, layer: DynamicsLayer) -> Shot:
    """*shot* with the follow-through *layer* on top of its body line's stack.

    The layer acts on every layer below it (:mod:`.dynamics`), so on top it
    gives follow-through to all that was drawn for that line: what
    ``stc convert --dynamics`` and the API's ``dynamics=`` do.

    Raises
    ------
    ShotError
        The shot has no body line named ``layer.body_line``.

    Examples
    --------
    >>> from ..io.shot_json import read_shot_file
    >>> from ..io._common import package_data_path
    >>> shot = read_shot_file(package_data_path("strokes", "refined.json"))
    >>> [x.kind for x in with_dynamics(shot, DynamicsLayer(frequency=1.0)).layers]
    ['keys', 'wave', 'twist', 'dynamics']
    """
    return dataclasses.replace(shot, layers=(*shot.layers, layer))


def _clamp_key_time(t: float) -> float:
    return float(np.clip(t, KEY_TIME_MARGIN, 1.0 - KEY_TIME_MARGIN))
