"""Motion compensation of a sweeping LiDAR's scan (de-skewing).

A spinning 2D LiDAR measures its beams in turn (`Scan.time_increment` apart; the stamp is the first beam's),
so on a robot that moves and turns through the sweep each return is seen from another pose: at 0.6 rad/s
and 10 Hz the last beam of a revolution is 0.06 rad off, 0.3 m at 5 m. Each return is moved into the laser
frame at the scan's stamp through the odometry's motion between the two times, keeping its place in the beam
order with its own bearing (`Scan.beam_angles`): consecutive beams are a fraction of a millisecond apart, so
the order stays the bearings' but across a full circle's seam.
"""

from __future__ import annotations

import numpy as np

from graphmap.geometry import se2_compose, se2_inverse, wrap_angle
from graphmap.records import Scan


def beam_offsets_ns(n: int, time_increment_s: float) -> np.ndarray:
    """Each beam's time after the scan's stamp [ns]."""
    return np.rint(np.arange(n) * time_increment_s * 1e9).astype(np.int64)


def sweep_end_ns(scan: Scan) -> int:
    """The stamp of a scan's last beam (its stamp is the first's)."""
    n = len(scan.ranges)
    return scan.stamp_ns + (int(beam_offsets_ns(n, abs(scan.time_increment))[-1]) if n else 0)


def deskew_beams(ranges: np.ndarray, angles: np.ndarray, laser_in_base: np.ndarray, beam_poses: np.ndarray,
                 valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each beam as the laser at the reference time sees it: (ranges float32, angles) in beam order.

    `beam_poses` (n, 3): base_link's pose at each beam's time in base_link at the reference time;
    `laser_in_base` (3,); `valid`: the beams that are returns. A return is moved into the reference laser
    frame (its range and bearing from there); a beam without one keeps its value and turns with the laser.
    """
    r = np.asarray(ranges, float)
    a = np.asarray(angles, float)
    laser = np.asarray(laser_in_base, float)
    # the laser frame at each beam's time, in the laser frame at the reference time
    moves = se2_compose(se2_inverse(laser), se2_compose(np.asarray(beam_poses, float), laser))
    valid = np.asarray(valid, bool) & np.isfinite(r)
    c, s = np.cos(moves[:, 2]), np.sin(moves[:, 2])
    px, py = np.where(valid, r, 0.0) * np.cos(a), np.where(valid, r, 0.0) * np.sin(a)
    qx, qy = c * px - s * py + moves[:, 0], s * px + c * py + moves[:, 1]
    moved_r = np.where(valid, np.hypot(qx, qy), r).astype(np.float32)
    moved_a = a + np.where(valid, wrap_angle(np.arctan2(qy, qx) - a), moves[:, 2])
    return moved_r, moved_a
