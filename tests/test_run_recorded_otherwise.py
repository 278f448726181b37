"""Bags recorded to the contract by other robots: ROS 1 tf's frame names (`/base_link`), odometry published
only as the transform odom -> base_link, boxes logged late, a base named `body`, a LiDAR mounted upside
down, beams listed clockwise, no range_max."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import rewrite_bag
from graphmap.cli import main
from graphmap.config import load_config
from graphmap.factors.scan_matching import scan_points
from graphmap.geometry import quat_from_rpy, quat_to_matrix
from graphmap.io.bag_writer import BagWriter
from graphmap.io.ros_convert import record_to_msg
from graphmap.io.source import open_source
from graphmap.records import Detections, Odometry, Scan, Transform
from test_semantic_classes import _objects

T = load_config().topics


def _slashed(rec):
    """A record as ROS 1 tf named its frames; the odometry message dropped (the bag keeps odom -> base_link
    on /tf)."""
    if isinstance(rec, Odometry):
        return []
    if isinstance(rec, Transform):
        return [dataclasses.replace(rec, parent="/" + rec.parent, child="/" + rec.child)]
    return [dataclasses.replace(rec, frame_id="/" + rec.frame_id)]


def _spot(rec):
    """A record as a Spot names its base: `body`."""
    def body(name: str) -> str:
        return "body" if name == "base_link" else name

    if isinstance(rec, Transform):
        return [dataclasses.replace(rec, parent=body(rec.parent), child=body(rec.child))]
    if isinstance(rec, Odometry):
        return [dataclasses.replace(rec, child_frame_id=body(rec.child_frame_id))]
    return [rec]


def test_ros1_frame_names_odometry_on_tf_and_late_boxes_map_the_same_objects(sim_dir: Path, sim_run: Path,
                                                                              tmp_path: Path):
    """A ROS 1 bag whose frames are tf's `/base_link`, `/laser`, ..., that has no /odom, and whose boxes a
    slow detector published 0.8 s after their image: the frames are tf2's names, the odometry is /tf's
    odom -> base_link, the boxes come in stamp order, and the objects are the sim run's bit for bit (its
    /odom carries no covariance, so nothing is lost)."""
    bag = tmp_path / "old.bag"
    with BagWriter(bag, "ros1", T) as w:
        for rec in open_source(sim_dir / "sample.mcap", T).records():
            for new in _slashed(rec):
                if isinstance(new, Detections):
                    msgtype, msg = record_to_msg(w.ts, new)
                    w.write_message(new.topic, msgtype, new.stamp_ns + 800_000_000, msg)
                else:
                    w.write(new)
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress",
                 "--set", "frames.base_link=/base_link"]) == 0  # a user's config may name them so too
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    raw = json.loads((sim_run / "report.json").read_text())
    assert report["odometry"]["source"] == {"topic": None, "transform": "odom -> base_link",
                                            "messages": raw["topics"][T.odom]["read"]}
    assert raw["odometry"]["source"] == {"topic": T.odom}
    assert report["records_skipped"] == raw["records_skipped"] == 1
    assert report["reorder"]["window_s"] == pytest.approx(1.0) and raw["reorder"]["window_s"] == 0.5
    assert report["slam"]["keyframes"] == raw["slam"]["keyframes"]
    assert _objects(tmp_path / "run") == _objects(sim_run) and len(_objects(sim_run)) >= 5


def test_a_base_named_body_maps_the_same_objects(sim_dir: Path, sim_run: Path, tmp_path: Path, capsys):
    bag = rewrite_bag(sim_dir / "sample.mcap", tmp_path / "spot", _spot)
    capsys.readouterr()
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    assert "looked up in the odometry's child frame body" in capsys.readouterr().out
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["odometry"]["base_frame"] == "body" and report["odometry"]["child_frames"] == {"body": None}
    assert report["records_skipped"] == 1
    assert _objects(tmp_path / "run") == _objects(sim_run)


def test_no_odometry_topic_nor_transform_is_one_line_naming_both(tmp_path: Path, capsys):
    bag = tmp_path / "b"
    with BagWriter(bag, "mcap", T) as w:
        for k in range(3):
            w.write(Transform(T.tf, 10**9 + k * 10**8, "base_link", "laser", np.zeros(3),
                              np.array([0.0, 0.0, 0.0, 1.0])))
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and str(bag) in err
    assert f"no topic {T.odom}" in err and f"{T.tf} has no transform out of frame 'odom'" in err


def _upside_down(rec):
    """The LiDAR turned half a turn about its x axis (its scan mirrored), listing its beams clockwise, its
    driver leaving range_max unset (0)."""
    if isinstance(rec, Transform) and rec.child == "laser":
        x, y, z, w = rec.rotation  # q * (1, 0, 0, 0): half a turn about the child's x axis
        return [dataclasses.replace(rec, rotation=np.array([w, z, -y, -x]))]
    if isinstance(rec, Scan):
        # mirrored, beam a -> -a, and listed clockwise: the same ranges from -angle_min on
        return [dataclasses.replace(rec, angle_min=-rec.angle_min, angle_increment=-rec.angle_increment,
                                    range_max=0.0)]
    return [rec]


def test_an_upside_down_lidar_listing_beams_clockwise_without_range_max_maps_the_same_objects(
        sim_dir: Path, sim_run: Path, tmp_path: Path):
    bag = rewrite_bag(sim_dir / "sample.mcap", tmp_path / "flipped", _upside_down)
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    raw = json.loads((sim_run / "report.json").read_text())
    assert report["slam"]["upside_down_scans"] == report["topics"][T.scan]["read"] > 100
    assert report["slam"]["scans_without_range_max"] == report["topics"][T.scan]["read"]
    assert raw["slam"]["upside_down_scans"] == raw["slam"]["scans_without_range_max"] == 0
    assert report["slam"]["keyframes"] == raw["slam"]["keyframes"]
    got, want = _objects(tmp_path / "run"), _objects(sim_run)
    assert [o[0] for o in got] == [o[0] for o in want]
    np.testing.assert_allclose([o[1:] for o in got], [o[1:] for o in want], atol=1e-5)  # the angles' rounding


def test_ascending_and_mirrored_scans_keep_their_points():
    """A clockwise scan's beams reversed, and an upside-down frame's scan mirrored onto the frame turned half
    a turn about its x axis (upright), are the same points in the parent frame."""
    ranges = np.array([1.0, np.nan, 2.0, 3.0, np.inf, 4.5], np.float32)
    scan = Scan(T.scan, 1, "laser", 0.3, -0.2, 0.1, 10.0, ranges)
    ascending = scan.ascending()
    assert ascending.angle_increment == pytest.approx(0.2) and ascending.angle_min == pytest.approx(-0.7)
    np.testing.assert_allclose(scan_points(ascending), scan_points(scan)[::-1], atol=1e-12)
    assert ascending.ascending() is ascending
    frame = quat_to_matrix(quat_from_rpy(np.pi, 0.0, 0.7))  # upside down, turned 0.7 rad
    upright = frame @ np.diag([1.0, -1.0, -1.0])
    assert upright[2, 2] == pytest.approx(1.0)
    seen = (frame[:2, :2] @ scan_points(ascending).T).T
    mirrored = ascending.mirrored()
    assert mirrored.angle_increment == pytest.approx(0.2) and mirrored.angle_min == pytest.approx(-0.3)
    np.testing.assert_allclose((upright[:2, :2] @ scan_points(mirrored).T).T[::-1], seen, atol=1e-12)


def test_a_topic_that_lost_its_messages_is_named_with_the_reason(sim_dir: Path, tmp_path: Path, capsys):
    """Boxes in a frame no transform names: every frame is skipped, and `graphmap run` says so (the run
    itself succeeds, with its map)."""
    def renamed(rec):
        return [dataclasses.replace(rec, frame_id="d435_optical")] if isinstance(rec, Detections) else [rec]

    bag = rewrite_bag(sim_dir / "sample.mcap", tmp_path / "b", renamed)
    capsys.readouterr()
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    out = capsys.readouterr().out
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    n = report["topics"][T.detections]["in_source"]
    reason = "'no transform base_link <- d435_optical'"
    assert f"skipped: {n} of {n} on {T.detections}, {n - 1} for {reason}" in out
    assert sum(line.startswith("skipped:") for line in out.splitlines()) == 1  # no other topic lost a tenth
