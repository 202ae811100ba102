"""The stroke roles: what each drawn stroke is to the shot (paper §4–5, §7.1).

:data:`ROLE_SPECS` is the one table of roles. Stroke files, shot files, the
Blender enums and the sketch session all read their role lists from it.

Examples
--------
>>> ROLES
('stc', 'key', 'wave', 'twist', 'secondary')
>>> sorted(TIMED_ROLES)
['key', 'secondary', 'twist']
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Final


@dataclass(frozen=True)
class Role:
    """One stroke role.

    Parameters
    ----------
    name : str
        The role as written in files (``"role"`` of a stroke).
    label, short_label : str
        Names shown in the UI (a list of strokes, the next-stroke picker).
    description : str
        What a stroke of this role is.
    prompt : str
        What the next picked-up stroke becomes with this role.
    timed : bool
        The stroke sits at one time of the shot (a key line, a secondary key, a can).
    in_stroke_file : bool
        A plain ``stc-stroke`` file can use it: its parameters have defaults.
        The others need what only a shot file holds.
    secondary_plane : bool
        Drawn on a secondary line's own plane, not in the shot's main view.
    """

    name: str
    label: str
    short_label: str
    description: str
    prompt: str
    timed: bool
    in_stroke_file: bool
    secondary_plane: bool = False


ROLE_SPECS: Final = MappingProxyType(
    {
        r.name: r
        for r in (
            Role(
                "stc",
                "Space-Time Curve",
                "Curve",
                "The stroke whose shape and drawing speed give the motion",
                "The next stroke is (re)drawn as the space-time curve",
                timed=False,
                in_stroke_file=True,
            ),
            Role(
                "key",
                "Key Line",
                "Key",
                "A line of action the body takes at one frame",
                "The next stroke is a key line of action at the current frame",
                timed=True,
                in_stroke_file=True,
            ),
            Role(
                "wave",
                "Wave",
                "Wave",
                "A periodic wave layered on the motion",
                "The next stroke is a wave layered on the motion",
                timed=False,
                in_stroke_file=True,
            ),
            Role(
                "twist",
                "Twist Can",
                "Twist",
                "A twist angle placed along the curve",
                "The next stroke places a twist can on the line at the current frame",
                timed=True,
                in_stroke_file=False,
            ),
            Role(
                "secondary",
                "Secondary Key",
                "Secondary",
                "A key line of a secondary body line, from another view",
                "The next stroke is a key of the active secondary line",
                timed=True,
                in_stroke_file=False,
                secondary_plane=True,
            ),
        )
    }
)
"""Every stroke role, by name, in the order the UI lists them."""

ROLES: Final[tuple[str, ...]] = tuple(ROLE_SPECS)
TIMED_ROLES: Final = frozenset(r.name for r in ROLE_SPECS.values() if r.timed)
STROKE_FILE_ROLES: Final = frozenset(r.name for r in ROLE_SPECS.values() if r.in_stroke_file)
