"""What every refinement layer shares: body-line names, errors, checks."""

from __future__ import annotations

import math
from typing import Final

import numpy as np

from ..dloa.classify import MAX_COORDINATE
from ..errors import ShotError
from ..strokes.stroke import Stroke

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
