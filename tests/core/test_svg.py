"""The SVG reader: path commands, curve flattening within tolerance, y flip, refusals."""

from __future__ import annotations

import contextlib
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io._common import ERR_DTD, package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.io.svg import (
    DEFAULT_TOLERANCE,
    ERR_NO_PATHS,
    ERR_NOT_SVG,
    ERR_PATH_DATA,
    ERR_TOLERANCE,
    ERR_TRANSFORM,
    flatten_path_data,
    loads_svg,
    read_svg,
)
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE

NS = 'xmlns="http://www.w3.org/2000/svg"'


def svg(*paths: str, wrap: str = "") -> str:
    body = "".join(f'<path d="{d}"/>' for d in paths)
    if wrap:
        body = f"<{wrap}>{body}</{wrap.split()[0]}>"
    return f"<svg {NS}>{body}</svg>"


def flat(d: str, tol: float = DEFAULT_TOLERANCE) -> list[list[list[float]]]:
    return [p.tolist() for p in flatten_path_data(d, tol)]


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        ("M0 0 L3 4", [[[0, 0], [3, 4]]]),
        ("m1 1 l2 0 l0 2", [[[1, 1], [3, 1], [3, 3]]]),
        ("M1 1 2 2 3 1", [[[1, 1], [2, 2], [3, 1]]]),  # implicit linetos
        ("m1 1 2 2 1 -1", [[[1, 1], [3, 3], [4, 2]]]),
        ("M0 0 H5 V2 h-1 v-1", [[[0, 0], [5, 0], [5, 2], [4, 2], [4, 1]]]),
        ("M0 0 L1 0 L1 1 Z", [[[0, 0], [1, 0], [1, 1], [0, 0]]]),
        ("M0 0 L1 0 Z L0 1", [[[0, 0], [1, 0], [0, 0]], [[0, 0], [0, 1]]]),
        ("M0 0 L1 0 Z m2 2 l1 0", [[[0, 0], [1, 0], [0, 0]], [[2, 2], [3, 2]]]),
        ("M0.5.5L1-1", [[[0.5, 0.5], [1, -1]]]),
        ("M 1e1,2E-1 l-1e0-2", [[[10, 0.2], [9, -1.8]]]),
        ("M0 0 M5 5 L6 6", [[[5, 5], [6, 6]]]),  # a lone moveto draws nothing
        ("", []),
    ],
)
def test_line_commands(d: str, expected: list[list[list[float]]]) -> None:
    got = flat(d)
    assert len(got) == len(expected)
    for g, e in zip(got, expected, strict=True):
        np.testing.assert_allclose(g, e, rtol=0, atol=1e-12)


def _bezier(ctrl: FloatArray, t: FloatArray) -> FloatArray:
    """Bernstein form, written independently of the reader."""
    n = len(ctrl) - 1
    basis = np.stack([math.comb(n, i) * (1 - t) ** (n - i) * t**i for i in range(n + 1)], axis=1)
    return np.asarray(basis @ ctrl, dtype=np.float64)


def _dist_to_polyline(q: FloatArray, poly: FloatArray) -> FloatArray:
    a, b = poly[:-1], poly[1:]
    ab = b - a
    t = np.clip(
        np.einsum("qsk,sk->qs", q[:, None, :] - a[None], ab) / np.einsum("sk,sk->s", ab, ab),
        0,
        1,
    )
    closest = a[None] + t[..., None] * ab[None]
    return np.asarray(np.linalg.norm(q[:, None, :] - closest, axis=-1).min(axis=1))


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("tol", [1.0, 0.05, 0.001])
@pytest.mark.parametrize("degree", [2, 3])
def test_curves_are_flattened_within_tolerance(seed: int, tol: float, degree: int) -> None:
    rng = np.random.default_rng(seed)
    ctrl = rng.uniform(-50, 50, size=(degree + 1, 2))
    cmd = "Q" if degree == 2 else "C"
    d = f"M{ctrl[0, 0]!r} {ctrl[0, 1]!r} {cmd}" + " ".join(f"{x!r} {y!r}" for x, y in ctrl[1:])
    (poly,) = flatten_path_data(d, tol)
    dense = _bezier(ctrl, np.linspace(0, 1, 4001))
    # Flattened points lie on the analytic curve...
    t = np.linspace(0, 1, poly.shape[0])
    np.testing.assert_allclose(poly, _bezier(ctrl, t), rtol=0, atol=1e-9)
    # ...and the curve stays within the tolerance of the polyline.
    assert _dist_to_polyline(dense, poly).max() <= tol
    np.testing.assert_allclose(poly[[0, -1]], ctrl[[0, -1]], rtol=0, atol=1e-12)


