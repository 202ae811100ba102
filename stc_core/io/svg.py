"""SVG reader: ``<path d="...">`` elements to a stroke file.

What is read
------------
* Every rendered ``<path>`` (not inside ``<defs>``, ``<clipPath>``, ``<mask>``,
  ``<marker>``, ``<pattern>`` or ``<symbol>``) is read. Each *subpath* (a
  ``M``/``m`` and the drawing commands after it) becomes one stroke, so one
  ``<path>`` drawn with a single pen-down gives exactly one stroke; a subpath of
  only a moveto draws nothing and is skipped. Other shapes (``<polyline>``,
  ``<line>``...) are not read.
* Commands ``M L H V C S Q T A Z`` in both cases, with implicit repetition and
  packed arc flags (``a5 5 0 0110 0``). ``transform`` attributes (on the path
  or an ancestor) are refused with an error naming the path.
* Curves are flattened to polylines with uniform parameter steps, as many as
  needed for every point of the curve to lie within ``tolerance`` (user units,
  default :data:`DEFAULT_TOLERANCE`) of the polyline: Wang's bound
  ``h²/8 · max|B''|`` for Béziers, the sagitta ``r (1 - cos(h/2))`` with
  ``r = max(rx, ry)`` for arcs. Flattened points lie on the curve.
* SVG ``y`` grows downwards; the reader returns ``-y``.

SVG paths carry no timing: the records get ``parameterisation="arc_length"``,
which is what callers should use for them (uniform spacing of flattened curve
points has no meaning). Placement is as for InkML: ``plane=``/``camera=``, by
default :data:`~.stroke_file.DEFAULT_PLANE`.
"""

from __future__ import annotations

import math
import re
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Final

import numpy as np

from .._typing import FloatArray
from ..errors import StrokeFileError
from ..strokes.record import Plane, StrokeFile, records_from_arrays, resolve_placement
from ._common import ERR_TOO_MANY, MAX_POINTS_PER_STROKE, _local, _read_bytes, parse_xml_safely

#: Largest distance, in SVG user units, between a flattened chord and its curve.
DEFAULT_TOLERANCE: Final = 0.05

ERR_TRANSFORM = "transform attributes are not supported"
ERR_PATH_DATA = "invalid path data"
ERR_NO_PATHS = "no drawn <path> elements (other shapes such as <polyline> are not read)"
ERR_NOT_SVG = "root element is not <svg>"
ERR_TOLERANCE = "tolerance must be a positive number"

_HIDDEN: Final = frozenset({"defs", "clipPath", "mask", "marker", "pattern", "symbol"})
_N_ARGS: Final = {"M": 2, "L": 2, "H": 1, "V": 1, "C": 6, "S": 4, "Q": 4, "T": 2, "Z": 0, "A": 7}
_TOKEN_RE: Final = re.compile(
    r"[\s,]*(?:(?P<cmd>[A-Za-z])|(?P<num>[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?))",
    re.ASCII,
)
_MAX_SEGMENT_STEPS: Final = 100_000


def _tokens(d: str, source: str, where: str) -> list[str]:
    """Commands (one letter) and numbers (their text: arc flags may be packed, "110")."""
    out: list[str] = []
    pos = 0
    while pos < len(d):
        m = _TOKEN_RE.match(d, pos)
        if m is None or m.end() == pos:
            rest = d[pos:].strip(" \t\r\n,")
            if not rest:
                break
            raise StrokeFileError(
                source, where, f"{ERR_PATH_DATA} at character {pos}: {rest[:20]!r}"
            )
        if m["cmd"] is not None:
            if m["cmd"].upper() not in _N_ARGS:
                raise StrokeFileError(
                    source, where, f"{ERR_PATH_DATA}: unknown command {m['cmd']!r}"
                )
            out.append(m["cmd"])
        else:
            out.append(m["num"])
        pos = m.end()
    return out


def _steps(second_diff: float, factor: float, tol: float, source: str, where: str) -> int:
    """Uniform steps so that chord error h²/8·max|B''| stays below ``tol``."""
    steps = math.sqrt(factor * second_diff / tol) if second_diff > 0 else 1.0
    # Check before ceil: ceil of an overflowed (inf) or NaN step count raises.
    if not math.isfinite(steps) or steps > _MAX_SEGMENT_STEPS:
        raise StrokeFileError(source, where, "curve too large for the flattening tolerance")
    return max(math.ceil(steps), 1)


