"""The InkML reader: channels, units, difference encodings, y flip, hostile XML."""

from __future__ import annotations

import contextlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from space_time_sketch.stc_core.errors import StrokeFileError
from space_time_sketch.stc_core.io import _common as io_common
from space_time_sketch.stc_core.io._common import ERR_DTD, ERR_XML, package_data_path
from space_time_sketch.stc_core.io.inkml import (
    ERR_BAD_VALUE,
    ERR_FIRST_DIFF,
    ERR_NO_TRACES,
    ERR_NO_XY,
    ERR_NOT_INKML,
    ERR_T_UNITS,
    ERR_VALUE_COUNT,
    loads_inkml,
    read_inkml,
)
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.strokes.record import DEFAULT_PLANE, Plane

NS = 'xmlns="http://www.w3.org/2003/InkML"'


def ink(body: str, fmt: str = "") -> str:
    return f"<ink {NS}>{fmt}{body}</ink>"


def channels(*names: str, t_units: str | None = None) -> str:
    out = []
    for n in names:
        units = f' units="{t_units}"' if n == "T" and t_units is not None else ""
        out.append(f'<channel name="{n}"{units}/>')
    return "<traceFormat>" + "".join(out) + "</traceFormat>"


def test_default_channels_and_y_flip() -> None:
    sf = loads_inkml(ink("<trace>0 0, 10 0, 10 5</trace>"), source="a.inkml")
    (rec,) = sf.strokes
    np.testing.assert_array_equal(rec.stroke.points, [[0, 0], [10, 0], [10, -5]])
    assert rec.stroke.times is None
    assert rec.stroke.pressure is None
    assert (rec.role, rec.time, rec.parameterisation) == ("stc", None, "uniform")
    assert sf.plane == DEFAULT_PLANE
    assert sf.camera is None
    assert sf.plane.view_direction == (0.0, 1.0, 0.0)  # Blender's front view looks along +Y
    assert sf.source == "a.inkml"


def test_line_geometry_is_kept() -> None:
    # 11 points on y = 2x in InkML (y down) -> y = -2x after the flip.
    x = np.linspace(0.0, 5.0, 11)
    text = ", ".join(f"{a!r} {2 * a!r}" for a in x)
    s = loads_inkml(ink(f"<trace>{text}</trace>")).strokes[0].stroke
    np.testing.assert_allclose(s.points, np.stack([x, -2 * x], 1), rtol=0, atol=1e-12)
    assert s.length == pytest.approx(5 * np.sqrt(5), rel=1e-12)


@pytest.mark.parametrize(("units", "scale"), [(None, 1e-3), ("ms", 1e-3), ("s", 1.0)])
def test_time_units(units: str | None, scale: float) -> None:
    doc = ink("<trace>0 0 0, 1 0 250, 2 0 1000</trace>", channels("X", "Y", "T", t_units=units))
    s = loads_inkml(doc).strokes[0].stroke
    np.testing.assert_allclose(s.times, np.array([0, 250, 1000]) * scale, rtol=1e-15)


def test_channel_order_force_and_extra_channels() -> None:
    doc = ink(
        "<trace>100 1 2 0.5 9, 110 3 4 0.25 9</trace>",
        channels("T", "X", "Y", "F", "Z"),
    )
    s = loads_inkml(doc).strokes[0].stroke
    np.testing.assert_array_equal(s.points, [[1, -2], [3, -4]])
    np.testing.assert_allclose(s.times, [0.1, 0.11], rtol=1e-15)
    np.testing.assert_array_equal(s.pressure, [0.5, 0.25])


def test_intermittent_channel_values_are_ignored() -> None:
    fmt = (
        '<traceFormat><channel name="X"/><channel name="Y"/>'
        '<intermittentChannels><channel name="F"/></intermittentChannels></traceFormat>'
    )
    s = loads_inkml(ink("<trace>0 0 1, 1 1, 2 2 3</trace>", fmt)).strokes[0].stroke
    np.testing.assert_array_equal(s.points, [[0, 0], [1, -1], [2, -2]])


