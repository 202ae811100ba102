"""What a space-time curve asks for (paper §4.2), and the single DLOA entry point.

:func:`classify` looks at a stroke and decides:

- ``roll`` — it has a *significant* self-intersection loop: the loop's arc is
  at least ``min_arc`` of the stroke and it encloses an area of at least
  ``min_roundness`` × (loop arc length)² (a circle has 1/(4π) ≈ 0.08; the
  thin crossings a hand makes when it retraces a cusp have ~0);
- ``bounce`` — otherwise, it has singular points
  (:func:`~.singular_points.detect_singular_points`);
- ``path`` — otherwise.

``keys`` (a static key line: the stroke itself) is only chosen by override.
A ``mode`` other than ``"auto"`` always wins; the evidence is still reported.

:func:`synthesise` classifies and builds the DLOA of that kind.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from types import MappingProxyType
from typing import Any, Literal, get_args

import numpy as np

from ..errors import DloaError
from ..strokes.stroke import PARAMETERISATIONS, Parameterisation, Stroke
from .bounce import bouncing
from .intersections import Intersection, stroke_self_intersections
from .keyframed import KeyframedDloa
from .path import PathFollowingDloa, resolve_b
from .polar import resample_line
from .roll import rolling
from .singular_points import SingularParams, SingularPoint, detect_singular_points
from .surface import Dloa

Kind = Literal["path", "bounce", "roll", "keys"]
Mode = Literal["auto", "path", "bounce", "roll", "keys"]
MODES: tuple[str, ...] = get_args(Mode)
MAX_LISTED_INTERSECTIONS = 100
STATIC_KEY_POINTS = 65
ROLL_EPS = 1e-3
#: Largest coordinate magnitude :func:`classify` accepts: the self-intersection search
#: and the singular-point tests square distances, which overflow for huge drawings.
MAX_COORDINATE = 1e12


@dataclass(frozen=True)
class LoopParams:
    """Thresholds for a loop to count as a roll; lengths are fractions of the stroke."""

    min_arc: float = 0.1
    min_roundness: float = 0.01
    merge: float = 0.02

    def to_dict(self) -> dict[str, float]:
        return {k: float(v) for k, v in asdict(self).items()}


@dataclass(frozen=True)
class Loop:
    """A significant loop between arc fractions ``u_a < u_b`` closing at ``point``."""

    u_a: float
    u_b: float
    point: tuple[float, float]
    arc: float
    roundness: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "u": [self.u_a, self.u_b],
            "point": [self.point[0], self.point[1]],
            "arc": self.arc,
            "roundness": self.roundness,
        }


@dataclass(frozen=True)
class Classification:
    """The kind chosen for a stroke and the evidence behind it."""

    kind: Kind
    mode: str
    reason: str
    singular_points: tuple[SingularPoint, ...]
    intersections: tuple[Intersection, ...]
    loops: tuple[Loop, ...]
    thresholds: MappingProxyType[str, float] = field(default_factory=lambda: MappingProxyType({}))

    def to_dict(self) -> dict[str, Any]:
        """Plain JSON-serialisable data (intersections listed up to 100, with the count)."""
        return {
            "kind": self.kind,
            "mode": self.mode,
            "reason": self.reason,
            "singular_points": [p.to_dict() for p in self.singular_points],
            "intersections": {
                "count": len(self.intersections),
                "listed": [x.to_dict() for x in self.intersections[:MAX_LISTED_INTERSECTIONS]],
            },
            "loops": [lp.to_dict() for lp in self.loops],
            "thresholds": dict(self.thresholds),
        }


def find_loops(
    stroke: Stroke, intersections: tuple[Intersection, ...], params: LoopParams | None = None
) -> tuple[Loop, ...]:
    """The significant loops among a stroke's self-intersections (see the module docstring).

    ``intersections`` must use arc-length parameters. Loops closer than
    ``merge`` in both ends are one loop (jitter makes a crossing several).
    """
    prm = params or LoopParams()
    if not intersections:
        return ()
    p = stroke.points
    length = stroke.length
    i = np.array([x.i for x in intersections])
    j = np.array([x.j for x in intersections])
    ua = np.array([x.u_a for x in intersections])
    ub = np.array([x.u_b for x in intersections])
    pt = np.array([x.point for x in intersections])
    arc = ub - ua
    keep = arc >= prm.min_arc
    if not np.any(keep):
        return ()
    i, j, ua, ub, pt, arc = i[keep], j[keep], ua[keep], ub[keep], pt[keep], arc[keep]
    # Shoelace area of X, p[i+1], ..., p[j], X with prefix sums of cross products.
    cr = p[:-1, 0] * p[1:, 1] - p[:-1, 1] * p[1:, 0]
    pre = np.concatenate([[0.0], np.cumsum(cr)])
    inner = pre[j] - pre[i + 1]
    close_a = pt[:, 0] * p[i + 1, 1] - pt[:, 1] * p[i + 1, 0]
    close_b = p[j, 0] * pt[:, 1] - p[j, 1] * pt[:, 0]
    area = 0.5 * np.abs(inner + close_a + close_b)
    roundness = area / (arc * length) ** 2
    good = np.flatnonzero(roundness >= prm.min_roundness)
    loops: list[Loop] = []
    for k in good[np.argsort(ua[good], kind="stable")]:
        if any(abs(ua[k] - lp.u_a) < prm.merge and abs(ub[k] - lp.u_b) < prm.merge for lp in loops):
            continue
        loops.append(
            Loop(
                u_a=float(ua[k]),
                u_b=float(ub[k]),
                point=(float(pt[k, 0]), float(pt[k, 1])),
                arc=float(arc[k]),
                roundness=float(roundness[k]),
            )
        )
    return tuple(loops)


def _check_mode(mode: str, label: str) -> None:
    if mode not in MODES:
        raise DloaError(f"{label}: unknown mode {mode!r}; expected one of {', '.join(MODES)}")


def _check_magnitude(stroke: Stroke) -> None:
    big = np.flatnonzero(np.any(np.abs(stroke.points) > MAX_COORDINATE, axis=1))
    if big.size:
        i = int(big[0])
        raise DloaError(
            f"{stroke.label}: point {i}: coordinate beyond {MAX_COORDINATE:g} "
            f"{stroke.points[i].tolist()} (rescale the drawing)"
        )


def classify(
    stroke: Stroke,
    *,
    mode: str = "auto",
    singular: SingularParams | None = None,
    loops: LoopParams | None = None,
) -> Classification:
    """Classify a stroke as path, bounce or roll (or take ``mode`` as given).

    Examples
    --------
    >>> th = np.linspace(0, 6 * np.pi, 600)
    >>> c = classify(Stroke(np.stack([th - np.sin(th), 1 - np.cos(th)], -1), times=th))
    >>> c.kind, len(c.singular_points)
    ('bounce', 2)
    >>> classify(Stroke([[0, 0], [1, 0.2], [2, 0]]), mode="roll").kind
    'roll'
    """
    _check_mode(mode, stroke.label)
    _check_magnitude(stroke)
    sp_params = singular or SingularParams()
    lp_params = loops or LoopParams()
    sps = detect_singular_points(stroke, sp_params)
    xs = stroke_self_intersections(stroke, "arc_length")
    lps = find_loops(stroke, xs, lp_params)
    thresholds = {f"singular.{k}": v for k, v in sp_params.to_dict().items()}
    thresholds.update({f"loop.{k}": v for k, v in lp_params.to_dict().items()})
    kind: Kind
    if mode != "auto":
        kind = mode  # type: ignore[assignment]  # checked by _check_mode
        reason = f"mode override {mode!r}"
    elif lps:
        kind, reason = "roll", f"{len(lps)} significant self-intersection loop(s)"
    elif sps:
        kind, reason = "bounce", f"{len(sps)} singular point(s), no significant loop"
    else:
        kind, reason = "path", "no singular point and no significant loop"
    return Classification(
        kind=kind,
        mode=mode,
        reason=reason,
        singular_points=sps,
        intersections=xs,
        loops=lps,
        thresholds=MappingProxyType(thresholds),
    )


def roll_parameters(c: Classification) -> tuple[float, float, float, float]:
    """(u0, u1, u2, u3) for the first loop: the contacts around it, or the stroke's ends."""
    if not c.loops:
        raise DloaError("rolling needs a self-intersection loop; none was found")
    lp = c.loops[0]
    before = [p.u for p in c.singular_points if p.u < lp.u_a]
    after = [p.u for p in c.singular_points if p.u > lp.u_b]
    u0, u3 = max(before, default=0.0), min(after, default=1.0)
    # A loop may close on the stroke's first or last segment: keep the order strict.
    u1 = max(lp.u_a, u0 + ROLL_EPS)
    u2 = min(lp.u_b, u3 - ROLL_EPS)
    return (u0, u1, u2, u3)


