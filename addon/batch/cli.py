"""The ``stc`` command.

Exit codes: 0 success, 2 bad input (one clear line on stderr), 1 internal error.
Commands that need Blender import ``bpy`` lazily, so ``stc inspect`` runs in any
Python with numpy and scipy.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import sys
from collections.abc import Iterator, Sequence
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path

from ...stc_core.dloa.classify import MODES
from ...stc_core.errors import StcError
from ...stc_core.io.readers import read_stroke_file
from ...stc_core.io.summary import summarise_stroke_file
from ..errors import UsageError

EXIT_OK = 0
EXIT_INTERNAL = 1
EXIT_BAD_INPUT = 2


def _version() -> str:
    try:
        return version("space-time-sketch")
    except PackageNotFoundError:
        return "unknown"


def cmd_inspect(args: argparse.Namespace) -> int:
    reports = []
    for path in args.files:
        if not Path(path).is_file():
            raise UsageError(f"{path}: no such file")
        reports.append(summarise_stroke_file(read_stroke_file(path), mode=args.mode))
    out = reports[0] if len(reports) == 1 else reports
    json.dump(out, sys.stdout, indent=2 if args.indent else None)
    sys.stdout.write("\n")
    return EXIT_OK


def _parse_line(text: str) -> tuple[str, str]:
    a, sep, b = text.partition(":")
    if not sep or not a or not b:
        raise UsageError(f"--line: expected FROM_BONE:TO_BONE, got {text!r}")
    return a, b


def _parse_frames(text: str) -> tuple[int, int]:
    a, sep, b = text.partition(":")
    try:
        start, end = int(a), int(b)
    except ValueError:
        raise UsageError(f"--frames: expected START:END integers, got {text!r}") from None
    if not sep or start >= end:
        raise UsageError(f"--frames: expected START:END with START < END, got {text!r}")
    return start, end


class _CtrlC:
    """Ctrl-C once ``bpy`` is imported: raise KeyboardInterrupt, and remember it.

    Importing ``bpy`` replaces the C-level SIGINT handler with Blender's own, which
    only sets a "break" flag nobody reads here, so a batch would go on to the end;
    Python still believes its handler is installed, so it is set again explicitly.
    Blender also runs Python handlers of its own while it loads a file (e.g. Cycles'
    ``version_update``) and swallows an exception raised in them: the flag makes the
    batch stop between inputs even then (see :meth:`check`).
    """

    pressed = False

    @classmethod
    def install(cls) -> None:
        cls.pressed = False
        # An inherited SIG_IGN (nohup, background jobs) stays ignored.
        if signal.getsignal(signal.SIGINT) in (signal.default_int_handler, None):
            signal.signal(signal.SIGINT, cls._handler)

    @classmethod
    def _handler(cls, signum: int, frame: object) -> None:
        cls.pressed = True
        raise KeyboardInterrupt

    @classmethod
    def check(cls) -> None:
        if cls.pressed:
            raise KeyboardInterrupt


@contextlib.contextmanager
def _blender_stdout_to_stderr() -> Iterator[None]:
    """Blender prints to fd 1 from C; keep stdout for our own output (e.g. --json)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        os.dup2(saved, 1)
        os.close(saved)


