"""CARMEN logs: the Intel log, ROBOTLASER1 + ODOM, gzip, malformed lines, truncated gzip."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.errors import InputError
from graphmap.io.carmen import CarmenSource, flaser_angles
from graphmap.io.source import open_source
from graphmap.io.tum import parse_stamp
from graphmap.records import Odometry, Scan

INTEL = Path("/work/shared/data/slam/intel_kf910_rawodom.clf")
TOPICS = load_config().topics


def robotlaser_line(stamp: str, n: int = 361, ranges: list[float] | None = None) -> str:
    ranges = ranges if ranges is not None else [1.0 + 0.01 * i for i in range(n)]
    ranges[5] = 81.9  # >= max_range 81.9: no return
    head = f"ROBOTLASER1 0 {-math.pi / 2:.10f} {math.pi:.10f} {math.pi / 360:.10f} 81.9 0.01 0 {n}"
    body = " ".join(f"{r:.2f}" for r in ranges)
    tail = f"2 0.5 0.5 0.1 0.2 0.3 1.0 2.0 3.0 0.0 0.0 0.1 0.1 0.0 {stamp} host {stamp}"
    return f"{head} {body} {tail}"


def odom_line(stamp: str, x: float) -> str:
    return f"ODOM {x} 0.5 0.25 0.1 0.0 0.0 {stamp} host {stamp}"


@pytest.fixture
def robotlaser_log() -> str:
    return "\n".join(
        [
            "# a comment",
            "PARAM robot_width 0.5 nohost 0.0",
            "PARAM robot_length 0.5 nohost 0.0",
            odom_line("100.000000001", 1.0),
            robotlaser_line("100.050000000"),
            odom_line("100.100000000", 2.0),
            "FLASER 3 1.0 2.0 nohost",  # malformed: n does not match
            robotlaser_line("100.150000000"),
            odom_line("100.080000000", 9.0),  # ODOM going backwards
            "SYNC tag host 1.0",
        ]
    ) + "\n"


def test_intel_log() -> None:
    src = open_source(INTEL, TOPICS)
    assert isinstance(src, CarmenSource)
    summary = {s.topic: s for s in src.summary()}
    scan, odom = summary[TOPICS.scan], summary[TOPICS.odom]
    assert (scan.msgtype, scan.count, odom.msgtype, odom.count) == ("FLASER", 910, "FLASER odometry", 910)
    assert scan.detail == "180 beams, 1.000 deg, -90.0..89.0 deg"
    first_line = next(line for line in INTEL.read_text().splitlines() if line.startswith("FLASER"))
    first_stamp = parse_stamp(first_line.split()[-3])
    assert scan.first_ns == first_stamp == 976052890244111000

    records = list(src.records())
    scans = [r for r in records if isinstance(r, Scan)]
    odoms = [r for r in records if isinstance(r, Odometry)]
    assert len(scans) == 910 and len(odoms) == 910 and src.skips.total() == 0
    assert all(len(s.ranges) == 180 and s.ranges.dtype == np.float32 for s in scans)
    stamps = [r.stamp_ns for r in records]
    assert stamps == sorted(stamps) and scans[0].stamp_ns == first_stamp
    s0 = scans[0]
    assert s0.angle_min == pytest.approx(-math.pi / 2) and s0.angle_increment == pytest.approx(math.pi / 180)
    assert s0.angles[-1] == pytest.approx(math.radians(89.0))
    raw = np.array(first_line.split()[2:182], dtype=float)
    assert np.all(np.isinf(s0.ranges[raw >= 80.0])) and np.isinf(s0.ranges).sum() == (raw >= 80.0).sum() > 0
    np.testing.assert_allclose(s0.ranges[raw < 80], raw[raw < 80], rtol=1e-6)
    o0 = odoms[0]
    assert (o0.frame_id, o0.child_frame_id, o0.x, o0.y, o0.yaw) == ("odom", "base_link", 0.698, -0.015, -0.463373)
    assert o0.stamp_ns == first_stamp and o0.covariance is None


def test_flaser_angle_convention() -> None:
    assert flaser_angles(180) == (-math.pi / 2, math.pi / 180)
    assert flaser_angles(181) == (-math.pi / 2, math.pi / 180)
    assert flaser_angles(361) == (-math.pi / 2, math.pi / 360)


@pytest.mark.parametrize("gz", [False, True])
def test_robotlaser_with_odom_lines(tmp_path: Path, robotlaser_log: str, gz: bool) -> None:
    path = tmp_path / ("run.log.gz" if gz else "run.log")
    path.write_bytes(gzip.compress(robotlaser_log.encode()) if gz else robotlaser_log.encode())
    src = open_source(path, TOPICS)
    records = list(src.records())
    scans = [r for r in records if isinstance(r, Scan)]
    odoms = [r for r in records if isinstance(r, Odometry)]
    assert len(scans) == 2 and len(odoms) == 2  # ODOM lines only; the ROBOTLASER1 robot pose is not duplicated
    assert [o.x for o in odoms] == [1.0, 2.0] and odoms[0].stamp_ns == 100_000_000_001
    s = scans[0]
    assert len(s.ranges) == 361 and s.stamp_ns == 100_050_000_000 and s.frame_id == "laser"
    assert s.angle_increment == pytest.approx(math.radians(0.5)) and s.angles[-1] == pytest.approx(math.pi / 2)
    assert s.range_max == pytest.approx(81.9) and np.isinf(s.ranges[5]) and np.isfinite(s.ranges).sum() == 360
    assert [r.stamp_ns for r in records] == sorted(r.stamp_ns for r in records)
    assert src.skips.as_dict() == {TOPICS.scan: {"malformed FLASER line": 1}, TOPICS.odom: {"out-of-order stamp": 1}}
    assert src.skips.examples(TOPICS.scan, "malformed FLASER line") == ["line 7"]
    assert src.ignored == {"PARAM": 2, "SYNC": 1}
    summary = {x.topic: x for x in src.summary()}
    assert summary[TOPICS.scan].msgtype == "ROBOTLASER1" and summary[TOPICS.odom].msgtype == "ODOM"
    assert summary[TOPICS.scan].detail == "361 beams, 0.500 deg, -90.0..90.0 deg"
    assert summary["PARAM"].count == 2


def test_malformed_numbers_are_counted(tmp_path: Path) -> None:
    good = "FLASER 3 1.0 2.0 3.0 0 0 0 0.1 0.2 0.3 5.0 host 5.0"
    bad = "FLASER 3 1.0 x 3.0 0 0 0 0.1 0.2 0.3 6.0 host 6.0"
    path = tmp_path / "a.clf"
    path.write_text(f"{good}\n{bad}\nFLASER\n")
    src = open_source(path, TOPICS)
    records = list(src.records())
    assert [type(r).__name__ for r in records] == ["Transform", "Odometry", "Scan"]  # extrinsic, then the good line
    assert src.skips.as_dict() == {TOPICS.scan: {"malformed FLASER line": 2}}
    assert src.skips.examples(TOPICS.scan, "malformed FLASER line") == ["line 2", "line 3"]


def test_truncated_gzip_and_missing_file(tmp_path: Path, robotlaser_log: str) -> None:
    data = gzip.compress((robotlaser_log * 50).encode())
    path = tmp_path / "cut.clf.gz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match=r"cut\.clf\.gz.*truncated"):
        list(open_source(path, TOPICS).records())
    with pytest.raises(InputError, match="missing.clf"):
        open_source(tmp_path / "missing.clf", TOPICS)
    with pytest.raises(InputError, match=r"notes\.pdf.*\.bag"):
        open_source(tmp_path / "notes.pdf", TOPICS)


def test_read_laser_poses(tmp_path: Path, robotlaser_log: str) -> None:
    from graphmap.io.carmen import read_laser_poses

    stamps, poses = read_laser_poses(INTEL)
    assert stamps.shape == (910,) and poses.shape == (910, 3) and stamps[0] == 976052890244111000
    np.testing.assert_allclose(poses[0], [0.698, -0.015, -0.463373])
    path = tmp_path / "r.log"
    path.write_text(robotlaser_log)
    stamps, poses = read_laser_poses(path)
    assert list(stamps) == [100_050_000_000, 100_150_000_000]
    np.testing.assert_allclose(poses, [[0.1, 0.2, 0.3]] * 2)


def test_laser_extrinsic_is_identity_for_flaser_and_the_offset_for_robotlaser(tmp_path: Path) -> None:
    flaser = tmp_path / "f.clf"
    flaser.write_text("FLASER 3 1.0 2.0 3.0 0 0 0 0.1 0.2 0.3 5.0 host 5.0\n")
    (tf,) = [r for r in open_source(flaser, TOPICS).records() if r.topic == TOPICS.tf_static]
    assert (tf.parent, tf.child, tf.static) == ("base_link", "laser", True)
    np.testing.assert_allclose(tf.translation, 0.0)
    # ROBOTLASER1: a robot at (1.0, 2.0) facing 0.5 rad with its laser 0.1 m ahead, at (1.0877583, 2.0479426)
    ranges = " ".join(["1.0"] * 5)
    line = (f"ROBOTLASER1 0 -1.5708 3.1416 0.7854 30.0 0.01 0 5 {ranges} 0 1.0877583 2.0479426 0.5 1.0 2.0 0.5 "
            "0 0 0 0 0 7.0 host 7.0\n")
    robot = tmp_path / "r.clf"
    robot.write_text(line)
    (tf,) = [r for r in open_source(robot, TOPICS).records() if r.topic == TOPICS.tf_static]
    np.testing.assert_allclose(tf.translation, [0.1, 0.0, 0.0], atol=1e-7)
