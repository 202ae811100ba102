"""The worker process's side of :mod:`.worker`: read requests on stdin, answer on stdout.

Blender prints from C to file descriptor 1; the answers go to a private copy of
the original stdout and fd 1 is pointed at stderr, so no Blender line can land in
the middle of an answer. Ctrl-C is the parent's to handle: it stops the workers.
"""

from __future__ import annotations

import json
import os
import signal
import sys

from . import session


def main() -> int:
    """Serve requests until stdin ends; return the process's exit code."""
    answers = os.fdopen(os.dup(1), "w", buffering=1, encoding="utf-8")
    os.dup2(2, 1)
    from . import convert  # lazy: imports bpy

    session.claim()
    # A terminal's Ctrl-C reaches the whole process group; the parent decides.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for line in sys.stdin:
        if not line.strip():
            continue
        answer = convert.answer_here(json.loads(line))
        sys.stdout.flush()
        answers.write(json.dumps(answer) + "\n")
        answers.flush()
    return 0
