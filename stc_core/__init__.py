"""Pure core of Space-Time Sketch: stroke → DLOA → shot → matching → keys.

Only numpy, scipy and the standard library are used here; nothing in this
package may import ``bpy``, ``mathutils`` or ``bmesh``. The names below are the
public API (as ``scipy.spatial.transform`` re-exports its private modules);
each lives in the sub-package of its pipeline stage.

Examples
--------
>>> from space_time_sketch import stc_core as stc
>>> sf = stc.read_stroke_file(stc.package_data_path("strokes", "path.json"))
>>> dloa, evidence = stc.synthesise(sf.strokes[0].stroke, b=0.3)
>>> evidence.kind
'path'
"""

from .dloa.classify import MODES, Classification, classify, synthesise
from .dloa.surface import Dloa
from .errors import (
    DloaError,
    KeyFitError,
    ManifestError,
    MatchError,
    ShotError,
    StcError,
    StrokeError,
    StrokeFileError,
)
from .io._common import package_data_path
from .io.readers import read_stroke_file
from .io.shot_json import read_shot_file, write_shot_file
from .io.stroke_json import write_stroke_file
from .keys import KEY_MODES, KEY_OUTPUTS, fit_keys
from .matching.body_line import BodyLine, body_line_path
from .matching.matcher import MatchOptions, MatchResult, match_body_line
from .matching.rig import RestPose
from .matching.view import CameraView, PlaneView
from .shot.build import build_shot
from .shot.model import Shot
from .solve import BakeSettings, Solution, load_shot, solve_shot
from .strokes.record import Plane, StrokeFile, StrokeRecord
from .strokes.roles import ROLES
from .strokes.stroke import PARAMETERISATIONS, Stroke, StrokeCurve

__all__ = [
    "KEY_MODES",
    "KEY_OUTPUTS",
    "MODES",
    "PARAMETERISATIONS",
    "ROLES",
    "BakeSettings",
    "BodyLine",
    "CameraView",
    "Classification",
    "Dloa",
    "DloaError",
    "KeyFitError",
    "ManifestError",
    "MatchError",
    "MatchOptions",
    "MatchResult",
    "Plane",
    "PlaneView",
    "RestPose",
    "Shot",
    "ShotError",
    "Solution",
    "StcError",
    "Stroke",
    "StrokeCurve",
    "StrokeError",
    "StrokeFile",
    "StrokeFileError",
    "StrokeRecord",
    "body_line_path",
    "build_shot",
    "classify",
    "fit_keys",
    "load_shot",
    "match_body_line",
    "package_data_path",
    "read_shot_file",
    "read_stroke_file",
    "solve_shot",
    "synthesise",
    "write_shot_file",
    "write_stroke_file",
]
