"""The layer union and the layer-kind registry."""

from __future__ import annotations

from typing import Final

from .keys import KeyLayer
from .twist import TwistLayer
from .wave import WaveLayer

Layer = KeyLayer | WaveLayer | TwistLayer
LAYER_KINDS: Final = {"keys": KeyLayer, "wave": WaveLayer, "twist": TwistLayer}