def _ellipse_arc(
    centre: FloatArray, rx: float, ry: float, phi: float, t0: float, t1: float, n: int
) -> FloatArray:
    t = np.linspace(t0, t1, n)
    c, s = math.cos(phi), math.sin(phi)
    ex, ey = rx * np.cos(t), ry * np.sin(t)
    return np.asarray(np.stack([c * ex - s * ey, s * ex + c * ey], axis=1) + centre)


@pytest.mark.parametrize("tol", [1.0, 0.05, 0.001])
@pytest.mark.parametrize(
    ("d", "centre", "rx", "ry", "phi", "t0", "t1"),
    [
        # Semicircle from (0,0) to (10,0); sweep=1 is increasing angle (clockwise on screen).
        ("M0 0 A5 5 0 0 1 10 0", (5, 0), 5, 5, 0, np.pi, 2 * np.pi),
        ("M0 0 A5 5 0 0 0 10 0", (5, 0), 5, 5, 0, np.pi, 0),
        # Radii too small: scaled up to reach (a semicircle of radius 5).
        ("M0 0 A1 1 0 0 1 10 0", (5, 0), 5, 5, 0, np.pi, 2 * np.pi),
        # Quarter circles: small and large arc between the same points.
        ("M10 0 A10 10 0 0 1 0 10", (0, 0), 10, 10, 0, 0, np.pi / 2),
        ("M10 0 A10 10 0 1 0 0 10", (0, 0), 10, 10, 0, 0, -1.5 * np.pi),
        # Relative, rotated ellipse (axes 8 and 3, rotated 30°) along its major axis,
        # with the flags 0 and 1 packed against the x coordinate: "0113.85...".
        (
            f"m0 0 a8 3 30 01{16 * math.cos(math.pi / 6)!r} {16 * math.sin(math.pi / 6)!r}",
            (8 * math.cos(math.pi / 6), 8 * math.sin(math.pi / 6)),
            8,
            3,
            math.pi / 6,
            np.pi,
            2 * np.pi,
        ),
    ],
)
def test_arcs_are_flattened_within_tolerance(
    d: str,
    centre: tuple[float, float],
    rx: float,
    ry: float,
    phi: float,
    t0: float,
    t1: float,
    tol: float,
) -> None:
    (poly,) = flatten_path_data(d, tol)
    exact = _ellipse_arc(np.array(centre, dtype=float), rx, ry, phi, t0, t1, 4001)
    np.testing.assert_allclose(poly[[0, -1]], exact[[0, -1]], rtol=0, atol=1e-9)
    # Flattened points lie on the ellipse...
    c, s = math.cos(phi), math.sin(phi)
    q = poly - np.array(centre)
    u, v = c * q[:, 0] + s * q[:, 1], -s * q[:, 0] + c * q[:, 1]
    np.testing.assert_allclose((u / rx) ** 2 + (v / ry) ** 2, 1.0, rtol=0, atol=1e-9)
    # ...and the arc stays within the tolerance of the polyline.
    assert _dist_to_polyline(exact, poly).max() <= tol


@pytest.mark.parametrize(
    ("d", "expected"),
    [
        ("M0 0 A0 5 0 0 1 10 0", [[0, 0], [10, 0]]),  # a zero radius draws a line
        ("M0 0 L1 0 A5 5 0 0 1 1 0 L2 0", [[0, 0], [1, 0], [2, 0]]),  # zero-length arc
    ],
)
def test_degenerate_arcs(d: str, expected: list[list[float]]) -> None:
    sf = loads_svg(svg(d))
    np.testing.assert_array_equal(sf.strokes[0].stroke.points, np.array(expected, dtype=float))


def test_tighter_tolerance_gives_more_points() -> None:
    d = "M0 0 C 0 100 100 100 100 0"
    counts = [flatten_path_data(d, tol)[0].shape[0] for tol in (1.0, 0.1, 0.01)]
    assert counts[0] < counts[1] < counts[2]


@pytest.mark.parametrize(
    ("short", "explicit"),
    [
        ("M0 0 C1 2 3 2 4 0 S7 -2 8 0", "M0 0 C1 2 3 2 4 0 C5 -2 7 -2 8 0"),
        ("M0 0 c1 2 3 2 4 0 s3 -2 4 0", "M0 0 C1 2 3 2 4 0 C5 -2 7 -2 8 0"),
        ("M0 0 S3 2 4 0", "M0 0 C0 0 3 2 4 0"),  # no previous curve: first control = start
        ("M0 0 Q2 3 4 0 T8 0", "M0 0 Q2 3 4 0 Q6 -3 8 0"),
        ("M0 0 q2 3 4 0 t4 0", "M0 0 Q2 3 4 0 Q6 -3 8 0"),
        ("M0 0 L1 1 T3 1", "M0 0 L1 1 Q1 1 3 1"),
    ],
)
def test_smooth_curves_reflect_the_previous_control(short: str, explicit: str) -> None:
    (a,) = flatten_path_data(short)
    (b,) = flatten_path_data(explicit)
    np.testing.assert_allclose(a, b, rtol=0, atol=1e-12)


