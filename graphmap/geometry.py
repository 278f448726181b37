"""Small rigid-body helpers on numpy arrays: SE(2) poses (x, y, yaw) and quaternions (x, y, z, w)."""

from __future__ import annotations

import numpy as np


def wrap_angle(angle: np.ndarray | float) -> np.ndarray | float:
    """Wrap to [-pi, pi)."""
    return (angle + np.pi) % (2.0 * np.pi) - np.pi


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of the fixed-axis roll-pitch-yaw rotation Rz(yaw) Ry(pitch) Rx(roll)."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


def quat_from_yaw(yaw: float) -> np.ndarray:
    """Quaternion (x, y, z, w) of a rotation about z."""
    return np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])


def yaw_from_quat(q: np.ndarray) -> float:
    """Heading (rotation about z) of a quaternion (x, y, z, w), as used to flatten a 3D pose."""
    x, y, z, w = q
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def rpy_from_matrix(rot: np.ndarray) -> tuple[float, float, float]:
    """(roll, pitch, yaw) of a 3x3 rotation, the inverse of `quat_from_rpy`'s Rz(yaw) Ry(pitch) Rx(roll)."""
    r = np.asarray(rot, float)
    pitch = float(np.arcsin(np.clip(-r[2, 0], -1.0, 1.0)))
    return float(np.arctan2(r[2, 1], r[2, 2])), pitch, float(np.arctan2(r[1, 0], r[0, 0]))


def roll_pitch_from_quat(q: np.ndarray) -> tuple[float, float]:
    """(roll, pitch) of a quaternion (x, y, z, w) in `quat_from_rpy`'s convention; (0, 0) for a quaternion
    of zero length (no orientation given)."""
    q = np.asarray(q, float)
    if not np.linalg.norm(q) > 1e-9:
        return 0.0, 0.0
    roll, pitch, _ = rpy_from_matrix(quat_to_matrix(q))
    return roll, pitch


def pixel_scaling(su: float, sv: float) -> np.ndarray:
    """3x3 map from an image's pixels to those of the same view resized by (su, sv), pixel centres kept
    (u' = (u + 0.5) su - 0.5): times K, the resized image's intrinsics."""
    return np.array([[su, 0.0, 0.5 * su - 0.5], [0.0, sv, 0.5 * sv - 0.5], [0.0, 0.0, 1.0]])


def tilt_matrix(roll: float, pitch: float) -> np.ndarray:
    """4x4 rotation Ry(pitch) Rx(roll): a body frame in the gravity-aligned frame of the same heading."""
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(quat_from_rpy(roll, pitch, 0.0))
    return t


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """3x3 rotation matrix of a quaternion (x, y, z, w); normalises first."""
    x, y, z, w = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def se3(translation: np.ndarray, rotation: np.ndarray) -> np.ndarray:
    """4x4 homogeneous matrix from a translation (3,) and a quaternion (x, y, z, w)."""
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(rotation)
    t[:3, 3] = translation
    return t


def is_level_camera(pose: np.ndarray, tol: float = 1e-6) -> bool:
    """Whether a camera optical frame's pose (4x4 or 3x3, in a z-up frame: base_link, map) looks level: its
    optical z axis horizontal and its image y axis straight down, within `tol`."""
    rot = np.asarray(pose, float)[:3, :3]
    return abs(rot[2, 2]) <= tol and rot[2, 1] <= -1.0 + tol


def se2_compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a ⊕ b for poses (x, y, yaw); broadcasts over leading axes."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [a[..., 0] + c * b[..., 0] - s * b[..., 1], a[..., 1] + s * b[..., 0] + c * b[..., 1],
         wrap_angle(a[..., 2] + b[..., 2])],
        axis=-1,
    )


def se2_compose_jacobian(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """d(a ⊕ b) / da (3x3) for one pose a and a fixed b: how a ⊕ b moves with a (to first order)."""
    c, s = np.cos(float(a[2])), np.sin(float(a[2]))
    return np.array([[1.0, 0.0, -s * b[0] - c * b[1]], [0.0, 1.0, c * b[0] - s * b[1]], [0.0, 0.0, 1.0]])


def se2_inverse(a: np.ndarray) -> np.ndarray:
    """⊖a for poses (x, y, yaw)."""
    a = np.asarray(a, float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack([-c * a[..., 0] - s * a[..., 1], s * a[..., 0] - c * a[..., 1], wrap_angle(-a[..., 2])], axis=-1)


def se2_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """⊖a ⊕ b: pose of b in the frame of a."""
    return se2_compose(se2_inverse(a), b)
