"""Plain-data summaries of stroke files (for the CLI ``inspect`` command and the UI).

Every value is a JSON-serialisable plain type (str, int, float, None, list,
dict), so a summary can be printed with :func:`json.dumps` as is. The dicts are
meant to be extended by callers (e.g. a stroke classification).
"""

from __future__ import annotations

from typing import Any

from ..dloa.classify import classify
from ..strokes.record import StrokeFile, StrokeRecord


def summarise_stroke(rec: StrokeRecord, *, mode: str = "auto") -> dict[str, Any]:
    """Per-stroke figures: counts, duration, length, dwell and parameterisation.

    A space-time curve (role ``stc``) also gets its ``classification``: the kind
    of motion (path, bounce, roll) and the evidence for it — singular points (u,
    position, dwell), self-intersections (u pairs, position), loops and the
    thresholds used (see :func:`.classify.classify`). *mode* overrides the
    automatic choice, as ``stc convert --mode`` does.

    ``point_count`` counts samples after collapsing duplicates,
    ``raw_sample_count`` the samples as drawn (sum of multiplicities);
    ``duration`` is in seconds or ``None`` without times; ``total_dwell`` is the
    time the pen rested on repeated positions.

    Examples
    --------
    >>> from ..strokes.stroke import Stroke
    >>> s = Stroke([[0, 0], [0, 0], [3, 4]], times=[0.0, 0.25, 1.0])
    >>> d = summarise_stroke(StrokeRecord(s, name="a"))
    >>> d["point_count"], d["raw_sample_count"], d["length"], d["total_dwell"], d["duration"]
    (2, 3, 5.0, 0.25, 1.0)
    """
    s = rec.stroke
    return {
        "name": rec.name,
        "role": rec.role,
        "time": None if rec.time is None else float(rec.time),
        "point_count": s.n_points,
        "raw_sample_count": int(s.multiplicity.sum()),
        "duration": s.duration,
        "length": s.length,
        "parameterisation": rec.parameterisation,
        "has_times": s.times is not None,
        "has_pressure": s.pressure is not None,
        "total_dwell": float(s.dwell.sum()),
        "classification": (classify(s, mode=mode).to_dict() if rec.role == "stc" else None),
    }


def summarise_stroke_file(sf: StrokeFile, *, mode: str = "auto") -> dict[str, Any]:
    """Summary of a whole file: placement, timing fields and one dict per stroke.

    Examples
    --------
    >>> from ._common import package_data_path
    >>> from .readers import read_stroke_file
    >>> d = summarise_stroke_file(read_stroke_file(package_data_path("strokes", "keys.json")))
    >>> d["stroke_count"], [s["time"] for s in d["strokes"]]
    (3, [0.0, 0.5, 1.0])
    """
    placement: dict[str, Any]
    if sf.plane is not None:
        placement = {"plane": sf.plane.to_json(), "view_direction": list(sf.plane.view_direction)}
    else:
        placement = {"camera": sf.camera}
    return {
        "source": sf.source,
        "name": sf.name,
        "placement": placement,
        "fps": sf.fps,
        "frame_range": None if sf.frame_range is None else list(sf.frame_range),
        "stroke_count": len(sf.strokes),
        "strokes": [summarise_stroke(r, mode=mode) for r in sf.strokes],
    }
