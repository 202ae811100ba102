"""``blender -c stc …``: the ``stc`` command registered inside Blender.

For users who installed the extension rather than the pip package. Registered by
:func:`..registration.register` with ``bpy.utils.register_cli_command`` (Blender
4.2 and later) and unregistered when the extension is disabled.
"""

from __future__ import annotations

from collections.abc import Sequence

import bpy

from . import cli

COMMAND_ID = "stc"

_handle: object | None = None


def execute(argv: Sequence[str]) -> int:
    """The command's handler: the arguments after ``-c stc``, as for ``stc`` itself."""
    return cli.main(list(argv), prog=f"blender -c {COMMAND_ID}")


def register() -> None:
    global _handle
    _handle = bpy.utils.register_cli_command(COMMAND_ID, execute)


def unregister() -> None:
    global _handle
    if _handle is not None:
        bpy.utils.unregister_cli_command(_handle)
        _handle = None


def registered() -> bool:
    """Whether this module's command is registered (it holds the handle)."""
    return _handle is not None
