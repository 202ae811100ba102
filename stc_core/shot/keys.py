"""Refinement layers of a shot (paper §5): over-sketched keys, waves, twist, secondary lines.

Every layer is a small frozen dataclass that names the body line it applies to
(``"primary"`` by default) and works on the *polar form* of a DLOA (eq. 1–2):
per frame, segment angles Θ (F, n), lengths L (F, n) and root X0 (F, 2).

- :class:`KeyLayer` — over-sketched keys, **absolute** (§5.1). Key k is blended
  over its influence interval [lo_k, hi_k] ∋ t_k with the Hermite weight of
  eq. 8: ``ω = smoothstep((t - lo)/(t_k - lo))`` rising, ``smoothstep((hi -
  t)/(hi - t_k))`` falling, 0 outside. ω(t_k) = 1 (the key shape exactly),
  ω = 0 outside the interval (the base exactly), ω' = 0 at lo, t_k, hi (C1).
  Automatic intervals run to the neighbouring keys, at most ``span`` away:
  lo_k = max(t_k - span, t_{k-1}, 0), hi_k = min(t_k + span, t_{k+1}, 1), so
  between two close keys the weights sum to one and the base drops out.
  Each key is *anchored* on the lines below it at t_k (:meth:`KeyLayer.anchor`):
  a key drawn from the other end is reversed (when reversed, its points, after
  the best translation, fit the lines below clearly better: half the sum of
  squared distances, :data:`REVERSE_RATIO`), and it is turned
  by the whole turns that bring it closest to them at t_k. Across its interval
  those turns follow the lines below continuously (tracked on a fixed time
  grid, so the result does not depend on which frames are evaluated), so the
  blend never jumps by a fraction of a turn.
- :class:`WaveLayer` — a wave stroke, **relative** (§5.2): angle offsets
  Δθ(s, t) = ∠(x_ref, c'(w_π(s, t))), x_ref = c(1) - c(0), added to Θ with
  basis weight 1.
- :class:`TwistLayer` — cans (s, t, γ) interpolated into γ(s, t) (§5.3).
- :class:`SecondaryLine` — keys for another body line drawn on its own 3D
  plane, optionally looped, root snapped to its parent line (§5.1, §7.1); the
  snapping itself is done by :mod:`.shot`.

The periodic warp w_π
---------------------
A window of width ``b_w`` (:attr:`WaveLayer.width`) in the wave stroke's
parameter space slides through it ``cycles`` times over the shot::

    x(s, t) = phase + b_w s - P · cycles · t,    w_π = wrap(x)

``wrap`` is ``"repeat"`` (u = x mod 1, P = 1; the stroke's angle profile is
read as periodic, linear across the seam from its last to its first segment)
or ``"mirror"`` (u = x mod 2 folded back into [0, 1], P = 2; C0 with no seam
for a stroke that is not periodic). With ``cycles > 0`` a feature of the wave
travels from s = 0 to s = 1 (a tail driven from its root); negative cycles
reverse it. The angle profile Δθ(u) takes each stroke segment's angle to
x_ref at the segment's mid-parameter and is linear in between, so the offsets
are continuous in s and t.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, Final

import numpy as np
from numpy.typing import ArrayLike

from .._typing import FloatArray
from ..dloa.keyframed import KeyframedDloa
from ..dloa.polar import (
    TWO_PI,
    PolarLines,
    align_turns,
    as_param,
    polar_decompose,
    polar_integrate,
    resample_line,
    smoothstep,
)
from ..errors import ShotError
from ..strokes.record import StrokeRecord
from ..strokes.stroke import Stroke
from .common import PRIMARY, FieldReader, StrokeAdder, _check_extent, _check_name, _finite

DEFAULT_SPAN: Final = 0.25
"""Half-width of an automatic key influence interval, in normalised time."""
REVERSE_RATIO: Final = 0.5
"""A key is reversed only if reversed it fits the lines below this much better (not when
it stands across them, where both ends are as far)."""
ANCHOR_SAMPLES: Final = 257
"""Fixed time samples over a key's interval on which the turns of the lines below are tracked."""

ERR_KEY_TIME = "over-sketched key time must lie in (0, 1)"
ERR_KEY_ORDER = "key times must be strictly increasing"
ERR_INTERVAL = "interval must satisfy 0 <= lo < time < hi <= 1"
ERR_SPAN = "span must be in (0, 1]"
ERR_UNPLACED = "a key has no time yet: place the shot's keys first (Shot.placed)"
#: Fields of an over-sketched key in a shot file.
SKETCHED_KEY_FIELDS: Final = frozenset({"stroke", "interval"})


