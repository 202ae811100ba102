"""Pure core of Space-Time Sketch: strokes, dynamic lines of action, matching.

Only numpy, scipy and the standard library are used here; nothing in this
package may import ``bpy``, ``mathutils`` or ``bmesh``.
"""

from .errors import StcError, StrokeError, StrokeFileError
from .strokes.stroke import PARAMETERISATIONS, Stroke, StrokeCurve

__all__ = [
    "PARAMETERISATIONS",
    "StcError",
    "Stroke",
    "StrokeCurve",
    "StrokeError",
    "StrokeFileError",
]