def test_paths_become_strokes_with_y_flipped() -> None:
    sf = loads_svg(svg("M0 0 L3 4", "M0 0 L1 0 M0 2 L1 2"), source="a.svg")
    assert [r.name for r in sf.strokes] == ["path[0]", "path[1].subpath[0]", "path[1].subpath[1]"]
    np.testing.assert_array_equal(sf.strokes[0].stroke.points, [[0, 0], [3, -4]])
    np.testing.assert_array_equal(sf.strokes[2].stroke.points, [[0, -2], [1, -2]])
    for r in sf.strokes:
        assert (r.role, r.parameterisation, r.stroke.times) == ("stc", "arc_length", None)
    assert sf.plane == DEFAULT_PLANE


def test_hidden_containers_are_skipped() -> None:
    doc = f'<svg {NS}><defs><path d="M0 0 L9 9"/></defs><g><path d="M0 0 L1 1"/></g></svg>'
    sf = loads_svg(doc)
    assert len(sf.strokes) == 1
    assert sf.strokes[0].stroke.length == pytest.approx(np.sqrt(2))


def test_bundled_example() -> None:
    path = package_data_path("strokes", "curve.svg")
    sf = read_stroke_file(path)
    assert read_svg(path) == sf
    arc, zigzag = sf.strokes
    assert "arc" in (arc.name or "")
    assert arc.stroke.n_points > 10
    np.testing.assert_array_equal(
        zigzag.stroke.points, [[10, -50], [30, -40], [50, -60], [70, -40]]
    )


@pytest.mark.parametrize(
    ("doc", "where", "problem"),
    [
        (svg("M0 0 A5 5 0 2 1 10 0"), "path[0]", "arc flag must be 0 or 1"),
        (svg("M0 0 L1 1", "M0 0 a5 5 0 0 -1 10 0"), "path[1]", "arc flag must be 0 or 1"),
        (svg("M0 0 A5 5 0 0 1 10"), "path[0]", "A needs 7 numbers"),
        (
            f'<svg {NS}><path id="p" transform="scale(2)" d="M0 0 L1 1"/></svg>',
            "path[0] (id 'p')",
            ERR_TRANSFORM,
        ),
        (svg("M0 0 L1 1", wrap='g transform="translate(1 0)"'), "path[0]", ERR_TRANSFORM),
        (svg("L1 1"), "path[0]", "must start with a moveto"),
        (svg("1 1"), "path[0]", "must start with a moveto"),
        (svg("M0 0 L1"), "path[0]", "L needs 2 numbers"),
        (svg("M0 0 C1 1 2 2"), "path[0]", "C needs 6 numbers"),
        (svg("M0 0 L1 1 Z 3 4"), "path[0]", "numbers after Z"),
        (svg("M0 0 L1 # 1"), "path[0]", ERR_PATH_DATA),
        (svg("M0 0 X1 1"), "path[0]", "unknown command 'X'"),
        (svg("M0 0 L0 0"), "path[0]", "2 distinct points"),
        (svg("M0 0 C0 1e200 1e200 0 1 1"), "path[0]", "too large"),
        (svg("M0 0 C0 1e308 -1e308 0 1 1"), "path[0]", "non-finite"),
        (svg("M0 0 L1e999 0"), "path[0]", "non-finite"),
        (svg("M0 0"), "", ERR_NO_PATHS),
        (f"<svg {NS}><polyline points='0 0 1 1'/></svg>", "", ERR_NO_PATHS),
        ("<ink/>", "", ERR_NOT_SVG),
        ('<!DOCTYPE svg PUBLIC "-//W3C//DTD SVG 1.1//EN" "x.dtd"><svg/>', "", ERR_DTD),
    ],
)
def test_errors_name_the_path(doc: str, where: str, problem: str) -> None:
    with pytest.raises(StrokeFileError) as info:
        loads_svg(doc, source="bad.svg")
    assert (info.value.source, info.value.where) == ("bad.svg", where)
    assert problem in info.value.problem


@pytest.mark.parametrize("tol", [0.0, -1.0, float("nan"), float("inf")])
def test_bad_tolerance(tol: float) -> None:
    with pytest.raises(StrokeFileError, match=ERR_TOLERANCE):
        loads_svg(svg("M0 0 L1 1"), tolerance=tol)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_stroke_file_error(data: bytes) -> None:
    with contextlib.suppress(StrokeFileError):
        loads_svg(data)


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet="MmLlHhVvCcSsQqTtZzAa0123456789 ,.-+eE", max_size=60))
def test_random_path_data_raises_only_stroke_file_error(d: str) -> None:
    with contextlib.suppress(StrokeFileError):
        loads_svg(svg(d))
