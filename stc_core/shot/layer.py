"""The layer-kind registry: one line per kind of refinement layer (paper §5).

:data:`LAYER_KINDS` maps the ``type`` of a shot-file layer to its class; the
class carries the rest (see :class:`~.common.Layer`): the fields it takes, their
defaults, ``from_json`` and ``to_json``. The shot model, the shot-file reader
and writer and the UI defaults read it.

Examples
--------
>>> list(LAYER_KINDS)
['keys', 'wave', 'twist', 'dynamics']
>>> dict(LAYER_KINDS["wave"].defaults)["cycles"]
1.0
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType
from typing import Final

from .common import Layer, ShapeLayer
from .dynamics import DynamicsLayer
from .keys import KeyLayer
from .twist import TwistLayer
from .wave import WaveLayer

__all__ = ["LAYER_KINDS", "Layer", "ShapeLayer"]

LAYER_KINDS: Final[Mapping[str, type[Layer]]] = MappingProxyType(
    {cls.kind: cls for cls in (KeyLayer, WaveLayer, TwistLayer, DynamicsLayer)}
)
