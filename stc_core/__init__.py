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

from typing import TYPE_CHECKING, Any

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
from .io.stroke_json import write_stroke_file
from .keys import KEY_MODES, KEY_OUTPUTS
from .strokes.record import Plane, StrokeFile, StrokeRecord
from .strokes.roles import ROLES
from .strokes.stroke import PARAMETERISATIONS, Stroke, StrokeCurve

if TYPE_CHECKING:
    from .io.shot_json import read_shot_file, write_shot_file
    from .keys.fitting import fit_keys
    from .matching.body_line import BodyLine, body_line_path
    from .matching.matcher import MatchOptions, MatchResult, match_body_line
    from .matching.rig import RestPose
    from .matching.view import CameraView, PlaneView
    from .shot.build import build_shot
    from .shot.model import Shot
    from .solve import BakeSettings, Solution, load_shot, solve_shot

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

# The matching and solving half loads on first use, so that ``stc`` starts fast.
_LAZY: dict[str, str] = {
    "read_shot_file": "io",
    "write_shot_file": "io",
    "fit_keys": "keys",
    "BodyLine": "matching",
    "body_line_path": "matching",
    "MatchOptions": "matching",
    "MatchResult": "matching",
    "match_body_line": "matching",
    "RestPose": "matching",
    "CameraView": "matching",
    "PlaneView": "matching",
    "build_shot": "shot",
    "Shot": "shot",
    "BakeSettings": "solve",
    "Solution": "solve",
    "load_shot": "solve",
    "solve_shot": "solve",
}


def __getattr__(name: str) -> Any:
    group = _LAZY.get(name)
    if group is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    if group == "io":
        from .io import shot_json  # lazy: see _LAZY

        return getattr(shot_json, name)
    if group == "keys":
        from .keys import fitting  # lazy: see _LAZY

        return getattr(fitting, name)
    if group == "shot":
        from .shot import build, model  # lazy: see _LAZY

        return getattr(build if name == "build_shot" else model, name)
    if group == "solve":
        from . import solve  # lazy: see _LAZY

        return getattr(solve, name)
    from .matching import body_line, matcher, rig, view  # lazy: see _LAZY

    return getattr(next(m for m in (body_line, matcher, rig, view) if hasattr(m, name)), name)


def __dir__() -> list[str]:
    return sorted(__all__)
