"""Keys (the last pipeline stage): solved pose channels as F-Curve keys, every frame or sparse."""

from typing import Final

from .fitting import (
    CHANNEL_PROPS,
    Channel,
    KeyFit,
    bezier_channel,
    evaluate_channel,
    every_frame_channels,
    fit_keys,
    motion_error,
    pose_from_channels,
    sparse_channels,
    thin_channels,
)

KEY_MODES: Final[tuple[str, ...]] = ("every-frame", "sparse")
"""How the solved motion is keyed: a linear key on every frame, or fitted Bézier keys."""
KEY_OUTPUTS: Final[tuple[str, ...]] = ("action", "nla-replace", "nla-combine")
"""Where the keys go: the rig's action, or a strip on its own NLA track (Replace/Combine)."""

__all__ = [
    "CHANNEL_PROPS",
    "KEY_MODES",
    "KEY_OUTPUTS",
    "Channel",
    "KeyFit",
    "bezier_channel",
    "evaluate_channel",
    "every_frame_channels",
    "fit_keys",
    "motion_error",
    "pose_from_channels",
    "sparse_channels",
    "thin_channels",
]