def synthesise(
    stroke: Stroke,
    *,
    body_length: float | None = None,
    b: float | None = None,
    mode: str = "auto",
    parameterisation: Parameterisation = "uniform",
) -> tuple[Dloa, Classification]:
    """Classify a stroke and build its DLOA; the one entry point other code calls.

    Parameters
    ----------
    stroke : Stroke
    body_length : float, optional
        Projected rest length of the body line in drawing units (eq. 6).
    b : float, optional
        Window width as a fraction of the stroke instead of ``body_length``
        (not both; neither: :data:`~.path_following.DEFAULT_B`).
    mode : {"auto", "path", "bounce", "roll", "keys"}
    parameterisation : {"uniform", "time", "arc_length"}
        How every kind reads its lines from the stroke: the path window, the
        bounce key lines at the contacts, the loop of a roll.

    Raises
    ------
    DloaError
        Bad b/body length, unknown mode, ``roll`` forced on a stroke with
        no loop, or a coordinate beyond :data:`MAX_COORDINATE`.

    Examples
    --------
    >>> d, c = synthesise(Stroke([[0, 0], [1, 0.5], [2, 0], [3, 0.5]]), b=0.5)
    >>> c.kind, d.evaluate_at(0.0, 0.0).tolist()
    ('path', [0.0, 0.0])
    """
    _check_mode(mode, stroke.label)
    if parameterisation not in PARAMETERISATIONS:
        raise DloaError(f"{stroke.label}: unknown parameterisation {parameterisation!r}")
    bb = resolve_b(stroke, b, body_length)
    c = classify(stroke, mode=mode)
    dloa: Dloa
    if c.kind == "path":
        dloa = PathFollowingDloa(stroke.curve(parameterisation), bb)
    elif c.kind == "bounce":
        dloa = bouncing(
            stroke, [p.u for p in c.singular_points], b=bb, parameterisation=parameterisation
        )
    elif c.kind == "roll":
        if not c.loops:
            raise DloaError(f"{stroke.label}: rolling needs a self-intersection loop; none found")
        dloa = rolling(stroke, roll_parameters(c), b=bb, parameterisation=parameterisation)
    else:
        dloa = KeyframedDloa([0.0], [resample_line(stroke.points, STATIC_KEY_POINTS)])
    return dloa, c
