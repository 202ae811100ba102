"""What a re-solve after an edit reuses: the curve's DLOA, its polar forms, its contact timing.

A sketching session re-solves the whole shot after every edit, mostly with the
same space-time curve. :func:`synthesise` keeps recent results by the stroke's
content, :meth:`Dloa.polar` keeps recent small results by their times, and the
typical dwell of a contact test is measured for all its probes at once. Each must
give exactly what the work done afresh gives, and a changed input must not be
answered from the cache.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from numpy.testing import assert_array_equal
from space_time_sketch.stc_core.dloa import classify as classify_mod
from space_time_sketch.stc_core.dloa import singular_points as sp
from space_time_sketch.stc_core.dloa.classify import (
    SYNTHESIS_CACHE_SIZE,
    clear_synthesis_cache,
    synthesise,
)
from space_time_sketch.stc_core.dloa.surface import POLAR_MEMO_CELLS
from space_time_sketch.stc_core.errors import DloaError
from space_time_sketch.stc_core.strokes.stroke import Stroke


def _arc(seed: int = 0, n: int = 160) -> Stroke:
    """A timed, slightly jittery arc, as the Draw tool leaves it (~120 Hz)."""
    rng = np.random.default_rng(seed)
    u = np.linspace(0.0, 1.0, n)
    pts = np.c_[0.15 + 0.7 * u, 0.45 + 0.12 * np.sin(2.0 * np.pi * u)]
    pts += rng.normal(scale=2e-4, size=pts.shape)
    return Stroke(pts, times=np.arange(n) / 120.0, label="test arc")


def _hops(n: int = 400) -> Stroke:
    """Three hops with a pause at each contact: a bounce whose contacts are timed."""
    th = np.linspace(0.0, 6.0 * np.pi, n)
    pts = np.stack([th - np.sin(th), 1.0 - np.cos(th)], -1)
    dt = np.full(n, 0.01)
    dt[np.abs(np.cos(th) - 1.0) < 0.02] = 0.06  # slow near the ground
    return Stroke(pts, times=np.cumsum(dt) - dt[0], label="test hops")


def _lines(d: object, t: np.ndarray) -> np.ndarray:
    return np.asarray(d.evaluate(np.linspace(0.0, 1.0, 33), t))  # type: ignore[attr-defined]


@pytest.fixture(autouse=True)
def _fresh_cache() -> None:
    clear_synthesis_cache()


def _count_classify(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    calls: list[int] = []
    real = classify_mod.classify

    def counting(*args: object, **kwargs: object) -> object:
        calls.append(1)
        return real(*args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(classify_mod, "classify", counting)
    return calls


def test_an_equal_stroke_read_again_is_not_classified_again(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    calls = _count_classify(monkeypatch)
    first = synthesise(_arc(), body_length=0.3)
    # A new Stroke with the same samples: what the next solve reads from the sketch.
    again = synthesise(_arc(), body_length=0.3)
    assert len(calls) == 1
    assert again[1] == first[1]
    t = np.linspace(0.0, 1.0, 50)
    assert_array_equal(_lines(again[0], t), _lines(first[0], t))


@pytest.mark.parametrize(
    "change",
    [
        "point",
        "time",
        "body_length",
        "mode",
        "parameterisation",
    ],
)
def test_any_changed_input_is_synthesised_afresh(
    change: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    base = _arc()
    kw: dict[str, object] = {"body_length": 0.3}
    synthesise(base, **kw)  # type: ignore[arg-type]
    stroke = base
    if change == "point":
        pts = np.array(base.points)
        pts[80, 1] += 1e-9  # the smallest edit still changes the stroke
        stroke = dataclasses.replace(base, points=pts)
    elif change == "time":
        times = np.array(base.times)
        times[100:] += 1e-6
        stroke = dataclasses.replace(base, times=times)
    elif change == "body_length":
        kw["body_length"] = 0.31
    elif change == "mode":
        kw["mode"] = "bounce"
    else:
        kw["parameterisation"] = "time"
    calls = _count_classify(monkeypatch)
    got = synthesise(stroke, **kw)  # type: ignore[arg-type]
    assert len(calls) == 1
    # And equal to a synthesis with nothing cached at all.
    clear_synthesis_cache()
    want = synthesise(stroke, **kw)  # type: ignore[arg-type]
    assert got[1] == want[1]
    t = np.linspace(0.0, 1.0, 50)
    assert_array_equal(_lines(got[0], t), _lines(want[0], t))


def test_a_stroke_renamed_is_the_same_analysis(monkeypatch: pytest.MonkeyPatch) -> None:
    """A picked-up stroke is named 'the new stroke' for its check, then by its index."""
    first = synthesise(_arc(), body_length=0.3)
    calls = _count_classify(monkeypatch)
    again = synthesise(dataclasses.replace(_arc(), label="sketch, stroke 1"), body_length=0.3)
    assert calls == []
    assert again is first


def test_a_refused_stroke_is_refused_by_its_own_name() -> None:
    """Errors are not kept: the same samples under another name are refused with that name."""
    synthesise(_arc(), body_length=0.3)  # its analysis is cached
    for label in ("first name", "second name"):
        with pytest.raises(DloaError, match=f"{label}: rolling needs a self-intersection loop"):
            synthesise(dataclasses.replace(_arc(), label=label), body_length=0.3, mode="roll")


def test_the_cache_keeps_only_the_most_recent_strokes(monkeypatch: pytest.MonkeyPatch) -> None:
    strokes = [_arc(seed) for seed in range(SYNTHESIS_CACHE_SIZE + 1)]
    for s in strokes:
        synthesise(s, body_length=0.3)
    calls = _count_classify(monkeypatch)
    synthesise(strokes[-1], body_length=0.3)  # recent: kept
    assert len(calls) == 0
    synthesise(strokes[0], body_length=0.3)  # the oldest: dropped
    assert len(calls) == 1
    assert len(classify_mod._SYNTHESISED) == SYNTHESIS_CACHE_SIZE


# -- Dloa.polar -------------------------------------------------------------------------
def test_polar_at_the_same_times_is_the_same_read_only_result() -> None:
    d, _ = synthesise(_arc(), body_length=0.3)
    t = np.linspace(0.0, 1.0, 250)
    first = d.polar(t, 32)
    again = d.polar(t.copy(), 32)
    assert again is first
    for a in (again.theta, again.lengths, again.root):
        assert not a.flags.writeable
        with pytest.raises(ValueError, match="read-only"):
            a[..., 0] = 0.0


def test_polar_at_other_times_or_segments_is_computed_afresh() -> None:
    d, _ = synthesise(_arc(), body_length=0.3)
    t = np.linspace(0.0, 1.0, 250)
    d.polar(t, 32)
    clear_synthesis_cache()
    fresh, _ = synthesise(_arc(), body_length=0.3)  # a new DLOA object: nothing memoised
    assert fresh is not d
    for tt, n in ((t[::2], 32), (t, 16), (np.r_[t[:-1], 0.999], 32)):
        got, want = d.polar(tt, n), fresh.polar(tt, n)
        assert_array_equal(got.theta, want.theta)
        assert_array_equal(got.lengths, want.lengths)
        assert_array_equal(got.root, want.root)


def test_large_polar_results_are_not_kept() -> None:
    d, _ = synthesise(_arc(), body_length=0.3)
    n = 64
    t = np.linspace(0.0, 1.0, POLAR_MEMO_CELLS // n + 1)
    a = d.polar(t, n)
    assert d.polar(t, n) is not a
    assert a.theta.flags.writeable


# -- contact timing ----------------------------------------------------------------------
@pytest.mark.parametrize("radius_fraction", [0.002, 0.02, 0.2, 2.0])
def test_dwell_of_all_probes_at_once_equals_each_probe_alone(radius_fraction: float) -> None:
    """The batched search gives each sample's dwell exactly, small discs to ones over the stroke
    (those widen past the batched window and finish one by one)."""
    for stroke in (_hops(), _hops(3000), _arc()):
        radius = radius_fraction * stroke.length
        js = np.arange(0, stroke.n_points, 7)
        got = sp._times_in_ball(stroke, js, radius)
        want = [sp._time_in_ball(stroke, int(j), radius) for j in js]
        assert_array_equal(got, want)
