"""Odometry of another body frame (a T265's camera_pose_frame) is moved onto base_link through the TF."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from graphmap.cli import main
from graphmap.config import load_config
from graphmap.geometry import se2_compose
from graphmap.io.tum import read_tum
from graphmap.records import Odometry, Transform

from conftest import rewrite_bag

T265_IN_BASE = np.array([0.30, -0.05, 0.20])  # x, y [m], yaw [rad]: a sensor ahead of the base, turned


def _as_t265(child: str, with_tf: bool):
    """A record's change for `rewrite_bag`: /odom gives the pose of `child`, mounted at T265_IN_BASE, instead
    of base_link's; `with_tf`: /tf_static also holds base_link -> child (before the first odometry)."""
    cfg = load_config()
    first = True

    def change(rec):
        nonlocal first
        if not isinstance(rec, Odometry):
            return [rec]
        out = []
        if first and with_tf:
            x, y, yaw = T265_IN_BASE
            quaternion = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
            out.append(Transform(cfg.topics.tf_static, rec.stamp_ns, cfg.frames.base_link, child,
                                 np.array([x, y, 0.1]), quaternion, static=True))
        first = False
        x, y, yaw = se2_compose(np.array([rec.x, rec.y, rec.yaw]), T265_IN_BASE)
        return out + [replace(rec, child_frame_id=child, x=float(x), y=float(y), yaw=float(yaw))]
    return change


def _run(bag: Path | None, out: Path) -> tuple[np.ndarray, dict]:
    """Keyframe poses and the report's odometry section of a run of `bag` into `out` (None: `out` exists)."""
    if bag is not None:
        assert main(["run", str(bag), "--out", str(out), "--no-progress"]) == 0
    return read_tum(out / "keyframes.tum")[1], json.loads((out / "report.json").read_text())["odometry"]



def test_odometry_of_a_sensor_frame_is_the_base_s_through_the_static_transform(sim_dir: Path, sim_run: Path,
                                                                              tmp_path: Path, capsys):
    sim_bag = sim_dir / "sample.mcap"
    base, report = _run(None, sim_run)
    assert report["child_frames"] == {}
    t265 = rewrite_bag(sim_bag, tmp_path / "t265", _as_t265("camera_pose_frame", True))
    capsys.readouterr()
    moved, report = _run(t265, tmp_path / "t265_run")
    assert "odometry: child frame camera_pose_frame moved onto base_link" in capsys.readouterr().out
    offset = report["child_frames"]["camera_pose_frame"]  # base_link's pose in the sensor frame
    np.testing.assert_allclose(se2_compose(T265_IN_BASE, np.array(offset)), 0.0, atol=1e-9)
    assert moved.shape == base.shape and len(base) > 10
    np.testing.assert_allclose(moved, base, atol=1e-4)
    # the same stream taken for base_link's (no transform to tell otherwise) is another trajectory
    no_tf = rewrite_bag(sim_bag, tmp_path / "notf", _as_t265("camera_pose_frame", False))
    taken, report = _run(no_tf, tmp_path / "notf_run")
    assert "child frame camera_pose_frame taken for base_link" in capsys.readouterr().out
    assert report["child_frames"] == {"camera_pose_frame": None}
    assert np.abs(taken[:, :2] - base[:, :2]).max() > 0.2


