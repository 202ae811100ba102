"""A small reader of the raw Omniglot online-stroke text format (tests only).

Format (see ``shared/data/omniglot/README.md``)::

    START
    x,y,t_ms
    ...
    BREAK      <- pen up: ends one stroke
    ...

The values are returned as they are in the file: no collapsing, no cleaning.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray


def omniglot_dir() -> Path:
    """The shared Omniglot subset: ``$STC_SHARED_DIR/data/omniglot``, else beside the repo."""
    env = os.environ.get("STC_SHARED_DIR")
    if env:
        return Path(env) / "data" / "omniglot"
    # tests/core/omniglot.py -> parents[2] is the repo, parents[3] holds shared/ beside it.
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "omniglot"


def read_drawing(path: Path) -> list[NDArray[np.float64]]:
    """Strokes of one drawing, each an (N, 3) array of x, y, t_ms (N may be 0 or 1)."""
    strokes: list[NDArray[np.float64]] = []
    current: list[list[float]] = []
    started = False
    for lineno, raw in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
        line = raw.strip()
        if not line:
            continue
        if line == "START":
            started = True
            continue
        if not started:
            raise ValueError(f"{path}:{lineno}: sample before START")
        if line == "BREAK":
            strokes.append(np.array(current, dtype=np.float64).reshape(-1, 3))
            current = []
            continue
        parts = line.split(",")
        if len(parts) != 3:
            raise ValueError(f"{path}:{lineno}: expected x,y,t, got {line!r}")
        current.append([float(p) for p in parts])
    if current:  # a drawing that ends without a final BREAK
        strokes.append(np.array(current, dtype=np.float64).reshape(-1, 3))
    return strokes


def drawing_files(root: Path) -> list[Path]:
    """Every drawing file under ``root``, sorted."""
    return sorted(root.rglob("*.txt"))
