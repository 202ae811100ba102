"""Worker processes: a Blender each, answering JSON requests one line at a time.

A worker is started with the interpreter that runs this code (the Blender
binary in ``--background`` mode when ``bpy.app.binary_path`` is set, else this
Python, which can import ``bpy``). It imports the package from the folder this
file lives in, so the pip package and an installed extension both work. The
worker's own side is :mod:`.serve`; Blender's output goes to its stderr, which
the parent points at its log.

Nothing here imports ``bpy``: ``stc convert --jobs N`` schedules without Blender.
"""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import IO, Any

from ..errors import WorkerError

#: Thread-pool sizes of numpy's BLAS and OpenMP, read when a process starts.
_THREAD_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: The folder holding the package, and the package's name in it.
_PACKAGE_DIR = Path(__file__).absolute().parents[2]


def worker_command() -> list[str]:
    """The command line that starts one worker (see module docs)."""
    # This process's path (an extension's bundled wheels live on it), without the
    # folders Blender adds itself: under the PyPI bpy they would shadow bpy.
    inherited = [p for p in sys.path if p and "bpy" not in Path(p).parts]
    paths = [str(_PACKAGE_DIR.parent), *inherited]
    code = (
        f"import sys; sys.path[:0] = {paths!r}; "
        f"from {_PACKAGE_DIR.name}.addon.batch import serve; raise SystemExit(serve.main())"
    )
    bpy = sys.modules.get("bpy")
    binary = str(getattr(getattr(bpy, "app", None), "binary_path", "") or "")
    if binary:
        return [binary, "--background", "--factory-startup", "--python-expr", code]
    return [sys.executable, "-c", code]


class Worker:
    """One worker process; :meth:`call` sends a request and waits for its answer."""

    def __init__(self, stderr: IO[Any] | int | None = None, *, one_thread: bool = False) -> None:
        env = None
        if one_thread:
            # N workers on N cores: a BLAS thread pool in each would oversubscribe them.
            env = dict(os.environ, **dict.fromkeys(_THREAD_VARIABLES, "1"))
        self.proc = subprocess.Popen(
            worker_command(),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=stderr,
            text=True,
            bufsize=1,
            env=env,
        )

    @property
    def pid(self) -> int:
        return self.proc.pid

    def call(self, request: dict[str, Any]) -> dict[str, Any]:
        """Send *request*; return the answer: ``{"result": ...}`` or ``{"error": ...}``."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        try:
            self.proc.stdin.write(json.dumps(request) + "\n")
            self.proc.stdin.flush()
        except (BrokenPipeError, OSError):
            pass  # the answer below reports how the worker ended
        line = self.proc.stdout.readline()
        if not line:
            code = self.proc.wait()
            raise WorkerError(f"worker process {self.pid} ended (exit {code})")
        answer = json.loads(line)
        if not isinstance(answer, dict):
            raise WorkerError(f"worker process {self.pid} answered {line[:80]!r}")
        return answer

    def end_input(self) -> None:
        """Tell the worker there is no more work: it exits once its last answer is out."""
        if self.proc.stdin is not None and not self.proc.stdin.closed:
            with contextlib.suppress(OSError):
                self.proc.stdin.close()

    def close(self) -> None:
        """Let the worker finish: end its input and wait."""
        self.end_input()
        try:
            self.proc.wait(timeout=60)
        except subprocess.TimeoutExpired:
            self.kill()

    def kill(self) -> None:
        """Stop the worker now (Ctrl-C in the parent)."""
        if self.proc.poll() is None:
            self.proc.kill()
        self.proc.wait()
        for stream in (self.proc.stdin, self.proc.stdout):
            if stream is not None:
                with contextlib.suppress(OSError):
                    stream.close()


def rig_check_request(
    rig: Path, armature: str | None, lines: Sequence[tuple[str, str]], cameras: Sequence[str]
) -> dict[str, Any]:
    """The request checking *rig* once for a batch (``convert.check_rig_here`` answers it)."""
    return {
        "op": "check_rig",
        "rig": str(rig),
        "armature": armature,
        "lines": [list(x) for x in lines],
        "cameras": list(cameras),
    }


def call_isolated(request: dict[str, Any]) -> dict[str, Any]:
    """Answer one request in a fresh worker; its output is kept only in a failure's message."""
    with tempfile.TemporaryFile("w+", prefix="stc-worker-") as log:
        worker = Worker(stderr=log)
        try:
            answer = worker.call(request)
        except WorkerError as exc:
            log.seek(0)
            tail = "".join(log.readlines()[-20:])
            raise WorkerError(f"{exc}; its last output:\n{tail}") from None
        finally:
            worker.close()
    return answer


def temp_path(out: Path, pid: int) -> Path:
    """The temp file process *pid* saves *out* to before renaming it (one per process)."""
    return out.with_name(f".{out.stem}.stc-tmp-{pid}.blend")


def temp_paths_of(pid: int, outputs: list[str]) -> list[Path]:
    """The temp files a worker *pid* may have left beside *outputs* when it was killed.

    Ours, and Blender's own (a save writes ``<file>@`` and renames it at the end,
    so a worker stopped mid-save leaves that one).
    """
    paths = [temp_path(Path(o), pid) for o in outputs]
    return [q for p in paths for q in (p, p.with_name(p.name + "@"))]


def cpu_count() -> int:
    """Cores this process may use (the default of ``--jobs``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)
