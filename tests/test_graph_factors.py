"""Pose graph and odometry factors: known relative poses are recovered, covariances are chosen right."""

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.factors.odometry import (
    OdometryScaleCalibration, message_covariance, odometry_covariance, odometry_delta, scaled_covariance,
)
from graphmap.geometry import se2_compose
from graphmap.graph import Constraint, PoseGraph

NOISE = load_config().slam.odometry_noise
SCALE = load_config().slam.odometry_scale


def _square(n_side: int = 5, step: float = 1.0) -> np.ndarray:
    poses = [np.zeros(3)]
    for k in range(4 * n_side):
        turn = np.pi / 2 if (k + 1) % n_side == 0 else 0.0
        poses.append(se2_compose(poses[-1], np.array([step, 0.0, turn])))
    return np.array(poses)


def test_odometry_delta_recovers_relative_pose():
    a = np.array([2.0, -1.0, 2.8])
    rel = np.array([0.4, 0.1, -0.3])
    np.testing.assert_allclose(odometry_delta(a, se2_compose(a, rel)), rel, atol=1e-12)


def test_covariance_from_messages_only_when_it_grew():
    pose_i = np.array([0.0, 0.0, np.pi / 2])
    delta = np.array([1.0, 0.0, 0.0])
    constant = np.diag([0.01, 0.01, 1e-4])  # T265-style: the same covariance in every message
    fallback = odometry_covariance(pose_i, se2_compose(pose_i, delta), constant, constant, NOISE)
    np.testing.assert_allclose(fallback, scaled_covariance(delta, NOISE))
    assert odometry_covariance(pose_i, se2_compose(pose_i, delta), None, None, NOISE)[0, 0] == pytest.approx(
        (NOISE.sigma_xy_per_m * 1.0) ** 2)
    grown = message_covariance(pose_i, np.diag([0.01, 0.01, 1e-4]), np.diag([0.01, 0.05, 2e-4]))
    assert grown is None  # x did not grow: not positive definite
    grown = message_covariance(pose_i, np.diag([0.01, 0.01, 1e-4]), np.diag([0.02, 0.05, 2e-4]))
    # keyframe i faces +y: the growth of 0.04 along odom y is along its own x
    np.testing.assert_allclose(np.diag(grown), [0.04, 0.01, 1e-4], atol=1e-12)


def test_scaled_sigmas_have_floors_and_grow_with_motion():
    still = scaled_covariance(np.zeros(3), NOISE)
    assert still[0, 0] == pytest.approx(NOISE.sigma_xy_min_m**2)
    assert still[2, 2] == pytest.approx(NOISE.sigma_yaw_min_rad**2)
    far = scaled_covariance(np.array([3.0, 4.0, 1.0]), NOISE)
    assert far[0, 0] == pytest.approx((5.0 * NOISE.sigma_xy_per_m) ** 2)
    assert far[2, 2] == pytest.approx(NOISE.sigma_yaw_per_rad**2)


def test_loop_closure_corrects_drifted_odometry_online_and_in_batch():
    truth = _square()
    graph = PoseGraph()
    graph.add_keyframe(truth[0])
    cov = np.diag([0.05**2, 0.05**2, 0.02**2])
    estimate = truth[0]
    for i in range(1, len(truth)):
        rel = odometry_delta(truth[i - 1], truth[i]) + np.array([0.03, 0.0, 0.01])  # biased odometry
        estimate = se2_compose(estimate, rel)
        graph.add_keyframe(estimate)
        graph.add_constraint(Constraint(i - 1, i, rel, cov, "odometry"))
        graph.update()
    drifted = np.linalg.norm(graph.pose(len(truth) - 1)[:2] - truth[-1][:2])
    assert drifted > 0.5
    # the last pose is the first pose again: a precise loop closure
    loop_cov = np.diag([0.05**2, 0.05**2, 0.01**2])  # the drift is 14 sigma of the closure: inside Cauchy(3)'s reach
    graph.add_constraint(Constraint(len(truth) - 1, 0, np.zeros(3), loop_cov, "loop", "cauchy", 3.0))
    graph.update(refresh_all=True, extra_iterations=2)
    closed = np.linalg.norm(graph.pose(len(truth) - 1)[:2] - truth[-1][:2])
    assert closed < 0.05 * drifted
    before, after = graph.optimize_batch()
    assert after <= before
    err = np.linalg.norm(graph.poses()[:, :2] - truth[:, :2], axis=1)
    assert err.max() < 0.5


def test_robust_kernel_limits_a_false_closure():
    truth = _square()
    graph = PoseGraph()
    graph.add_keyframe(truth[0])
    cov = np.diag([0.02**2, 0.02**2, 0.005**2])
    for i in range(1, len(truth)):
        graph.add_keyframe(truth[i])
        graph.add_constraint(Constraint(i - 1, i, odometry_delta(truth[i - 1], truth[i]), cov, "odometry"))
    graph.update()
    wrong = np.array([3.0, 2.0, 1.0])  # claims keyframe 10 sits 3.6 m from where it is relative to keyframe 2
    tight = np.diag([0.05**2, 0.05**2, 0.01**2])
    robust = PoseGraph()
    plain = PoseGraph()
    for g, kernel in ((robust, "cauchy"), (plain, "none")):
        g.add_keyframe(truth[0])
        for i in range(1, len(truth)):
            g.add_keyframe(truth[i])
            g.add_constraint(Constraint(i - 1, i, odometry_delta(truth[i - 1], truth[i]), cov, "odometry"))
        g.add_constraint(Constraint(2, 10, wrong, tight, "loop", kernel, 3.0))
        g.update(refresh_all=True, extra_iterations=3)
        g.optimize_batch()
    robust_err = np.linalg.norm(robust.poses()[:, :2] - truth[:, :2], axis=1).max()
    plain_err = np.linalg.norm(plain.poses()[:, :2] - truth[:, :2], axis=1).max()
    assert plain_err > 1.0
    assert robust_err < 0.1


