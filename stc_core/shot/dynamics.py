"""The dynamics layer: follow-through, the line of action as a damped elastic band.

The DLOA is geometric: when the line below turns sharply the body follows
exactly and stops dead. After the authors' follow-up (Guay, Ronfard, Gleicher,
Cani, *Adding dynamics to sketch-based character animations*, SBIM 2015), this
layer lets the shape lag, overshoot and settle while still meeting every key.

Model
-----
The line is the shot's chain of ``n_segments`` segments along s. The absolute
angle θ_j of segment j follows the angle r_j(τ) of the line below (its rest /
target shape) through a damped spring, in animation time τ (seconds)::

    θ_j'' + 2 ζ ω_j θ_j' + ω_j² θ_j = ω_j² r_j(τ),    ω_j = 2π · frequency · falloff^(-s_j)

with s_j the segment's distance along the line from its *anchor*: ``falloff`` 1
is uniform, > 1 makes the far end looser than the anchor, as a tail is (the far
end's natural frequency is ``frequency / falloff``). The anchor (``"root"``,
s = 0, or ``"tip"``, s = 1) keeps its place on the line below; the lengths come
from the line below, so squash and stretch and the path-following travel are
unchanged; only the shape lags. A body line drawn from the tail to the head
whips its tail with ``anchor="tip"``. The simulation starts at rest on the line
below at t = 0.

Integration is exact for a target that is linear over each step (the step's
transition matrix of the linear dynamics, vectorised over segments), on a fixed
grid of :data:`STEPS_PER_SECOND` steps a second or more (never fewer than
:data:`STEPS_PER_PERIOD` per period of the fastest segment): it is stable at any
stiffness and does not depend on the frame rate. Between steps the angles are
read by cubic Hermite interpolation of the exact values and rates, C1 in t.

Keys are met (``pin_keys``)
---------------------------
At each key time t_k of the layers below (base keys, secondary keys,
over-sketched keys), the free simulation misses the key by Δ_k = r(t_k) − θ(t_k).
The correction between neighbouring anchors is the smoothstep blend of their
Δ (in the spirit of the paper's trajectory correction, eq. 7): it equals Δ_k at
t_k, has zero slope there, and vanishes at the neighbouring keys. The ends of
the shot are anchors with Δ = 0 when they are not keys. So the line meets each
key with the free simulation's angular velocity: it swings through keys and
overshoots after the last one.

Examples
--------
>>> layer = DynamicsLayer(frequency=2.0, damping=0.3, falloff=4.0)
>>> np.round(layer.segment_frequencies(2), 6).tolist()  # Hz at s = 0.25 and 0.75
[1.414214, 0.707107]
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Final

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..dloa.polar import PolarLines
from ..errors import ShotError
from .common import PRIMARY, FieldReader, StrokeAdder, _check_name, _finite

__all__ = [
    "DEFAULT_DAMPING",
    "DEFAULT_FALLOFF",
    "DEFAULT_FREQUENCY",
    "DynamicsLayer",
    "FollowThrough",
    "oscillator_step",
    "simulate_angles",
]

DEFAULT_FREQUENCY: Final = 2.0
DEFAULT_DAMPING: Final = 0.3
DEFAULT_FALLOFF: Final = 1.0
#: Simulation steps per second of animation, at least: the line below is sampled there and
#: followed as piecewise linear between samples (an error of h² r''/8 on a smooth line).
STEPS_PER_SECOND: Final = 60
#: Steps per period of the fastest segment, at least (capped by :data:`MAX_STEPS_PER_SECOND`).
STEPS_PER_PERIOD: Final = 24
#: The step is exact for any stiffness; beyond this rate only the target's sampling would gain.
MAX_STEPS_PER_SECOND: Final = 2400
#: Largest natural frequency of a file's layer (Hz); ``math.inf`` (API only) turns it off.
MAX_FREQUENCY: Final = 1e6
#: Largest damping ratio and falloff accepted (beyond, the layer is the line below or frozen).
MAX_DAMPING: Final = 1e3
MAX_FALLOFF: Final = 1e3

ERR_FREQUENCY = "frequency must be a positive number of Hz"
ERR_DAMPING = "damping must be a ratio ≥ 0"
ERR_FALLOFF = "falloff must be a positive ratio (1 = uniform)"
ERR_PIN = "pin_keys must be true or false"
ERR_ANCHOR = "anchor must be 'root' or 'tip'"
#: Which end of the line keeps its place on the line below.
ANCHORS: Final = ("root", "tip")
ERR_DURATION = "needs the shot's duration in seconds (a frame range and fps)"

_NUMBERS: Final = ("frequency", "damping", "falloff")

#: The stack below the layer: times t (F,) -> its polar lines.
Below = Callable[[FloatArray], PolarLines]


@dataclass(frozen=True)
class DynamicsLayer:
    """Follow-through of a body line: its segment angles on damped springs (module docstring).

    Parameters
    ----------
    body_line : str
        The body line it acts on.
    frequency : float
        Natural frequency of the root segment, Hz (``math.inf``: no dynamics).
    damping : float
        Damping ratio ζ (1 is critical: no overshoot from rest).
    falloff : float
        Root-to-tip ratio of natural frequencies (1 uniform, > 1 looser tip).
    pin_keys : bool
        Meet every key of the layers below exactly (module docstring).
    anchor : {"root", "tip"}
        The end (s = 0 or s = 1) that stays on the line below; the falloff runs from it.
    """

    body_line: str = PRIMARY
    frequency: float = DEFAULT_FREQUENCY
    damping: float = DEFAULT_DAMPING
    falloff: float = DEFAULT_FALLOFF
    pin_keys: bool = True
    anchor: str = "root"
    kind: ClassVar[str] = "dynamics"
    fields: ClassVar[frozenset[str]] = frozenset(
        {"type", "body_line", "frequency", "damping", "falloff", "pin_keys", "anchor"}
    )
    defaults: ClassVar[Mapping[str, float | str]] = MappingProxyType(
        {
            "frequency": DEFAULT_FREQUENCY,
            "damping": DEFAULT_DAMPING,
            "falloff": DEFAULT_FALLOFF,
            "pin_keys": True,
            "anchor": "root",
        }
    )

    def __post_init__(self) -> None:
        _check_name(self.body_line, "dynamics layer")
        f = self.frequency
        if isinstance(f, bool) or not isinstance(f, int | float | np.floating | np.integer):
            raise ShotError(f"dynamics layer: {ERR_FREQUENCY}, got {f!r:.40}")
        f = float(f)
        if not (f > 0.0 and (f <= MAX_FREQUENCY or f == math.inf)):
            raise ShotError(f"dynamics layer: {ERR_FREQUENCY} (at most {MAX_FREQUENCY:g}), got {f}")
        object.__setattr__(self, "frequency", f)
        d = _finite(self.damping, "dynamics layer: damping")
        if not 0.0 <= d <= MAX_DAMPING:
            raise ShotError(f"dynamics layer: {ERR_DAMPING} (at most {MAX_DAMPING:g}), got {d}")
        object.__setattr__(self, "damping", d)
        k = _finite(self.falloff, "dynamics layer: falloff")
        if not 0.0 < k <= MAX_FALLOFF:
            raise ShotError(f"dynamics layer: {ERR_FALLOFF} (at most {MAX_FALLOFF:g}), got {k}")
        object.__setattr__(self, "falloff", k)
        if not isinstance(self.pin_keys, bool | np.bool_):
            raise ShotError(f"dynamics layer: {ERR_PIN}, got {self.pin_keys!r:.40}")
        object.__setattr__(self, "pin_keys", bool(self.pin_keys))
        if self.anchor not in ANCHORS:
            raise ShotError(f"dynamics layer: {ERR_ANCHOR}, got {self.anchor!r:.40}")

    @classmethod
    def from_json(
        cls, d: dict[str, Any], where: str, body_line: str, r: FieldReader
    ) -> DynamicsLayer:
        """The layer of a shot-file ``dynamics`` object (it has no stroke)."""
        num = {k: r.number(d.get(k, cls.defaults[k]), f"{where}.{k}") for k in _NUMBERS}
        pin = d.get("pin_keys", True)
        if not isinstance(pin, bool):
            raise r.fail(f"{where}.pin_keys", f"must be true or false, got {pin!r:.40}")
        anchor = r.string(d.get("anchor", "root"), f"{where}.anchor")
        if anchor not in ANCHORS:
            raise r.fail(f"{where}.anchor", f"must be one of {ANCHORS}, got {anchor!r:.40}")
        # Each number checked alone first, so that a range error names its field.
        r.build(f"{where}.frequency", lambda: cls(body_line, frequency=num["frequency"]))
        r.build(f"{where}.damping", lambda: cls(body_line, damping=num["damping"]))
        r.build(f"{where}.falloff", lambda: cls(body_line, falloff=num["falloff"]))
        return r.build(
            where,
            lambda: cls(body_line, num["frequency"], num["damping"], num["falloff"], pin, anchor),
        )

    def to_json(self, add: StrokeAdder) -> dict[str, Any]:
        """The shot-file object: the spring's parameters."""
        if not math.isfinite(self.frequency):
            raise ShotError(
                f"dynamics layer {self.body_line!r}: an infinite frequency (no dynamics) "
                "cannot be written to a shot file; leave the layer out"
            )
        return {
            "type": self.kind,
            "body_line": self.body_line,
            "frequency": self.frequency,
            "damping": self.damping,
            "falloff": self.falloff,
            "pin_keys": self.pin_keys,
            "anchor": self.anchor,
        }

    @property
    def is_rigid(self) -> bool:
        """Whether the layer is off (infinite frequency): the line below as it is."""
        return self.frequency == math.inf

    def segment_frequencies(self, n_segments: int) -> FloatArray:
        """Natural frequency (Hz) of each of ``n_segments`` segments, root to tip."""
        s_mid = (np.arange(n_segments) + 0.5) / n_segments
        away = s_mid if self.anchor == "root" else 1.0 - s_mid
        return np.asarray(self.frequency * self.falloff ** (-away), dtype=np.float64)

    def simulate(
        self,
        below: Below,
        n_segments: int,
        duration: float | None,
        key_times: Sequence[float] = (),
    ) -> FollowThrough:
        """Simulate the line over the shot: ``below`` is the stack under the layer.

        ``duration`` is the shot's length in seconds (t = 1); ``key_times`` the
        times in [0, 1] the line is pinned at when :attr:`pin_keys` is set.
        """
        if duration is None:
            raise ShotError(f"dynamics layer {self.body_line!r}: {ERR_DURATION}")
        T = _finite(duration, f"dynamics layer {self.body_line!r}: duration")
        if not T > 0.0:
            raise ShotError(f"dynamics layer {self.body_line!r}: duration must be > 0, got {T}")
        freq = self.segment_frequencies(n_segments)
        rate = min(
            max(STEPS_PER_SECOND, STEPS_PER_PERIOD * float(freq.max())), MAX_STEPS_PER_SECOND
        )
        n_steps = max(1, math.ceil(T * rate - 1e-9))
        t_nodes = np.linspace(0.0, 1.0, n_steps + 1)
        target = np.unwrap(below(t_nodes).theta, axis=0)
        theta, rate_s = simulate_angles(target, T / n_steps, 2.0 * np.pi * freq, self.damping)
        pins = np.unique(np.clip(np.asarray(key_times, dtype=np.float64), 0.0, 1.0))
        tip = self.anchor == "tip"
        if not self.pin_keys or pins.size == 0:
            return FollowThrough(t_nodes, target, theta, rate_s * T, anchored_tip=tip)
        follow = FollowThrough(t_nodes, target, theta, rate_s * T)
        free = follow.free_theta(pins)
        ref = follow.target_theta(pins)
        # The exact line below at the key, on the simulation's branch of the angle.
        exact = below(pins).theta
        delta = _wrap(exact - ref) + (ref - free)
        anchors, values = pins, delta
        if anchors[0] > 0.0:
            anchors = np.concatenate([[0.0], anchors])
            values = np.concatenate([np.zeros((1, n_segments)), values])
        if anchors[-1] < 1.0:
            anchors = np.concatenate([anchors, [1.0]])
            values = np.concatenate([values, np.zeros((1, n_segments))])
        return FollowThrough(t_nodes, target, theta, rate_s * T, anchors, values, tip)