def _bezier(ctrl: FloatArray, tol: float, source: str, where: str) -> FloatArray:
    """Points of a quadratic or cubic Bézier after its start, flattened."""
    with np.errstate(over="ignore", invalid="ignore"):
        d2 = ctrl[:-2] - 2.0 * ctrl[1:-1] + ctrl[2:]
        m = float(np.max(np.hypot(d2[:, 0], d2[:, 1])))
    if not math.isfinite(m):
        raise StrokeFileError(source, where, "non-finite curve coordinates")
    degree = ctrl.shape[0] - 1
    # max|B''| <= degree (degree - 1) m, and the chord error is h²/8 max|B''|.
    n = _steps(m, degree * (degree - 1) / 8.0, tol, source, where)
    t = np.linspace(0.0, 1.0, n + 1)[1:, None]
    s = 1.0 - t
    if degree == 2:
        return np.asarray(s * s * ctrl[0] + 2 * s * t * ctrl[1] + t * t * ctrl[2])
    return np.asarray(
        s**3 * ctrl[0] + 3 * s * s * t * ctrl[1] + 3 * s * t * t * ctrl[2] + t**3 * ctrl[3]
    )


def _split_flags(toks: list[str], i: int, source: str, where: str) -> None:
    """Unpack the two arc flags at ``toks[i + 3]``, ``toks[i + 4]`` in place ("0110" -> 0 1 10)."""
    for k in (i + 3, i + 4):
        if k >= len(toks) or toks[k].isalpha():
            return  # the argument count check reports it
        text = toks[k]
        if text[0] not in "01":
            raise StrokeFileError(source, where, f"{ERR_PATH_DATA}: arc flag must be 0 or 1")
        if len(text) > 1:
            toks[k : k + 1] = [text[0], *_tokens(text[1:], source, where)]


def _arc(
    p1: FloatArray,
    rx: float,
    ry: float,
    phi_deg: float,
    large: bool,
    sweep: bool,
    p2: FloatArray,
    tol: float,
    source: str,
    where: str,
) -> FloatArray:
    """Points of an SVG elliptical arc after its start (SVG 1.1 implementation notes F.6.5-6)."""
    if np.array_equal(p1, p2):
        return p2.reshape(1, 2).copy()  # a zero-length arc is omitted; keep the end point
    rx, ry = abs(rx), abs(ry)
    if rx == 0.0 or ry == 0.0:
        return p2.reshape(1, 2).copy()  # out-of-range radii: a straight line
    phi = math.radians(phi_deg % 360.0)
    c, s = math.cos(phi), math.sin(phi)
    hx, hy = (p1 - p2) / 2.0
    x1, y1 = c * hx + s * hy, -s * hx + c * hy
    lam = (x1 / rx) ** 2 + (y1 / ry) ** 2
    if lam > 1.0:  # radii too small to reach: scale them up just enough
        rx, ry = rx * math.sqrt(lam), ry * math.sqrt(lam)
    num = (rx * ry) ** 2 - (rx * y1) ** 2 - (ry * x1) ** 2
    den = (rx * y1) ** 2 + (ry * x1) ** 2
    coef = math.sqrt(max(0.0, num / den)) if den > 0 else 0.0
    if large == sweep:
        coef = -coef
    cx1, cy1 = coef * rx * y1 / ry, -coef * ry * x1 / rx
    centre = np.array([c * cx1 - s * cy1, s * cx1 + c * cy1]) + (p1 + p2) / 2.0
    theta1 = math.atan2((y1 - cy1) / ry, (x1 - cx1) / rx)
    theta2 = math.atan2((-y1 - cy1) / ry, (-x1 - cx1) / rx)
    dtheta = (theta2 - theta1) % (2.0 * math.pi)
    if not sweep and dtheta > 0:
        dtheta -= 2.0 * math.pi
    r = max(rx, ry)
    if not (math.isfinite(r) and math.isfinite(dtheta) and np.all(np.isfinite(centre))):
        raise StrokeFileError(source, where, "non-finite arc")
    # Sagitta r (1 - cos(h/2)) <= tol bounds the chord error (an ellipse is a
    # linear image of a circle, stretched by at most r).
    step = 2.0 * math.acos(max(1.0 - tol / r, -1.0))
    n = max(1, math.ceil(abs(dtheta) / step)) if step > 0 else _MAX_SEGMENT_STEPS + 1
    if n > _MAX_SEGMENT_STEPS:
        raise StrokeFileError(source, where, "curve too large for the flattening tolerance")
    th = theta1 + dtheta * np.linspace(0.0, 1.0, n + 1)[1:]
    ex, ey = rx * np.cos(th), ry * np.sin(th)
    pts = np.stack([c * ex - s * ey, s * ex + c * ey], axis=1) + centre
    pts[-1] = p2  # land exactly on the end point
    return np.asarray(pts, dtype=np.float64)


