"""The matcher's scratch arrays, reused across solves of one shape, never reach a result.

Work that never leaves a solve goes into per-thread arrays kept for the next solve of
the same shape (``matcher._scratch``). A result must own its arrays: solving again
must not change an earlier result, stale scratch contents must not change a new one,
and threads must not share scratch.
"""

from __future__ import annotations

import threading

import numpy as np
import pytest
from space_time_sketch.stc_core.matching import matcher
from space_time_sketch.stc_core.matching.body_line import BodyLine, body_line_path
from space_time_sketch.stc_core.matching.matcher import MatchResult, match_body_line
from space_time_sketch.stc_core.matching.rig import RestPose
from test_matching import FRONT, S_GRID, camera, rest_dloa, vertical_chain

FIELDS = (
    "rotations",
    "scales",
    "locations",
    "target_lengths",
    "lengths",
    "stretch",
    "theta",
    "degenerate",
    "line_pose",
)
FRAMES = 12


def bent(dloa: np.ndarray, amount: float) -> np.ndarray:
    """``dloa`` (F, S, 2) bent about its first point by an angle growing along s and t."""
    f, s = dloa.shape[:2]
    ang = amount * np.linspace(0.2, 1.0, f)[:, None] * np.linspace(0.0, 1.0, s)[None, :]
    rel = dloa - dloa[:, :1]
    c, sn = np.cos(ang), np.sin(ang)
    out = np.stack([c * rel[..., 0] - sn * rel[..., 1], sn * rel[..., 0] + c * rel[..., 1]], -1)
    return out * (1.0 + 0.2 * amount) + dloa[:, :1]


def problem(view_name: str, n_line: int) -> tuple[RestPose, BodyLine, object, np.ndarray]:
    rest = vertical_chain(5)
    line = body_line_path(rest, rest.names[0], rest.names[n_line - 1])
    view = FRONT if view_name == "front" else camera(True)
    return rest, line, view, rest_dloa(rest, line, view, FRAMES)


def solve(rest: RestPose, line: BodyLine, view: object, dloa: np.ndarray) -> MatchResult:
    twist = 0.8 * np.linspace(0.0, 1.0, FRAMES)[:, None] * S_GRID[None, :]
    return match_body_line(rest, line, view, dloa, S_GRID, twist=twist)  # type: ignore[arg-type]


def snapshot(res: MatchResult) -> dict[str, np.ndarray]:
    return {n: np.array(getattr(res, n), copy=True) for n in FIELDS}


def assert_equal(res: MatchResult, kept: dict[str, np.ndarray]) -> None:
    for n in FIELDS:
        np.testing.assert_array_equal(getattr(res, n), kept[n], err_msg=n)


# The front view takes the batched solve, the perspective camera the bone-by-bone one; a
# one-bone line has (F, 1) arrays whose transposes are contiguous (a copy could be a view).
@pytest.mark.parametrize("view_name", ["front", "perspective"])
@pytest.mark.parametrize("n_line", [1, 5])
def test_the_next_solve_of_the_same_shape_leaves_a_result_alone(
    view_name: str, n_line: int
) -> None:
    rest, line, view, dloa = problem(view_name, n_line)
    first = solve(rest, line, view, bent(dloa, 0.6))
    second = solve(rest, line, view, bent(dloa, -0.9))
    # (line_pose is assembled on first access: only now, after the second solve.)
    got = snapshot(first)
    assert_equal(solve(rest, line, view, bent(dloa, 0.6)), got)
    # The second solve is a different pose, so sharing memory would have shown above.
    assert np.max(np.abs(second.rotations - first.rotations)) > 0.1


@pytest.mark.parametrize("view_name", ["front", "perspective"])
def test_stale_scratch_does_not_change_a_result(view_name: str) -> None:
    rest, line, view, dloa = problem(view_name, 5)
    matcher._SCRATCH.__dict__.pop("arrays", None)
    fresh = snapshot(solve(rest, line, view, bent(dloa, 0.5)))
    for amount in (-1.0, 0.3):  # leave other poses in the scratch arrays
        solve(rest, line, view, bent(dloa, amount))
    assert_equal(solve(rest, line, view, bent(dloa, 0.5)), fresh)
    assert matcher._SCRATCH.__dict__.get("arrays"), "the solve should keep its scratch"


def test_scratch_over_the_limit_is_not_kept(monkeypatch: pytest.MonkeyPatch) -> None:
    rest, line, view, dloa = problem("front", 5)
    kept = snapshot(solve(rest, line, view, bent(dloa, 0.5)))
    monkeypatch.setattr(matcher, "_SCRATCH_BYTES", 0)
    matcher._SCRATCH.__dict__.pop("arrays", None)
    assert_equal(solve(rest, line, view, bent(dloa, 0.5)), kept)
    assert not matcher._SCRATCH.__dict__.get("arrays")
    a = matcher._scratch("probe", (4, 4))
    assert a.shape == (4, 4) and matcher._scratch("probe", (4, 4)) is not a


def test_threads_do_not_share_scratch() -> None:
    rest, line, view, dloa = problem("front", 5)
    amounts = (0.7, -0.8)
    expected = [snapshot(solve(rest, line, view, bent(dloa, a))) for a in amounts]
    failures: list[str] = []
    start = threading.Barrier(len(amounts))

    def worker(i: int) -> None:
        start.wait()
        for _ in range(30):
            got = solve(rest, line, view, bent(dloa, amounts[i]))
            for n in FIELDS:
                if not np.array_equal(getattr(got, n), expected[i][n]):
                    failures.append(f"thread {i}: {n}")
                    return

    threads = [threading.Thread(target=worker, args=(i,)) for i in range(len(amounts))]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not failures, failures
