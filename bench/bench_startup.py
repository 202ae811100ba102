"""Start-up cost: importing the ``stc`` command's module, beyond numpy.

Run::

    .venv/bin/python bench/bench_startup.py [--runs 9]

Each run is a fresh ``python -X importtime -c "import MODULE"``; the cumulative
import time of the module and of numpy inside it are read from that one
process, so the difference is ours (and scipy's) alone. Prints medians; the
goal is printed beside the figure.
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import sys

GOAL_BEYOND_NUMPY_S = 0.15
LINE = re.compile(r"import time:\s+(\d+)\s+\|\s+(\d+)\s+\|(\s*)(\S+)")


def one_run(module: str) -> tuple[float, float, list[tuple[float, str]]]:
    """(module seconds, numpy seconds, top-level imports of the module) for one process."""
    err = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", f"import {module}"],
        capture_output=True,
        text=True,
        check=True,
    ).stderr
    cum: dict[str, float] = {}
    for m in LINE.finditer(err):
        cum[m.group(4)] = max(cum.get(m.group(4), 0.0), int(m.group(2)) / 1e6)
    heavy = sorted(((s, n) for n, s in cum.items() if "." not in n), reverse=True)[:6]
    return cum[module], cum.get("numpy", 0.0), heavy


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=9)
    ap.add_argument("--module", default="space_time_sketch.addon.batch.cli")
    args = ap.parse_args()
    runs = [one_run(args.module) for _ in range(args.runs)]
    total = statistics.median(r[0] for r in runs)
    numpy_s = statistics.median(r[1] for r in runs)
    beyond = statistics.median(r[0] - r[1] for r in runs)
    print(f"import {args.module}: median {total * 1e3:.0f} ms over {args.runs} processes")
    print(f"  of which numpy     {numpy_s * 1e3:.0f} ms")
    print(
        f"  beyond numpy       {beyond * 1e3:.0f} ms   (goal <= {GOAL_BEYOND_NUMPY_S * 1e3:.0f} ms)"
    )
    print(
        "  top-level packages in the last run:",
        ", ".join(f"{n} {s * 1e3:.0f} ms" for s, n in runs[-1][2]),
    )


if __name__ == "__main__":
    main()
