"""Timestamped planar trajectories and their interpolation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.geometry import wrap_angle


def interpolate_poses(stamps_ns: np.ndarray, poses: np.ndarray, query_ns: np.ndarray) -> np.ndarray:
    """Poses (x, y, yaw) at `query_ns`, linear in x, y and along the shorter arc in yaw.

    `stamps_ns` must be sorted; queries outside [first, last] are clamped to the end poses.
    """
    stamps_ns = np.asarray(stamps_ns, dtype=np.int64)
    poses = np.asarray(poses, dtype=float)
    query_ns = np.asarray(query_ns, dtype=np.int64)
    if len(stamps_ns) == 1:
        return np.repeat(poses[:1], len(query_ns), axis=0)
    hi = np.clip(np.searchsorted(stamps_ns, query_ns, side="right"), 1, len(stamps_ns) - 1)
    lo = hi - 1
    span = (stamps_ns[hi] - stamps_ns[lo]).astype(float)
    alpha = np.clip(np.divide((query_ns - stamps_ns[lo]).astype(float), span, out=np.zeros_like(span),
                              where=span > 0), 0.0, 1.0)
    delta = poses[hi] - poses[lo]
    delta[:, 2] = wrap_angle(delta[:, 2])
    out = poses[lo] + alpha[:, None] * delta
    out[:, 2] = wrap_angle(out[:, 2])
    return out


@dataclass
class Trajectory:
    """Poses (N, 3) at sorted int-nanosecond stamps (N,)."""

    stamps_ns: np.ndarray
    poses: np.ndarray

    def __len__(self) -> int:
        return len(self.stamps_ns)

    def at(self, query_ns: np.ndarray) -> np.ndarray:
        """Interpolated poses at the query stamps (clamped at the ends)."""
        return interpolate_poses(self.stamps_ns, self.poses, query_ns)

    def path_length(self) -> float:
        """Distance travelled [m]."""
        return float(np.sum(np.hypot(*np.diff(self.poses[:, :2], axis=0).T))) if len(self) > 1 else 0.0
