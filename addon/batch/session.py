"""Whether this process owns its Blender session.

The ``stc`` command and its worker processes own theirs: they may open rig
files, replacing whatever is open. A user's Blender (a script, the Python
console, an add-on calling :func:`.convert.convert_file`) does not, and its
conversions run in a separate process instead.
"""

from __future__ import annotations

_owned = False


def claim() -> None:
    """Mark this process as one that may replace the open file (``stc``, a worker)."""
    global _owned
    _owned = True


def owned() -> bool:
    """True once :func:`claim` was called in this process."""
    return _owned