def test_a_pitched_sensor_s_odometry_gives_the_base_s_heading_and_attitude():
    """A T265 mounted turned down 20 deg and to the side: its 6-DoF odometry (gravity-aligned odom frame) of a
    body that rolls and pitches is moved onto base_link in 3D: the base's x, y, yaw, roll and pitch (a planar
    composition would swing the heading with the sensor's pitch when the body rolls)."""
    from graphmap.geometry import quat_from_rpy, quat_to_matrix, rpy_from_matrix, se3, tilt_matrix
    from graphmap.pipeline import BaseOdometry
    from graphmap.tf_buffer import TfBuffer

    tf = TfBuffer()
    tf.add_static("base_link", "camera_pose_frame", [0.3, -0.05, 0.2], [0.0, np.deg2rad(20.0), 0.4])
    convert = BaseOdometry(tf, "base_link")
    base_child = se3(np.array([0.3, -0.05, 0.2]), quat_from_rpy(0.0, np.deg2rad(20.0), 0.4))
    for x, y, yaw, roll, pitch in [(1.0, 2.0, 0.5, 0.04, -0.03), (-3.0, 0.5, -2.8, -0.05, 0.06)]:
        odom_base = se3(np.array([x, y, 0.3]), quat_from_rpy(roll, pitch, yaw))
        odom_child = odom_base @ base_child
        r, p, w = rpy_from_matrix(odom_child[:3, :3])
        got = convert.convert(Odometry("/odom", 1, "odom", "camera_pose_frame", float(odom_child[0, 3]),
                                       float(odom_child[1, 3]), w, None, r, p))
        assert got.child_frame_id == "base_link"
        np.testing.assert_allclose([got.x, got.y, got.yaw, got.roll, got.pitch], [x, y, yaw, roll, pitch],
                                   atol=1e-9)
        unturned = quat_to_matrix(quat_from_rpy(0.0, 0.0, -yaw)) @ odom_base[:3, :3]
        np.testing.assert_allclose(tilt_matrix(got.roll, got.pitch)[:3, :3], unturned, atol=1e-9)
    # a frame no TF names is taken for base_link, but its attitude (its unknown mounting's too) is not used
    unknown = convert.convert(Odometry("/odom", 1, "odom", "t265_frame", 1.0, 2.0, 0.5, None, 0.1, 0.35))
    assert (unknown.x, unknown.y, unknown.yaw, unknown.roll, unknown.pitch) == (1.0, 2.0, 0.5, 0.0, 0.0)


def test_a_base_named_otherwise_keeps_its_attitude_and_takes_the_sensors_transforms():
    """A Spot's odometry of `body`, its sensors' transforms from `body`, and no transform naming base_link:
    `body` is the base (its roll and pitch are the body's), the frame the sensors are looked up in. Once a
    transform names base_link, base_link is."""
    from graphmap.pipeline import BaseOdometry, OdometryIntegrator, base_frame
    from graphmap.tf_buffer import TfBuffer

    tf = TfBuffer()
    tf.add_static("body", "laser", [0.2, 0.0, 0.1], [0.0, 0.0, 0.0])
    odometry = OdometryIntegrator()
    assert base_frame(tf, "base_link", odometry) == "base_link"  # no odometry yet
    got = BaseOdometry(tf, "base_link").convert(Odometry("/odom", 1, "odom", "body", 1.0, 2.0, 0.5, None,
                                                         0.04, -0.03))
    assert (got.child_frame_id, got.roll, got.pitch) == ("body", 0.04, -0.03)
    odometry.add(got)
    assert base_frame(tf, "base_link", odometry) == "body"
    tf.add_static("base_link", "body", [0.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    assert base_frame(tf, "base_link", odometry) == "base_link"


def test_the_body_attitude_is_interpolated_at_the_image_stamp():
    from graphmap.pipeline import OdometryIntegrator

    odometry = OdometryIntegrator()
    assert odometry.attitude_at(5) == (0.0, 0.0)
    for stamp, roll, pitch in [(100, 0.01, -0.02), (200, 0.03, 0.02), (400, -0.01, 0.0)]:
        odometry.add(Odometry("/odom", stamp, "odom", "base_link", 0.0, 0.0, 0.0, None, roll, pitch))
    assert odometry.attitude_at(150) == pytest.approx((0.02, 0.0))
    assert odometry.attitude_at(300) == pytest.approx((0.01, 0.01))
    assert odometry.attitude_at(50) == pytest.approx((0.01, -0.02))  # clamped at the ends
    assert odometry.attitude_at(900) == pytest.approx((-0.01, 0.0))


def test_poses_at_a_sweep_s_beams_in_either_order():
    """The odometry at a scan's beam times, ascending or (a clockwise scan reversed) descending: the same
    poses as one by one."""
    from graphmap.pipeline import OdometryIntegrator

    odometry = OdometryIntegrator()
    for k in range(50):
        odometry.add(Odometry("/odom", 1000 + 20 * k, "odom", "base_link", 0.01 * k, 0.002 * k * k, 0.03 * k))
    beams = np.arange(1203, 1290, 7)
    one_by_one = np.array([odometry.at(int(t))[0] for t in beams])
    np.testing.assert_allclose(odometry.poses_at(beams), one_by_one, atol=1e-12)
    np.testing.assert_allclose(odometry.poses_at(beams[::-1]), one_by_one[::-1], atol=1e-12)
