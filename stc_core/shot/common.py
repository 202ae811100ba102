"""What every refinement layer shares: the layer protocol, body-line names, checks.

A layer kind is a frozen dataclass with the class attributes of :class:`Layer`
(its ``kind``, the shot-file ``fields`` it takes and their ``defaults``), a
``from_json`` class method that builds it from its shot-file object through a
:class:`FieldReader`, and ``to_json``. :data:`~.layer.LAYER_KINDS` lists the
kinds; the shot-file reader and writer go through it.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, ClassVar, Final, Protocol, TypeVar, runtime_checkable

import numpy as np

from .._typing import FloatArray
from ..dloa.classify import MAX_COORDINATE
from ..dloa.polar import PolarLines
from ..errors import ShotError
from ..strokes.record import StrokeRecord
from ..strokes.stroke import Stroke

T = TypeVar("T")

StrokeAdder = Callable[[StrokeRecord], int]
"""Adds a stroke to the file being written and returns its index in ``strokes``."""


class FieldReader(Protocol):
    """What a layer's ``from_json`` asks of the shot-file reader.

    Every method raises the reader's error naming the field ``where`` (e.g.
    ``layers[2].cycles``); :meth:`ref` checks the stroke index, that the stroke
    is used once and that it has ``role``.
    """

    def fail(self, where: str, problem: str) -> Exception: ...
    def obj(self, value: object, where: str, allowed: frozenset[str]) -> dict[str, Any]: ...
    def number(self, value: object, where: str) -> float: ...
    def string(self, value: object, where: str) -> str: ...
    def array(self, value: object, where: str) -> list[Any]: ...
    def ref(self, value: object, where: str, role: str) -> StrokeRecord: ...
    def timed(self, rec: StrokeRecord, where: str) -> float: ...
    def build(self, where: str, make: Callable[[], T]) -> T: ...


class Layer(Protocol):
    """A refinement layer of one body line (paper §5)."""

    kind: ClassVar[str]
    fields: ClassVar[frozenset[str]]
    defaults: ClassVar[Mapping[str, float | str]]

    @property
    def body_line(self) -> str: ...

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str, body_line: str, r: FieldReader) -> Layer:
        """The layer of shot-file object ``d`` (its keys already checked against ``fields``)."""
        ...

    def to_json(self, add: StrokeAdder) -> dict[str, Any]:
        """The layer's shot-file object (``type`` and ``body_line`` included)."""
        ...


@runtime_checkable
class ShapeLayer(Protocol):
    """A layer that changes the shape of its line, applied bottom-up in polar form."""

    @property
    def body_line(self) -> str: ...

    def apply(self, polar: PolarLines, t: FloatArray) -> PolarLines:
        """The lines ``polar`` at times ``t`` with this layer applied."""
        ...


PRIMARY: Final = "primary"
"""Name of the body line the base DLOA drives."""
ERR_NAME = "body line name must be a non-empty string"


def _finite(value: float, what: str) -> float:
    try:
        f = float(value)
    except (TypeError, ValueError):
        raise ShotError(f"{what}: not a number: {value!r}") from None
    if not math.isfinite(f):
        raise ShotError(f"{what}: must be finite, got {f}")
    return f


def _check_extent(stroke: Stroke, what: str) -> None:
    """Refuse coordinates whose lengths overflow (arc length or key polar form → NaN)."""
    big = np.flatnonzero(np.any(np.abs(stroke.points) > MAX_COORDINATE, axis=1))
    if big.size:
        i = int(big[0])
        raise ShotError(
            f"{what}: {stroke.label}: point {i}: coordinate beyond "
            f"{MAX_COORDINATE:g} {stroke.points[i].tolist()} (rescale the drawing)"
        )


def _check_name(name: str, what: str) -> str:
    if not isinstance(name, str) or not name:
        raise ShotError(f"{what}: {ERR_NAME}, got {name!r}")
    return name
