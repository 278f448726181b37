"""Typed internal records every source yields and every later stage consumes.

Stamps are int nanoseconds (sensor time: the message header stamp). Poses are
(x, y, yaw) in metres and radians; 3D rotations are unit quaternions (x, y, z, w).
Each record names the topic it came from so a stream can be routed and counted. Frame ids are tf2's
names (`frame_name`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


def frame_name(frame_id: str) -> str:
    """tf2's name of a frame: without ROS 1 tf's leading '/' (`/base_link`), which tf2 drops too."""
    return frame_id.lstrip("/")


@dataclass(frozen=True, slots=True)
class Scan:
    """A planar laser scan (sensor_msgs/LaserScan). Invalid beams are NaN or inf."""

    topic: str
    stamp_ns: int
    frame_id: str
    angle_min: float
    angle_increment: float
    range_min: float
    range_max: float
    ranges: np.ndarray  # float32, shape (n,)
    time_increment: float = 0.0  # [s] between beams (the stamp is the first beam's); 0: all at the stamp
    # each beam's own angle where they are not angle_min + k angle_increment (a de-skewed scan's: the
    # returns as seen from the laser at the stamp); None: uniform
    beam_angles: np.ndarray | None = None

    @property
    def angles(self) -> np.ndarray:
        """Beam angles [rad] in the scan frame."""
        if self.beam_angles is not None:
            return self.beam_angles
        return self.angle_min + self.angle_increment * np.arange(len(self.ranges))

    @property
    def full_circle(self) -> bool:
        """Whether the beams cover the whole circle (the last neighbours the first)."""
        return abs(len(self.ranges) * self.angle_increment - 2 * np.pi) < 1e-6

    @property
    def angle_max(self) -> float:
        """Angle [rad] of the last beam."""
        return self.angle_min + self.angle_increment * max(len(self.ranges) - 1, 0)

    def ascending(self) -> Scan:
        """The same beams in counter-clockwise order (a scan with a negative increment, reversed)."""
        if self.angle_increment >= 0:
            return self
        return replace(self, angle_min=self.angle_max, angle_increment=-self.angle_increment,
                       ranges=self.ranges[::-1].copy(),
                       beam_angles=None if self.beam_angles is None else self.beam_angles[::-1].copy())

    def mirrored(self) -> Scan:
        """The scan as the frame turned half a turn about its x axis sees it (beam at angle a -> -a): an
        upside-down LiDAR's scan, as the upright frame sees it."""
        return replace(self, angle_min=-self.angle_max, ranges=self.ranges[::-1].copy(),
                       beam_angles=None if self.beam_angles is None else -self.beam_angles[::-1])


@dataclass(frozen=True, slots=True)
class Odometry:
    """Planar odometry of `child_frame_id` in `frame_id` (nav_msgs/Odometry, flattened)."""

    topic: str
    stamp_ns: int
    frame_id: str
    child_frame_id: str
    x: float
    y: float
    yaw: float
    covariance: np.ndarray | None = None  # 3x3 over (x, y, yaw); None when the message has none
    roll: float = 0.0  # the child frame's attitude in frame_id (a VIO's odom frame is gravity-aligned)
    pitch: float = 0.0


@dataclass(frozen=True, slots=True)
class Image:
    """A colour image, always stored as RGB uint8 (H, W, 3)."""

    topic: str
    stamp_ns: int
    frame_id: str
    rgb: np.ndarray


@dataclass(frozen=True, slots=True)
class Depth:
    """A depth image in metres, float32 (H, W); 0 marks no return."""

    topic: str
    stamp_ns: int
    frame_id: str
    depth_m: np.ndarray


@dataclass(frozen=True, slots=True)
class CameraInfo:
    """Pinhole intrinsics (sensor_msgs/CameraInfo)."""

    topic: str
    stamp_ns: int
    frame_id: str
    width: int
    height: int
    k: np.ndarray  # 3x3
    d: np.ndarray  # distortion coefficients
    distortion_model: str = "plumb_bob"


@dataclass(frozen=True, slots=True)
class Detection:
    """One 2D detection: box centre and size in pixels, class name, score in [0, 1]; `cut`: its left and
    right sides lie on the border of the image it was detected in, where that is not this box's image's
    border (a box moved onto the level camera's canvas: `semantic.level`)."""

    class_id: str
    score: float
    cx: float
    cy: float
    w: float
    h: float
    cut: tuple[bool, bool] = (False, False)


@dataclass(frozen=True, slots=True)
class Detections:
    """All detections of one colour frame (vision_msgs/Detection2DArray)."""

    topic: str
    stamp_ns: int
    frame_id: str
    detections: tuple[Detection, ...] = field(default_factory=tuple)


@dataclass(frozen=True, slots=True)
class Transform:
    """A rigid transform: pose of `child` in `parent` (one entry of tf2_msgs/TFMessage)."""

    topic: str
    stamp_ns: int
    parent: str
    child: str
    translation: np.ndarray  # (3,)
    rotation: np.ndarray  # quaternion (x, y, z, w)
    static: bool = False


Record = Scan | Odometry | Image | Depth | CameraInfo | Detections | Transform

RECORD_KINDS: dict[type, str] = {
    Scan: "scan",
    Odometry: "odometry",
    Image: "image",
    Depth: "depth",
    CameraInfo: "camera_info",
    Detections: "detections",
    Transform: "transform",
}
