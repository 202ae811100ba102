"""The twist layer (paper §5.3): cans interpolated into γ(s, t).

A can is placed either at a point (s, t) of the DLOA (``t`` or a key's time),
or at a space-time position along the STC, its curve parameter ``u`` (paper
Fig. 10): the body meets it where its window passes there, at every (s, t)
with w(s, t) = u, so the twist travels along the body as the body travels
along the curve. Cans along the curve give a profile γ_c(u) (Catmull-Rom
Hermite across their u, constant beyond the first and last), read through the
window: γ(s, t) = γ_c(w(s, t)). Both kinds add up.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, ClassVar, Final

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..dloa.polar import as_param, hermite_catmull_rom
from ..errors import ShotError
from ..strokes.record import StrokeRecord
from ..strokes.stroke import Stroke
from .common import PRIMARY, FieldReader, StrokeAdder, _check_name, _finite

ERR_CAN_PLACE = "a can needs exactly one of 't', 'key' and 'u'"
ERR_CAN_U = "can u must lie in [0, 1]"
ERR_CAN_U_S = "a can at 'u' is placed along the curve: it takes no 's'"
ERR_CAN_NEEDS_S = "a can at 't' or 'key' needs its 's'"
ERR_CAN_WINDOW = "cans at 'u' need a path-following STC base (its window w(s, t))"

#: Window of a path-following base: (s (1, S), t (F, 1)) -> curve parameter u (F, S).
Window = Callable[[FloatArray, FloatArray], FloatArray]
ERR_CAN_S = "can s must lie in [0, 1]"
ERR_CAN_DUP = "two cans at the same (s, t)"


#: Largest twist angle of a can, in radians (about 1600 turns).
MAX_TWIST_ANGLE = 1e4
ERR_CAN_ANGLE = "angle beyond the limit"
#: Twist of a can drawn without an angle (radians, about 45 degrees); edited afterwards.
DEFAULT_CAN_ANGLE: Final = 0.785398
#: Fields of a can in a shot file.
CAN_FIELDS: Final = frozenset({"s", "t", "key", "u", "angle", "stroke"})


# -- twist (§5.3) -------------------------------------------------------------------------
@dataclass(frozen=True)
class TwistCan:
    """A can: twist ``angle`` (radians) at ``s`` and time ``t`` or key ``key``, or at ``u``.

    A can placed on a key (``key`` = the key's name) follows the key's time
    when the key is moved. A can at ``u`` sits at that parameter of the STC
    (module docstring) and takes no ``s``. ``stroke`` is the can as drawn
    (role ``twist``), kept for display only.
    """

    s: float | None
    angle: float
    t: float | None = None
    key: str | None = None
    stroke: Stroke | None = None
    u: float | None = None

    def __post_init__(self) -> None:
        if sum(x is not None for x in (self.t, self.key, self.u)) != 1:
            raise ShotError(f"twist can: {ERR_CAN_PLACE}")
        if self.u is not None:
            if self.s is not None:
                raise ShotError(f"twist can: {ERR_CAN_U_S}")
            u = _finite(self.u, "twist can: u")
            if not 0.0 <= u <= 1.0:
                raise ShotError(f"twist can: {ERR_CAN_U}, got {u}")
            object.__setattr__(self, "u", u)
        elif self.s is None:
            raise ShotError(f"twist can: {ERR_CAN_NEEDS_S}")
        else:
            s = _finite(self.s, "twist can: s")
            if not 0.0 <= s <= 1.0:
                raise ShotError(f"twist can: {ERR_CAN_S}, got {s}")
            object.__setattr__(self, "s", s)
        angle = _finite(self.angle, "twist can: angle")
        if abs(angle) > MAX_TWIST_ANGLE:  # its interpolation would overflow
            raise ShotError(f"twist can: {ERR_CAN_ANGLE} ({MAX_TWIST_ANGLE:g}), got {angle}")
        object.__setattr__(self, "angle", angle)
        if self.t is not None:
            t = _finite(self.t, "twist can: t")
            if not 0.0 <= t <= 1.0:
                raise ShotError(f"twist can: t must lie in [0, 1], got {t}")
            object.__setattr__(self, "t", t)
        elif self.key is not None and (not isinstance(self.key, str) or not self.key):
            raise ShotError(f"twist can: key must be a key name, got {self.key!r}")


@dataclass(frozen=True)
class TwistLayer:
    """Cans of one body line; see :meth:`field`."""

    cans: tuple[TwistCan, ...]
    body_line: str = PRIMARY
    kind: ClassVar[str] = "twist"
    fields: ClassVar[frozenset[str]] = frozenset({"type", "body_line", "cans"})
    defaults: ClassVar[Mapping[str, float | str]] = MappingProxyType({"angle": DEFAULT_CAN_ANGLE})

    def __post_init__(self) -> None:
        _check_name(self.body_line, "twist layer")
        object.__setattr__(self, "cans", tuple(self.cans))
        if not self.cans:
            raise ShotError("twist layer: needs at least one can")

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str, body_line: str, r: FieldReader) -> TwistLayer:
        """The layer of a shot-file ``twist`` object: cans at ``t``, on a ``key`` or at ``u``."""
        cans = [
            _can_from_json(c, f"{where}.cans[{j}]", r)
            for j, c in enumerate(r.array(d.get("cans"), f"{where}.cans"))
        ]
        return r.build(where, lambda: cls(tuple(cans), body_line))

    def to_json(self, add: StrokeAdder) -> dict[str, Any]:
        """The shot-file object: every can, with its drawn stroke when it has one."""
        cans = []
        for c in self.cans:
            can: dict[str, Any] = {} if c.s is None else {"s": c.s}
            can["angle"] = c.angle
            if c.u is not None:
                can["u"] = c.u
            if c.t is not None:
                can["t"] = c.t
            if c.key is not None:
                can["key"] = c.key
            if c.stroke is not None:
                can["stroke"] = add(StrokeRecord(c.stroke, "twist"))
            cans.append(can)
        return {"type": self.kind, "body_line": self.body_line, "cans": cans}

    def field(
        self, key_times: Mapping[str, float], window: Window | None = None, *, check: bool = False
    ) -> TwistField:
        """γ(s, t) from the cans.

        ``key_times`` resolves cans placed on keys by name; ``window`` is the
        base's w(s, t), needed by cans at ``u`` (``check=True`` validates the
        cans without it).
        """
        placed: dict[float, dict[float, float]] = {}
        along: dict[float, float] = {}
        for can in self.cans:
            if can.u is not None:
                if can.u in along:
                    raise ShotError(f"twist layer {self.body_line!r}: two cans at u = {can.u}")
                along[can.u] = can.angle
                continue
            assert can.s is not None
            if can.key is not None:
                if can.key not in key_times:
                    raise ShotError(
                        f"twist can: no key named {can.key!r} on {self.body_line!r} "
                        "(or the name is not unique)"
                    )
                t = key_times[can.key]
            else:
                assert can.t is not None
                t = can.t
            row = placed.setdefault(t, {})
            if can.s in row:
                raise ShotError(f"twist layer {self.body_line!r}: {ERR_CAN_DUP} ({can.s}, {t})")
            row[can.s] = can.angle
        times = sorted(placed)
        groups = tuple(
            (
                np.array(sorted(placed[t]), dtype=np.float64),
                np.array([placed[t][s] for s in sorted(placed[t])], dtype=np.float64),
            )
            for t in times
        )
        curve: tuple[FloatArray, FloatArray] | None = None
        if along:
            if window is None and not check:
                raise ShotError(f"twist layer {self.body_line!r}: {ERR_CAN_WINDOW}")
            us = sorted(along)
            curve = (np.array(us), np.array([along[u] for u in us]))
        return TwistField(np.array(times, dtype=np.float64), groups, curve, window)


def _can_from_json(value: object, where: str, r: FieldReader) -> TwistCan:
    d = r.obj(value, where, CAN_FIELDS)
    # A can along the curve (u) takes no s; the others need one.
    for key in ("angle",) if "u" in d else ("s", "angle"):
        if key not in d:
            raise r.fail(f"{where}.{key}", "is required")
    s = r.number(d["s"], f"{where}.s") if "s" in d else None
    angle = r.number(d["angle"], f"{where}.angle")
    t = r.number(d["t"], f"{where}.t") if "t" in d else None
    u = r.number(d["u"], f"{where}.u") if "u" in d else None
    key_name = r.string(d["key"], f"{where}.key") if "key" in d else None
    stroke = r.ref(d["stroke"], f"{where}.stroke", "twist").stroke if "stroke" in d else None
    return r.build(where, lambda: TwistCan(s, angle, t, key_name, stroke, u))


@dataclass(frozen=True, eq=False)
class TwistField:
    """γ(s, t): Catmull-Rom Hermite in s across the cans of one time, then in t across times.

    Cans of the same time give a C1 profile γ_j(s) (constant beyond the first
    and last can); profiles of different times are interpolated with the
    Hermite/Catmull-Rom spline of eq. 3 (held before the first and after the
    last time). It passes exactly through every can. Cans along the curve
    (``along``: their u and angles) add γ_c(w(s, t)) through ``window``
    (module docstring). No cans: γ = 0.

    Examples
    --------
    >>> f = TwistLayer((TwistCan(0.0, 0.0, t=0.0), TwistCan(1.0, 1.0, t=0.0))).field({})
    >>> f.evaluate([0.0, 0.5, 1.0], [0.3]).tolist()
    [[0.0, 0.5, 1.0]]
    """

    times: FloatArray
    groups: tuple[tuple[FloatArray, FloatArray], ...] = field(default=())
    along: tuple[FloatArray, FloatArray] | None = None
    window: Window | None = field(default=None, repr=False)

    def evaluate(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Grid evaluation: s (S,), t (F,) -> (F, S)."""
        ss = np.clip(as_param(s, "twist: s", ndim=1), 0.0, 1.0)
        tt = as_param(t, "twist: t", ndim=1)
        out = np.zeros((tt.size, ss.size))
        if self.groups:
            profiles = np.stack([hermite_catmull_rom(sk, gk, ss) for sk, gk in self.groups])
            out += hermite_catmull_rom(self.times, profiles, tt)
        if self.along is not None:
            if self.window is None:
                raise ShotError(f"twist: {ERR_CAN_WINDOW}")
            u = self.window(ss[None, :], tt[:, None])
            out += hermite_catmull_rom(*self.along, u.reshape(-1)).reshape(u.shape)
        return out

    def evaluate_at(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Pointwise γ: s and t broadcast together."""
        ss, tt = np.broadcast_arrays(as_param(s, "twist: s"), as_param(t, "twist: t"))
        s_u, s_i = np.unique(ss.reshape(-1), return_inverse=True)
        t_u, t_i = np.unique(tt.reshape(-1), return_inverse=True)
        grid = self.evaluate(s_u, t_u)
        return np.asarray(grid[t_i, s_i].reshape(ss.shape), dtype=np.float64)


ZERO_TWIST: Final = TwistField(np.zeros(0))
