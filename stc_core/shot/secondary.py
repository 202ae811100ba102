"""Secondary lines (paper §5.1, §7.1): keys for another body line."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .._typing import FloatArray
from ..dloa.keyframed import KeyframedDloa
from ..dloa.surface import GridDloa
from ..errors import ShotError
from ..strokes.record import Plane
from .common import PRIMARY, _check_name, _finite
from .keys import ERR_KEY_ORDER, Keyframe, keyframed_dloa

ERR_PERIOD = "period must be positive and longer than the span of the key times"


# -- secondary lines ------------------------------------------------------------------------
@dataclass(frozen=True)
class SecondaryLine:
    """Keys for another body line, drawn on their own plane (§5.1 "secondary lines").

    Parameters
    ----------
    name : str
        The body line this line drives.
    keys : tuple of Keyframe
        Key lines in ``plane`` coordinates, times strictly increasing.
    plane : Plane
        Where the keys were drawn (3D).
    parent : str
        Body line whose final DLOA the root snaps to (``"primary"`` or an
        earlier secondary line).
    period : float or None
        Loop: the keys repeat every ``period`` of normalised time (cyclic
        Catmull-Rom, C1 across the loop); must exceed the span of the key
        times. None plays them once.
    snap : bool
        Snap the root to the intersection of ``plane`` and the parent line.
    """

    name: str
    keys: tuple[Keyframe, ...]
    plane: Plane
    parent: str = PRIMARY
    period: float | None = None
    snap: bool = True

    def __post_init__(self) -> None:
        _check_name(self.name, "secondary line")
        _check_name(self.parent, f"secondary line {self.name!r}: parent")
        if self.name == PRIMARY:
            raise ShotError(f"secondary line: the name {PRIMARY!r} is the base's")
        if self.parent == self.name:
            raise ShotError(f"secondary line {self.name!r}: cannot be its own parent")
        object.__setattr__(self, "keys", tuple(self.keys))
        times = [k.time for k in self.keys]
        if not times or any(b <= a for a, b in itertools.pairwise(times)):
            raise ShotError(f"secondary line {self.name!r}: {ERR_KEY_ORDER}, got {times}")
        if self.period is not None:
            p = _finite(self.period, f"secondary line {self.name!r}: period")
            if not p > times[-1] - times[0]:
                raise ShotError(f"secondary line {self.name!r}: {ERR_PERIOD}, got {p}")
            object.__setattr__(self, "period", p)

    def dloa(self, n_points: int) -> GridDloa:
        """The keyframed (and possibly looped) DLOA of the keys, before snapping."""
        if self.period is None or len(self.keys) == 1:
            return keyframed_dloa(self.keys, n_points)
        return LoopedDloa(self.keys, self.period, n_points)


class LoopedDloa(GridDloa):
    """Keys repeated with a period: cyclic Catmull-Rom over copies of the keys one period away."""

    def __init__(self, keys: Sequence[Keyframe], period: float, n_points: int) -> None:
        times = np.array([k.time for k in keys], dtype=np.float64)
        m = times.size
        # Two copies each side give every key in the base period a cyclic tangent.
        ext_t = np.concatenate([times[-2:] - period, times, times[:2] + period])
        idx = np.concatenate([np.arange(m)[-2:], np.arange(m), np.arange(m)[:2]])
        self.inner = KeyframedDloa(ext_t, [keys[i].stroke.points for i in idx], n_points=n_points)
        self.t0 = float(times[0])
        self.period = float(period)
        self.s_grid = self.inner.s_grid

    def local_time(self, t: FloatArray) -> FloatArray:
        tt = np.clip(t, 0.0, 1.0)
        return np.asarray(self.t0 + np.mod(tt - self.t0, self.period), dtype=np.float64)

    def lines(self, t: FloatArray) -> FloatArray:
        return self.inner.lines(self.local_time(t))