def flatten_path_data(
    d: str, tolerance: float = DEFAULT_TOLERANCE, source: str = "<path>", where: str = "d"
) -> list[FloatArray]:
    """Subpaths of SVG path data as flattened (N, 2) polylines in SVG coordinates (y down).

    Examples
    --------
    >>> [p.tolist() for p in flatten_path_data("M0 0 h10 v5 Z m1 1 l1,1")]
    [[[0.0, 0.0], [10.0, 0.0], [10.0, 5.0], [0.0, 0.0]], [[1.0, 1.0], [2.0, 2.0]]]
    """
    if not (isinstance(tolerance, int | float) and math.isfinite(tolerance) and tolerance > 0):
        raise StrokeFileError(source, where, f"{ERR_TOLERANCE}, got {tolerance!r}")
    toks = _tokens(d, source, where)
    subpaths: list[list[FloatArray]] = []
    cur = np.zeros(2)
    start = np.zeros(2)
    last_ctrl: FloatArray | None = None  # for S/T reflection
    last_kind = ""
    open_sub: list[FloatArray] | None = None
    total = 0
    i = 0
    cmd = ""
    while i < len(toks):
        tok = toks[i]
        if tok.isalpha():
            if not subpaths and tok not in "Mm":
                raise StrokeFileError(source, where, f"{ERR_PATH_DATA}: must start with a moveto")
            cmd = tok
            i += 1
        elif not cmd:
            raise StrokeFileError(source, where, f"{ERR_PATH_DATA}: must start with a moveto")
        up = cmd.upper()
        n_args = _N_ARGS[up]
        if up == "Z":
            if open_sub is not None:
                open_sub.append(start.reshape(1, 2).copy())
            cur = start.copy()
            open_sub = None
            last_kind = "Z"
            cmd = "" if i < len(toks) and not toks[i].isalpha() else cmd
            if not cmd:
                raise StrokeFileError(source, where, f"{ERR_PATH_DATA}: numbers after Z")
            continue
        if up == "A":
            _split_flags(toks, i, source, where)
        args = toks[i : i + n_args]
        if len(args) < n_args or any(t.isalpha() for t in args):
            raise StrokeFileError(source, where, f"{ERR_PATH_DATA}: {cmd} needs {n_args} numbers")
        i += n_args
        a = np.array([float(t) for t in args], dtype=np.float64)
        rel = cmd.islower()
        base = cur if rel else np.zeros(2)
        if up == "M":
            cur = base + a
            start = cur.copy()
            open_sub = [cur.reshape(1, 2).copy()]
            subpaths.append(open_sub)
            cmd = "l" if rel else "L"  # further pairs are implicit linetos
            last_kind = "M"
            continue
        if open_sub is None:  # drawing after Z starts a new subpath at its start
            open_sub = [cur.reshape(1, 2).copy()]
            subpaths.append(open_sub)
        ctrl2: FloatArray | None = None
        if up == "L":
            new = (base + a).reshape(1, 2)
        elif up == "H":
            new = np.array([[a[0] + (cur[0] if rel else 0.0), cur[1]]])
        elif up == "V":
            new = np.array([[cur[0], a[0] + (cur[1] if rel else 0.0)]])
        elif up in "CS":
            if up == "C":
                c1, ctrl2, end = base + a[0:2], base + a[2:4], base + a[4:6]
            else:
                c1 = (
                    2 * cur - last_ctrl
                    if last_ctrl is not None and last_kind in ("C", "S")
                    else cur
                )
                ctrl2, end = base + a[0:2], base + a[2:4]
            new = _bezier(np.stack([cur, c1, ctrl2, end]), tolerance, source, where)
        elif up == "A":
            end = base + a[5:7]
            new = _arc(cur, a[0], a[1], a[2], a[3] != 0, a[4] != 0, end, tolerance, source, where)
        else:  # Q, T
            if up == "Q":
                ctrl2, end = base + a[0:2], base + a[2:4]
            else:
                ctrl2 = (
                    2 * cur - last_ctrl
                    if last_ctrl is not None and last_kind in ("Q", "T")
                    else cur
                )
                end = base + a[0:2]
            new = _bezier(np.stack([cur, ctrl2, end]), tolerance, source, where)
        last_ctrl = ctrl2
        last_kind = up
        open_sub.append(new)
        cur = new[-1].copy()
        total += new.shape[0]
        if total > MAX_POINTS_PER_STROKE:
            raise StrokeFileError(source, where, f"{ERR_TOO_MANY} ({MAX_POINTS_PER_STROKE})")
    # A subpath of only a moveto draws nothing.
    return [np.concatenate(s, axis=0) for s in subpaths if len(s) > 1]


