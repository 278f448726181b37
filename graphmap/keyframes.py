"""Keyframe policy: a new keyframe after enough travel, turn or time since the last one."""

from __future__ import annotations

import numpy as np

from graphmap.config import Keyframes


def is_keyframe(motion: np.ndarray, elapsed_s: float, policy: Keyframes) -> bool:
    """True when the motion (x, y, yaw) since the last keyframe, or the time, passes a threshold."""
    return bool(
        np.hypot(motion[0], motion[1]) >= policy.min_travel_m
        or abs(motion[2]) >= policy.min_heading_rad
        or elapsed_s >= policy.max_interval_s
    )