def test_edge_to_missing_keyframe_is_rejected():
    graph = PoseGraph()
    graph.add_keyframe(np.zeros(3))
    with pytest.raises(IndexError, match="does not exist"):
        graph.add_constraint(Constraint(0, 1, np.zeros(3), np.eye(3), "odometry"))


def _steps(n: int, scale_error: float, rng: np.random.Generator, noise_m: float = 0.02):
    """n keyframe steps of ~0.5 m: (odometry motion, matched motion); odometry over-reads by scale_error."""
    for _ in range(n):
        true = np.array([rng.uniform(0.3, 0.6), rng.normal(0, 0.05), rng.normal(0, 0.1)])
        odom = true.copy()
        odom[:2] *= 1 + scale_error
        matched = true + np.r_[rng.normal(0, noise_m, 2), 0.0]
        yield odom, matched


def test_odometry_scale_is_recovered_from_well_matched_steps():
    rng = np.random.default_rng(4)
    cal = OdometryScaleCalibration(SCALE)
    cov = np.diag([0.02**2, 0.02**2, 1e-4])
    for odom, matched in _steps(20, 0.03, rng):  # ~9 m: not yet enough motion, the scale stays 1
        cal.observe(odom, matched, cov, degenerate=False)
    assert cal.scale() == 1.0
    for odom, matched in _steps(200, 0.03, rng):
        cal.observe(odom, matched, cov, degenerate=False)
    assert cal.scale() == pytest.approx(1 / 1.03, abs=0.005)
    np.testing.assert_allclose(cal.apply(np.array([1.0, -2.0, 0.3])), [cal.scale(), -2 * cal.scale(), 0.3])


def test_odometry_scale_ignores_steps_the_scans_do_not_pin():
    rng = np.random.default_rng(5)
    cal = OdometryScaleCalibration(SCALE)
    good, loose = np.diag([0.02**2, 0.02**2, 1e-4]), np.diag([0.2**2, 0.02**2, 1e-4])  # loose along x
    for odom, matched in _steps(100, 0.03, rng):
        assert cal.observe(odom, matched, good, degenerate=True) is False  # a corridor: match = prediction
        assert cal.observe(odom, matched, loose, degenerate=False) is False  # motion along x is not pinned
        assert cal.observe(odom, matched * 0.5, good, degenerate=False) is False  # a slip, not a scale
        assert cal.observe(odom * 0.05, matched * 0.05, good, degenerate=False) is False  # a turn on the spot
    assert cal.scale() == 1.0 and cal.summary()["steps_used"] == 0


def test_odometry_scale_is_clamped_and_follows_a_change():
    rng = np.random.default_rng(6)
    cal = OdometryScaleCalibration(SCALE.model_copy(update={"max_ratio_error": 0.9}))
    cov = np.diag([0.02**2, 0.02**2, 1e-4])
    for odom, matched in _steps(300, -0.4, rng):  # odometry reads 40 % short: beyond max_scale
        cal.observe(odom, matched, cov, degenerate=False)
    assert cal.scale() == SCALE.max_scale
    for odom, matched in _steps(600, 0.02, rng):  # 270 m at a new scale: the old one is forgotten
        cal.observe(odom, matched, cov, degenerate=False)
    assert cal.scale() == pytest.approx(1 / 1.02, abs=0.01)


def test_odometry_scale_calibration_can_be_switched_off():
    cal = OdometryScaleCalibration(SCALE.model_copy(update={"enabled": False}))
    rng = np.random.default_rng(7)
    for odom, matched in _steps(100, 0.03, rng):
        cal.observe(odom, matched, np.diag([4e-4, 4e-4, 1e-4]), degenerate=False)
    assert cal.scale() == 1.0


def test_odometry_distance_is_uncertain_until_the_scale_is_calibrated():
    """Before calibration a factor's covariance gets (prior_std d)^2 along the motion, nothing across it
    or in yaw; once calibrated (or with the calibration off) the covariance is left as it is."""
    rng = np.random.default_rng(8)
    cal = OdometryScaleCalibration(SCALE)
    cov = np.diag([0.02**2, 0.03**2, 1e-4])
    motion = np.array([0.3, 0.4, 0.2])  # 0.5 m along (0.6, 0.8)
    out = cal.covariance(motion, cov)
    u = np.array([0.6, 0.8])
    assert u @ (out - cov)[:2, :2] @ u == pytest.approx((SCALE.prior_std * 0.5) ** 2)
    assert np.array([-0.8, 0.6]) @ (out - cov)[:2, :2] @ np.array([-0.8, 0.6]) == pytest.approx(0.0, abs=1e-15)
    assert out[2, 2] == cov[2, 2] and np.all(np.linalg.eigvalsh(out) > 0)
    assert np.array_equal(cal.covariance(np.zeros(3), cov), cov)  # a turn on the spot
    for odom, matched in _steps(200, 0.03, rng):
        cal.observe(odom, matched, cov, degenerate=False)
    assert cal.calibrated() and np.array_equal(cal.covariance(motion, cov), cov)
    off = OdometryScaleCalibration(SCALE.model_copy(update={"enabled": False}))
    assert np.array_equal(off.covariance(motion, cov), cov)