def key_polar(stroke: Stroke, n_segments: int) -> PolarLines:
    """One frame of polar form of a key stroke resampled by arc length to ``n_segments``.

    Examples
    --------
    >>> p = key_polar(Stroke([[0, 0], [0, 2]]), 2)
    >>> np.round(p.theta, 6).tolist(), p.lengths.tolist(), p.root.tolist()
    ([[1.570796, 1.570796]], [[1.0, 1.0]], [[0.0, 0.0]])
    """
    pts = resample_line(stroke.points, n_segments + 1)
    theta, lengths, root = polar_decompose(pts)
    return PolarLines(theta=theta[None], lengths=lengths[None], root=root[None])


# -- keyframes ----------------------------------------------------------------------
@dataclass(frozen=True)
class Keyframe:
    """A key line drawn at a normalised time in [0, 1] (base keys, secondary keys)."""

    stroke: Stroke
    time: float
    name: str | None = None

    def __post_init__(self) -> None:
        t = _finite(self.time, f"key {self.name or ''}".strip())
        if not 0.0 <= t <= 1.0:
            raise ShotError(f"key {self.name!r}: time must lie in [0, 1], got {t}")
        object.__setattr__(self, "time", t)
        _check_extent(self.stroke, f"key {self.name or ''}".strip())


def keyframed_dloa(keys: Sequence[Keyframe], n_points: int) -> KeyframedDloa:
    """The §4.1 keyframed DLOA of ``keys`` (times increasing), resampled to ``n_points``."""
    times = [k.time for k in keys]
    if not keys or any(b <= a for a, b in itertools.pairwise(times)):
        raise ShotError(f"keyframes: {ERR_KEY_ORDER}, got {times}")
    return KeyframedDloa(times, [k.stroke.points for k in keys], n_points=n_points)


# -- over-sketched keys (§5.1) --------------------------------------------------------
@dataclass(frozen=True)
class SketchedKey:
    """A key stroke over-sketched at time ``time`` in (0, 1).

    ``time`` None places the key where it was drawn over the STC (u* -> t*,
    :meth:`~stc_core.shot.model.Shot.key_time`) when the shot is evaluated.
    ``interval`` is the influence interval ``(lo, hi)`` with lo < time < hi,
    or None for the automatic one (see the module docstring).
    """

    stroke: Stroke
    time: float | None
    interval: tuple[float, float] | None = None
    name: str | None = None

    def __post_init__(self) -> None:
        label = f"over-sketched key {self.name!r}" if self.name else "over-sketched key"
        _check_extent(self.stroke, label)
        if self.time is None:
            if self.interval is not None:
                raise ShotError(f"{label}: an interval needs the key's time")
            return
        t = _finite(self.time, label)
        if not 0.0 < t < 1.0:
            raise ShotError(f"{label}: {ERR_KEY_TIME}, got {t}")
        object.__setattr__(self, "time", t)
        if self.interval is not None:
            lo, hi = (_finite(x, f"{label}: interval") for x in self.interval)
            if not 0.0 <= lo < t < hi <= 1.0:
                raise ShotError(f"{label}: {ERR_INTERVAL}, got ({lo}, {hi}) for time {t}")
            object.__setattr__(self, "interval", (lo, hi))


