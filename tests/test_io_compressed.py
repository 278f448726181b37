"""Bags recorded through image_transport: compressed colour (jpeg, png) and compressedDepth (png) images,
decoded on the contract's colour and depth topics, or on their `/compressed`, `/compressedDepth` siblings."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from graphmap.cli import main
from graphmap.config import load_config
from graphmap.io.bag_writer import BagWriter
from graphmap.io.ros_convert import COMPRESSED_DEPTH_HEADER, COMPRESSED_IMAGE, header
from graphmap.io.rvl import encode_rvl
from graphmap.io.source import open_source
from graphmap.records import Depth, Image

from test_semantic_classes import _objects

T = load_config().topics
MS = 1_000_000
QUANT = 100.0, 10.0  # compressed_depth_image_transport's depth_quantization and depth_max [m] (its defaults)


def compressed_colour(ts, image: Image, codec: str = ".jpg"):
    """image_transport's `compressed` message of an RGB image (stored bgr8, as its encoder does)."""
    ok, buf = cv2.imencode(codec, np.ascontiguousarray(image.rgb[:, :, ::-1]))
    assert ok
    fmt = f"rgb8; {'jpeg' if codec == '.jpg' else 'png'} compressed bgr8"
    return ts.types[COMPRESSED_IMAGE](header=header(ts, image.stamp_ns, image.frame_id), format=fmt,
                                      data=np.frombuffer(buf.tobytes(), np.uint8))


def compressed_depth(ts, depth: Depth, encoding: str = "16UC1"):
    """compressed_depth_image_transport's message: 12-byte header, then a 16-bit png of millimetres (16UC1)
    or of quantised inverse depth, A / depth + B (32FC1)."""
    d = np.asarray(depth.depth_m, np.float64)
    if encoding == "16UC1":
        png, params = np.round(d * 1000.0).astype(np.uint16), (0.0, 0.0)
    else:
        a = QUANT[0] * (QUANT[0] + 1.0)
        b = 1.0 - a / QUANT[1]
        with np.errstate(divide="ignore"):
            png = np.where(d > 0, np.round(a / np.where(d > 0, d, 1.0) + b), 0).astype(np.uint16)
        params = (a, b)
    ok, buf = cv2.imencode(".png", png)
    assert ok
    data = COMPRESSED_DEPTH_HEADER.pack(0, *params) + buf.tobytes()
    return ts.types[COMPRESSED_IMAGE](header=header(ts, depth.stamp_ns, depth.frame_id),
                                      format=f"{encoding}; compressedDepth png",
                                      data=np.frombuffer(data, np.uint8))


def rvl_depth(ts, depth: Depth):
    """compressed_depth_image_transport's rvl message of a depth image (16UC1 millimetres)."""
    mm = np.round(np.asarray(depth.depth_m, np.float64) * 1000.0).astype(np.uint16)
    rows, cols = mm.shape
    size = np.array([cols, rows], "<i4").tobytes()
    data = COMPRESSED_DEPTH_HEADER.pack(0, 0.0, 0.0) + size + encode_rvl(mm)
    return ts.types[COMPRESSED_IMAGE](header=header(ts, depth.stamp_ns, depth.frame_id),
                                      format="16UC1; compressedDepth rvl", data=np.frombuffer(data, np.uint8))


