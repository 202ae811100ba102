"""The ``stc`` command.

Exit codes: 0 success, 2 bad input (one clear line on stderr), 1 internal error.
Commands that need Blender import ``bpy`` lazily, so ``stc inspect`` runs in any
Python with numpy and scipy.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path

from ..stc_core.errors import StcError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2


class UsageError(StcError):
    """A command-line request that cannot be carried out as given."""


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("space-time-sketch")
    except PackageNotFoundError:
        return "unknown"


def cmd_inspect(args: argparse.Namespace) -> int:
    from ..stc_core.inspect import summarise_stroke_file
    from ..stc_core.stroke_file import read_stroke_file

    reports = []
    for path in args.files:
        if not Path(path).is_file():
            raise UsageError(f"{path}: no such file")
        reports.append(summarise_stroke_file(read_stroke_file(path)))
    out = reports[0] if len(reports) == 1 else reports
    json.dump(out, sys.stdout, indent=2 if args.indent else None)
    sys.stdout.write("\n")
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="stc",
        description="Space-Time Sketch: turn pen strokes into character animation.",
        epilog="Exit codes: 0 ok, 2 bad input, 1 internal error.",
    )
    ap.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "inspect",
        help="print what a stroke file holds, as JSON",
        description="Print, as JSON, each stroke of the files: point count, duration, "
        "length, parameterisation.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="stroke file (.json, .inkml, .svg)")
    p.add_argument("--compact", dest="indent", action="store_false", help="one-line JSON")
    p.set_defaults(func=cmd_inspect)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except StcError as exc:
        print(f"stc: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("stc: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # noqa: BLE001 - last resort: report, exit 1
        print(f"stc: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
