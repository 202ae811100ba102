"""Errors of the Blender side: each one is bad input to what was asked, named in its message.

Every class derives from :class:`~..stc_core.errors.StcError` (a ``ValueError``), so
the command line, the panel and the API treat them all as one thing: a request that
cannot be carried out as given, reported in one line, with nothing changed. Anything
else that escapes is an internal error (``stc`` exits 1, see :mod:`.batch.cli`).
"""

from __future__ import annotations

from ..stc_core.errors import DloaError, KeyFitError, MatchError, ShotError, StcError, StrokeError


class UsageError(StcError):
    """A command-line request that cannot be carried out as given."""


class ConvertError(StcError):
    """A conversion request that cannot be carried out; names the file or object."""


class BakeError(StcError):
    """A bake request that cannot be carried out (wrong object type, missing camera...)."""


class ViewError(StcError):
    """A view cannot be built from the given Blender object."""


class GreasePencilError(StcError):
    """A Grease Pencil object, layer or frame cannot be read or written as asked."""


class KeyWriteError(StcError):
    """Keys cannot be written (bad arrays, unknown bones, non-editable data...)."""


class SketchError(StcError):
    """A sketching request that cannot be carried out (the message says why)."""


class PreviewError(StcError):
    """Bad input to the preview functions (sizes, frames, overlays, images, paths)."""


class GifError(StcError):
    """Frames or settings that cannot be written as a GIF."""


class DemoRigError(StcError):
    """The demo character cannot be built or framed here (wrong mode, bad target...)."""


class PreviewRenderError(RuntimeError):
    """A preview of a converted shot failed on the project's own data: an internal error.

    Not an :class:`StcError`: the request was valid (its paths were checked before
    anything ran), so ``stc`` exits 1, not 2.
    """


class WorkerError(RuntimeError):
    """A worker process ended or answered in a way the protocol does not allow."""


#: Input errors whose message is their only argument, by class name: a worker
#: process's error is raised again in the parent as the same class.
_BY_NAME: dict[str, type[StcError]] = {
    cls.__name__: cls
    for cls in (
        StrokeError,
        DloaError,
        MatchError,
        ShotError,
        KeyFitError,
        UsageError,
        ConvertError,
        BakeError,
        ViewError,
        GreasePencilError,
        KeyWriteError,
        SketchError,
        PreviewError,
        GifError,
        DemoRigError,
    )
}


def input_error(type_name: str, message: str) -> StcError:
    """The input error named *type_name* with *message*, else a :class:`ConvertError`.

    Errors built from several fields (a file and a field, a row and a column) and
    unknown names come back as :class:`ConvertError` with the same message.

    Examples
    --------
    >>> type(input_error("MatchError", "body line a:b: no such bone")).__name__
    'MatchError'
    >>> input_error("StrokeFileError", "f.json: points: missing")
    ConvertError('f.json: points: missing')
    """
    return _BY_NAME.get(type_name, ConvertError)(message)
