"""Blender's C-level output kept off the terminal: file descriptors 1 and 2 go to a log.

Blender writes from C (``Read blend``, ``render | Saved: …``, ``Info: Saved copy as …``,
EGL warnings) straight to fds 1 and 2, past ``sys.stdout``. While
:class:`BlenderLog` is active both point at a log file (opened for appending, so
worker processes inheriting them write whole lines to it too), and the tool's own
lines go to :attr:`BlenderLog.out` / :attr:`BlenderLog.err`: copies of the
original streams. The log is shown with ``--verbose``; its tail is shown when a
shot fails on an internal error.
"""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections import deque
from pathlib import Path
from types import TracebackType
from typing import TextIO


class BlenderLog:
    """Redirect fds 1 and 2 to *path* (a temp file when ``None``) while active.

    Parameters
    ----------
    path : Path, optional
        Where to write the log; kept. Without it the log is a temp file, kept only
        if :meth:`keep` was called (something failed), else deleted on exit.
    """

    def __init__(self, path: Path | None = None) -> None:
        self.path = path
        self._temporary = path is None
        self._keep = not self._temporary
        self._read_at = 0
        self._saved: tuple[int, int] | None = None
        self.out: TextIO = sys.stdout
        self.err: TextIO = sys.stderr
        self._streams: tuple[TextIO, TextIO] = (sys.stdout, sys.stderr)
        self._log_text: TextIO | None = None

    def __enter__(self) -> BlenderLog:
        if self.path is None:
            fd, name = tempfile.mkstemp(prefix="stc-", suffix=".log")
            os.close(fd)
            self.path = Path(name)
        for stream in (sys.stdout, sys.stderr):
            stream.flush()
        log = os.open(self.path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC | os.O_APPEND, 0o644)
        self._saved = (os.dup(1), os.dup(2))
        self.out = open(
            os.dup(self._saved[0]), "w", buffering=1, encoding="utf-8", errors="replace"
        )
        self.err = open(
            os.dup(self._saved[1]), "w", buffering=1, encoding="utf-8", errors="replace"
        )
        os.dup2(log, 1)
        os.dup2(log, 2)
        os.close(log)
        # Python-level prints (Blender's own scripts, add-ons) go to the log as well,
        # even when sys.stdout is not fd 1 (e.g. under a test runner's capture).
        self._streams = (sys.stdout, sys.stderr)
        self._log_text = open(self.path, "a", buffering=1, encoding="utf-8", errors="replace")
        sys.stdout = sys.stderr = self._log_text
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for stream in (sys.stdout, sys.stderr, self.out, self.err):
            with contextlib.suppress(BrokenPipeError, OSError, ValueError):
                stream.flush()
        sys.stdout, sys.stderr = self._streams
        if self._log_text is not None:
            self._log_text.close()
        assert self._saved is not None
        os.dup2(self._saved[0], 1)
        os.dup2(self._saved[1], 2)
        for fd in self._saved:
            os.close(fd)
        for stream in (self.out, self.err):
            with contextlib.suppress(BrokenPipeError, OSError):
                stream.close()
        self.out, self.err = sys.stdout, sys.stderr
        if self._temporary and not self._keep and self.path is not None:
            self.path.unlink(missing_ok=True)

    def keep(self) -> None:
        """Keep the log file after exit (something failed: the user may want to read it)."""
        self._keep = True

    def new_text(self) -> str:
        """What Blender wrote since the last call (for ``--verbose``)."""
        assert self.path is not None
        sys.stdout.flush()
        with self.path.open("rb") as fh:
            fh.seek(self._read_at)
            data = fh.read()
        self._read_at += len(data)
        return data.decode("utf-8", errors="replace")

    def tail(self, lines: int = 15) -> list[str]:
        """The last *lines* lines of the log."""
        assert self.path is not None
        sys.stdout.flush()
        with self.path.open("r", encoding="utf-8", errors="replace") as fh:
            return [ln.rstrip("\n") for ln in deque(fh, maxlen=lines)]