def test_rvl_decodes_what_its_encoder_writes():
    """A hand-made stream (pixels 0, 0, 5: runs of 2 zeros and 1 nonzero, zigzag(5) = 10 in two nibbles, one
    padded word), which the encoder writes too; then images with holes, long runs and steps both ways."""
    from graphmap.io.rvl import decode_rvl

    hand = np.frombuffer(np.array([0x21A10000], "<u4").tobytes(), np.uint8)
    assert decode_rvl(hand, 3).tolist() == [0, 0, 5]
    assert encode_rvl(np.array([0, 0, 5], np.uint16)) == hand.tobytes()
    rng = np.random.default_rng(2)
    for shape in ((1, 1), (7, 9), (30, 40)):
        mm = rng.integers(1, 65535, shape).astype(np.uint16)
        mm[rng.random(shape) < 0.3] = 0
        mm.reshape(-1)[: mm.size // 3] = 0  # a long run of holes
        stream = np.frombuffer(encode_rvl(mm), np.uint8)
        np.testing.assert_array_equal(decode_rvl(stream, mm.size).reshape(shape), mm)


def write_compressed(src: Path, out: Path, colour_topic: str, depth_topic: str, codec: str = ".jpg",
                     encoding: str = "16UC1", fmt: str = "mcap") -> Path:
    """A copy of the bag `src` whose colour and depth images are image_transport's compressed messages on
    the given topics."""
    with BagWriter(out, fmt, T) as w:
        for rec in open_source(src, T).records():
            if isinstance(rec, Image):
                msg = compressed_colour(w.ts, rec, codec)
                w.write_message(colour_topic, COMPRESSED_IMAGE, rec.stamp_ns, msg)
            elif isinstance(rec, Depth):
                msg = compressed_depth(w.ts, rec, encoding)
                w.write_message(depth_topic, COMPRESSED_IMAGE, rec.stamp_ns, msg)
            else:
                w.write(rec)
    return out


def _frames(stamp: int = 1000 * MS) -> tuple[Image, Depth]:
    rng = np.random.default_rng(5)
    v, u = np.mgrid[0:24, 0:32]
    rgb = np.stack([u * 8, v * 10, np.full_like(u, 200)], axis=-1).astype(np.uint8)  # smooth, channels apart
    depth = np.round(rng.uniform(0.3, 8.0, (24, 32)) * 1000.0).astype(np.float32) / np.float32(1000.0)
    depth[:2, :5] = 0.0  # no return
    return (Image(T.color_image, stamp, "camera_color_optical_frame", rgb),
            Depth(T.depth_image, stamp, "camera_color_optical_frame", depth))


@pytest.mark.parametrize("fmt, name", [("mcap", "b"), ("ros1", "b.bag")])
def test_compressed_images_decode_on_the_contract_topics(tmp_path: Path, fmt: str, name: str):
    """png colour, and 16UC1 depth in png or rvl, exactly; 32FC1 depth within its quantisation; jpeg colour
    within its loss."""
    image, depth = _frames()
    later_image, later_depth = _frames(1100 * MS)
    with BagWriter(tmp_path / name, fmt, T) as w:
        for topic, rec, msg in ((T.color_image, image, compressed_colour(w.ts, image, ".png")),
                                (T.depth_image, depth, compressed_depth(w.ts, depth)),
                                (T.color_image, later_image, compressed_colour(w.ts, later_image)),
                                (T.depth_image, later_depth, compressed_depth(w.ts, later_depth, "32FC1"))):
            w.write_message(topic, COMPRESSED_IMAGE, rec.stamp_ns, msg)
        rvl_frame = _frames(1200 * MS)[1]
        w.write_message(T.depth_image, COMPRESSED_IMAGE, rvl_frame.stamp_ns, rvl_depth(w.ts, rvl_frame))
    src = open_source(tmp_path / name, T)
    got = list(src.records())
    assert src.skips.total() == 0 and [type(r) for r in got] == [Image, Depth, Image, Depth, Depth]
    np.testing.assert_array_equal(got[4].depth_m, depth.depth_m)  # rvl: lossless
    np.testing.assert_array_equal(got[0].rgb, image.rgb)
    np.testing.assert_array_equal(got[1].depth_m, depth.depth_m)
    assert got[1].depth_m.dtype == np.float32 and got[1].frame_id == depth.frame_id
    assert np.mean(np.abs(got[2].rgb.astype(int) - later_image.rgb)) < 4  # jpeg: lossy, channels not swapped
    assert np.mean(np.abs(got[2].rgb[:, :, ::-1].astype(int) - later_image.rgb)) > 40
    z, true = got[3].depth_m, later_depth.depth_m
    assert (z[true == 0] == 0).all() and (z[true > 0] > 0).all()
    step = 8.0 ** 2 / (QUANT[0] * (QUANT[0] + 1))  # inverse-depth steps: dz = z^2 / A, 6 mm at 8 m
    np.testing.assert_allclose(z[true > 0], true[true > 0], atol=0.5 * step + 1e-6)
    details = {s.topic: s.detail for s in src.summary()}
    assert details[T.depth_image] == "compressed, 16UC1; compressedDepth png"


def test_bad_compressed_images_are_skipped_and_counted(tmp_path: Path):
    image, depth = _frames()
    with BagWriter(tmp_path / "b", "mcap", T) as w:
        bad = compressed_colour(w.ts, image)
        bad.data = bad.data[:40]  # truncated jpeg
        w.write_message(T.color_image, COMPRESSED_IMAGE, image.stamp_ns, bad)
        rvl = rvl_depth(w.ts, depth)
        rvl.data = rvl.data[:40]  # truncated
        w.write_message(T.depth_image, COMPRESSED_IMAGE, depth.stamp_ns, rvl)
        plain = compressed_colour(w.ts, image, ".png")  # a colour png on the depth topic
        w.write_message(T.depth_image, COMPRESSED_IMAGE, depth.stamp_ns + 1, plain)
    src = open_source(tmp_path / "b", T)
    assert list(src.records()) == []
    skips = src.skips.as_dict()
    assert list(skips[T.color_image]) == ["cannot decode the compressed image (rgb8; jpeg compressed bgr8)"]
    assert set(skips[T.depth_image]) == {
        "compressedDepth rvl: runs beyond the image or the data",
        "compressed depth format 'rgb8; png compressed bgr8': expected image_transport's compressedDepth"}


def test_a_bag_recorded_through_image_transport_maps_the_same_objects(sim_dir: Path, sim_run: Path,
                                                                      tmp_path: Path, capsys):
    """The shared sim's bag with its colour as jpeg on `.../image_raw/compressed` and its depth as
    compressedDepth png on `.../image_raw/compressedDepth` (the contract topics absent): the run reads them
    there and maps the raw bag's objects bit for bit (16UC1 png is lossless)."""
    colour, depth = T.color_image + "/compressed", T.depth_image + "/compressedDepth"
    bag = write_compressed(sim_dir / "sample.mcap", tmp_path / "compressed", colour, depth)
    capsys.readouterr()
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    printed = capsys.readouterr().out
    assert f"input: {T.depth_image} read from {depth}" in printed
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["topics_substituted"] == {T.color_image: colour, T.depth_image: depth}
    assert report["topics"][depth]["read"] == report["topics"][depth]["in_source"] > 200
    assert report["records_skipped"] == 1  # the camera frame before the first keyframe, as the raw bag's
    assert _objects(tmp_path / "run") == _objects(sim_run) and len(_objects(sim_run)) >= 5


def test_contract_topics_a_bag_lacks_are_read_from_their_transport_or_namespace():
    """Only where one topic of an accepted type fits: an image_transport sibling first, then the same name
    (or its sibling) under a namespace; two cameras' camera_info under two namespaces fit neither."""
    from graphmap.io.bag import resolve_topics

    present = {"/robot/scan": "sensor_msgs/msg/LaserScan", "/robot/odom": "nav_msgs/msg/Odometry",
               "/tf": "tf2_msgs/msg/TFMessage", "/tf_static": "tf2_msgs/msg/TFMessage",
               "/camera/camera/color/image_raw/compressed": COMPRESSED_IMAGE,
               "/camera/aligned_depth_to_color/image_raw/compressedDepth": COMPRESSED_IMAGE,
               "/camera/aligned_depth_to_color/image_raw/theora": "theora_image_transport/msg/Packet",
               "/front/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
               "/rear/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
               "/my/detections": "std_msgs/msg/String"}  # not a Detection2DArray
    topics, used = resolve_topics(T, present)
    assert used == {T.scan: "/robot/scan", T.odom: "/robot/odom",
                    T.color_image: "/camera/camera/color/image_raw/compressed",
                    T.depth_image: "/camera/aligned_depth_to_color/image_raw/compressedDepth"}
    assert topics.scan == "/robot/scan"
    assert (topics.camera_info, topics.detections) == (T.camera_info, T.detections)  # none or several fit
    assert resolve_topics(T, {T.scan: "sensor_msgs/msg/LaserScan", "/a/scan": "sensor_msgs/msg/LaserScan"}) \
        == (T, {})  # the configured topic is there: nothing is looked for
    # the scan, the odometry and the detections by their type alone: a T265's and darknet_ros's own names
    odd = {"/front_laser": "sensor_msgs/msg/LaserScan", "/camera/odom/sample": "nav_msgs/msg/Odometry",
           "/darknet_ros/bounding_boxes": "darknet_ros_msgs/msg/BoundingBoxes",
           "/camera/color/info": "sensor_msgs/msg/CameraInfo"}
    assert resolve_topics(T, odd)[1] == {T.scan: "/front_laser", T.odom: "/camera/odom/sample",
                                         T.detections: "/darknet_ros/bounding_boxes"}  # camera_info: no
    two = {"/camera/odom/sample": "nav_msgs/msg/Odometry", "/odometry/filtered": "nav_msgs/msg/Odometry"}
    assert resolve_topics(T, two) == (T, {})


def test_a_bag_under_a_namespace_is_read(tmp_path: Path):
    """Every record of a bag whose topics live under `/robot`, read as the contract's."""
    image, depth = _frames()
    with BagWriter(tmp_path / "b", "mcap", T) as w:
        w.write_message("/robot" + T.color_image, COMPRESSED_IMAGE, image.stamp_ns,
                        compressed_colour(w.ts, image, ".png"))
        w.write_message("/robot" + T.depth_image + "/compressedDepth", COMPRESSED_IMAGE, depth.stamp_ns,
                        compressed_depth(w.ts, depth))
    src = open_source(tmp_path / "b", T)
    got = list(src.records())
    assert src.substituted_topics == {T.color_image: "/robot" + T.color_image,
                                      T.depth_image: "/robot" + T.depth_image + "/compressedDepth"}
    assert [type(r) for r in got] == [Image, Depth] and src.skips.total() == 0
    np.testing.assert_array_equal(got[1].depth_m, depth.depth_m)

