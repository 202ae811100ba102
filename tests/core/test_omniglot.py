"""Every real Omniglot stroke through Stroke validation (and a sample through the InkML reader).

A stroke is one pen-down..BREAK run of raw samples. Each must either load or
raise StrokeError, and the rejected ones must be exactly those with fewer than
two distinct positions, plus those whose timestamps go back (the data README
says t is non-decreasing, but two strokes have a timestamp 5-7 ms earlier than
the one before it; the stroke model rightly refuses them). Both conditions are
computed here with numpy, independently of stroke.py, and each rejection must
give the matching reason.
"""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from omniglot import drawing_files, omniglot_dir, read_drawing
from space_time_sketch.stc_core._typing import FloatArray
from space_time_sketch.stc_core.errors import StrokeError
from space_time_sketch.stc_core.io.inkml import loads_inkml
from space_time_sketch.stc_core.strokes.stroke import ERR_TIMES_DECREASE, ERR_TOO_FEW, Stroke

ROOT = omniglot_dir()
pytestmark = pytest.mark.skipif(
    not ROOT.is_dir(), reason=f"Omniglot data not found at {ROOT} (set STC_SHARED_DIR)"
)


@pytest.fixture(scope="module")
def drawings() -> list[tuple[Path, list[FloatArray]]]:
    files = drawing_files(ROOT)
    assert files, f"no drawings under {ROOT}"
    return [(f, read_drawing(f)) for f in files]


def _distinct_positions(samples: FloatArray) -> int:
    return 0 if samples.shape[0] == 0 else int(np.unique(samples[:, :2], axis=0).shape[0])


def test_every_stroke_loads_or_is_rejected_for_too_few_positions(
    drawings: list[tuple[Path, list[FloatArray]]],
) -> None:
    loaded = 0
    reasons: Counter[str] = Counter()
    mismatches = []
    for path, strokes in drawings:
        for i, samples in enumerate(strokes):
            label = f"{path.relative_to(ROOT)}[{i}]"
            if _distinct_positions(samples) < 2:
                expected: str | None = ERR_TOO_FEW
            elif np.any(np.diff(samples[:, 2]) < 0):
                expected = ERR_TIMES_DECREASE
            else:
                expected = None
            try:
                s = Stroke(samples[:, :2], times=samples[:, 2] / 1000.0, label=label)
            except StrokeError as exc:  # anything else propagates and fails the test
                msg = str(exc)
                n_raw = samples.shape[0]
                detail = f"{n_raw} raw sample(s)" if n_raw < 3 else ">= 3 raw samples"
                reasons[f"{expected or msg} ({detail})"] += 1
                if expected is None or expected not in msg:
                    mismatches.append(f"expected {expected}, got {msg}")
                continue
            loaded += 1
            if expected is not None:
                mismatches.append(f"{label}: loaded, expected {expected}")
                continue
            # Collapsing keeps every raw sample and the whole duration.
            assert int(s.multiplicity.sum()) == samples.shape[0]
            assert s.duration == pytest.approx((samples[-1, 2] - samples[0, 2]) / 1000.0, abs=1e-12)
    rejected = sum(reasons.values())
    print(f"\nOmniglot: {len(drawings)} drawings, {loaded} strokes loaded, {rejected} rejected")
    for reason, count in sorted(reasons.items()):
        print(f"  rejected {count}: {reason}")
    assert not mismatches, mismatches[:10]
    assert loaded > 0


def _to_inkml(strokes: list[FloatArray]) -> str:
    # Files store y negated (y up); InkML's y grows down, so write -y.
    traces = "".join(
        "<trace>" + ", ".join(f"{x!r} {-y!r} {t!r}" for x, y, t in s) + "</trace>" for s in strokes
    )
    return (
        '<ink xmlns="http://www.w3.org/2003/InkML"><traceFormat><channel name="X"/>'
        '<channel name="Y"/><channel name="T" units="ms"/></traceFormat>' + traces + "</ink>"
    )


def test_inkml_reader_reproduces_omniglot_strokes(
    drawings: list[tuple[Path, list[FloatArray]]],
) -> None:
    # Every 20th drawing whose strokes are all valid, converted to InkML text.
    checked = 0
    for path, strokes in drawings[::20]:
        if any(_distinct_positions(s) < 2 or np.any(np.diff(s[:, 2]) < 0) for s in strokes):
            continue
        sf = loads_inkml(_to_inkml(strokes), source=str(path))
        assert len(sf.strokes) == len(strokes)
        for rec, samples in zip(sf.strokes, strokes, strict=True):
            direct = Stroke(samples[:, :2], times=samples[:, 2] / 1000.0)
            np.testing.assert_array_equal(rec.stroke.points, direct.points)
            np.testing.assert_allclose(rec.stroke.times, direct.times, rtol=0, atol=1e-12)
        checked += 1
    assert checked > 10
