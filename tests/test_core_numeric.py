"""Numeric helpers: SE(2) algebra, trajectory interpolation, TUM round trip, stream statistics."""

from pathlib import Path

import numpy as np
import pytest

from graphmap.errors import InputError
from graphmap.geometry import (quat_from_rpy, quat_to_matrix, roll_pitch_from_quat, rpy_from_matrix,
                               se2_between, se2_compose, se2_compose_jacobian, tilt_matrix, yaw_from_quat)
from graphmap.io.tum import format_stamp, parse_stamp, read_tum, write_tum
from graphmap.stats import rate_stats
from graphmap.trajectory import interpolate_poses


def test_se2_between_inverts_compose():
    rng = np.random.default_rng(1)
    a = rng.uniform(-3, 3, (50, 3))
    b = rng.uniform(-3, 3, (50, 3))
    np.testing.assert_allclose(se2_between(a, se2_compose(a, b)), np.c_[b[:, :2], (b[:, 2] + np.pi) % (2 * np.pi) - np.pi],
                               atol=1e-12)


def test_se2_compose_jacobian_moves_a_covariance_as_sampling_does():
    """A pose's covariance carried through a ⊕ b to first order: the samples' covariance of a ⊕ b."""
    a, b = np.array([1.0, -2.0, 0.7]), np.array([0.3, -0.05, 0.2])
    cov = np.array([[4e-4, 1e-4, 2e-5], [1e-4, 9e-4, -3e-5], [2e-5, -3e-5, 2.5e-4]])
    samples = np.random.default_rng(0).multivariate_normal(a, cov, 200_000)
    moved = np.cov(se2_compose(samples, b).T)
    jac = se2_compose_jacobian(a, b)
    np.testing.assert_allclose(jac @ cov @ jac.T, moved, rtol=0.02, atol=2e-7)
    assert not np.allclose(moved, cov, rtol=0.1)  # the lever arm matters: yaw swings the composed point


def test_quaternion_rpy_matches_rotation_matrices():
    r, p, y = 0.3, -0.2, 2.5
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    np.testing.assert_allclose(quat_to_matrix(quat_from_rpy(r, p, y)), rz @ ry @ rx, atol=1e-12)
    assert yaw_from_quat(quat_from_rpy(0, 0, y)) == pytest.approx(y)
    assert rpy_from_matrix(rz @ ry @ rx) == pytest.approx((r, p, y), abs=1e-12)
    assert roll_pitch_from_quat(quat_from_rpy(r, p, y)) == pytest.approx((r, p), abs=1e-12)
    assert roll_pitch_from_quat(np.zeros(4)) == (0.0, 0.0)  # no orientation given
    np.testing.assert_allclose(tilt_matrix(r, p)[:3, :3], ry @ rx, atol=1e-12)


def test_interpolation_takes_the_short_way_round_in_yaw():
    stamps = np.array([0, 1_000_000_000])
    poses = np.array([[0.0, 0.0, np.pi - 0.1], [2.0, -2.0, -np.pi + 0.1]])
    mid = interpolate_poses(stamps, poses, np.array([500_000_000]))[0]
    assert mid[:2] == pytest.approx([1.0, -1.0])
    assert abs(abs(mid[2]) - np.pi) < 1e-9  # through +-pi, not through 0
    quarter = interpolate_poses(stamps, poses, np.array([250_000_000]))[0]
    assert quarter[2] == pytest.approx(np.pi - 0.05)


def test_stamps_are_exact_to_the_nanosecond():
    for ns in (0, 1, 979718482384541000, 1_700_000_000_123_456_789):
        assert parse_stamp(format_stamp(ns)) == ns
    assert parse_stamp("979718482.384541") == 979718482384541000


def test_tum_round_trip_and_errors(tmp_path: Path):
    stamps = np.array([1_000_000_001, 2_000_000_002], dtype=np.int64)
    poses = np.array([[1.0, 2.0, 0.5], [-3.0, 4.0, -2.9]])
    path = tmp_path / "t.tum"
    write_tum(path, stamps, poses)
    got_stamps, got_poses = read_tum(path)
    np.testing.assert_array_equal(got_stamps, stamps)
    np.testing.assert_allclose(got_poses, poses, atol=1e-6)
    path.write_text("1.0 0 0 0 0 0 0 1\n2.0 0 nan 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"t.tum:2: NaN"):
        read_tum(path)
    path.write_text("1.0 0 0 0 0 0 1\n")
    with pytest.raises(InputError, match=r"t.tum:1: expected 8 fields"):
        read_tum(path)


def test_rate_stats_finds_the_gap():
    stamps = (np.arange(200) * 100_000_000).astype(np.int64)  # 10 Hz
    stamps[120:] += 3_000_000_000  # one 3.1 s dropout
    stats = rate_stats(stamps, gap_factor=3.0)
    assert stats["count"] == 200
    assert stats["median_period_s"] == pytest.approx(0.1)
    assert stats["gaps"] == 1
    assert stats["max_gap_s"] == pytest.approx(3.1)
    assert stats["rate_hz"] == pytest.approx(199 / 22.9)
    assert all(r == pytest.approx(10.0) for n, r in stats["rate_series"] if n <= 120)
