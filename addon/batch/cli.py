"""The ``stc`` command (also ``blender -c stc`` once the extension is enabled).

Exit codes come from one table, :data:`.exits.EXIT_CODES`: 0 success, 2 bad input
(one ``stc: error:`` line per problem on stderr), 1 internal error, 130 Ctrl-C. A
reader closing the output early (``stc inspect … | head``) ends quietly with 0.
Commands that need Blender import ``bpy`` lazily, so ``stc inspect`` runs in any
Python with numpy and scipy; while Blender works its own output goes to a log
(:mod:`.capture`), and only the tool's lines reach the terminal.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

from ...stc_core.dloa.classify import MODES
from ...stc_core.dloa.surface import PLAY_AS_DRAWN
from ...stc_core.io.manifest import (
    ShotDefaults,
    ShotSpec,
    parse_dynamics,
    parse_fps,
    parse_frame_range,
    parse_line,
    parse_shard,
    read_manifest,
    select_shard,
)
from ...stc_core.io.readers import read_stroke_file
from ...stc_core.io.summary import summarise_stroke_file
from ...stc_core.keys import KEY_MODES, KEY_OUTPUTS
from ...stc_core.strokes.stroke import PARAMETERISATIONS
from ..errors import UsageError
from . import exits, runner, session
from .capture import BlenderLog
from .plan import shots_from_inputs
from .results import ConvertResult, write_report
from .worker import cpu_count

EXIT_OK = exits.EXIT_OK
EXIT_INTERNAL = exits.EXIT_INTERNAL
EXIT_BAD_INPUT = exits.EXIT_BAD_INPUT


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version  # lazy: ~30 ms, --version only

    try:
        return version("space-time-sketch")
    except PackageNotFoundError:
        return "unknown"


class _VersionAction(argparse.Action):
    """``--version``, with the version looked up only when asked for."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: object) -> None:
        super().__init__(option_strings, dest, nargs=0, help="show the version and exit")

    def __call__(self, parser: argparse.ArgumentParser, *args: object, **kwargs: object) -> None:
        sys.stdout.write(f"{parser.prog} {_version()}\n")
        parser.exit()


def cmd_inspect(args: argparse.Namespace) -> int:
    reports = []
    for path in args.files:
        if not Path(path).is_file():
            raise UsageError(f"{path}: no such file")
        reports.append(summarise_stroke_file(read_stroke_file(path), mode=args.mode))
    out = reports[0] if len(reports) == 1 else reports
    json.dump(out, sys.stdout, indent=2 if args.indent else None)
    sys.stdout.write("\n")
    sys.stdout.flush()
    return EXIT_OK


def _usage(parse: object, text: str) -> object:
    """Run a core parser on a command-line value; its ValueError becomes a usage error."""
    try:
        return parse(text)  # type: ignore[operator]
    except ValueError as exc:
        raise UsageError(str(exc)) from None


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


class _Terminal:
    """The tool's own lines, with a one-line progress bar on a terminal.

    Lines are written whole; the bar is erased first and drawn again after, so
    nothing lands in the middle of it (Blender's output is in the log, not here).
    """

    def __init__(self, out: TextIO, err: TextIO, *, bar: bool) -> None:
        self.out, self.err = out, err
        self.bar = bar and err.isatty()
        self._drawn = ""
        self._closed: set[TextIO] = set()

    def _erase(self) -> None:
        if self._drawn:
            self.err.write("\r\x1b[K")
            self.err.flush()
            self._drawn = ""

    def line(self, text: str, *, error: bool = False) -> None:
        drawn = self._drawn
        self._erase()
        stream = self.err if error else self.out
        if stream not in self._closed:
            try:
                stream.write(text + "\n")
                stream.flush()
            except BrokenPipeError:
                # The reader went away: the batch still runs to the end (and its exit
                # code and --report still say how it went).
                self._closed.add(stream)
        if drawn:
            self.err.write(drawn)
            self.err.flush()
            self._drawn = drawn

    def progress(self, done: int, total: int, name: str) -> None:
        if not self.bar:
            return
        width = 24
        fill = width * done // max(total, 1)
        text = f"[{'#' * fill}{'-' * (width - fill)}] {done}/{total} {name[-40:]}"
        self._erase()
        if done < total:
            self.err.write(text)
            self.err.flush()
            self._drawn = text

    def finish(self) -> None:
        self._erase()


