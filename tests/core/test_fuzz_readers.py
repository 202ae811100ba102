"""A fast subset of ``bench/fuzz_readers.py``: bad files are refused, never crash or hang.

The readers (stroke and shot JSON, InkML, SVG) and the evaluation of what they read
may only raise the project's own errors (``StcError``). Cases are real files mutated
(byte flips, truncation, duplicated chunks, replaced numbers...) and generated
documents; each runs under a per-case wall-clock budget (a hang guard, not a speed
test: 5 s, about 6 times the slowest of 13 000 cases in the bench, 0.8 s).

Files over :data:`~space_time_sketch.stc_core.io._common.MAX_FILE_BYTES` are refused
by every reader: through a sparse file one byte over the real limit, and through a
patched small limit for bytes given directly.
"""

from __future__ import annotations

import importlib.util
import json
import math
import sys
from pathlib import Path
from types import ModuleType

import pytest
from space_time_sketch.stc_core.errors import StcError, StrokeFileError
from space_time_sketch.stc_core.io import _common as io_common
from space_time_sketch.stc_core.io import (
    inkml,
    svg,
)
from space_time_sketch.stc_core.io import shot_json as shot_file
from space_time_sketch.stc_core.io import stroke_json as stroke_file
from space_time_sketch.stc_core.io._common import MAX_FILE_BYTES, package_data_path
from space_time_sketch.stc_core.io.readers import read_stroke_file
from space_time_sketch.stc_core.solve import load_shot

BUDGET_S = 5.0
N_MUTATED = 360
N_GENERATED = 40  # per reader


def _load_bench() -> ModuleType:
    path = Path(__file__).resolve().parents[2] / "bench" / "fuzz_readers.py"
    spec = importlib.util.spec_from_file_location("stc_fuzz_readers", path)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up while it loads
    spec.loader.exec_module(mod)
    return mod


fuzz = _load_bench()


def _assert_clean(tally: object) -> None:
    bad = tally.bad  # type: ignore[attr-defined]
    report = "\n".join(f"{name}: {outcome}\n  {data[:300]!r}" for name, outcome, data in bad[:5])
    assert not bad, f"{len(bad)} bad case(s):\n{report}"


def test_seed_files_are_valid_and_cover_every_reader() -> None:
    seeds = fuzz.seed_files()
    assert {suffix for _, suffix, _ in seeds} == {".json", ".inkml", ".svg"}
    if fuzz.omniglot_dir().is_dir():
        assert any(name.startswith("omniglot/") for name, _, _ in seeds)
    readers = {
        ".json": shot_file.loads_shot_json,
        ".inkml": inkml.loads_inkml,
        ".svg": svg.loads_svg,
    }
    outcomes = {}
    for name, suffix, data in seeds:
        if name != "wave.json":  # a lone wave stroke is a layer, not a shot
            readers[suffix](data, name)  # every seed is a valid file...
        outcomes[name], _ = fuzz.run_case(suffix, data, BUDGET_S)
    # ... and all but the lone wave stroke (a layer, not a shot) evaluate.
    assert {n for n, o in outcomes.items() if o != "ok"} == {"wave.json"}, outcomes


def test_mutated_real_files_only_raise_stc_errors() -> None:
    tally = fuzz.run(fuzz.mutated_cases(N_MUTATED, seed=1), BUDGET_S)
    _assert_clean(tally)
    assert tally.total == N_MUTATED
    # Some mutations keep the file valid, most are refused: both paths are exercised.
    assert tally.counts["ok"] > 0
    assert sum(v for k, v in tally.counts.items() if k.startswith("refused:")) > N_MUTATED / 2


def test_generated_documents_only_raise_stc_errors() -> None:
    tally = fuzz.run(fuzz.generated_cases(N_GENERATED, seed=1), BUDGET_S)
    _assert_clean(tally)
    assert tally.total == 3 * N_GENERATED


