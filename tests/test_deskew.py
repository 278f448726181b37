"""De-skewing a sweeping LiDAR's scan: each beam moved to the scan's stamp by the motion through the sweep."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.deskew import beam_offsets_ns, deskew_ranges
from graphmap.geometry import se2_between, se2_compose
from graphmap.sim.raycast import cast, unit_directions

# a 6 x 4 m room with a pillar-like box inside (depth edges)
ROOM = np.array([[[-3, -2], [3, -2]], [[3, -2], [3, 2]], [[3, 2], [-3, 2]], [[-3, 2], [-3, -2]],
                 [[1, 0.5], [1.5, 0.5]], [[1.5, 0.5], [1.5, 1.0]], [[1.5, 1.0], [1, 1.0]], [[1, 1.0], [1, 0.5]]],
                float)
LASER = np.array([0.2, 0.05, 0.1])  # laser pose in base_link


def _ranges(laser_poses: np.ndarray, angles: np.ndarray) -> np.ndarray:
    dist, _ = cast(laser_poses[..., :2], unit_directions(laser_poses[..., 2] + angles), ROOM)
    return dist


@pytest.mark.parametrize("n, fov", [(360, 2 * np.pi), (1081, np.deg2rad(270.0))])
def test_a_swept_scan_deskewed_is_the_scan_at_its_stamp(n: int, fov: float):
    """A base moving 0.7 m/s and turning 0.6 rad/s through a 0.1 s revolution: the swept scan is up to tens
    of centimetres off the one at the stamp; deskewed, within a few millimetres but at the box's edges."""
    full = abs(fov - 2 * np.pi) < 1e-9
    inc = fov / (n if full else n - 1)
    angles = -fov / 2 + inc * np.arange(n)
    dt = 0.1 / (2 * np.pi / inc)  # one revolution per 0.1 s
    t = beam_offsets_ns(n, dt) / 1e9
    assert t[-1] == pytest.approx((n - 1) * dt, abs=1e-9)
    start = np.array([-0.5, -0.3, 0.4])
    base = np.column_stack([start[0] + 0.7 * t * np.cos(start[2]), start[1] + 0.7 * t * np.sin(start[2]),
                            start[2] + 0.6 * t])
    swept = _ranges(se2_compose(base, LASER), angles)
    at_stamp = _ranges(se2_compose(base[0], LASER), angles)
    got = deskew_ranges(swept, angles, LASER, se2_between(base[0], base), np.isfinite(swept), full)
    assert got.dtype == np.float32 and got.shape == swept.shape
    raw_err, err = np.abs(swept - at_stamp), np.abs(got - at_stamp)
    assert np.nanmax(raw_err) > 0.1
    assert np.median(err) < 0.001 and np.quantile(err, 0.97) < 0.005
    # a motionless sweep is the scan itself
    still = deskew_ranges(at_stamp, angles, LASER, np.zeros((n, 3)), np.isfinite(at_stamp), full)
    np.testing.assert_allclose(still, at_stamp, atol=1e-5)


def test_no_returns_keep_their_values_and_are_not_blended():
    """NaN and inf beams, and a beam at range_max (a driver's no-return), stay as they are; a return next to
    one is not interpolated with it."""
    n = 360
    angles = -np.pi + 2 * np.pi / n * np.arange(n)
    ranges = np.full(n, 2.0)
    ranges[10], ranges[11], ranges[200] = np.nan, np.inf, 20.0
    valid = np.isfinite(ranges) & (ranges < 20.0)
    poses = np.zeros((n, 3))
    poses[:, 2] = np.linspace(0.0, 0.005, n)  # a slight turn: beams move less than one step
    got = deskew_ranges(ranges, angles, np.zeros(3), poses, valid, True)
    assert np.isnan(got[10]) and got[11] == np.inf and got[200] == pytest.approx(20.0)
    assert np.all(np.abs(got[valid] - 2.0) < 1e-6)
