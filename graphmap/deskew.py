"""Motion compensation of a sweeping LiDAR's scan (de-skewing).

A spinning 2D LiDAR measures its beams in turn (`Scan.time_increment` apart; the stamp is the first beam's),
so on a robot that moves and turns through the sweep each return is seen from another pose: at 0.6 rad/s
and 10 Hz the last beam of a revolution is 0.06 rad off, 0.3 m at 5 m. Each return is moved into the laser
frame at the scan's stamp through the odometry's motion between the two times, then the scan is sampled
again at its own beam angles, so it keeps the uniform layout every later stage indexes by bearing.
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


def deskew_ranges(ranges: np.ndarray, angles: np.ndarray, laser_in_base: np.ndarray, beam_poses: np.ndarray,
                  valid: np.ndarray, full_circle: bool, edge_m: float = 0.1, edge_rel: float = 0.05) -> np.ndarray:
    """Ranges at the beam angles `angles` as the laser at the reference time sees the returns.

    `beam_poses` (n, 3): base_link's pose at each beam's time in base_link at the reference time;
    `laser_in_base` (3,); `valid`: the beams that are returns (the others, NaN, inf, out of range, keep their
    value). Each return is moved into the reference laser frame; at each beam angle the two moved beams
    around it give the range, linearly between them where both are returns on one surface (ranges within
    `edge_m` + `edge_rel` of the nearer), else the nearer in angle's. `full_circle`: the last beam
    neighbours the first.
    """
    r = np.asarray(ranges, float)
    a = np.asarray(angles, float)
    n = len(r)
    if n < 2:
        return r.astype(np.float32)
    # the laser frame at each beam's time, in the laser frame at the reference time
    laser = np.asarray(laser_in_base, float)
    moves = se2_compose(se2_inverse(laser), se2_compose(np.asarray(beam_poses, float), laser))
    valid = np.asarray(valid, bool) & np.isfinite(r)
    c, s = np.cos(moves[:, 2]), np.sin(moves[:, 2])
    px, py = np.where(valid, r, 0.0) * np.cos(a), np.where(valid, r, 0.0) * np.sin(a)
    qx, qy = c * px - s * py + moves[:, 0], s * px + c * py + moves[:, 1]
    moved_r = np.where(valid, np.hypot(qx, qy), r)
    # a no-return turns with the laser; a return's bearing is where it now lies
    moved_a = a + np.where(valid, wrap_angle(np.arctan2(qy, qx) - a), moves[:, 2])
    if full_circle:  # the neighbours across the seam, a revolution away
        moved_a = np.concatenate([moved_a[-1:] - 2 * np.pi, moved_a, moved_a[:1] + 2 * np.pi])
        moved_r = np.concatenate([moved_r[-1:], moved_r, moved_r[:1]])
        valid = np.concatenate([valid[-1:], valid, valid[:1]])
    order = np.argsort(moved_a, kind="stable")
    moved_a, moved_r, valid = moved_a[order], moved_r[order], valid[order]
    right = np.clip(np.searchsorted(moved_a, a, side="right"), 1, len(moved_a) - 1)
    left = right - 1
    span = moved_a[right] - moved_a[left]
    w = np.clip((a - moved_a[left]) / np.where(span > 0, span, 1.0), 0.0, 1.0)
    r_left, r_right = moved_r[left], moved_r[right]
    nearer = np.where(w <= 0.5, r_left, r_right)
    with np.errstate(invalid="ignore"):
        one_surface = (valid[left] & valid[right]
                       & (np.abs(r_left - r_right) <= edge_m + edge_rel * np.fmin(r_left, r_right)))
        between = r_left + w * (r_right - r_left)
    return np.where(one_surface, between, nearer).astype(np.float32)
