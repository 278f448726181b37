"""De-skewing a sweeping LiDAR's scan: each beam moved to the scan's stamp by the motion through the sweep."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.deskew import beam_offsets_ns, deskew_beams
from graphmap.geometry import se2_between, se2_compose, wrap_angle
from graphmap.sim.raycast import cast, unit_directions

# a 6 x 4 m room with a pillar-like box inside (depth edges)
ROOM = np.array([[[-3, -2], [3, -2]], [[3, -2], [3, 2]], [[3, 2], [-3, 2]], [[-3, 2], [-3, -2]],
                 [[1, 0.5], [1.5, 0.5]], [[1.5, 0.5], [1.5, 1.0]], [[1.5, 1.0], [1, 1.0]],
                 [[1, 1.0], [1, 0.5]]], float)
LASER = np.array([0.2, 0.05, 0.1])  # laser pose in base_link


def _ranges(laser_poses: np.ndarray, angles: np.ndarray) -> np.ndarray:
    dist, _ = cast(laser_poses[..., :2], unit_directions(laser_poses[..., 2] + angles), ROOM)
    return dist


@pytest.mark.parametrize("n, fov", [(360, 2 * np.pi), (1081, np.deg2rad(270.0))])
def test_a_swept_scan_deskewed_is_what_the_laser_at_its_stamp_sees(n: int, fov: float):
    """A base moving 0.7 m/s and turning 0.6 rad/s through a 0.1 s revolution: the swept scan is up to tens
    of centimetres off the one at the stamp; each de-skewed beam is the return the laser at the stamp sees
    along its new bearing, exactly, and the bearings keep the beams' order."""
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
    at_stamp = se2_compose(base[0], LASER)
    assert np.nanmax(np.abs(swept - _ranges(at_stamp, angles))) > 0.1
    ranges, bearings = deskew_beams(swept, angles, LASER, se2_between(base[0], base), np.isfinite(swept))
    assert ranges.dtype == np.float32 and bearings.shape == angles.shape
    np.testing.assert_allclose(ranges, _ranges(at_stamp, bearings), rtol=1e-6)
    turned = wrap_angle(bearings - angles)
    assert turned[0] == pytest.approx(0.0, abs=1e-9) and turned[-1] == pytest.approx(0.6 * t[-1], abs=0.02)
    assert np.all(np.diff(bearings) > 0)  # consecutive beams stay in order
    # a motionless sweep is the scan itself
    still, same = deskew_beams(swept, angles, LASER, np.zeros((n, 3)), np.isfinite(swept))
    np.testing.assert_allclose(still, swept, rtol=1e-6)
    np.testing.assert_allclose(same, angles, atol=1e-12)


def test_no_returns_keep_their_values_and_turn_with_the_laser():
    """NaN and inf beams, and a beam at range_max (a driver's no-return), keep their values; their bearing
    turns with the laser."""
    n = 360
    angles = -np.pi + 2 * np.pi / n * np.arange(n)
    ranges = np.full(n, 2.0)
    ranges[10], ranges[11], ranges[200] = np.nan, np.inf, 20.0
    valid = np.isfinite(ranges) & (ranges < 20.0)
    poses = np.zeros((n, 3))
    poses[:, 2] = np.linspace(0.0, 0.005, n)  # a slight turn
    got, bearings = deskew_beams(ranges, angles, np.zeros(3), poses, valid)
    assert np.isnan(got[10]) and got[11] == np.inf and got[200] == pytest.approx(20.0)
    np.testing.assert_allclose(bearings - angles, poses[:, 2], atol=1e-12)
    np.testing.assert_allclose(got[valid], 2.0, atol=1e-6)


def test_the_nearest_of_a_deskewed_scan_s_beams_around_the_circle():
    """A bearing's beam among bearings that are not a grid (a full circle's last beams past its first)."""
    from graphmap.semantic.lidar import _nearest_beam

    rng = np.random.default_rng(0)
    for n, fov in ((360, 2 * np.pi), (1081, np.deg2rad(270.0))):
        full = abs(fov - 2 * np.pi) < 1e-9
        angles = -fov / 2 + fov / (n if full else n - 1) * np.arange(n) + np.linspace(0.0, 0.06, n)
        bearings = np.concatenate([rng.uniform(-np.pi, np.pi, 500), [np.pi - 1e-3, -np.pi + 1e-3]])
        gaps = np.abs((angles[None, :] - bearings[:, None] + np.pi) % (2 * np.pi) - np.pi)
        np.testing.assert_array_equal(_nearest_beam(angles, bearings), np.argmin(gaps, axis=1))
