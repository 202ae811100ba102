"""Running a batch of shots: skip what is up to date, check each rig once, convert.

:func:`run_batch` takes complete shots (:class:`~...stc_core.io.manifest.ShotSpec`,
from a manifest or from the command line's inputs) and

1. marks as skipped, with ``skip_existing``, every shot whose outputs exist and are
   newer than its input and rig;
2. opens each rig once (per armature) and checks the body lines and cameras its
   shots name: a rig-level error fails every shot on that rig with one message;
3. converts the rest, in this process (``jobs=1``) or spread over ``jobs``
   worker processes (:mod:`.worker`), a failing shot never stopping the others.

Results come back in the shots' order, whatever order the workers finish in.
Nothing here imports ``bpy`` unless the work runs in this process.
"""

from __future__ import annotations

import queue
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ...stc_core.io.manifest import ShotSpec
from . import worker as workers
from .plan import previews_for
from .results import ConvertResult

Answer = dict[str, Any]


@dataclass(frozen=True)
class BatchSettings:
    """What applies to every shot of a batch (the rest is per shot, in :class:`ShotSpec`).

    ``previews`` are written beside each output, named after it (``single``: the
    paths exactly as given, for one shot with ``--output``).
    """

    stretch: bool = True
    volume: bool = True
    force: bool = False
    previews: tuple[Path, ...] = ()
    single: bool = False
    skip_existing: bool = False
    jobs: int = 1
    key_mode: str = "every-frame"
    output_as: str = "action"
    camera_pinned: bool = False


def previews_of(shot: ShotSpec, settings: BatchSettings) -> tuple[Path, ...]:
    """The preview files of *shot* (see :class:`BatchSettings`)."""
    return previews_for(shot.output, settings.previews, single=settings.single)


def up_to_date(shot: ShotSpec, settings: BatchSettings) -> bool:
    """Every output of *shot* exists and is newer than its input and its rig."""
    outs = [shot.output, *previews_of(shot, settings)]
    try:
        newest_input = max(shot.input.stat().st_mtime_ns, shot.rig.stat().st_mtime_ns)
        oldest_output = min(p.stat().st_mtime_ns for p in outs)
    except OSError:  # a missing output (or input: then converting reports it)
        return False
    return oldest_output > newest_input


def convert_request(shot: ShotSpec, settings: BatchSettings) -> dict[str, Any]:
    """The worker request converting *shot* (``ConvertOptions.from_dict`` reads it)."""
    return {
        "op": "convert",
        "input": str(shot.input),
        "output": str(shot.output),
        "rig": str(shot.rig),
        "line": list(shot.line),
        "armature": shot.armature,
        "camera": shot.camera,
        "frames": list(shot.frames) if isinstance(shot.frames, tuple) else shot.frames,
        "fps": shot.fps,
        "mode": shot.mode,
        "parameterisation": shot.parameterisation,
        "dynamics": None if shot.dynamics is None else list(shot.dynamics),
        "stretch": settings.stretch,
        "volume": settings.volume,
        "force": settings.force,
        "previews": [str(p) for p in previews_of(shot, settings)],
        "key_mode": settings.key_mode,
        "output_as": settings.output_as,
        "camera_pinned": settings.camera_pinned,
    }


def rig_request(rig: Path, armature: str | None, shots: Sequence[ShotSpec]) -> dict[str, Any]:
    """The worker request checking *rig* for every line and camera *shots* name."""
    lines = sorted({s.line for s in shots})
    cameras = sorted({s.camera for s in shots if s.camera})
    return workers.rig_check_request(rig, armature, lines, cameras)


def _rig_failure(shot: ShotSpec, check: Answer) -> str | None:
    if "error" in check:
        return f"{shot.rig}: cannot be checked: {check['error']}"
    found: dict[str, Any] = check["result"]
    if found["rig"]:
        return str(found["rig"])
    line_error = found["lines"].get(":".join(shot.line))
    if line_error:
        return str(line_error)
    if shot.camera and found["cameras"].get(shot.camera):
        return str(found["cameras"][shot.camera])
    return None


class _InOrder:
    """Hand results to *on_result* in the shots' order as soon as each is known."""

    def __init__(self, n: int, on_result: Callable[[int, ConvertResult], None] | None) -> None:
        self.results: list[ConvertResult | None] = [None] * n
        self.next = 0
        self.on_result = on_result

    def put(self, i: int, result: ConvertResult) -> None:
        self.results[i] = result
        while self.next < len(self.results) and self.results[self.next] is not None:
            if self.on_result is not None:
                self.on_result(self.next, self.results[self.next])  # type: ignore[arg-type]
            self.next += 1


Executor = Callable[[list[dict[str, Any]], Callable[[int, Answer], None]], None]
"""Runs requests and calls back ``(index, answer)`` for each, in any order."""


def _here(between: Callable[[], None]) -> Executor:
    def run(requests: list[dict[str, Any]], done: Callable[[int, Answer], None]) -> None:
        from . import convert  # lazy: imports bpy

        for i, request in enumerate(requests):
            between()
            done(i, convert.answer_here(request))

    return run