def _wrap(a: FloatArray) -> FloatArray:
    return np.asarray((a + np.pi) % (2.0 * np.pi) - np.pi, dtype=np.float64)


def oscillator_step(omega: ArrayLike, damping: float, h: float) -> FloatArray:
    """Transition matrix over a step ``h`` of x'' + 2ζω x' + ω² x = 0, per ω.

    Returns ``(..., 2, 2)`` with ``[x(h), x'(h)] = M @ [x(0), x'(0)]``, exact
    for under-, critically and over-damped springs (no overflow at any stiffness).

    Examples
    --------
    >>> m = oscillator_step([2.0 * np.pi], 0.0, 0.25)[0]  # a quarter period undamped
    >>> np.round(m, 6).tolist()
    [[0.0, 0.159155], [-6.283185, 0.0]]
    """
    w = np.asarray(omega, dtype=np.float64)
    a = damping * w
    wd = w * np.sqrt(complex(1.0 - damping * damping))
    z = wd * h
    small = np.abs(z) < 1e-4
    zs = np.where(small, 0.0, z)
    ez_plus = np.exp(-a * h + 1j * zs)
    ez_minus = np.exp(-a * h - 1j * zs)
    e = np.exp(-a * h)
    # e·cos(z) and e·sin(z)/wd, by exponentials so a stiff overdamped spring never overflows.
    ec = np.where(small, e * (1.0 - z * z / 2.0 + z**4 / 24.0), 0.5 * (ez_plus + ez_minus))
    with np.errstate(divide="ignore", invalid="ignore"):
        es_big = (ez_plus - ez_minus) / (2j * np.where(small, 1.0, wd))
    es = np.where(small, e * h * (1.0 - z * z / 6.0 + z**4 / 120.0), es_big)
    out = np.empty((*w.shape, 2, 2))
    out[..., 0, 0] = (ec + a * es).real
    out[..., 0, 1] = es.real
    out[..., 1, 0] = (-(w * w) * es).real
    out[..., 1, 1] = (ec - a * es).real
    return out