class _Progress:
    """A one-line progress bar on a terminal; silent otherwise."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled

    def __call__(self, done: int, total: int, name: str) -> None:
        if not self.enabled:
            return
        width = 24
        fill = width * done // max(total, 1)
        bar = "#" * fill + "-" * (width - fill)
        end = "\n" if done >= total else ""
        sys.stderr.write(f"\r[{bar}] {done}/{total} {name[-40:]:<40}{end}")
        sys.stderr.flush()


def cmd_convert(args: argparse.Namespace) -> int:
    if (args.output is None) == (args.output_dir is None):
        raise UsageError("give exactly one of --output or --output-dir")
    for path in args.inputs:
        if not Path(path).is_file():
            raise UsageError(f"{path}: no such file")
    line = _parse_line(args.line)
    frames = _parse_frames(args.frames) if args.frames else None
    bar = _Progress(sys.stderr.isatty() and not args.json)

    def progress(done: int, total: int, name: str) -> None:
        _CtrlC.check()  # called between inputs: stop there if Ctrl-C was swallowed
        bar(done, total, name)

    # Blender prints while it loads and works: keep stdout for our summary.
    with _blender_stdout_to_stderr():
        from .convert import ConvertOptions, convert_files  # lazy: imports bpy

        _CtrlC.install()
        options = ConvertOptions(
            rig=Path(args.rig),
            line=line,
            armature=args.armature,
            camera=args.camera,
            frames=frames,
            fps=args.fps,
            mode=args.mode,
            stretch=args.stretch,
            volume=args.volume,
            force=args.force,
            previews=(Path(args.preview),) if args.preview else (),
            key_mode=args.keys,
            output_as=args.output_as,
        )
        results = convert_files(
            args.inputs,
            options,
            output=Path(args.output) if args.output else None,
            output_dir=Path(args.output_dir) if args.output_dir else None,
            progress=progress,
        )
        _CtrlC.check()
    failed = [r for r in results if not r.ok]
    if args.json:
        summary = {"results": [r.to_dict() for r in results], "failed": len(failed)}
        json.dump(summary, sys.stdout, indent=2)
        sys.stdout.write("\n")
    else:
        for r in results:
            if r.ok:
                print(
                    f"{r.input} -> {r.output} ({r.kind}, {len(r.bones)} bones, "
                    f"frames {r.frames[0]}-{r.frames[1]}, {r.seconds:.2f} s)"
                )
    for r in failed:
        print(f"stc: error: {r.error}", file=sys.stderr)
    return EXIT_BAD_INPUT if failed else EXIT_OK


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.output_dir)
    with _blender_stdout_to_stderr():
        from .demo import run_demo  # lazy: imports bpy

        _CtrlC.install()
        written = run_demo(out, previews=not args.no_preview, force=True)
        _CtrlC.check()
    for path in written:
        print(path)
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
        "length, parameterisation and, for space-time curves, the kind of motion (path, "
        "bounce, roll) with its evidence: singular points, self-intersections, thresholds.",
    )
    p.add_argument("files", nargs="+", metavar="FILE", help="stroke file (.json, .inkml, .svg)")
    p.add_argument("--compact", dest="indent", action="store_false", help="one-line JSON")
    p.add_argument(
        "--mode",
        default="auto",
        choices=MODES,
        help="classify as this kind instead of automatically",
    )
    p.set_defaults(func=cmd_inspect)

    p = sub.add_parser(
        "convert",
        help="bake stroke files onto a rig, writing .blend files",
        description="Turn stroke files into keyed actions on a rig, one .blend per input. "
        "The rig file is opened with scripts disabled and is never modified.",
    )
    p.add_argument("inputs", nargs="+", metavar="SHOT_OR_STROKE", help="stroke or shot files")
    p.add_argument("--rig", required=True, metavar="RIG.blend", help="the .blend with the rig")
    p.add_argument("--armature", metavar="NAME", help="armature object (default: the only one)")
    p.add_argument(
        "--line",
        required=True,
        metavar="FROM_BONE:TO_BONE",
        help="body line: the path between these bones follows the line of action",
    )
    p.add_argument("--camera", metavar="NAME", help="camera the strokes were drawn in")
    p.add_argument("--frames", metavar="START:END", help="frame range (default: file, then scene)")
    p.add_argument("--fps", type=float, help="frames per second of the output scene")
    p.add_argument(
        "--mode",
        default="auto",
        choices=MODES,
        help="how the stroke becomes motion (default: classify it)",
    )
    p.add_argument(
        "--no-stretch",
        dest="stretch",
        action="store_false",
        help="rigid bones: no squash and stretch",
    )
    vol = p.add_mutually_exclusive_group()
    vol.add_argument(
        "--volume",
        dest="volume",
        action="store_true",
        default=True,
        help="preserve volume when stretching (default)",
    )
    vol.add_argument(
        "--no-volume",
        dest="volume",
        action="store_false",
        help="scale bones along their length only",
    )
    outg = p.add_mutually_exclusive_group(required=True)
    outg.add_argument("--output", metavar="OUT.blend", help="output file (one input)")
    outg.add_argument("--output-dir", metavar="DIR", help="output folder (one .blend per input)")
    p.add_argument(
        "--preview",
        metavar="FILE.png|FILE.gif",
        help="also render a contact sheet (.png) or an animated GIF",
    )
    p.add_argument(
        "--keys",
        default="every-frame",
        choices=["every-frame", "sparse"],
        help="a key on every frame (default), or Bézier keys within 0.5%% of the body length",
    )
    p.add_argument(
        "--output-as",
        default="action",
        choices=["action", "nla-replace", "nla-combine"],
        help="keys in the rig's action (default), or a strip on a new NLA track (Replace/Combine)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument("--json", action="store_true", help="print a machine-readable summary")
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser(
        "demo",
        help="build the bundled dragon and bake the bundled strokes onto it",
        description="Build a dragon character in code, bake the bundled path-following, "
        "bounce and roll strokes onto it, and write .blend files and previews.",
    )
    p.add_argument(
        "--output-dir",
        default="stc-demo",
        metavar="DIR",
        help="where to write (default: ./stc-demo)",
    )
    p.add_argument("--no-preview", action="store_true", help="skip the preview pictures")
    p.set_defaults(func=cmd_demo)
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
    except Exception as exc:  # last resort: report, exit 1
        print(f"stc: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    raise SystemExit(main())