@dataclass(frozen=True)
class KeyLayer:
    """Over-sketched keys of one body line, blended absolutely (eq. 8 in polar form).

    Examples
    --------
    >>> k = SketchedKey(Stroke([[0, 0], [0, 1]]), 0.5)
    >>> KeyLayer((k,)).intervals().tolist()
    [[0.25, 0.75]]
    """

    keys: tuple[SketchedKey, ...]
    body_line: str = PRIMARY
    span: float = DEFAULT_SPAN
    kind: ClassVar[str] = "keys"
    fields: ClassVar[frozenset[str]] = frozenset({"type", "body_line", "span", "keys"})
    defaults: ClassVar[Mapping[str, float | str]] = MappingProxyType({"span": DEFAULT_SPAN})

    def __post_init__(self) -> None:
        _check_name(self.body_line, "key layer")
        object.__setattr__(self, "keys", tuple(self.keys))
        sp = _finite(self.span, "key layer: span")
        if not 0.0 < sp <= 1.0:
            raise ShotError(f"key layer: {ERR_SPAN}, got {sp}")
        object.__setattr__(self, "span", sp)
        times = [k.time for k in self.keys if k.time is not None]
        if any(b <= a for a, b in itertools.pairwise(times)):
            raise ShotError(f"key layer {self.body_line!r}: {ERR_KEY_ORDER}, got {times}")

    @property
    def placed(self) -> bool:
        """Whether every key has a time (see :meth:`~stc_core.shot.model.Shot.placed`)."""
        return all(k.time is not None for k in self.keys)

    @property
    def times(self) -> FloatArray:
        if not self.placed:
            raise ShotError(f"key layer {self.body_line!r}: {ERR_UNPLACED}")
        return np.array([k.time for k in self.keys], dtype=np.float64)

    def intervals(self) -> FloatArray:
        """Influence intervals (M, 2): explicit ones as given, automatic ones from neighbours."""
        tk = self.times
        prev = np.concatenate([[0.0], tk[:-1]])
        nxt = np.concatenate([tk[1:], [1.0]])
        lo = np.maximum(tk - self.span, prev)
        hi = np.minimum(tk + self.span, nxt)
        for i, k in enumerate(self.keys):
            if k.interval is not None:
                lo[i], hi[i] = k.interval
        return np.stack([lo, hi], axis=-1)

    def weights(self, t: ArrayLike) -> FloatArray:
        """Blend weights ω_k(t), shape (F, M); rows are scaled down where they sum above 1."""
        tt = np.clip(as_param(t, "key layer: t", ndim=1), 0.0, 1.0)
        tk = self.times
        iv = self.intervals()
        lo, hi = iv[:, 0], iv[:, 1]
        x = tt[:, None]
        rising = smoothstep((x - lo) / (tk - lo))
        falling = smoothstep((hi - x) / (hi - tk))
        w = np.where(x <= tk, rising, falling)
        total = w.sum(axis=1, keepdims=True)
        # Only user-edited overlapping intervals can push the sum above one.
        return np.asarray(w / np.maximum(total, 1.0), dtype=np.float64)

    def anchor(self, below: Callable[[FloatArray], PolarLines], n_segments: int) -> KeyAnchors:
        """Orientation and turns of every key against the lines ``below`` this layer.

        ``below(t)`` gives the polar form (``n_segments`` segments) of the lines
        under this layer at times t (F,). See the module docstring.
        """
        iv = self.intervals()
        polars: list[PolarLines] = []
        grids: list[FloatArray] = []
        offsets: list[FloatArray] = []
        for key, tk, (lo, hi) in zip(self.keys, self.times, iv, strict=True):
            # t_k is a sample of the grid, so the tracked turns are exact there.
            grid = np.unique(np.concatenate([np.linspace(lo, hi, ANCHOR_SAMPLES), [tk]]))
            p = below(grid)
            k = int(np.searchsorted(grid, tk))
            at_key = polar_integrate(p.theta[k], p.lengths[k], p.root[k])
            pts = resample_line(key.stroke.points, n_segments + 1)
            if _misfit(pts[::-1], at_key) < REVERSE_RATIO * _misfit(pts, at_key):
                pts = pts[::-1]  # drawn head to tail
            theta, lengths, root = polar_decompose(pts)
            kp = PolarLines(theta=theta[None], lengths=lengths[None], root=root[None])
            # Mean angle of the lines below, continuous over the grid, shifted so
            # that at t_k it is the key's mean angle within half a turn.
            mean = np.mean(align_turns(p.theta), axis=-1)
            mean -= TWO_PI * np.round((mean[k] - float(np.mean(theta))) / TWO_PI)
            polars.append(kp)
            grids.append(grid)
            offsets.append(mean)
        return KeyAnchors(tuple(polars), tuple(grids), tuple(offsets))

    def apply(self, polar: PolarLines, t: FloatArray, anchors: KeyAnchors) -> PolarLines:
        """Blend the keys over ``polar`` (the lines below this layer at times ``t``).

        ``anchors`` come from :meth:`anchor` on the same lines below.
        """
        if not self.keys:
            return polar
        w = self.weights(t)
        tt = np.clip(t, 0.0, 1.0)
        theta, lengths, root = polar.theta.copy(), polar.lengths.copy(), polar.root.copy()
        below_mean = np.mean(polar.theta, axis=-1)
        for i, kp in enumerate(anchors.keys):
            # Whole turns of this frame's lines below against the tracked angle:
            # the key follows them, so a turn of theirs is not a jump.
            tracked = np.interp(tt, anchors.grids[i], anchors.means[i])
            turns = np.round((below_mean - tracked) / TWO_PI)
            wi = w[:, i : i + 1]
            theta += wi * (kp.theta + TWO_PI * turns[:, None] - polar.theta)
            lengths += wi * (kp.lengths - polar.lengths)
            root += wi * (kp.root - polar.root)
        return PolarLines(theta=theta, lengths=lengths, root=root)

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str, body_line: str, r: FieldReader) -> KeyLayer:
        """The layer of a shot-file ``keys`` object; a key with no time is placed on the STC."""
        span = r.number(d.get("span", DEFAULT_SPAN), f"{where}.span")
        keys = [
            _sketched_key_from_json(k, f"{where}.keys[{j}]", r)
            for j, k in enumerate(r.array(d.get("keys"), f"{where}.keys"))
        ]
        return r.build(where, lambda: cls(tuple(keys), body_line, span))

    def to_json(self, add: StrokeAdder) -> dict[str, Any]:
        """The shot-file object: the span and each key's stroke (and explicit interval)."""
        keys = []
        for k in self.keys:
            item: dict[str, Any] = {"stroke": add(StrokeRecord(k.stroke, "key", k.time, k.name))}
            if k.interval is not None:
                item["interval"] = list(k.interval)
            keys.append(item)
        return {"type": self.kind, "body_line": self.body_line, "span": self.span, "keys": keys}

    def with_key(self, key: SketchedKey) -> KeyLayer:
        """A layer with ``key`` (placed) inserted in time order; its neighbours' intervals reset."""
        times = self.times.tolist()
        if key.time is None:
            raise ShotError(f"key layer {self.body_line!r}: {ERR_UNPLACED}")
        if key.time in times:
            raise ShotError(f"key layer {self.body_line!r}: a key already sits at t = {key.time}")
        i = int(np.searchsorted(np.array(times, dtype=np.float64), key.time))
        keys = list(self.keys)
        for j in (i - 1, i):
            if 0 <= j < len(keys):
                keys[j] = _reset(keys[j])
        keys.insert(i, key)
        return KeyLayer(tuple(keys), self.body_line, self.span)

    def with_key_moved(self, index: int, time: float) -> KeyLayer:
        """A layer with key ``index`` moved to ``time``; the order must be kept.

        The moved key and its neighbours get automatic intervals again.
        """
        m = len(self.keys)
        if isinstance(index, bool) or not isinstance(index, int) or not -m <= index < m:
            raise ShotError(f"key layer {self.body_line!r}: no key {index!r} (has {m})")
        i = index % m
        tk = self.times  # refuses unplaced keys
        t = _finite(time, "move key: time")
        if not 0.0 < t < 1.0:
            raise ShotError(f"move key: {ERR_KEY_TIME}, got {t}")
        lo = float(tk[i - 1]) if i > 0 else 0.0
        hi = float(tk[i + 1]) if i + 1 < m else 1.0
        if not lo < t < hi:
            raise ShotError(
                f"move key: time {t} would change the key order (must lie in ({lo}, {hi}))"
            )
        keys = list(self.keys)
        keys[i] = SketchedKey(keys[i].stroke, t, None, keys[i].name)
        for j in (i - 1, i + 1):
            if 0 <= j < m:
                keys[j] = _reset(keys[j])
        return KeyLayer(tuple(keys), self.body_line, self.span)


