"""The degenerate-input catalogue, core side: each case is refused with a clear ``StcError``.

Every case names what is wrong and where (file, stroke field, point, bone). File cases
also go through ``stc inspect``: exit code 2, one ``stc: error:`` line naming the file,
nothing on stdout. Two cases are *handled* rather than refused, because they are
ordinary in real rigs: one bone of a longer line pointing along the view axis, or of
zero length, keeps its rest rotation (flagged ``degenerate``) while the rest of the line
follows the DLOA; a whole line with no length in the view is refused.
Blender-side cases (rigs, cameras, actions, files) are in
``tests/blender/test_degenerate_blender.py``.
"""

from __future__ import annotations

import json
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
import pytest
from space_time_sketch.addon.batch import cli
from space_time_sketch.stc_core.dloa.classify import synthesise
from space_time_sketch.stc_core.errors import (
    DloaError,
    MatchError,
    StcError,
    StrokeError,
    StrokeFileError,
)
from space_time_sketch.stc_core.io import stroke_json as stroke_file
from space_time_sketch.stc_core.matching.rig import (
    RestPose,
    make_chain_rest_pose,
    rest_pose_from_bones,
)
from space_time_sketch.stc_core.matching.view import PlaneView
from space_time_sketch.stc_core.solve import BakeSettings, load_shot, solve_shot
from space_time_sketch.stc_core.strokes.stroke import Stroke

FRONT = PlaneView(origin=[0, 0, 0], u=[1, 0, 0], v=[0, 0, 1])
GOOD = [[0.0, 0.0], [0.5, 0.3], [1.0, 0.0], [1.5, 0.3], [2.0, 0.0]]
#: Hang guard for the big cases (seconds); generous: a guard, not a speed test.
HANG_GUARD_S = 120


def _doc(stroke: dict[str, Any]) -> str:
    return json.dumps(
        {
            "format": "stc-stroke",
            "version": 1,
            "plane": {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [0, 0, 1]},
            "strokes": [stroke],
        }
    )


def _inkml(trace: str) -> str:
    return f'<ink xmlns="http://www.w3.org/2003/InkML"><trace>{trace}</trace></ink>'


@contextmanager
def hang_guard(seconds: int) -> Iterator[None]:
    def fail(signum: int, frame: FrameType | None) -> None:
        raise TimeoutError(f"no answer within {seconds} s")

    old = signal.signal(signal.SIGALRM, fail)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def _chain_solve(
    path: Path, rest: RestPose | None = None, line: tuple[str, str] = ("bone.000", "bone.002")
) -> None:
    rp = rest or make_chain_rest_pose([[0, 0, 0], [0, 0, 0.4], [0, 0, 0.8], [0, 0, 1.2]])
    solve_shot(load_shot(path), rp, line, FRONT, BakeSettings(frames=(1, 24)))


# (name, file name, content, error type, substrings the message must hold, stage)
# stage "read": refused by the reader; "solve": the file reads, the solve refuses it.
FILE_CASES: list[tuple[str, str, str, type[StcError], tuple[str, ...], str]] = [
    (
        "one point",
        "one.json",
        _doc({"points": [[1, 2]]}),
        StrokeFileError,
        ("one.json", "strokes[0]", "2 distinct points"),
        "read",
    ),
    (
        "two identical points",
        "two.json",
        _doc({"points": [[1, 2], [1, 2]]}),
        StrokeFileError,
        ("two.json", "strokes[0]", "2 distinct points"),
        "read",
    ),
    (
        "only duplicates (zero length)",
        "dups.json",
        _doc({"points": [[3, 4]] * 500}),
        StrokeFileError,
        ("dups.json", "strokes[0]", "500 sample(s) at one position"),
        "read",
    ),
    (
        "NaN (JSON has none)",
        "nan.json",
        _doc({"points": GOOD}).replace("0.3", "NaN", 1),
        StrokeFileError,
        ("nan.json", "NaN"),
        "read",
    ),
    (
        "inf by overflow",
        "inf.json",
        _doc({"points": GOOD}).replace("0.3", "1e999", 1),
        StrokeFileError,
        ("inf.json", "strokes[0].points[1][1]", "finite"),
        "read",
    ),
    (
        "NaN in InkML",
        "nan.inkml",
        _inkml("0 0, nan 1, 2 2"),
        StrokeFileError,
        ("nan.inkml", "trace[0].point[1]", "not a number"),
        "read",
    ),
    (
        "non-monotonic times",
        "back.json",
        _doc({"points": GOOD, "t": [0.0, 0.1, 0.05, 0.2, 0.3]}),
        StrokeFileError,
        ("back.json", "strokes[0].t[2]", "decrease"),
        "read",
    ),
    (
        "times not one per point",
        "short.json",
        _doc({"points": GOOD, "t": [0.0, 0.1]}),
        StrokeFileError,
        ("short.json", "strokes[0].t", "5 points"),
        "read",
    ),
    (
        "enormous coordinates",
        "huge.json",
        _doc({"points": [[0, 0], [1e300, 0.5], [2, 0]]}),
        DloaError,
        ("huge.json", "strokes[0]", "point 1", "beyond"),
        "solve",
    ),
    (
        "enormous coordinates, all of them",
        "allhuge.json",
        _doc({"points": (np.array(GOOD) * 1e300).tolist()}),
        DloaError,
        ("allhuge.json", "strokes[0]", "point 1", "beyond"),
        "solve",
    ),
]