@pytest.mark.parametrize(
    ("name", "suffix", "data", "where"),
    [
        (
            "unknown XML encoding",
            ".inkml",
            b'<?xml version="1.0" encoding="UTF-1"?><ink><trace>0 0, 1 1</trace></ink>',
            "",
        ),
        (
            "unknown XML encoding (SVG)",
            ".svg",
            b'<?xml version="1.0" encoding="pTF-8"?><svg><path d="M0 0 L1 1"/></svg>',
            "",
        ),
        (
            "SVG coordinate at the float limit",
            ".svg",
            b'<svg xmlns="http://www.w3.org/2000/svg"><path d="M 10 1.7976931348623157e308 '
            b'C 40 10, 160 10, 190 .5"/></svg>',
            "path[0]",
        ),
    ],
)
def test_regressions_found_by_fuzzing(name: str, suffix: str, data: bytes, where: str) -> None:
    reader = {".inkml": inkml.loads_inkml, ".svg": svg.loads_svg}[suffix]
    with pytest.raises(StrokeFileError) as info:
        reader(data, "bad" + suffix)
    assert info.value.source == "bad" + suffix and where in info.value.where


def test_huge_twist_angle_is_refused_not_nan() -> None:
    """A twist can at 1.8e308 rad made the twist field overflow to NaN (found by fuzzing)."""
    text = package_data_path("strokes", "refined.json").read_text()
    assert '"angle": 0.0' in text
    bad = text.replace('"angle": 0.0', '"angle": 1.7976931348623157e308', 1)
    with pytest.raises(StcError, match="angle"):
        shot_file.loads_shot_json(bad, "refined.json")


# -- size limit ----------------------------------------------------------------------------
@pytest.mark.parametrize("suffix", [".json", ".inkml", ".svg"])
def test_file_over_the_limit_is_refused(tmp_path: Path, suffix: str) -> None:
    big = tmp_path / f"big{suffix}"
    with big.open("wb") as fh:  # sparse: no disk blocks are written
        fh.truncate(MAX_FILE_BYTES + 1)
    for read in (read_stroke_file, load_shot):
        with pytest.raises(StrokeFileError, match="larger than the limit") as info:
            read(big)
        assert info.value.source == str(big)


def test_file_at_the_limit_is_read_not_refused_for_size(tmp_path: Path) -> None:
    exact = tmp_path / "exact.json"
    with exact.open("wb") as fh:
        fh.truncate(MAX_FILE_BYTES)  # NUL bytes: not JSON, but not too big either
    with pytest.raises(StrokeFileError) as info:
        read_stroke_file(exact)
    assert "larger than the limit" not in str(info.value)


@pytest.mark.parametrize("reader", ["stroke", "shot", "inkml", "svg"])
def test_bytes_over_a_patched_limit_are_refused(
    monkeypatch: pytest.MonkeyPatch, reader: str
) -> None:
    limit = 100
    # Every reader reads through io._common, which holds the one limit.
    monkeypatch.setattr(io_common, "MAX_FILE_BYTES", limit)
    fn, name = {
        "stroke": (stroke_file.loads_stroke_json, "line.inkml"),
        "shot": (shot_file.loads_shot_json, "path.json"),
        "inkml": (inkml.loads_inkml, "line.inkml"),
        "svg": (svg.loads_svg, "curve.svg"),
    }[reader]
    data = package_data_path("strokes", name).read_bytes()
    assert len(data) > limit
    with pytest.raises(StrokeFileError, match="larger than the limit"):
        fn(data, "big")


def test_segments_too_short_to_square_give_finite_intersections() -> None:
    """Segments ~1e-191 long have squared lengths of 0: their overlap was located as NaN."""
    from space_time_sketch.stc_core.dloa.classify import classify

    sf = svg.loads_svg(
        b'<svg xmlns="http://www.w3.org/2000/svg"><path d="M -605.8 -4e-298 '
        b'Q 0 0 0 0 H -9.5e-191 0 Q 0 0 0 0"/></svg>',
        "tiny.svg",
    )
    c = classify(sf.strokes[0].stroke)
    assert c.intersections, "the case must exercise a collinear overlap"
    for x in c.intersections:
        assert all(math.isfinite(v) for v in (x.alpha, x.beta, x.u_a, x.u_b, *x.point)), x


@pytest.mark.parametrize("index", [1, 2])  # the key stroke, the wave stroke
def test_huge_refinement_stroke_is_refused_not_a_crash(index: int) -> None:
    """A point at 1.8e308 in a wave stroke made its arc length inf and crashed np.interp."""
    doc = json.loads(package_data_path("strokes", "refined.json").read_text())
    doc["strokes"][index]["points"][3] = [1.7976931348623157e308, 0.0]
    with pytest.raises(StcError, match=r"point 3: coordinate beyond") as info:
        shot_file.loads_shot_json(json.dumps(doc), "refined.json")
    assert "refined.json" in str(info.value)
