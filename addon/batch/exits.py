"""Exit codes of ``stc``: one table from error classes to codes, read top to bottom.

Bad input is every :class:`~...stc_core.errors.StcError` subclass (the core's and
:mod:`..errors`): a request that cannot be carried out as given, exit 2. Anything
else is an internal failure, exit 1 (for instance a preview that fails on a shot
that converted: :class:`..errors.PreviewRenderError`). Ctrl-C is 130.
"""

from __future__ import annotations

from typing import Final

from ...stc_core.errors import StcError

EXIT_OK: Final = 0
EXIT_INTERNAL: Final = 1
EXIT_BAD_INPUT: Final = 2
EXIT_INTERRUPTED: Final = 130

#: (error class, exit code, what a batch report calls it), first match wins.
EXIT_CODES: Final[tuple[tuple[type[BaseException], int, str], ...]] = (
    (KeyboardInterrupt, EXIT_INTERRUPTED, "interrupted"),
    (StcError, EXIT_BAD_INPUT, "bad input"),
    (BaseException, EXIT_INTERNAL, "internal"),
)

#: The text ``stc --help`` and the README show.
EXIT_CODES_HELP: Final = (
    "exit codes: 0 success (also when a reader such as `head` closes the output early); "
    "1 internal error; 2 bad input (one `stc: error:` line per problem); 130 interrupted (Ctrl-C)"
)


def classify(exc: BaseException) -> tuple[int, str]:
    """``(exit code, class name)`` of *exc* by :data:`EXIT_CODES`.

    Examples
    --------
    >>> classify(StcError("x.json: bad"))
    (2, 'bad input')
    >>> classify(RuntimeError("bug"))
    (1, 'internal')
    """
    for cls, code, name in EXIT_CODES:
        if isinstance(exc, cls):
            return code, name
    raise AssertionError("BaseException matches every exception")  # pragma: no cover


def batch_exit_code(error_classes: list[str | None]) -> int:
    """A batch's exit code: internal failures win over bad input, then success."""
    if "internal" in error_classes:
        return EXIT_INTERNAL
    if "bad input" in error_classes:
        return EXIT_BAD_INPUT
    return EXIT_OK