def _shot_line(r: ConvertResult) -> str:
    if r.status == "skipped":
        return f"skipped {r.input} -> {r.output} (up to date)"
    frames = f"frames {r.frames[0]}-{r.frames[1]}" if r.frames else "no frames"
    return (
        f"ok      {r.input} -> {r.output} ({r.kind}, {len(r.bones)} bones, {frames}, "
        f"{r.keys} keys, {r.seconds:.2f} s)"
    )


def _frames_arg(args: argparse.Namespace) -> tuple[int, int] | str | None:
    """``--frames START:END`` or ``drawn``; ``--play-as-drawn`` is ``--frames drawn``."""
    if args.play_as_drawn:
        if args.frames and args.frames != PLAY_AS_DRAWN:
            raise UsageError("give --frames START:END or --play-as-drawn, not both")
        return PLAY_AS_DRAWN
    if not args.frames:
        return None
    return _usage(parse_frame_range, args.frames)  # type: ignore[return-value]


def _plan(args: argparse.Namespace) -> list[ShotSpec]:
    """Every shot of the request, validated before anything runs (no ``bpy``)."""
    if args.output is not None and args.output_dir is not None:
        raise UsageError("give --output or --output-dir, not both")
    output_dir = Path(args.output_dir) if args.output_dir else None
    if output_dir is not None and not output_dir.is_dir():
        raise UsageError(f"{output_dir}: output folder does not exist")
    defaults = ShotDefaults(
        rig=Path(args.rig) if args.rig else None,
        armature=args.armature,
        line=_usage(parse_line, args.line) if args.line else None,  # type: ignore[arg-type]
        camera=args.camera,
        frames=_frames_arg(args),
        fps=_usage(parse_fps, args.fps) if args.fps is not None else None,  # type: ignore[arg-type]
        mode=args.mode,
        parameterisation=args.parameterisation,
        dynamics=_usage(parse_dynamics, args.dynamics) if args.dynamics else None,  # type: ignore[arg-type]
        output_dir=output_dir,
    )
    if args.manifest:
        if args.inputs:
            raise UsageError("give input files or --manifest, not both")
        if args.output:
            raise UsageError("--output names one file; a manifest uses --output-dir or its column")
        if not Path(args.manifest).is_file():
            raise UsageError(f"{args.manifest}: no such file")
        shots = read_manifest(args.manifest, defaults)
    else:
        if not args.inputs:
            raise UsageError("give input files or --manifest")
        if args.output is None and output_dir is None:
            raise UsageError("give --output (one input) or --output-dir")
        shots = shots_from_inputs(
            args.inputs, defaults, output=Path(args.output) if args.output else None
        )
        for s in shots:
            if not s.input.is_file():
                raise UsageError(f"{s.input}: no such file")
    for p in args.preview or []:
        if Path(p).suffix.lower() not in (".png", ".gif"):
            raise UsageError(f"--preview: {p}: must end in .png or .gif")
    shard = _usage(parse_shard, args.shard) if args.shard else None
    return select_shard(shots, shard)  # type: ignore[arg-type]