def test_difference_encodings_equal_explicit_values() -> None:
    x = [3.0, 4.0, 6.0, 9.0, 13.0, 14.0, 14.5]
    y = [1.0, 1.0, 2.0, 4.0, 4.0, 5.0, 7.0]
    explicit = ", ".join(f"{a} {b}" for a, b in zip(x, y, strict=True))
    # x: explicit, then first differences, then second differences, then explicit again.
    # y: explicit throughout, with a "!" on point 3 to show it is accepted.
    encoded = "3 1, '1 1, 2 2, \"1 !4, 1 4, !14 5, '0.5 7"
    a = loads_inkml(ink(f"<trace>{explicit}</trace>")).strokes[0].stroke
    b = loads_inkml(ink(f"<trace>{encoded}</trace>")).strokes[0].stroke
    np.testing.assert_allclose(b.points, a.points, rtol=0, atol=1e-12)


def test_numbers_without_separating_spaces() -> None:
    s = loads_inkml(ink("<trace>1-2,.5 1e1,-3.25-4</trace>")).strokes[0].stroke
    np.testing.assert_array_equal(s.points, np.array([[1, 2], [0.5, -10], [-3.25, 4]]))


def test_trace_groups_pen_up_and_context_formats() -> None:
    doc = f"""<ink {NS}>
      <definitions>
        <context xml:id="ctxT">{channels("X", "Y", "T", t_units="s")}</context>
        <traceFormat xml:id="fmtF">{channels("X", "Y", "F")[13:-14]}</traceFormat>
        <context xml:id="ctxF" traceFormatRef="#fmtF"/>
      </definitions>
      <traceGroup>
        <trace>0 0, 1 1</trace>
        <trace type="penUp">5 5, 6 6</trace>
        <trace contextRef="#ctxT">0 0 0, 2 0 0.5</trace>
        <trace contextRef="#ctxF">0 0 0.5, 2 0 0.25</trace>
      </traceGroup>
    </ink>"""
    sf = loads_inkml(doc)
    assert [r.name for r in sf.strokes] == ["trace[0]", "trace[2]", "trace[3]"]
    # Formats in <definitions> apply only where referenced: trace 0 keeps X Y.
    assert sf.strokes[0].stroke.times is None
    np.testing.assert_array_equal(sf.strokes[1].stroke.times, [0.0, 0.5])
    np.testing.assert_array_equal(sf.strokes[2].stroke.pressure, [0.5, 0.25])


def test_top_level_format_is_the_default() -> None:
    doc = ink("<trace>0 0 5, 1 1 6</trace>", channels("X", "Y", "T", t_units="s"))
    np.testing.assert_array_equal(loads_inkml(doc).strokes[0].stroke.times, [5, 6])


def test_placement_keywords() -> None:
    plane = Plane((0, 0, 1), (0, 1, 0), (0, 0, 1))
    assert loads_inkml(ink("<trace>0 0, 1 1</trace>"), plane=plane).plane == plane
    sf = loads_inkml(ink("<trace>0 0, 1 1</trace>"), camera="Cam")
    assert (sf.camera, sf.plane) == ("Cam", None)
    with pytest.raises(StrokeFileError, match="exactly one"):
        loads_inkml(ink("<trace>0 0, 1 1</trace>"), plane=plane, camera="Cam")


def test_bundled_example(tmp_path: Path) -> None:
    path = package_data_path("strokes", "line.inkml")
    sf = read_stroke_file(path)
    assert read_inkml(path) == sf
    assert len(sf.strokes) == 2
    first, second = sf.strokes
    np.testing.assert_array_equal(first.stroke.points[:, 1], [-100, -90, -80, -70, -60])
    assert second.stroke.n_points == 4  # (50, 50) repeated: collapsed with a 60 ms dwell
    assert second.stroke.dwell[2] == pytest.approx(0.06, abs=1e-12)