def simulate_angles(
    target: FloatArray, h: float, omega: FloatArray, damping: float
) -> tuple[FloatArray, FloatArray]:
    """Angles and rates (per second) of springs following ``target`` (N + 1, n), step ``h`` s.

    Exact for a target linear over each step; starts at rest on the target.

    Examples
    --------
    A stiff spring tracks a ramp with the lag 2ζ/ω of its velocity:

    >>> ramp = np.linspace(0.0, 1.0, 101)[:, None]  # 1 rad/s over 1 s
    >>> th, _ = simulate_angles(ramp, 0.01, np.array([100.0]), 0.5)
    >>> round(float(ramp[-1, 0] - th[-1, 0]), 6)
    0.01
    """
    r = np.asarray(target, dtype=np.float64)
    m = oscillator_step(omega, damping, h)
    lag = 2.0 * damping / omega  # the steady lag behind a ramp, per unit of its rate
    v = np.diff(r, axis=0) / h  # the target's rate over each step (N, n)
    # One step is affine in the state: X_{k+1} = M X_k + u_k, with (e0, e1) = (x - r_k + lag v_k,
    # x' - v_k) advanced by M and the particular solution added back.
    c0 = lag * v - r[:-1]
    x = np.empty_like(r)
    xd = np.empty_like(r)
    x[0], xd[0] = r[0], 0.0
    x[1:] = r[1:] - lag * v + m[:, 0, 0] * c0 - m[:, 0, 1] * v
    xd[1:] = v + m[:, 1, 0] * c0 - m[:, 1, 1] * v
    # X_k = sum_i M^(k-i) Z_i, by a doubling scan over time (log2 N vectorised passes; powers
    # of a stable M only decay, so no term grows).
    p = m
    d = 1
    while d < r.shape[0]:
        a, b = x[:-d], xd[:-d]
        add_x = p[:, 0, 0] * a + p[:, 0, 1] * b
        add_xd = p[:, 1, 0] * a + p[:, 1, 1] * b
        x[d:] += add_x
        xd[d:] += add_xd
        p = p @ p
        d *= 2
    return x, xd


