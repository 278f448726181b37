"""SE(3) pose arrays (N, 4, 4) for evaluation; planar poses are the special case z = 0, yaw only."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def se3_from_planar(poses: np.ndarray) -> np.ndarray:
    """(N, 3) poses (x, y, yaw) as (N, 4, 4) matrices."""
    poses = np.asarray(poses, float).reshape(-1, 3)
    out = np.tile(np.eye(4), (len(poses), 1, 1))
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    out[:, 0, 0], out[:, 0, 1], out[:, 1, 0], out[:, 1, 1] = c, -s, s, c
    out[:, 0, 3], out[:, 1, 3] = poses[:, 0], poses[:, 1]
    return out


def se3_from_quaternions(positions: np.ndarray, quats_xyzw: np.ndarray) -> np.ndarray:
    """(N, 3) positions and (N, 4) unit quaternions (x, y, z, w) as (N, 4, 4) matrices."""
    q = np.asarray(quats_xyzw, float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    out = np.tile(np.eye(4), (len(q), 1, 1))
    out[:, 0, 0] = 1 - 2 * (y * y + z * z)
    out[:, 0, 1] = 2 * (x * y - z * w)
    out[:, 0, 2] = 2 * (x * z + y * w)
    out[:, 1, 0] = 2 * (x * y + z * w)
    out[:, 1, 1] = 1 - 2 * (x * x + z * z)
    out[:, 1, 2] = 2 * (y * z - x * w)
    out[:, 2, 0] = 2 * (x * z - y * w)
    out[:, 2, 1] = 2 * (y * z + x * w)
    out[:, 2, 2] = 1 - 2 * (x * x + y * y)
    out[:, :3, 3] = positions
    return out


def se3_inverse(t: np.ndarray) -> np.ndarray:
    """Inverse of (..., 4, 4) rigid transforms."""
    out = np.zeros_like(t)
    rt = np.swapaxes(t[..., :3, :3], -1, -2)
    out[..., :3, :3] = rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rt, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inv(a) · b, batched."""
    return se3_inverse(a) @ b


def rotation_angle(t: np.ndarray) -> np.ndarray:
    """Angle [rad] of the rotation part of (..., 4, 4) (or (..., 3, 3)) transforms, in [0, pi]."""
    r = t[..., :3, :3]
    cos = np.clip((np.trace(r, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return np.arccos(cos)


def planar(t: np.ndarray) -> np.ndarray:
    """(N, 4, 4) as (N, 3) (x, y, yaw): drops z, roll and pitch."""
    return np.stack([t[:, 0, 3], t[:, 1, 3], np.arctan2(t[:, 1, 0], t[:, 0, 0])], axis=1)


@dataclass
class PoseSeries:
    """A trajectory for evaluation: int-ns stamps (N,), SE(3) poses (N, 4, 4), and where it came from.

    `indexed` marks a trajectory without timestamps (KITTI): its stamps are frame indices.
    """

    name: str
    stamps_ns: np.ndarray
    poses: np.ndarray
    indexed: bool = False

    def __len__(self) -> int:
        return len(self.stamps_ns)

    @property
    def positions(self) -> np.ndarray:
        return self.poses[:, :3, 3]

    def subset(self, idx: np.ndarray) -> PoseSeries:
        return PoseSeries(self.name, self.stamps_ns[idx], self.poses[idx], self.indexed)

    def path_distances(self) -> np.ndarray:
        """Cumulative distance travelled at each pose [m], starting at 0."""
        steps = np.linalg.norm(np.diff(self.positions, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(steps)])