@pytest.mark.parametrize(
    ("doc", "where", "problem"),
    [
        (ink("<trace>0 0, 1</trace>"), "trace[0].point[1]", ERR_VALUE_COUNT),
        (ink("<trace>0 0, 1 1 1</trace>"), "trace[0].point[1]", ERR_VALUE_COUNT),
        (ink("<trace>0 0</trace><trace>0 0, 1 x</trace>"), "trace[1].point[1]", ERR_BAD_VALUE),
        (ink("<trace>0 0, * 1</trace>"), "trace[0].point[1]", ERR_BAD_VALUE),
        (ink("<trace>0 0, ? 1</trace>"), "trace[0].point[1]", ERR_BAD_VALUE),
        (ink("<trace>'0 0, 1 1</trace>"), "trace[0].point[0]", ERR_FIRST_DIFF),
        (ink("<trace>0 0, 1e999 1</trace>"), "trace[0].point[1]", "non-finite"),
        (ink("<trace>0 0, 0 0</trace>"), "trace[0]", "2 distinct points"),
        (ink("<trace>0 0 5, 1 1 4</trace>", channels("X", "Y", "T")), "trace[0]", "decrease"),
        (ink("<trace>0 0 -1, 1 1 1</trace>", channels("X", "Y", "F")), "trace[0]", "negative"),
        (ink("<trace>0 0, 1 1</trace>", channels("X", "T")), "trace[0]", ERR_NO_XY),
        (
            ink("<trace>0 0 0, 1 1 1</trace>", channels("X", "Y", "T", t_units="min")),
            "trace[0]",
            ERR_T_UNITS,
        ),
        (ink(""), "", ERR_NO_TRACES),
        (ink('<trace type="penUp">0 0, 1 1</trace>'), "", ERR_NO_TRACES),
        ("<svg><trace>0 0, 1 1</trace></svg>", "", ERR_NOT_INKML),
        ("<ink><trace>0 0, 1 1</trace>", "line 1 column 28", ERR_XML),
        ("", "line 1 column 0", ERR_XML),
    ],
)
def test_errors_name_trace_and_point(doc: str, where: str, problem: str) -> None:
    with pytest.raises(StrokeFileError) as info:
        loads_inkml(doc, source="bad.inkml")
    assert (info.value.source, info.value.where) == ("bad.inkml", where)
    assert problem in info.value.problem


BILLION_LAUGHS = """<?xml version="1.0"?>
<!DOCTYPE lolz [
 <!ENTITY lol "lol">
 <!ENTITY lol2 "&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;&lol;">
 <!ENTITY lol3 "&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;&lol2;">
 <!ENTITY lol9 "&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;&lol3;">
]>
<ink><trace>&lol9;</trace></ink>"""

EXTERNAL_ENTITY = """<?xml version="1.0"?>
<!DOCTYPE ink [<!ENTITY xxe SYSTEM "file:///etc/passwd">]>
<ink><trace>&xxe;</trace></ink>"""


@pytest.mark.parametrize(
    "data",
    [
        BILLION_LAUGHS.encode(),
        EXTERNAL_ENTITY.encode(),
        b'<!doctype ink SYSTEM "http://example.invalid/ink.dtd"><ink/>',
        b'<?xml version="1.0"?><!DocType ink><ink><trace>0 0, 1 1</trace></ink>',
        b"<!ENTITY x 'y'><ink/>",
        b"<!  DOCTYPE ink><ink/>",
        # UTF-16 with BOM: the declaration is only visible after decoding.
        "\ufeff" + EXTERNAL_ENTITY.replace('version="1.0"', 'version="1.0" encoding="UTF-16"'),
    ],
    ids=["billion-laughs", "external-entity", "lower", "mixed", "entity-only", "spaces", "utf16"],
)
def test_hostile_xml_is_refused_before_parsing(data: bytes | str) -> None:
    raw = data.encode("utf-16-le") if isinstance(data, str) else data
    with pytest.raises(StrokeFileError, match=ERR_DTD):
        loads_inkml(raw, source="evil.inkml")


def test_utf16_without_doctype_is_read() -> None:
    doc = '\ufeff<?xml version="1.0" encoding="UTF-16"?>' + ink("<trace>0 0, 1 1</trace>")
    assert loads_inkml(doc.encode("utf-16-le")).strokes[0].stroke.n_points == 2


def test_nul_bytes_without_bom_are_refused() -> None:
    with pytest.raises(StrokeFileError, match="NUL byte"):
        loads_inkml("<ink/>".encode("utf-16-le"))


def test_size_limit(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    doc = ink("<trace>0 0, 1 1</trace>")
    path = tmp_path / "a.inkml"
    path.write_text(doc)
    monkeypatch.setattr(io_common, "MAX_FILE_BYTES", len(doc) - 1)
    with pytest.raises(StrokeFileError, match="larger than the limit"):
        read_inkml(path)


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_stroke_file_error(data: bytes) -> None:
    with contextlib.suppress(StrokeFileError):
        loads_inkml(data)


_trace_text = st.text(alphabet="0123456789 ,.-+eE!'\"*?x\n", max_size=60)


@settings(max_examples=200, deadline=None)
@given(_trace_text, st.sampled_from(["", channels("X", "Y", "T"), channels("F", "Y", "X")]))
def test_random_trace_text_raises_only_stroke_file_error(text: str, fmt: str) -> None:
    with contextlib.suppress(StrokeFileError):
        loads_inkml(ink(f"<trace>{text}</trace>", fmt))
