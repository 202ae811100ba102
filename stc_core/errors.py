"""Error types of the core.

Every error raised on bad input is a :class:`ValueError` subclass whose message
names what is wrong and where (file, stroke, point, field or bone), so that the
CLI and the UI can show it as one line.
"""

from __future__ import annotations


class StcError(ValueError):
    """Base class of every input error the project raises on purpose."""


class StrokeError(StcError):
    """A stroke's samples are unusable (too few, non-finite, times going back...)."""


class StrokeFileError(StcError):
    """A stroke or shot file is malformed; the message names the file and the field."""

    def __init__(self, source: str, where: str, problem: str) -> None:
        self.source = source
        self.where = where
        self.problem = problem
        loc = f"{source}: {where}" if where else source
        super().__init__(f"{loc}: {problem}")


class DloaError(StcError):
    """A dynamic line of action cannot be built from the given input."""


class MatchError(StcError):
    """A rig or body line cannot be matched (unknown bones, broken chain...)."""


class ShotError(StcError):
    """A shot or one of its layers is inconsistent (bad times, unknown body line...)."""


class KeyFitError(StcError):
    """Pose channels cannot be turned into keys (bad shapes, frames, tolerance)."""