def cmd_convert(args: argparse.Namespace) -> int:
    shots = _plan(args)
    if args.jobs is not None and args.jobs < 1:
        raise UsageError(f"--jobs: must be at least 1, got {args.jobs}")
    jobs = min(args.jobs or cpu_count(), max(1, len(shots)))
    settings = runner.BatchSettings(
        stretch=args.stretch,
        volume=args.volume,
        force=args.force,
        previews=tuple(Path(p) for p in args.preview or ()),
        single=args.output is not None,
        skip_existing=args.skip_existing,
        jobs=jobs,
        key_mode=args.keys,
        output_as=args.output_as,
        camera_pinned=args.camera_pinned,
    )
    with BlenderLog(Path(args.log) if args.log else None) as log:
        term = _Terminal(log.out, log.err, bar=not args.json)

        def on_result(_: int, r: ConvertResult) -> None:
            if args.verbose:
                text = log.new_text()
                if text:
                    term.line(text.rstrip("\n"), error=True)
            if r.status == "failed" and not r.rig_error:
                label = "internal error" if r.error_class == "internal" else "error"
                term.line(f"stc: {label}: {r.error}", error=True)
            elif r.status != "failed" and not args.json:
                term.line(_shot_line(r))

        if jobs == 1:
            from . import convert  # noqa: F401  # lazy: imports bpy

            session.claim()
            _CtrlC.install()
        results: list[ConvertResult] = []
        try:
            results = runner.run_batch(
                shots,
                settings,
                on_result=on_result,
                on_done=term.progress,
                between=_CtrlC.check,
            )
            _CtrlC.check()
        finally:
            term.finish()
            if args.report:
                write_report(Path(args.report), results)
        # A rig-level error is one message for all the shots on that rig.
        rig_errors: dict[str, int] = {}
        for r in results:
            if r.rig_error and r.error is not None:
                rig_errors[r.error] = rig_errors.get(r.error, 0) + 1
        for message, n in rig_errors.items():
            term.line(f"stc: error: {message} ({_shots(n)} not converted)", error=True)
        code = exits.batch_exit_code([r.error_class for r in results if r.status == "failed"])
        if code == EXIT_INTERNAL:
            log.keep()
            _show_tail(log, term)
        if args.json:
            summary = {
                "results": [r.to_dict() for r in results],
                "failed": sum(r.status == "failed" for r in results),
                "skipped": sum(r.status == "skipped" for r in results),
            }
            log.out.write(json.dumps(summary, indent=2) + "\n")
            log.out.flush()
    return code


def _shots(n: int) -> str:
    return f"{n} shot" if n == 1 else f"{n} shots"


def _show_tail(log: BlenderLog, term: _Terminal) -> None:
    tail = [ln for ln in log.tail() if ln.strip()]
    if tail:
        term.line(f"stc: Blender's last lines (whole log: {log.path}):", error=True)
        for ln in tail:
            term.line(f"    {ln}", error=True)


def cmd_demo(args: argparse.Namespace) -> int:
    out = Path(args.output_dir)
    with BlenderLog(Path(args.log) if args.log else None) as log:
        term = _Terminal(log.out, log.err, bar=True)
        from .demo import demo_plan, run_demo  # lazy: imports bpy

        session.claim()
        _CtrlC.install()
        names = [n for n, _, _ in demo_plan()]
        total = len(names)

        def on_shot(name: str, result: ConvertResult | None, paths: list[Path]) -> None:
            _CtrlC.check()
            if args.verbose:
                text = log.new_text()
                if text:
                    term.line(text.rstrip("\n"), error=True)
            written = " ".join(str(p) for p in paths)
            if result is None:
                term.line(f"rig     {written}")
            else:
                frames = f"frames {result.frames[0]}-{result.frames[1]}"
                term.line(
                    f"{Path(name).stem:<8}{written} ({result.kind}, "
                    f"{len(result.bones)} bones, {frames}, {result.seconds:.2f} s)"
                )
            done = 0 if result is None else 1 + names.index(name)
            term.progress(done, total, "")

        try:
            run_demo(out, previews=not args.no_preview, force=True, on_shot=on_shot)
            _CtrlC.check()
        except Exception:
            log.keep()
            term.finish()
            _show_tail(log, term)
            raise
        term.finish()
    return EXIT_OK


