"""Odometry of another body frame (a T265's camera_pose_frame) is moved onto base_link through the TF."""

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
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
