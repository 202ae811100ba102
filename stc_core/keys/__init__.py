"""Keys (the last pipeline stage): solved pose channels as F-Curve keys, every frame or sparse."""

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
)

__all__ = [
    "CHANNEL_PROPS",
    "Channel",
    "KeyFit",
    "bezier_channel",
    "evaluate_channel",
    "every_frame_channels",
    "fit_keys",
    "motion_error",
    "pose_from_channels",
    "sparse_channels",
]