EXAMPLES = """\
examples:
  stc demo                                   the bundled dragon, animated (writes ./stc-demo)
  stc inspect stroke.json                    what a stroke file holds, and why it is a bounce
  stc convert path.json --rig rig.blend --line tail.007:head --output shot.blend
  stc convert strokes/*.json --rig rig.blend --line root:head --output-dir out/ --jobs 4
  stc convert path.json --rig rig.blend --line tail.007:head --dynamics 1.5:0.2:3 \\
      --output shot.blend                    with follow-through (a tail that whips)
  stc convert --manifest shots.csv --output-dir out/ --shard 0/3 --skip-existing \\
      --report report-0.json                 one farm task of three (see docs/farm.md)
  blender -c stc convert ...                 the same commands, from an installed extension

"""


def build_parser(prog: str = "stc") -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog=prog,
        description="Space-Time Sketch: turn pen strokes into character animation.",
        epilog=EXAMPLES + exits.EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    ap.add_argument("--version", action=_VersionAction)
    sub = ap.add_subparsers(dest="command", metavar="COMMAND", required=True)

    p = sub.add_parser(
        "inspect",
        help="print what a stroke file holds, as JSON",
        description="Print, as JSON, each stroke of the files: point count, duration, "
        "length, parameterisation and, for space-time curves, the kind of motion (path, "
        "bounce, roll) with its evidence: singular points, self-intersections, thresholds.",
        epilog="example:\n  stc inspect bounce.json --compact | head -c 600\n\n"
        + exits.EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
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
        description="Turn stroke files into keyed actions on a rig, one .blend per input "
        "(or per row of a --manifest). Rig files are opened with scripts disabled and are "
        "never modified. Every input is validated and every rig checked once before any "
        "shot is converted; a failing shot is reported and the batch goes on.",
        epilog=EXAMPLES + exits.EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("inputs", nargs="*", metavar="SHOT_OR_STROKE", help="stroke or shot files")
    p.add_argument(
        "--manifest",
        metavar="SHOTS.json|SHOTS.csv",
        help="one row per shot: input, rig, armature, line, camera, frames, fps, mode, "
        "parameterisation, dynamics, output "
        "(missing columns default to the options below; see docs/manifest.md)",
    )
    p.add_argument("--rig", metavar="RIG.blend", help="the .blend with the rig")
    p.add_argument("--armature", metavar="NAME", help="armature object (default: the only one)")
    p.add_argument(
        "--line",
        metavar="FROM_BONE:TO_BONE",
        help="body line: the path between these bones follows the line of action",
    )
    p.add_argument("--camera", metavar="NAME", help="camera the strokes were drawn in")
    p.add_argument(
        "--camera-pinned",
        action="store_true",
        help="camera strokes: pin the line in the world, where the camera saw it on the "
        "shot's first frame (the moving camera films it drifting), instead of solving each "
        "frame through that frame's camera (the line stays where it was drawn on screen)",
    )
    p.add_argument(
        "--frames",
        metavar="START:END|drawn",
        help="frame range (default: file, then scene); 'drawn' plays the shot as drawn: "
        "the curve's drawing time x fps",
    )
    p.add_argument(
        "--play-as-drawn",
        action="store_true",
        help="same as --frames drawn: the shot lasts as long as its curve took to draw",
    )
    p.add_argument(
        "--parameterisation",
        choices=PARAMETERISATIONS,
        help="how the curve is parameterised: uniform (squash and stretch from drawing "
        "speed), time, arc_length (no stretch) (default: the file's, else uniform)",
    )
    p.add_argument("--fps", help="frames per second of the output scene")
    p.add_argument(
        "--mode",
        default="auto",
        choices=MODES,
        help="how the stroke becomes motion (default: classify it)",
    )
    p.add_argument(
        "--dynamics",
        metavar="FREQUENCY:DAMPING[:FALLOFF]",
        help="follow-through: the line of action lags, overshoots and settles like a damped "
        "spring of this natural frequency (Hz; higher is stiffer) and damping ratio (0 swings, "
        "1 never overshoots), still meeting every key; FALLOFF > 1 makes the tip looser than the "
        "root (default 1). Added on top of the primary line's layers (docs/shot-format.md)",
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
    p.add_argument("--output", metavar="OUT.blend", help="output file (one input)")
    p.add_argument("--output-dir", metavar="DIR", help="output folder (one .blend per input)")
    p.add_argument(
        "--preview",
        metavar="FILE.png|FILE.gif",
        action="append",
        help="also render a contact sheet (.png) or an animated GIF (in a batch: beside each "
        "output, named after it); may be given twice",
    )
    p.add_argument(
        "--keys",
        default="every-frame",
        choices=KEY_MODES,
        help="a key on every frame (default), or Bézier keys within 0.5%% of the body length",
    )
    p.add_argument(
        "--output-as",
        default="action",
        choices=KEY_OUTPUTS,
        help="keys in the rig's action (default), or a strip on a new NLA track (Replace/Combine)",
    )
    p.add_argument("--force", action="store_true", help="overwrite existing outputs")
    p.add_argument(
        "--skip-existing",
        action="store_true",
        help="skip a shot whose outputs exist and are newer than its input and rig",
    )
    p.add_argument(
        "--shard",
        metavar="I/N",
        help="only the shots whose index (from 0) mod N is I: one of N farm tasks",
    )
    p.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        help="worker processes (default: the number of cores)",
    )
    p.add_argument(
        "--report",
        metavar="REPORT.json",
        help="write per shot: input, output, status, kind, frames, bones, keys, seconds, error",
    )
    p.add_argument("--json", action="store_true", help="print a machine-readable summary")
    _log_options(p)
    p.set_defaults(func=cmd_convert)

    p = sub.add_parser(
        "demo",
        help="build the bundled dragon and bake the bundled strokes onto it",
        description="Build a dragon character in code, bake the bundled path-following, "
        "bounce and roll strokes onto it, and write .blend files and previews.",
        epilog="example:\n  stc demo --output-dir /tmp/stc-demo --no-preview\n\n"
        + exits.EXIT_CODES_HELP,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "--output-dir",
        default="stc-demo",
        metavar="DIR",
        help="where to write (default: ./stc-demo)",
    )
    p.add_argument("--no-preview", action="store_true", help="skip the preview pictures")
    _log_options(p)
    p.set_defaults(func=cmd_demo)
    return ap


def _log_options(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--verbose", action="store_true", help="also show Blender's own output (it is logged)"
    )
    p.add_argument(
        "--log",
        metavar="FILE",
        help="keep Blender's output in FILE (default: a temp file, kept if a shot fails)",
    )


def _quiet_closed_pipe() -> None:
    """The reader went away: drop what is still buffered instead of failing at exit."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, sys.stdout.fileno())
    except (OSError, ValueError):
        pass
    finally:
        os.close(devnull)


def main(argv: Sequence[str] | None = None, prog: str = "stc") -> int:
    """Run ``stc`` with *argv*; return the exit code (see :data:`.exits.EXIT_CODES`)."""
    parser = build_parser(prog)
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error (argparse's 2)
        return int(exc.code or 0)
    try:
        return int(args.func(args))
    except BrokenPipeError:
        _quiet_closed_pipe()
        return EXIT_OK
    except (Exception, KeyboardInterrupt) as exc:
        code, _ = exits.classify(exc)
        try:
            if code == exits.EXIT_INTERRUPTED:
                print("stc: interrupted", file=sys.stderr)
            elif code == EXIT_BAD_INPUT:
                print(f"stc: error: {exc}", file=sys.stderr)
            else:
                print(f"stc: internal error: {type(exc).__name__}: {exc}", file=sys.stderr)
        except BrokenPipeError:
            pass
        return code


if __name__ == "__main__":
    raise SystemExit(main())
