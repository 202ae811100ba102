"""What a space-time curve asks for (paper §4.2), and the single DLOA entry point.

:func:`classify` looks at a stroke and decides:

- ``roll`` — it has a *significant* self-intersection loop: the loop's arc is
  at least ``min_arc`` of the stroke and it encloses an area of at least
  ``min_roundness`` × (loop arc length)² (a circle has 1/(4π) ≈ 0.08; the
  thin crossings a hand makes when it retraces a cusp have ~0). Every loop
  rolls, and a stroke mixing contacts and loops (hop, roll, hop) is cut at its
  contacts and composed in order (:func:`pieces`, :class:`ComposedDloa`);
- ``bounce`` — otherwise, it has singular points
  (:func:`~.singular_points.detect_singular_points`);
- ``path`` — otherwise.

``keys`` (a static key line: the stroke itself) is only chosen by override.
A ``mode`` other than ``"auto"`` always wins; the evidence is still reported.

:func:`synthesise` classifies and builds the DLOA of that kind through
:data:`MODE_SPECS`, the one table of modes: mode -> synthesiser, plus the
names the UI shows. Every list of modes (the CLI, the converter, the shot
model and file reader, the Blender enum) is read from it.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from itertools import pairwise
from types import MappingProxyType
from typing import Any, Final, Literal

import numpy as np
from numpy.typing import NDArray

from .._typing import FloatArray
from ..errors import DloaError
from ..strokes.stroke import PARAMETERISATIONS, Parameterisation, Stroke
from .bounce import DEFAULT_GROUND_WINDOW, KEY_POINTS, bouncing
from .intersections import Intersection, stroke_self_intersections
from .keyframed import KeyframedDloa
from .path import PathFollowingDloa, resolve_b
from .polar import resample_line
from .roll import rolling
from .singular_points import (
    SingularParams,
    SingularPoint,
    clock,
    detect_singular_points,
    has_clock,
)
from .surface import Dloa, GridDloa

AUTO: Final = "auto"
"""The mode in which the classifier picks the kind."""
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

    kind: str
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
    mode: str = AUTO,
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
    kind: str
    if mode != AUTO:
        kind = mode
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


@dataclass(frozen=True)
class Piece:
    """A stretch [u_start, u_end] of the stroke (arc fractions) and the DLOA kind it gets.

    ``bounce``: hops, with the interior ``contacts``; ``roll``: the loops from
    ``u_roll[0]`` (first loop's start) to ``u_roll[1]`` (last loop's end).
    """

    kind: Literal["bounce", "roll"]
    u_start: float
    u_end: float
    contacts: tuple[float, ...] = ()
    u_roll: tuple[float, float] = (0.0, 0.0)


def pieces(c: Classification) -> tuple[Piece, ...]:
    """The stroke cut at its contacts, in order: loops roll, runs of plain hops bounce.

    Between two contacts (or a contact and an end) a stretch holding loops is
    one roll over all of them; consecutive stretches without a loop are one
    bounce. A contact inside a loop is not a cut (the loop's own crossing).

    Examples
    --------
    >>> th = np.linspace(0, 6 * np.pi, 600)
    >>> c = classify(Stroke(np.stack([th - np.sin(th), 1 - np.cos(th)], -1), times=th))
    >>> [(p.kind, len(p.contacts)) for p in pieces(c)]
    [('bounce', 2)]
    """
    loops = sorted(c.loops, key=lambda lp: lp.u_a)
    cuts = [p.u for p in c.singular_points if not any(lp.u_a < p.u < lp.u_b for lp in loops)]
    edges = [0.0, *sorted(cuts), 1.0]
    out: list[Piece] = []
    for lo, hi in pairwise(edges):
        inside = [lp for lp in loops if lo <= lp.u_a and lp.u_b <= hi]
        if inside:
            # A loop may close on the stroke's first or last segment: keep the order strict.
            u1 = max(inside[0].u_a, lo + ROLL_EPS)
            u2 = min(max(lp.u_b for lp in inside), hi - ROLL_EPS)
            out.append(Piece("roll", lo, hi, (), (u1, u2)))
        elif out and out[-1].kind == "bounce":
            prev = out[-1]
            out[-1] = Piece("bounce", prev.u_start, hi, (*prev.contacts, lo))
        else:
            out.append(Piece("bounce", lo, hi))
    return tuple(out)


def roll_parameters(c: Classification) -> tuple[float, float, float, float]:
    """(u0, u1, u2, u3) of the first roll: the contacts around its loops, or the stroke's ends.

    u1 is the start of the first loop of that stretch and u2 the end of its last
    one, so every loop between the two contacts rolls.
    """
    if not c.loops:
        raise DloaError("rolling needs a self-intersection loop; none was found")
    first = next(p for p in pieces(c) if p.kind == "roll")
    return (first.u_start, first.u_roll[0], first.u_roll[1], first.u_end)


class ComposedDloa(GridDloa):
    """DLOAs one after another in time, each on its own stretch of the stroke.

    Part k runs over [t_k, t_{k+1}] (its local time 0..1); between two parts
    that meet at a contact, a ground phase interpolates the landing line of the
    first into the takeoff line of the next (eq. 3; both have s = 0 on the
    contact, so the foot stays there).
    """

    def __init__(self, parts: Sequence[Dloa], bounds: FloatArray, n_points: int = 129) -> None:
        self.parts = tuple(parts)
        self.bounds = np.asarray(bounds, dtype=np.float64)
        if self.bounds.size != len(self.parts) + 1 or np.any(np.diff(self.bounds) <= 0):
            raise DloaError(f"composed DLOA: need increasing bounds, got {self.bounds.tolist()}")
        self.s_grid = np.linspace(0.0, 1.0, n_points)

    def lines(self, t: FloatArray) -> FloatArray:
        tt = np.clip(np.asarray(t, dtype=np.float64), self.bounds[0], self.bounds[-1])
        k = np.clip(np.searchsorted(self.bounds, tt, side="right") - 1, 0, len(self.parts) - 1)
        out = np.empty((tt.size, self.s_grid.size, 2))
        for i, part in enumerate(self.parts):
            sel = np.flatnonzero(k == i)
            if sel.size:
                a, b = self.bounds[i], self.bounds[i + 1]
                out[sel] = part.evaluate(self.s_grid, (tt[sel] - a) / (b - a))
        return out


def _ground_phase(before: Dloa, after: Dloa) -> KeyframedDloa:
    """Landing line of ``before`` (its t = 1) into the takeoff line of ``after`` (t = 0)."""
    s = np.linspace(0.0, 1.0, KEY_POINTS)
    return KeyframedDloa([0.0, 1.0], [before.evaluate(s, [1.0])[0], after.evaluate(s, [0.0])[0]])


def composed(
    stroke: Stroke,
    parts: Sequence[Piece],
    *,
    b: float,
    parameterisation: Parameterisation,
) -> Dloa:
    """One DLOA per piece, composed along the stroke (a single piece is returned as is)."""
    dloas: list[Dloa] = []
    for piece in parts:
        if piece.kind == "roll":
            u = (piece.u_start, piece.u_roll[0], piece.u_roll[1], piece.u_end)
            dloas.append(rolling(stroke, u, b=b, parameterisation=parameterisation))
        else:
            span = (piece.u_start, piece.u_end)
            dloas.append(
                bouncing(stroke, piece.contacts, b=b, parameterisation=parameterisation, span=span)
            )
    if len(dloas) == 1:
        return dloas[0]
    # Each junction is a contact: the ground phase lasts while the pen is within
    # DEFAULT_GROUND_WINDOW of it, as at the contacts inside a bounce.
    junction = np.array([p.u_end for p in parts[:-1]])
    widths = np.array([p.u_end - p.u_start for p in parts])
    delta = np.minimum(DEFAULT_GROUND_WINDOW, 0.25 * np.minimum(widths[:-1], widths[1:]))
    marks = np.concatenate(
        [[0.0], np.stack([junction - delta, junction + delta], -1).ravel(), [1.0]]
    )
    times = clock(stroke, marks)
    if not (has_clock(stroke) and np.all(np.diff(times) > 1e-6)):
        times = clock(stroke, marks, use_times=False)
    seq: list[Dloa] = []
    for i, d in enumerate(dloas):
        if i:
            seq.append(_ground_phase(dloas[i - 1], d))
        seq.append(d)
    return ComposedDloa(seq, times)


def synthesise(
    stroke: Stroke,
    *,
    body_length: float | None = None,
    b: float | None = None,
    mode: str = AUTO,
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
    mode : str
        One of :data:`MODES`.
    parameterisation : {"uniform", "time", "arc_length"}
        How every kind reads its lines from the stroke: the path window, the
        bounce key lines at the contacts, the loop of a roll.

    Raises
    ------
    DloaError
        Bad b/body length, unknown mode, ``roll`` forced on a stroke with
        no loop, or a coordinate beyond :data:`MAX_COORDINATE`.

    Notes
    -----
    The last :data:`SYNTHESIS_CACHE_SIZE` results are kept, by the stroke's
    content and the options: re-solving a shot after an edit that left its
    space-time curve as it was (a new key line) does not classify it again.
    The DLOA and classification returned are shared then; both are read-only.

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
    key = _synthesis_key(stroke, bb, mode, parameterisation)
    with _SYNTHESIS_LOCK:
        hit = _SYNTHESISED.get(key)
        if hit is not None:
            _SYNTHESISED.move_to_end(key)
            return hit
    c = classify(stroke, mode=mode)
    synthesiser = MODE_SPECS[c.kind].synthesise
    assert synthesiser is not None  # classify returns a kind, never "auto"
    out = synthesiser(stroke, c, bb, parameterisation), c
    with _SYNTHESIS_LOCK:
        _SYNTHESISED[key] = out
        if len(_SYNTHESISED) > SYNTHESIS_CACHE_SIZE:
            _SYNTHESISED.popitem(last=False)
    return out


#: How many recent (stroke, options) results :func:`synthesise` keeps: a sketching
#: session re-solves its shot after every edit, mostly with the same curve.
SYNTHESIS_CACHE_SIZE = 8
_SYNTHESISED: OrderedDict[tuple[Any, ...], tuple[Dloa, Classification]] = OrderedDict()
# A library caller may solve from several threads: the cache's reads and writes are atomic.
_SYNTHESIS_LOCK = threading.Lock()


def _synthesis_key(
    stroke: Stroke, b: float, mode: str, parameterisation: Parameterisation
) -> tuple[Any, ...]:
    """Everything :func:`synthesise` reads, by value: equal keys give equal results.

    The stroke's arrays are compared as bytes (not by identity: each solve reads
    the strokes afresh). Not its label: that only names the stroke in the errors
    a synthesis raises, and a raising synthesis is not kept.
    """

    def raw(a: NDArray[Any] | None) -> tuple[Any, ...] | None:
        return None if a is None else (a.dtype.str, a.shape, a.tobytes())

    return (
        raw(stroke.points),
        raw(stroke.times),
        raw(stroke.pressure),
        raw(stroke.dwell),
        raw(stroke.multiplicity),
        float(b),
        mode,
        parameterisation,
    )


def clear_synthesis_cache() -> None:
    """Forget every cached :func:`synthesise` result (tests; nothing else needs it)."""
    with _SYNTHESIS_LOCK:
        _SYNTHESISED.clear()


# -- the modes -----------------------------------------------------------------------------
Synthesiser = Callable[[Stroke, Classification, float, Parameterisation], Dloa]
"""Builds the DLOA of one kind: (stroke, classification, window width b, parameterisation)."""


def _path(stroke: Stroke, c: Classification, b: float, param: Parameterisation) -> Dloa:
    return PathFollowingDloa(stroke.curve(param), b)


def _bounce(stroke: Stroke, c: Classification, b: float, param: Parameterisation) -> Dloa:
    return bouncing(stroke, [p.u for p in c.singular_points], b=b, parameterisation=param)


def _roll(stroke: Stroke, c: Classification, b: float, param: Parameterisation) -> Dloa:
    if not c.loops:
        raise DloaError(f"{stroke.label}: rolling needs a self-intersection loop; none found")
    return composed(stroke, pieces(c), b=b, parameterisation=param)


def _static_key(stroke: Stroke, c: Classification, b: float, param: Parameterisation) -> Dloa:
    return KeyframedDloa([0.0], [resample_line(stroke.points, STATIC_KEY_POINTS)])


@dataclass(frozen=True)
class ModeSpec:
    """One mode: how its DLOA is built and how the UI names it.

    ``synthesise`` is None for ``auto`` (the classifier picks a kind).
    ``from_stc`` is False for ``keys``: over a shot, that mode keyframes the key
    lines and ignores the space-time curve (a shot's STC base takes the others).
    """

    name: str
    label: str
    description: str
    synthesise: Synthesiser | None
    from_stc: bool = True


MODE_SPECS: Final = MappingProxyType(
    {
        m.name: m
        for m in (
            ModeSpec(AUTO, "Auto", "Classify the space-time curve by its shape", None),
            ModeSpec("path", "Path", "The line of action follows the drawn path", _path),
            ModeSpec("bounce", "Bounce", "Bounce between the contacts of the curve", _bounce),
            ModeSpec("roll", "Roll", "Roll along the loops of the curve", _roll),
            ModeSpec("keys", "Keys", "Interpolate the key lines only", _static_key, False),
        )
    }
)
"""Every mode by name, in the order the CLI and the UI list them."""

MODES: Final[tuple[str, ...]] = tuple(MODE_SPECS)
STC_MODES: Final[tuple[str, ...]] = tuple(m.name for m in MODE_SPECS.values() if m.from_stc)
"""Modes a shot's space-time-curve base takes (``keys`` turns it into key lines)."""
