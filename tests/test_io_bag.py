"""Bags: BagWriter -> open_source round trips (mcap, sqlite3, ROS 1) and bad inputs, on real files."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability
from rosbags.rosbag1 import Writer as Writer1
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from graphmap.config import load_config
from graphmap.errors import GraphmapError, InputError
from graphmap.geometry import quat_from_yaw
from graphmap.io import ros_convert as rc
from graphmap.io.bag import BagSource
from graphmap.io.bag_writer import BagWriteError, BagWriter
from graphmap.io.ros_types import ros2_typestore
from graphmap.io.source import open_source, require_topics
from graphmap.records import CameraInfo, Depth, Detection, Detections, Image, Odometry, Record, Scan, Transform

T = load_config().topics
MS = 1_000_000
FMTS = [("mcap", "bag_mcap"), ("sqlite3", "bag_sqlite"), ("ros1", "bag.bag")]


def sample_records() -> list[Record]:
    rng = np.random.default_rng(7)
    depth = rng.uniform(0.3, 5.0, (6, 8)).astype(np.float32)
    depth[0, :3] = 0.0
    recs: list[Record] = [
        Transform(T.tf_static, 1000 * MS, "base_link", "laser", np.array([0.2, 0.0, 0.3]), np.array([0.0, 0.0, 0.0, 1.0]), True),
        CameraInfo(T.camera_info, 1000 * MS, "camera_color_optical_frame", 8, 6,
                   np.array([[50.0, 0, 4.0], [0, 51.0, 3.0], [0, 0, 1]]), np.array([0.1, -0.2, 0.0, 0.0, 0.01])),
    ]
    for i in range(5):
        t = (1000 + 100 * i) * MS
        ranges = rng.uniform(0.1, 20.0, 90).astype(np.float32)
        ranges[[3, 4, 5]] = [np.nan, np.inf, -np.inf]
        f32 = lambda v: float(np.float32(v))  # noqa: E731 - LaserScan angles/limits are float32
        recs.append(Scan(T.scan, t, "laser", f32(-math.pi / 2), f32(math.pi / 89), f32(0.1), 30.0, ranges,
                         f32(1.0 / 3600 * (i % 2))))  # a swept scan's time_increment, and none
        cov = None if i == 0 else np.array([[0.1, 0.01, 0.0], [0.01, 0.2, 0.002], [0.0, 0.002, 0.05]]) * i
        recs.append(Odometry(T.odom, t + 1, "odom", "base_link", 0.1 * i, -0.2 * i, 0.3 * i - 1.0, cov,
                             roll=0.02 * i, pitch=-0.03 * i))  # a walking body's attitude
        recs.append(Transform(T.tf, t + 2, "odom", "base_link", np.array([0.1 * i, -0.2 * i, 0.0]), quat_from_yaw(0.3 * i)))
    recs += [
        Image(T.color_image, 1250 * MS, "camera_color_optical_frame", rng.integers(0, 256, (6, 8, 3), dtype=np.uint8)),
        Depth(T.depth_image, 1250 * MS, "camera_color_optical_frame", depth),
        Detections(T.detections, 1250 * MS, "camera_color_optical_frame",
                   (Detection("chair", 0.9, 10.5, 20.0, 5.0, 6.0), Detection("person", 0.7, 1.0, 2.0, 3.0, 4.0))),
        Detections(T.detections, 1300 * MS, "camera_color_optical_frame", ()),
    ]
    return sorted(recs, key=lambda r: r.stamp_ns)


def assert_same(a: Record, b: Record) -> None:
    assert type(a) is type(b)
    for f in dataclasses.fields(a):
        x, y = getattr(a, f.name), getattr(b, f.name)
        if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
            assert x is not None and y is not None, f.name
            assert np.asarray(x).shape == np.asarray(y).shape, f.name
            np.testing.assert_allclose(x, y, rtol=1e-12, atol=1e-12, err_msg=f.name)
        elif isinstance(x, float):
            assert x == pytest.approx(y, abs=1e-12), f.name
        else:
            assert x == y, f.name


def write_bag(path: Path, fmt: str, records: list[Record]) -> Path:
    with BagWriter(path, fmt, T) as w:
        for r in records:
            w.write(r)
    return path


@pytest.mark.parametrize(("fmt", "name"), FMTS)
def test_round_trip(tmp_path: Path, fmt: str, name: str) -> None:
    recs = sample_records()
    src = open_source(write_bag(tmp_path / name, fmt, recs), T)
    assert isinstance(src, BagSource)
    got = list(src.records())
    assert len(got) == len(recs) and src.skips.total() == 0
    for a, b in zip(recs, got):
        assert_same(a, b)
    scan = next(r for r in got if isinstance(r, Scan))
    assert np.isnan(scan.ranges[3]) and scan.ranges[4] == np.inf and scan.ranges[5] == -np.inf
    summary = {s.topic: s for s in src.summary()}
    assert summary[T.scan].count == 5 and summary[T.scan].detail.startswith("90 beams, 2.022 deg, -90.0..90.0 deg")
    assert summary[T.scan].first_ns == 1000 * MS and summary[T.scan].last_ns == 1400 * MS
    assert summary[T.color_image].detail == "8x6 rgb8" and summary[T.tf].count == 5


def test_ros1_and_ros2_give_same_records(tmp_path: Path) -> None:
    recs = sample_records()
    a = list(open_source(write_bag(tmp_path / "a.bag", "ros1", recs), T).records())
    b = list(open_source(write_bag(tmp_path / "b", "sqlite3", recs), T).records())
    assert len(a) == len(b) == len(recs)
    for x, y in zip(a, b):
        assert_same(x, y)


@pytest.mark.parametrize(("fmt", "ext"), [("mcap", "mcap"), ("sqlite3", "db3")])
def test_bare_storage_file(tmp_path: Path, fmt: str, ext: str) -> None:
    recs = sample_records()
    write_bag(tmp_path / "b", fmt, recs)
    got = list(open_source(tmp_path / "b" / f"b.{ext}", T).records())
    assert len(got) == len(recs)
    assert_same(got[-1], recs[-1])


def test_static_tf_qos_and_latching(tmp_path: Path) -> None:
    recs = sample_records()
    for p, fmt in ((tmp_path / "m", "mcap"), (tmp_path / "r.bag", "ros1")):
        write_bag(p, fmt, recs)
        with AnyReader([p]) as reader:
            conn = next(c for c in reader.connections if c.topic == T.tf_static)
            if fmt == "ros1":
                assert conn.ext.latching == 1
            else:
                assert conn.ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL


def test_write_transforms_and_16uc1_depth(tmp_path: Path) -> None:
    tfs = [
        Transform(T.tf_static, 5, "base_link", "camera_link", np.array([0.3, 0, 0.25]), np.array([0, 0, 0, 1.0]), True),
        Transform(T.tf_static, 5, "camera_link", "cam_opt", np.array([0, 0, 0.0]), np.array([-0.5, 0.5, -0.5, 0.5]), True),
    ]
    depth = np.array([[0.0, 1.2345, 65.0], [np.nan, 0.3, 2.0]], dtype=np.float32)
    path = tmp_path / "d"
    with BagWriter(path, "mcap", T, depth_encoding="16UC1") as w:
        w.write_transforms(T.tf_static, 5, tfs, static=True)
        w.write(Depth(T.depth_image, 10, "cam_opt", depth))
    got = list(open_source(path, T).records())
    assert [(r.parent, r.child, r.static) for r in got[:2]] == [("base_link", "camera_link", True), ("camera_link", "cam_opt", True)]
    np.testing.assert_allclose(got[2].depth_m, [[0.0, 1.234, 65.0], [0.0, 0.3, 2.0]], rtol=1e-6)
    assert got[2].depth_m.dtype == np.float32


def test_writer_refuses_existing_path(tmp_path: Path) -> None:
    (tmp_path / "x").mkdir()
    with pytest.raises(BagWriteError, match="already exists"):
        BagWriter(tmp_path / "x", "mcap", T)
    with pytest.raises(GraphmapError, match=r"\*\.bag"):
        BagWriter(tmp_path / "y.mcap", "ros1", T)


def _image_msg(ts, stamp: int, encoding: str, h: int, w: int, step: int, data: np.ndarray):
    return ts.types["sensor_msgs/msg/Image"](
        header=rc.header(ts, stamp, "cam"), height=h, width=w, encoding=encoding, is_bigendian=0, step=step, data=data
    )


@pytest.mark.parametrize(("fmt", "name"), [("mcap", "m"), ("ros1", "r.bag")])
def test_bad_messages_are_counted(tmp_path: Path, fmt: str, name: str) -> None:
    path = tmp_path / name
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    padded = np.zeros((2, 12), np.uint8)
    padded[:, :9] = rgb[..., ::-1].reshape(2, 9)  # bgr8 with 3 bytes of row padding
    with BagWriter(path, fmt, T) as w:
        ts = w.ts
        w.write_message(T.scan, "std_msgs/msg/String", 1 * MS, ts.types["std_msgs/msg/String"](data="hello"))
        w.write_message(T.color_image, "sensor_msgs/msg/Image", 2 * MS,
                        _image_msg(ts, 2 * MS, "bgr8", 2, 3, 12, padded.reshape(-1)))
        w.write_message(T.color_image, "sensor_msgs/msg/Image", 3 * MS,  # depth on the colour topic
                        _image_msg(ts, 3 * MS, "16UC1", 2, 3, 6, np.zeros(12, np.uint8)))
        w.write_message(T.color_image, "sensor_msgs/msg/Image", 4 * MS,
                        _image_msg(ts, 4 * MS, "rgb8", 2, 3, 9, np.zeros(10, np.uint8)))
        w.write_message("/chatter", "std_msgs/msg/String", 5 * MS, ts.types["std_msgs/msg/String"](data="other"))
        w._writer.write(w._connection(T.odom, "nav_msgs/msg/Odometry"), 6 * MS, b"\x00\x01\x00\x00garbage")
        # log time = header stamp: 1050 comes after 1100 but within the reorder window
        for i, stamp in enumerate([1000, 1100, 1050, 300, 1200]):
            w.write(Scan(T.scan, stamp * MS, "laser", 0.0, 0.1, 0.1, 10.0, np.full(4, float(i), np.float32)))
        # a stale scan (stamp 200 ms) logged at 2 s, long after newer scans were emitted
        w.write_message(T.scan, "sensor_msgs/msg/LaserScan", 2000 * MS,
                        rc.scan_to_msg(ts, Scan(T.scan, 200 * MS, "laser", 0.0, 0.1, 0.1, 10.0, np.zeros(4, np.float32))))
        # a late static transform is kept, re-stamped to the last emitted stamp (it holds at any time)
        w.write(Transform(T.tf_static, 2100 * MS, "a", "b", np.zeros(3), np.array([0, 0, 0, 1.0]), True))
        w.write_transforms(T.tf_static, 2200 * MS, [
            Transform(T.tf_static, 100 * MS, "base_link", "laser", np.zeros(3), np.array([0, 0, 0, 1.0]), True)
        ], static=True)
    src = open_source(path, T)
    got = list(src.records())
    images = [r for r in got if isinstance(r, Image)]
    assert len(images) == 1
    np.testing.assert_array_equal(images[0].rgb, rgb)
    scans = [r for r in got if isinstance(r, Scan)]
    assert [s.stamp_ns // MS for s in scans] == [300, 1000, 1050, 1100, 1200]
    assert [r.stamp_ns for r in got] == sorted(r.stamp_ns for r in got)
    late = [r for r in got if isinstance(r, Transform)]
    assert [(r.child, r.stamp_ns) for r in late] == [("laser", 1200 * MS), ("b", 2100 * MS)]
    skips = src.skips.as_dict()
    assert skips[T.scan] == {
        "unsupported message type std_msgs/msg/String (expected sensor_msgs/msg/LaserScan)": 1,
        "out-of-order stamp": 1,
    }
    assert skips[T.color_image]["unsupported encoding 16UC1"] == 1
    assert any("height*step" in k for k in skips[T.color_image])
    assert skips[T.odom] == {"deserialisation failed": 1}
    assert "/chatter" not in skips
    summary = {s.topic: s for s in src.summary()}
    assert summary["/chatter"].count == 1 and summary["/chatter"].msgtype == "std_msgs/msg/String"


@pytest.mark.parametrize("lag_ms, max_window_s, window_ms, skipped, clock_s",
                         [(800, 5.0, 1000, 0, 0), (800, 0.5, 500, 30, 0), (7000, 5.0, 5000, 29, 0),
                          (800, 5.0, 1000, 0, 1.7e9)])
def test_a_topic_logged_behind_its_stamps_widens_the_reorder_window(
        tmp_path: Path, lag_ms: int, max_window_s: float, window_ms: int, skipped: int,
        clock_s: float) -> None:
    """Detections stamped with their image and logged when a slow detector publishes them (0.8 s later):
    the window grows to their lag, so they come in stamp order among the scans; beyond the window's
    limit they are late, skipped and counted, as is a lag longer than the limit (but its first message, which
    comes before the scans it is older than are emitted). A bag logged by another clock (the wall clock's
    2023 for stamps from a simulation's zero) has every topic that far behind: lags count from there."""
    path = tmp_path / "late"
    clock = int(clock_s * 1e9)
    with BagWriter(path, "mcap", T) as w:
        for k in range(40):
            stamp = 1000 * MS + k * 100 * MS
            scan = Scan(T.scan, stamp, "laser", 0.0, 0.1, 0.1, 10.0, np.ones(4, np.float32))
            w._write_msg(T.scan, "sensor_msgs/msg/LaserScan", stamp + clock, rc.scan_to_msg(w.ts, scan))
            if k < 30:
                dets = Detections(T.detections, stamp, "cam", (Detection("chair", 0.9, 5, 5, 2, 2),))
                msgtype, msg = rc.record_to_msg(w.ts, dets)
                w._write_msg(T.detections, msgtype, stamp + lag_ms * MS + clock, msg)
    src = open_source(path, T, 0.5, max_window_s)
    got = list(src.records())
    assert src.clock_offset_ns == clock
    assert src.log_lags == {T.detections: pytest.approx(lag_ms / 1000), T.scan: 0.0}
    assert src.window_ns == window_ms * MS  # the lag and a 0.2 s margin, within the limits
    assert [r.stamp_ns for r in got] == sorted(r.stamp_ns for r in got)
    assert sum(isinstance(r, Detections) for r in got) == 30 - skipped
    assert sum(isinstance(r, Scan) for r in got) == 40
    assert src.skips.as_dict().get(T.detections, {}) == ({"out-of-order stamp": skipped} if skipped else {})


def test_colour_encodings_decode_to_rgb() -> None:
    """bgr8, rgba8, bgra8 exactly; mono8 as grey; a Bayer mosaic of each pattern demosaiced to the image's
    colours (a pattern read as another swaps red and blue); UYVY and YUYV by their byte order."""
    ts = ros2_typestore()
    v, u = np.mgrid[0:24, 0:32]
    rgb = np.stack([40 + u * 5, 60 + v * 6, 200 - u * 3], axis=-1).astype(np.uint8)  # smooth, channels apart

    def decode(encoding: str, pixels: np.ndarray) -> np.ndarray:
        h, w = pixels.shape[:2]
        data = np.ascontiguousarray(pixels).reshape(-1)
        return rc.image_from_msg(_image_msg(ts, MS, encoding, h, w, data.size // h, data), T.color_image).rgb

    alpha = np.full(rgb.shape[:2] + (1,), 255, np.uint8)
    np.testing.assert_array_equal(decode("bgr8", rgb[..., ::-1]), rgb)
    np.testing.assert_array_equal(decode("rgba8", np.concatenate([rgb, alpha], -1)), rgb)
    np.testing.assert_array_equal(decode("bgra8", np.concatenate([rgb[..., ::-1], alpha], -1)), rgb)
    grey = rgb[..., 1]
    np.testing.assert_array_equal(decode("mono8", grey), np.repeat(grey[..., None], 3, -1))
    channel = {"r": 0, "g": 1, "b": 2}
    for pattern in ("rggb", "bggr", "gbrg", "grbg"):
        mosaic = np.zeros(rgb.shape[:2], np.uint8)
        for k, c in enumerate(pattern):  # the 2x2 cell, row by row
            mosaic[k // 2::2, k % 2::2] = rgb[k // 2::2, k % 2::2, channel[c]]
        got = decode(f"bayer_{pattern}8", mosaic).astype(int)
        assert np.abs(got - rgb)[2:-2, 2:-2].max() <= 6, pattern
    y, cb, cr = 150, 90, 200  # one colour, written byte by byte: UYVY is U Y V Y, YUYV is Y U Y V
    uyvy = np.tile(np.array([cb, y, cr, y], np.uint8), (2, 4)).reshape(2, 8, 2)
    yuyv = np.tile(np.array([y, cb, y, cr], np.uint8), (2, 4)).reshape(2, 8, 2)
    want = [y + 1.402 * (cr - 128), y - 0.344 * (cb - 128) - 0.714 * (cr - 128), y + 1.772 * (cb - 128)]
    for encoding, pixels in (("yuv422", uyvy), ("yuv422_yuy2", yuyv)):
        got = decode(encoding, pixels).reshape(-1, 3).astype(float)
        assert np.abs(got - np.clip(want, 0, 255)).max() <= 6, encoding


def test_uncalibrated_camera_info_is_skipped_and_counted(tmp_path: Path) -> None:
    """An uncalibrated camera's CameraInfo (K all zeros, as a driver without calibration publishes it) would
    project every box to infinity: skipped and counted, the calibrated one kept."""
    k = np.array([[600.0, 0, 319.5], [0, 600.0, 239.5], [0, 0, 1]])
    good = CameraInfo(T.camera_info, 2 * MS, "cam", 640, 480, k, np.zeros(5))
    bad = [dataclasses.replace(good, stamp_ns=1 * MS, k=np.zeros((3, 3))),
           dataclasses.replace(good, stamp_ns=3 * MS, d=np.array([np.nan, 0, 0, 0, 0])),
           dataclasses.replace(good, stamp_ns=4 * MS, width=0)]
    path = write_bag(tmp_path / "c.mcap", "mcap", [bad[0], good, *bad[1:]])
    src = open_source(path, T)
    assert [r.stamp_ns for r in src.records()] == [2 * MS]
    assert src.skips.as_dict()[T.camera_info] == {
        "uncalibrated camera matrix (fx and fy must be positive)": 1, "non-finite distortion coefficients": 1,
        "image size 0x480": 1}


def test_ros1_vision_msgs_1x_layout(tmp_path: Path) -> None:
    """A ROS 1 bag with vision_msgs 1.x definitions (int64 id, geometry_msgs/Pose2D centre) reads too."""
    ts = get_typestore(Stores.ROS1_NOETIC)
    defs = {
        "vision_msgs/msg/ObjectHypothesisWithPose": "int64 id\nfloat64 score\ngeometry_msgs/PoseWithCovariance pose\n",
        "vision_msgs/msg/BoundingBox2D": "geometry_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
        "vision_msgs/msg/Detection2D": (
            "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\nvision_msgs/BoundingBox2D bbox\n"
            "sensor_msgs/Image source_img\n"
        ),
        "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
    }
    types = {}
    for name, text in defs.items():
        types.update(get_types_from_msg(text, name))
    ts.register(types)
    ty = ts.types
    hdr = rc.header(ts, 7 * MS, "cam")
    pose = ty["geometry_msgs/msg/PoseWithCovariance"](
        pose=ty["geometry_msgs/msg/Pose"](position=ty["geometry_msgs/msg/Point"](x=0.0, y=0.0, z=0.0),
                                          orientation=ty["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0)),
        covariance=np.zeros(36),
    )
    hyps = [ty["vision_msgs/msg/ObjectHypothesisWithPose"](id=i, score=s, pose=pose) for i, s in ((3, 0.4), (56, 0.8))]
    img = _image_msg(ts, 0, "rgb8", 0, 0, 0, np.zeros(0, np.uint8))
    det = ty["vision_msgs/msg/Detection2D"](
        header=hdr, results=hyps, source_img=img,
        bbox=ty["vision_msgs/msg/BoundingBox2D"](center=ty["geometry_msgs/msg/Pose2D"](x=5.0, y=6.0, theta=0.0), size_x=2.0, size_y=3.0),
    )
    msg = ty["vision_msgs/msg/Detection2DArray"](header=hdr, detections=[det])
    path = tmp_path / "v1.bag"
    with Writer1(path) as w:
        conn = w.add_connection(T.detections, "vision_msgs/msg/Detection2DArray", typestore=ts)
        w.write(conn, 7 * MS, ts.serialize_ros1(msg, "vision_msgs/msg/Detection2DArray"))
    (got,) = list(open_source(path, T).records())
    assert got.detections == (Detection("56", 0.8, 5.0, 6.0, 2.0, 3.0),)


def test_missing_truncated_and_required(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"nothere\.bag.*no such file"):
        open_source(tmp_path / "nothere.bag", T)
    recs = sample_records()
    for fmt, name, storage in (("mcap", "m", "m/m.mcap"), ("sqlite3", "s", "s/s.db3"), ("ros1", "r.bag", "r.bag")):
        write_bag(tmp_path / name, fmt, recs)
        f = tmp_path / storage
        data = f.read_bytes()
        f.write_bytes(data[: len(data) // 2])
        with pytest.raises(InputError, match=str(tmp_path / name)):
            list(open_source(tmp_path / name, T).records())
    path = write_bag(tmp_path / "ok", "mcap", [r for r in recs if not isinstance(r, Odometry)])
    src = open_source(path, T)
    require_topics(src, [T.scan, T.tf])
    with pytest.raises(InputError) as err:
        require_topics(src, [T.scan, T.odom])
    msg = str(err.value)
    assert msg.startswith(f"{path}: required topic /odom (nav_msgs/msg/Odometry) is absent; topics present: ")
    assert "/scan (sensor_msgs/msg/LaserScan)" in msg


@pytest.mark.parametrize(("fmt", "name"), FMTS)
def test_compressed_bags(tmp_path: Path, fmt: str, name: str) -> None:
    recs = sample_records()
    path = tmp_path / name
    with BagWriter(path, fmt, T, compress=True) as w:
        for r in recs:
            w.write(r)
    got = list(open_source(path, T).records())
    assert len(got) == len(recs)
    for a, b in zip(recs, got):
        assert_same(a, b)
