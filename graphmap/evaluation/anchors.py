"""An anchored object's error split into the map's and its own.

A confirmed object is its anchor keyframe's optimised pose composed with a fixed relative pose
(`semantic.anchors`). Composing the same relative pose with the keyframe's true pose instead gives where the
object would be on a perfect map: its distance to the true object is the error of the object's own
estimate (detection, depth, footprint), and what the published position adds to it is the map's.
"""

from __future__ import annotations

import numpy as np

from graphmap.geometry import se2_compose
from graphmap.trajectory import interpolate_poses


def at_true_anchors(relative: np.ndarray, anchor_stamps_ns: np.ndarray, truth_stamps_ns: np.ndarray,
                    truth_poses: np.ndarray) -> np.ndarray:
    """(N, 2) positions of objects given by their pose relative to their anchor keyframe (N, 3), with each
    anchor keyframe at the true pose (x, y, yaw) interpolated at its stamp (N,)."""
    true_anchor = interpolate_poses(truth_stamps_ns, truth_poses, np.asarray(anchor_stamps_ns, np.int64))
    return se2_compose(true_anchor, np.asarray(relative, float).reshape(-1, 3))[:, :2]


__all__ = ["at_true_anchors"]