@pytest.mark.parametrize(
    ("name", "fname", "text", "err", "parts", "stage"), FILE_CASES, ids=[c[0] for c in FILE_CASES]
)
def test_degenerate_file_is_refused_clearly(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    name: str,
    fname: str,
    text: str,
    err: type[StcError],
    parts: tuple[str, ...],
    stage: str,
) -> None:
    path = tmp_path / fname
    path.write_text(text)
    run = load_shot if stage == "read" else _chain_solve
    with pytest.raises(err) as info:
        run(path)
    for part in parts:
        assert part in str(info.value), f"{name}: {part!r} not in {info.value}"
    # The command line says the same in one line and writes nothing to stdout.
    rc = cli.main(["inspect", str(path)])
    out, errs = capsys.readouterr()
    assert rc == cli.EXIT_BAD_INPUT, errs
    lines = errs.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("stc: error:") and fname in lines[0]
    assert out == ""


# (name, build, error type, substrings)
API_CASES: list[tuple[str, Callable[[], object], type[StcError], tuple[str, ...]]] = [
    ("one point", lambda: Stroke([[0, 0]], label="s"), StrokeError, ("s:", "2 distinct")),
    ("no points", lambda: Stroke(np.zeros((0, 2)), label="s"), StrokeError, ("no points",)),
    (
        "NaN point",
        lambda: Stroke([[0, 0], [np.nan, 1]], label="s"),
        StrokeError,
        ("point 1", "non-finite"),
    ),
    (
        "inf time",
        lambda: Stroke(GOOD, times=[0, 1, np.inf, 2, 3], label="s"),
        StrokeError,
        ("time 2", "non-finite"),
    ),
    (
        "times go back",
        lambda: Stroke(GOOD, times=[0, 1, 0.5, 2, 3], label="s"),
        StrokeError,
        ("time 2", "decrease"),
    ),
    (
        "zero duration, by time",
        lambda: Stroke(GOOD, times=[1.0] * 5, label="s").curve("time"),
        StrokeError,
        ("s:", "zero duration"),
    ),
    (
        "enormous coordinates",
        lambda: synthesise(Stroke([[0, 0], [1, 1], [1e300, 0]], label="s"), b=0.3),
        DloaError,
        ("s:", "point 2", "beyond"),
    ),
    (
        "a huge stroke coordinate 1e13",
        lambda: synthesise(Stroke(np.array(GOOD) * 1e13, label="s"), b=0.3),
        DloaError,
        ("point 1", "beyond"),
    ),
]


@pytest.mark.parametrize(
    ("name", "build", "err", "parts"), API_CASES, ids=[c[0] for c in API_CASES]
)
def test_degenerate_stroke_is_refused_clearly(
    name: str, build: Callable[[], object], err: type[StcError], parts: tuple[str, ...]
) -> None:
    with pytest.raises(err) as info:
        build()
    for part in parts:
        assert part in str(info.value), f"{name}: {part!r} not in {info.value}"


def test_largest_accepted_coordinates_still_solve() -> None:
    """Just inside the limit (1e12) the same drawing gives a finite DLOA and pose."""
    pts = np.array(GOOD) * 1e11
    dloa, _ = synthesise(Stroke(pts), b=0.3)
    assert np.all(np.isfinite(dloa.evaluate(np.linspace(0, 1, 9), np.linspace(0, 1, 5))))