def loads_svg(
    data: bytes | str,
    source: str = "<string>",
    *,
    plane: Plane | None = None,
    camera: str | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> StrokeFile:
    """Read an SVG document (bytes or text) into a :class:`StrokeFile`.

    Raises
    ------
    StrokeFileError
        For any malformed or refused document; ``where`` names the path.

    Examples
    --------
    >>> sf = loads_svg('<svg xmlns="http://www.w3.org/2000/svg"><path d="M0 0 L3 4"/></svg>')
    >>> rec = sf.strokes[0]
    >>> rec.stroke.points.tolist(), rec.stroke.length, rec.parameterisation
    ([[0.0, 0.0], [3.0, -4.0]], 5.0, 'arc_length')
    """
    raw = data.encode("utf-8") if isinstance(data, str) else bytes(data)
    root = parse_xml_safely(raw, source)
    if _local(root.tag) != "svg":
        raise StrokeFileError(source, "", f"{ERR_NOT_SVG} (got <{_local(root.tag)}>)")
    plane, camera = resolve_placement(source, plane, camera)
    arrays: list[tuple[str, FloatArray, FloatArray | None, FloatArray | None]] = []
    k = -1
    # Iterative walk (documents may nest deeply) carrying "an ancestor has a transform".
    stack: list[tuple[ET.Element, bool]] = [(root, False)]
    while stack:
        el, transformed = stack.pop()
        tag = _local(el.tag)
        if tag in _HIDDEN:
            continue
        transformed = transformed or el.get("transform") is not None
        if tag == "path":
            k += 1
            pid = el.get("id")
            where = f"path[{k}]" + (f" (id {pid!r})" if pid else "")
            if transformed:
                raise StrokeFileError(source, where, ERR_TRANSFORM)
            subs = flatten_path_data(el.get("d", ""), tolerance, source, where)
            for j, sub in enumerate(subs):
                w = where if len(subs) == 1 else f"{where}.subpath[{j}]"
                pts = np.stack([sub[:, 0], 0.0 - sub[:, 1]], axis=1)  # y down -> up
                arrays.append((w, pts, None, None))
        stack.extend((c, transformed) for c in reversed(list(el)))
    if not arrays:
        raise StrokeFileError(source, "", ERR_NO_PATHS)
    records = records_from_arrays(arrays, source, parameterisation="arc_length")
    return StrokeFile(records, plane=plane, camera=camera, source=source)


def read_svg(
    path: str | Path,
    *,
    plane: Plane | None = None,
    camera: str | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
) -> StrokeFile:
    """Read an ``.svg`` file; see :func:`loads_svg`."""
    p = Path(path)
    return loads_svg(
        _read_bytes(p, str(p)), str(p), plane=plane, camera=camera, tolerance=tolerance
    )