@dataclass(frozen=True, eq=False)
class KeyAnchors:
    """Keys of a layer anchored on the lines below (:meth:`KeyLayer.anchor`).

    ``keys`` are the keys' polar forms (oriented, one frame each); ``means``
    is the mean angle of the lines below on the time samples ``grids`` of each
    key's interval, continuous and within half a turn of the key at t_k.
    """

    keys: tuple[PolarLines, ...]
    grids: tuple[FloatArray, ...]
    means: tuple[FloatArray, ...]


def _misfit(points: FloatArray, line: FloatArray) -> float:
    """Sum of squared distances between two polylines after the best translation."""
    d = points - line
    d = d - d.mean(axis=0)
    return float(np.einsum("ij,ij->", d, d))


def _sketched_key_from_json(value: object, where: str, r: FieldReader) -> SketchedKey:
    d = r.obj(value, where, SKETCHED_KEY_FIELDS)
    if "stroke" not in d:
        raise r.fail(f"{where}.stroke", "is required")
    rec = r.ref(d["stroke"], f"{where}.stroke", "key")
    time = rec.time  # None: placed on the STC where it was drawn (u* -> t*)
    interval: tuple[float, float] | None = None
    if "interval" in d:
        iv = r.array(d["interval"], f"{where}.interval")
        if len(iv) != 2:
            raise r.fail(f"{where}.interval", f"must be [lo, hi], got {len(iv)} values")
        interval = (
            r.number(iv[0], f"{where}.interval[0]"),
            r.number(iv[1], f"{where}.interval[1]"),
        )
    return r.build(where, lambda: SketchedKey(rec.stroke, time, interval, rec.name))


def _reset(key: SketchedKey) -> SketchedKey:
    return SketchedKey(key.stroke, key.time, None, key.name)
