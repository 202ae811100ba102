"""The wave layer (paper §5.2): relative angle offsets from a wave stroke."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Final, Literal

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..dloa.polar import PolarLines
from ..errors import ShotError
from ..strokes.record import StrokeRecord
from ..strokes.stroke import PARAMETERISATIONS, Parameterisation, Stroke
from .common import PRIMARY, FieldReader, StrokeAdder, _check_extent, _check_name, _finite

Wrap = Literal["repeat", "mirror"]
WRAPS: Final[tuple[Wrap, ...]] = ("repeat", "mirror")
ERR_WIDTH = "width must be in (0, 1]"
ERR_WRAP = "wrap must be 'repeat' or 'mirror'"
ERR_NO_REF = "wave stroke has coincident end points (no reference axis c(1) - c(0))"
#: Passes of the window through the wave per shot, and its width, when not given.
DEFAULT_CYCLES: Final = 1.0
DEFAULT_WIDTH: Final = 0.5


_NUMBERS: Final = ("cycles", "width", "phase")


# -- waves (§5.2) -----------------------------------------------------------------------
@dataclass(frozen=True)
class WaveLayer:
    """A periodic wave added to the angles of a body line (relative layer).

    Parameters
    ----------
    stroke : Stroke
        The wave curve c(u).
    cycles : float
        Passes of the window through the wave per shot (the period in t is 1 / cycles).
    width : float
        Window width b_w in the wave's parameter space, in (0, 1].
    phase : float
        Window start at t = 0, in wave parameter units.
    wrap : {"repeat", "mirror"}
        How w_π leaves [0, 1] (module docstring).
    parameterisation : str
        Parameterisation of c(u); arc length by default (the wave's shape, not
        its drawing speed, matters).
    """

    stroke: Stroke
    cycles: float = DEFAULT_CYCLES
    width: float = DEFAULT_WIDTH
    phase: float = 0.0
    wrap: Wrap = "repeat"
    body_line: str = PRIMARY
    name: str | None = None
    parameterisation: Parameterisation = "arc_length"
    kind: ClassVar[str] = "wave"
    fields: ClassVar[frozenset[str]] = frozenset(
        {"type", "body_line", "stroke", "cycles", "width", "phase", "wrap"}
    )
    defaults: ClassVar[Mapping[str, float | str]] = MappingProxyType(
        {"cycles": DEFAULT_CYCLES, "width": DEFAULT_WIDTH, "phase": 0.0, "wrap": "repeat"}
    )

    def __post_init__(self) -> None:
        _check_name(self.body_line, "wave layer")
        _check_extent(self.stroke, "wave layer")
        for attr in ("cycles", "width", "phase"):
            object.__setattr__(self, attr, _finite(getattr(self, attr), f"wave layer: {attr}"))
        if not 0.0 < self.width <= 1.0:
            raise ShotError(f"wave layer: {ERR_WIDTH}, got {self.width}")
        if self.wrap not in WRAPS:
            raise ShotError(f"wave layer: {ERR_WRAP}, got {self.wrap!r}")
        if self.parameterisation not in PARAMETERISATIONS:
            raise ShotError(f"wave layer: unknown parameterisation {self.parameterisation!r}")
        if not np.any(self.stroke.points[-1] != self.stroke.points[0]):
            raise ShotError(f"wave layer {self.name!r}: {ERR_NO_REF}")
        self.stroke.parameters(self.parameterisation)  # fails early for "time" without times

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str, body_line: str, r: FieldReader) -> WaveLayer:
        """The layer of a shot-file ``wave`` object; its ``stroke`` has role ``wave``."""
        if "stroke" not in d:
            raise r.fail(f"{where}.stroke", "is required")
        rec = r.ref(d["stroke"], f"{where}.stroke", "wave")
        num = {k: r.number(d.get(k, cls.defaults[k]), f"{where}.{k}") for k in _NUMBERS}
        wrap = r.string(d.get("wrap", cls.defaults["wrap"]), f"{where}.wrap")
        if wrap not in WRAPS:
            raise r.fail(f"{where}.wrap", f"must be one of {WRAPS}, got {wrap!r:.40}")
        return r.build(
            where,
            lambda: cls(
                rec.stroke,
                num["cycles"],
                num["width"],
                num["phase"],
                wrap,
                body_line,
                rec.name,
                rec.parameterisation,
            ),
        )

    def to_json(self, add: StrokeAdder) -> dict[str, Any]:
        """The shot-file object: the wave stroke and the window parameters."""
        rec = StrokeRecord(self.stroke, "wave", None, self.name, self.parameterisation)
        return {
            "type": self.kind,
            "body_line": self.body_line,
            "stroke": add(rec),
            "cycles": self.cycles,
            "width": self.width,
            "phase": self.phase,
            "wrap": self.wrap,
        }

    def profile(self) -> tuple[FloatArray, FloatArray]:
        """Δθ(u): segment mid-parameters (K,) and their angles to x_ref (K,), unwrapped.

        Examples
        --------
        >>> u, a = WaveLayer(Stroke([[0, 0], [1, 1], [2, 0]])).profile()
        >>> u.tolist(), np.round(np.degrees(a), 6).tolist()
        ([0.25, 0.75], [45.0, -45.0])
        """
        curve = self.stroke.curve(self.parameterisation)
        pts = curve.points
        ref = pts[-1] - pts[0]
        d = np.diff(pts, axis=0)
        cross = ref[0] * d[:, 1] - ref[1] * d[:, 0]
        dot = ref[0] * d[:, 0] + ref[1] * d[:, 1]
        angle = np.unwrap(np.arctan2(cross, dot))
        du = np.diff(curve.u)
        keep = du > 0  # a time parameterisation can give zero-width segments
        mid = 0.5 * (curve.u[:-1] + curve.u[1:])
        return np.asarray(mid[keep]), np.asarray(angle[keep])

    def warp(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """w_π(s, t) in [0, 1] (module docstring); s and t broadcast together."""
        ss = np.asarray(s, dtype=np.float64)
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        period = 1.0 if self.wrap == "repeat" else 2.0
        x = self.phase + self.width * ss - period * self.cycles * tt
        if self.wrap == "repeat":
            return np.asarray(np.mod(x, 1.0), dtype=np.float64)
        y = np.mod(x, 2.0)
        return np.asarray(np.where(y <= 1.0, y, 2.0 - y), dtype=np.float64)

    def offsets(self, s: ArrayLike, t: ArrayLike) -> FloatArray:
        """Δθ(s, t) for s broadcast against t (e.g. s (n,), t (F, 1) -> (F, n))."""
        u_mid, angle = self.profile()
        u = self.warp(s, t)
        if self.wrap == "repeat" and u_mid.size > 1:
            return np.asarray(np.interp(u, u_mid, angle, period=1.0), dtype=np.float64)
        return np.asarray(np.interp(u, u_mid, angle), dtype=np.float64)

    def apply(self, polar: PolarLines, t: FloatArray) -> PolarLines:
        """Add Δθ at the segment mid-points of ``polar`` (basis weight b_wave = 1)."""
        n = polar.n_segments
        s_mid = (np.arange(n) + 0.5) / n
        d = self.offsets(s_mid[None, :], t[:, None])
        return PolarLines(theta=polar.theta + d, lengths=polar.lengths, root=polar.root)