class _Pool:
    """Requests spread over *jobs* workers, all started with the first requests and kept
    for the whole batch (rig checks, then shots), stopped by :meth:`close`.

    The first requests are the rig checks, usually one: the other workers import
    Blender meanwhile instead of after it (*jobs* is at most the number of shots).
    """

    def __init__(self, jobs: int) -> None:
        self.jobs = jobs
        self.workers: list[workers.Worker] = []

    def __call__(self, requests: list[dict[str, Any]], done: Callable[[int, Answer], None]) -> None:
        if not requests:
            return
        while len(self.workers) < self.jobs:
            self.workers.append(workers.Worker(one_thread=True))
        todo: queue.Queue[tuple[int, dict[str, Any]]] = queue.Queue()
        for item in enumerate(requests):
            todo.put(item)
        answers: queue.Queue[tuple[int, Answer]] = queue.Queue()
        busy: dict[int, dict[str, Any]] = {}

        def serve(w: workers.Worker) -> None:
            while True:
                try:
                    i, request = todo.get_nowait()
                except queue.Empty:
                    return
                busy[w.pid] = request
                try:
                    answer = w.call(request)
                except Exception as exc:  # the worker died: this request failed
                    answer = {"error": str(exc), "class": "internal"}
                busy.pop(w.pid, None)
                answers.put((i, answer))

        threads = [threading.Thread(target=serve, args=(w,), daemon=True) for w in self.workers]
        for t in threads:
            t.start()
        try:
            for _ in requests:
                while True:
                    try:
                        i, answer = answers.get(timeout=0.1)
                        break
                    except queue.Empty:
                        continue
                done(i, answer)
        except BaseException:
            # Ctrl-C (or a failing callback): stop every worker, leave no temp file.
            self.kill(busy)
            raise
        for t in threads:
            t.join()

    def kill(self, busy: dict[int, dict[str, Any]]) -> None:
        for w in self.workers:
            # Read before the kill: the worker's serving thread forgets it once it dies.
            request = busy.get(w.pid)
            w.kill()
            if request is not None and request.get("op") == "convert":
                for tmp in workers.temp_paths_of(w.pid, [request["output"]]):
                    tmp.unlink(missing_ok=True)
                if request.get("previews"):  # a half-written shot leaves nothing
                    for p in [request["output"], *request["previews"]]:
                        Path(p).unlink(missing_ok=True)
        self.workers = []

    def close(self) -> None:
        # Every worker told first: they shut Blender down side by side, not one after another.
        for w in self.workers:
            w.end_input()
        for w in self.workers:
            w.close()
        self.workers = []


def run_batch(
    shots: Sequence[ShotSpec],
    settings: BatchSettings,
    *,
    on_result: Callable[[int, ConvertResult], None] | None = None,
    on_done: Callable[[int, int, str], None] | None = None,
    between: Callable[[], None] = lambda: None,
) -> list[ConvertResult]:
    """Run *shots* (see module docs); one result per shot, in their order.

    Parameters
    ----------
    shots : sequence of ShotSpec
        Complete shots, already validated (:func:`~...stc_core.io.manifest.read_manifest`).
    settings : BatchSettings
        Squash and stretch, ``force``, previews, ``skip_existing`` and ``jobs``.
    on_result : callable, optional
        ``(position, result)`` for each shot, in the shots' order, as soon as known.
    on_done : callable, optional
        ``(done, total, input)`` after each shot finishes, in the order they finish
        (for a progress bar).
    between : callable, optional
        Called between shots run in this process (the CLI checks for Ctrl-C there).
    """
    total = len(shots)
    order = _InOrder(total, on_result)
    finished = 0

    def record(i: int, result: ConvertResult) -> None:
        nonlocal finished
        finished += 1
        if on_done is not None:
            on_done(finished, total, str(shots[i].input))
        order.put(i, result)

    todo: list[int] = []
    for i, shot in enumerate(shots):
        if settings.skip_existing and up_to_date(shot, settings):
            outputs = [str(p) for p in previews_of(shot, settings)]
            skipped = ConvertResult(
                input=str(shot.input),
                output=str(shot.output),
                ok=True,
                status="skipped",
                row=shot.row,
                previews=outputs,
            )
            record(i, skipped)
        else:
            todo.append(i)

    # Workers all start with the rig checks: no more of them than shots to convert.
    pool = _Pool(min(settings.jobs, max(1, len(todo)))) if settings.jobs > 1 else None
    run: Executor = pool if pool is not None else _here(between)
    try:
        _run_checked(shots, todo, settings, run, record)
    finally:
        if pool is not None:
            pool.close()
    return [r for r in order.results if r is not None]


def _run_checked(
    shots: Sequence[ShotSpec],
    todo: list[int],
    settings: BatchSettings,
    run: Executor,
    record: Callable[[int, ConvertResult], None],
) -> None:
    """Check each rig of the *todo* shots once, then convert those whose rig passed."""

    # Each rig (and armature) once, before any shot is converted.
    groups: dict[tuple[Path, str | None], list[int]] = {}
    for i in todo:
        groups.setdefault((shots[i].rig, shots[i].armature), []).append(i)
    keys = list(groups)
    checks: dict[tuple[Path, str | None], Answer] = {}

    def checked(k: int, answer: Answer) -> None:
        checks[keys[k]] = answer

    run([rig_request(r, a, [shots[i] for i in groups[(r, a)]]) for r, a in keys], checked)

    convert: list[int] = []
    for i in todo:
        shot = shots[i]
        problem = _rig_failure(shot, checks[(shot.rig, shot.armature)])
        if problem is not None:
            record(
                i,
                ConvertResult.failed(
                    shot.input, problem, "bad input", rig_error=True, row=shot.row
                ),
            )
        else:
            convert.append(i)

    def converted(k: int, answer: Answer) -> None:
        i = convert[k]
        if "error" in answer:
            record(
                i,
                ConvertResult.failed(
                    shots[i].input, str(answer["error"]), str(answer["class"]), row=shots[i].row
                ),
            )
        else:
            result = ConvertResult.from_dict(answer["result"])
            result.row = shots[i].row
            record(i, result)

    run([convert_request(shots[i], settings) for i in convert], converted)
