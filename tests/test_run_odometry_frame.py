"""Odometry of another body frame (a T265's camera_pose_frame) is moved onto base_link through the TF."""

import json
from pathlib import Path

import numpy as np
import pytest

from graphmap.cli import main
from graphmap.config import load_config
from graphmap.geometry import se2_compose
from graphmap.io.bag_writer import BagWriter
from graphmap.io.source import open_source
from graphmap.io.tum import read_tum
from graphmap.records import Odometry, Transform

T265_IN_BASE = np.array([0.30, -0.05, 0.20])  # x, y [m], yaw [rad]: a sensor ahead of the base, turned


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "sim"
    assert main(["sim", "--out", str(out), "--duration", "20", "--seed", "3"]) == 0
    return out / "sample.mcap"


def _t265_bag(src: Path, out: Path, child: str, with_tf: bool) -> Path:
    """The sim's bag with /odom giving the pose of `child`, mounted at T265_IN_BASE, instead of base_link's;
    `with_tf`: /tf_static also holds base_link -> child."""
    cfg = load_config()
    first = True
    with BagWriter(out, "mcap", cfg.topics) as w:
        for rec in open_source(src, cfg.topics).records():
            if isinstance(rec, Odometry):
                if first and with_tf:
                    x, y, yaw = T265_IN_BASE
                    quaternion = np.array([0.0, 0.0, np.sin(yaw / 2), np.cos(yaw / 2)])
                    w.write(Transform(cfg.topics.tf_static, rec.stamp_ns, cfg.frames.base_link, child,
                                      np.array([x, y, 0.1]), quaternion, static=True))
                first = False
                x, y, yaw = se2_compose(np.array([rec.x, rec.y, rec.yaw]), T265_IN_BASE)
                rec = Odometry(rec.topic, rec.stamp_ns, rec.frame_id, child, float(x), float(y), float(yaw),
                               rec.covariance)
            w.write(rec)
    return out


def _run(bag: Path, out: Path) -> tuple[np.ndarray, dict]:
    assert main(["run", str(bag), "--out", str(out), "--no-progress"]) == 0
    return read_tum(out / "keyframes.tum")[1], json.loads((out / "report.json").read_text())["odometry"]


def test_odometry_of_a_sensor_frame_is_the_base_s_through_the_static_transform(sim_bag: Path, tmp_path: Path):
    base, report = _run(sim_bag, tmp_path / "base")
    assert report["child_frames"] == {}
    t265 = _t265_bag(sim_bag, tmp_path / "t265", "camera_pose_frame", True)
    moved, report = _run(t265, tmp_path / "t265_run")
    offset = report["child_frames"]["camera_pose_frame"]  # base_link's pose in the sensor frame
    np.testing.assert_allclose(se2_compose(T265_IN_BASE, np.array(offset)), 0.0, atol=1e-9)
    assert moved.shape == base.shape and len(base) > 10
    np.testing.assert_allclose(moved, base, atol=1e-4)
    # the same stream taken for base_link's (no transform to tell otherwise) is another trajectory
    no_tf = _t265_bag(sim_bag, tmp_path / "notf", "camera_pose_frame", False)
    taken, report = _run(no_tf, tmp_path / "notf_run")
    assert report["child_frames"] == {"camera_pose_frame": None}
    assert np.abs(taken[:, :2] - base[:, :2]).max() > 0.2