class FollowThrough:
    """The simulated angles of one body line over the shot, read at any t in [0, 1].

    ``theta``/``rate_t`` (N + 1, n) are the free simulation's angles and rates
    (per unit of t) at the nodes ``t_nodes``; ``target`` the line below there.
    ``anchors`` (A,) and ``corrections`` (A, n) are the pinning term (module
    docstring); None: unpinned. ``anchored_tip``: the line keeps its s = 1 end on
    the line below (else its root).
    """

    def __init__(
        self,
        t_nodes: FloatArray,
        target: FloatArray,
        theta: FloatArray,
        rate_t: FloatArray,
        anchors: FloatArray | None = None,
        corrections: FloatArray | None = None,
        anchored_tip: bool = False,
    ) -> None:
        self.t_nodes = t_nodes
        self.target = target
        self.theta = theta
        self.rate_t = rate_t
        self.anchors = anchors
        self.corrections = corrections
        self.anchored_tip = anchored_tip

    def _locate(self, t: FloatArray) -> tuple[FloatArray, FloatArray, float]:
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        n = self.t_nodes.size - 1
        h = 1.0 / n
        k = np.minimum((tt * n).astype(np.intp), n - 1)
        u = (tt - self.t_nodes[k]) / h
        return k, u, h

    def free_theta(self, t: FloatArray) -> FloatArray:
        """The unpinned simulation's angles (F, n) at t (F,) (cubic Hermite, C1)."""
        k, u, h = self._locate(t)
        u = u[:, None]
        u2, u3 = u * u, u * u * u
        h00, h10 = 2 * u3 - 3 * u2 + 1, u3 - 2 * u2 + u
        h01, h11 = -2 * u3 + 3 * u2, u3 - u2
        th, dt = self.theta, self.rate_t
        out = h00 * th[k] + h10 * h * dt[k] + h01 * th[k + 1] + h11 * h * dt[k + 1]
        return np.asarray(out, dtype=np.float64)

    def target_theta(self, t: FloatArray) -> FloatArray:
        """The line below's angles as the simulation sampled them (linear between nodes)."""
        k, u, _ = self._locate(t)
        u = u[:, None]
        return np.asarray((1.0 - u) * self.target[k] + u * self.target[k + 1], dtype=np.float64)

    def correction(self, t: FloatArray) -> FloatArray:
        """The pinning term (F, n) at t (F,): zero when unpinned."""
        tt = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
        if self.anchors is None or self.corrections is None:
            return np.zeros((tt.size, self.theta.shape[1]))
        a = self.anchors
        i = np.clip(np.searchsorted(a, tt, side="right") - 1, 0, a.size - 2)
        u = ((tt - a[i]) / (a[i + 1] - a[i]))[:, None]
        w = u * u * (3.0 - 2.0 * u)
        c = self.corrections
        return np.asarray((1.0 - w) * c[i] + w * c[i + 1], dtype=np.float64)

    def angles(self, t: FloatArray) -> FloatArray:
        """The dynamic line's segment angles (F, n) at t (F,)."""
        return self.free_theta(t) + self.correction(t)

    def apply(self, polar: PolarLines, t: FloatArray) -> PolarLines:
        """The lines below at ``t`` with the simulated angles (lengths and the anchor kept)."""
        theta = self.angles(t)
        if not self.anchored_tip:
            return PolarLines(theta=theta, lengths=polar.lengths, root=polar.root)
        # The root moves so that the s = 1 end stays where the line below has it.
        lengths = np.maximum(polar.lengths, 0.0)  # as the lines are integrated
        span = np.stack(
            [
                np.sum(lengths * (np.cos(polar.theta) - np.cos(theta)), axis=-1),
                np.sum(lengths * (np.sin(polar.theta) - np.sin(theta)), axis=-1),
            ],
            axis=-1,
        )
        return PolarLines(theta=theta, lengths=polar.lengths, root=polar.root + span)