def test_too_many_points_is_refused_by_the_documented_limit(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The real limit is 2 000 000 samples; the check is the same with a small one.
    monkeypatch.setattr(stroke_file, "MAX_POINTS_PER_STROKE", 100)
    path = tmp_path / "many.json"
    path.write_text(_doc({"points": [[i, i % 3] for i in range(101)]}))
    with pytest.raises(StrokeFileError, match="more samples than the limit") as info:
        load_shot(path)
    assert "many.json" in str(info.value) and "strokes[0].points" in str(info.value)


def test_a_million_points_are_handled(tmp_path: Path) -> None:
    """1 M samples (half the limit): read from a file and solved, finite, under a hang guard."""
    n = 1_000_000
    u = np.linspace(0.0, 1.0, n)
    pts = np.c_[4.0 * u, 0.3 * np.sin(2 * np.pi * u)]
    path = tmp_path / "million.json"
    path.write_text(_doc({"points": pts.round(6).tolist()}))  # not the writer under test
    with hang_guard(HANG_GUARD_S):
        shot = load_shot(path)
        rp = make_chain_rest_pose([[0, 0, 0], [0, 0, 0.4], [0, 0, 0.8], [0, 0, 1.2]])
        (sol,) = solve_shot(shot, rp, ("bone.000", "bone.002"), FRONT, BakeSettings(frames=(1, 24)))
    assert shot.base.stroke.n_points == n  # type: ignore[union-attr]
    assert sol.kind == "path"
    assert np.all(np.isfinite(sol.rotations)) and np.all(np.isfinite(sol.scales))


# -- rigs and body lines -------------------------------------------------------------------
def _solve(path: Path, rest: RestPose, line: tuple[str, str]) -> object:
    return solve_shot(load_shot(path), rest, line, FRONT, BakeSettings(frames=(1, 12)))


CHAIN = make_chain_rest_pose([[0, 0, 0], [0, 0, 1], [0, 0, 2]])
ALONG_VIEW = make_chain_rest_pose([[0, 0, 0], [0, 1, 0], [0, 2, 0]])
ZERO = make_chain_rest_pose([[0, 0, 0], [0, 0, 0]])
TWO_TREES = rest_pose_from_bones(
    ["a", "b"], [-1, -1], [[0, 0, 0], [1, 0, 0]], [[0, 0, 1], [1, 0, 1]]
)

# (name, build from a valid stroke file, error type, substrings)
RIG_CASES: list[tuple[str, Callable[[Path], object], type[StcError], tuple[str, ...]]] = [
    (
        "unknown from bone",
        lambda p: _solve(p, CHAIN, ("nope", "bone.001")),
        MatchError,
        ("'nope'",),
    ),
    (
        "unknown to bone",
        lambda p: _solve(p, CHAIN, ("bone.000", "tail.9")),
        MatchError,
        ("'tail.9'",),
    ),
    (
        "body line not a path",
        lambda p: _solve(p, TWO_TREES, ("a", "b")),
        MatchError,
        ("'a'", "'b'", "not connected"),
    ),
    (
        "line along the view axis",
        lambda p: _solve(p, ALONG_VIEW, ("bone.000", "bone.001")),
        MatchError,
        ("bone.000:bone.001", "view direction"),
    ),
    (
        "zero-length line",
        lambda p: _solve(p, ZERO, ("bone.000", "bone.000")),
        MatchError,
        ("bone.000:bone.000", "zero length"),
    ),
    (
        "armature with no bones",
        lambda p: rest_pose_from_bones([], [], np.zeros((0, 3)), np.zeros((0, 3))),
        MatchError,
        ("no bones",),
    ),
    ("frames backwards", lambda p: BakeSettings(frames=(10, 3)), DloaError, ("frames",)),
    ("frames not whole", lambda p: BakeSettings(frames=(1.5, 3)), DloaError, ("frames",)),
    ("unknown mode", lambda p: BakeSettings(frames=(1, 3), mode="hop"), DloaError, ("'hop'",)),
]


@pytest.mark.parametrize(
    ("name", "build", "err", "parts"), RIG_CASES, ids=[c[0] for c in RIG_CASES]
)
def test_degenerate_rig_is_refused_clearly(
    tmp_path: Path,
    name: str,
    build: Callable[[Path], object],
    err: type[StcError],
    parts: tuple[str, ...],
) -> None:
    p = tmp_path / "s.json"
    p.write_text(_doc({"points": GOOD}))
    with pytest.raises(err) as info:
        build(p)
    for part in parts:
        assert part in str(info.value), f"{name}: {part!r} not in {info.value}"


@pytest.mark.parametrize(
    ("name", "joints", "odd"),
    [
        ("one bone along the view axis", [[0, 0, 0], [0, 0, 1], [0, 1, 1], [0, 1, 2]], 1),
        ("one zero-length bone", [[0, 0, 0], [0, 0, 1], [0, 0, 1], [0, 0, 2]], 1),
    ],
)
def test_one_degenerate_bone_keeps_its_rest_pose(
    tmp_path: Path, name: str, joints: list[list[float]], odd: int
) -> None:
    p = tmp_path / "s.json"
    p.write_text(_doc({"points": GOOD}))
    rest = make_chain_rest_pose(joints)
    (sol,) = solve_shot(
        load_shot(p), rest, ("bone.000", "bone.002"), FRONT, BakeSettings(frames=(1, 12))
    )
    res = sol.match
    assert np.all(np.isfinite(res.rotations)) and np.all(np.isfinite(res.scales))
    k = list(sol.body_line.bones).index(odd)
    assert res.degenerate[:, k].all(), name
    assert not res.degenerate[:, [i for i in range(res.degenerate.shape[1]) if i != k]].any()
    # Its local rotation is the rest one (identity) on every frame.
    b = rest.names.index(rest.names[odd])
    np.testing.assert_allclose(np.abs(res.rotations[:, b, 0]), 1.0, atol=1e-9)
