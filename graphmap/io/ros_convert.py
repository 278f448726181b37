"""ROS message <-> record conversion, for ROS 2 and ROS 1 messages alike.

Messages are read by field name (AnyReader builds its own classes from a bag's definitions, so
`isinstance` is meaningless). A message that cannot become a record raises `ConvertError`, whose text
is the skip reason a source counts. Writing takes a typestore (ROS 2 or ROS 1, see `ros_types`).
"""

from __future__ import annotations

import struct
from typing import Any

import cv2
import numpy as np

from graphmap.geometry import quat_from_rpy, roll_pitch_from_quat, yaw_from_quat
from graphmap.io.rvl import RvlError, decode_rvl
from graphmap.records import (
    CameraInfo,
    Depth,
    Detection,
    Detections,
    Image,
    Odometry,
    Record,
    Scan,
    Transform,
    frame_name,
)

NS = 1_000_000_000
POSE_XY_YAW = (0, 1, 5)  # (x, y, yaw) rows/cols of a 6x6 ROS pose covariance

MSGTYPES: dict[type, str] = {
    Scan: "sensor_msgs/msg/LaserScan",
    Odometry: "nav_msgs/msg/Odometry",
    Image: "sensor_msgs/msg/Image",
    Depth: "sensor_msgs/msg/Image",
    CameraInfo: "sensor_msgs/msg/CameraInfo",
    Detections: "vision_msgs/msg/Detection2DArray",
    Transform: "tf2_msgs/msg/TFMessage",
}
"""Message type each record kind is written as."""


class ConvertError(ValueError):
    """A message that cannot be converted; the text is the skip reason."""


# ---------------------------------------------------------------- message -> record


def stamp_ns(header: Any) -> int:
    """Header stamp as int nanoseconds (ROS 1 and ROS 2 Time both have sec/nanosec in rosbags)."""
    return int(header.stamp.sec) * NS + int(header.stamp.nanosec)


def _field(msg: Any, *names: str) -> Any:
    for name in names:
        if hasattr(msg, name):
            return getattr(msg, name)
    raise ConvertError(f"message has no field {'/'.join(names)}")


def scan_from_msg(msg: Any, topic: str) -> Scan:
    """sensor_msgs/LaserScan -> Scan (ranges as float32, NaN/inf kept)."""
    return Scan(
        topic=topic,
        stamp_ns=stamp_ns(msg.header),
        frame_id=frame_name(msg.header.frame_id),
        angle_min=float(msg.angle_min),
        angle_increment=float(msg.angle_increment),
        range_min=float(msg.range_min),
        range_max=float(msg.range_max),
        ranges=np.array(msg.ranges, dtype=np.float32),
        time_increment=float(msg.time_increment) if np.isfinite(msg.time_increment) else 0.0,
    )


def covariance_xy_yaw(cov36: Any) -> np.ndarray | None:
    """3x3 (x, y, yaw) block of a row-major 6x6 pose covariance; None when it is all zero."""
    cov = np.asarray(cov36, dtype=float)
    if cov.size != 36:
        raise ConvertError(f"pose covariance has {cov.size} values, expected 36")
    if not np.any(cov):
        return None
    return cov.reshape(6, 6)[np.ix_(POSE_XY_YAW, POSE_XY_YAW)].copy()


def odometry_from_msg(msg: Any, topic: str) -> Odometry:
    """nav_msgs/Odometry -> planar Odometry (x, y, yaw and the (x, y, yaw) covariance block)."""
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    quat = np.array([q.x, q.y, q.z, q.w], dtype=float)
    roll, pitch = roll_pitch_from_quat(quat)
    return Odometry(
        topic=topic,
        stamp_ns=stamp_ns(msg.header),
        frame_id=frame_name(msg.header.frame_id),
        child_frame_id=frame_name(msg.child_frame_id),
        x=float(p.x),
        y=float(p.y),
        yaw=yaw_from_quat(quat),
        covariance=covariance_xy_yaw(msg.pose.covariance),
        roll=roll,
        pitch=pitch,
    )


def transforms_from_msg(msg: Any, topic: str, static: bool) -> list[Transform]:
    """tf2_msgs/TFMessage -> one Transform per entry."""
    out = []
    for ts in msg.transforms:
        t, r = ts.transform.translation, ts.transform.rotation
        out.append(
            Transform(
                topic=topic,
                stamp_ns=stamp_ns(ts.header),
                parent=frame_name(ts.header.frame_id),
                child=frame_name(ts.child_frame_id),
                translation=np.array([t.x, t.y, t.z], dtype=float),
                rotation=np.array([r.x, r.y, r.z, r.w], dtype=float),
                static=static,
            )
        )
    return out


def _pixels(msg: Any, dtype: np.dtype, channels: int) -> np.ndarray:
    """(H, W[, C]) view of an Image's data honouring `step` padding; ConvertError on short data."""
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    data = np.asarray(msg.data, dtype=np.uint8).reshape(-1)
    row = w * channels * dtype.itemsize
    if step < row:
        raise ConvertError(f"image step {step} is less than width*bytes per pixel {row}")
    if data.size < h * step:
        raise ConvertError(f"image data has {data.size} bytes, expected height*step = {h * step}")
    rows = data[: h * step].reshape(h, step)[:, :row]
    arr = np.ascontiguousarray(rows).view(dtype)
    return arr.reshape(h, w, channels) if channels > 1 else arr.reshape(h, w)


# colour encodings other than rgb8 (sensor_msgs/image_encodings) -> (channels, OpenCV conversion to RGB);
# Bayer and YUV codes as cv_bridge maps them (OpenCV names a Bayer pattern by its second row)
_TO_RGB: dict[str, tuple[int, int]] = {
    "bgr8": (3, cv2.COLOR_BGR2RGB), "rgba8": (4, cv2.COLOR_RGBA2RGB), "bgra8": (4, cv2.COLOR_BGRA2RGB),
    "mono8": (1, cv2.COLOR_GRAY2RGB), "8uc1": (1, cv2.COLOR_GRAY2RGB),
    "bayer_rggb8": (1, cv2.COLOR_BayerBG2RGB), "bayer_bggr8": (1, cv2.COLOR_BayerRG2RGB),
    "bayer_gbrg8": (1, cv2.COLOR_BayerGR2RGB), "bayer_grbg8": (1, cv2.COLOR_BayerGB2RGB),
    "yuv422": (2, cv2.COLOR_YUV2RGB_UYVY), "uyvy": (2, cv2.COLOR_YUV2RGB_UYVY),
    "yuv422_yuy2": (2, cv2.COLOR_YUV2RGB_YUYV), "yuyv": (2, cv2.COLOR_YUV2RGB_YUYV),
}


def image_from_msg(msg: Any, topic: str) -> Image:
    """sensor_msgs/Image -> Image (RGB uint8): rgb8, bgr8, rgba8, bgra8, mono8 (grey in all three), the
    four 8-bit Bayer patterns (demosaiced) and YUV 4:2:2 (yuv422 = UYVY, yuv422_yuy2 = YUYV)."""
    enc = str(msg.encoding).lower()
    if enc == "rgb8":
        rgb = _pixels(msg, np.dtype(np.uint8), 3).copy()
    elif enc in _TO_RGB:
        channels, code = _TO_RGB[enc]
        rgb = cv2.cvtColor(_pixels(msg, np.dtype(np.uint8), channels), code)
    else:
        raise ConvertError(f"unsupported encoding {msg.encoding}")
    return Image(topic=topic, stamp_ns=stamp_ns(msg.header), frame_id=frame_name(msg.header.frame_id),
                 rgb=rgb)


COMPRESSED_IMAGE = "sensor_msgs/msg/CompressedImage"  # image_transport's `compressed` and `compressedDepth`
COMPRESSED_DEPTH_HEADER = struct.Struct("<iff")  # compressed_depth_image_transport: format, depthQuantA, B


def _decode(data: Any, what: str) -> np.ndarray:
    """An encoded image (jpeg, png, ...) through OpenCV, as stored (channels in the file's order)."""
    buf = np.frombuffer(bytes(data), np.uint8) if not isinstance(data, np.ndarray) else data.astype(np.uint8)
    img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED) if buf.size else None
    if img is None:
        raise ConvertError(f"cannot decode the {what}")
    return img


def compressed_image_from_msg(msg: Any, topic: str) -> Image:
    """sensor_msgs/CompressedImage (image_transport's `compressed`: jpeg or png, e.g. format "rgb8; jpeg
    compressed bgr8") -> Image (RGB uint8). The stored channel order is bgr8 unless the format says rgb8."""
    fmt = str(msg.format).lower()
    if "compresseddepth" in fmt:
        raise ConvertError(f"a compressedDepth image ({msg.format}) on the colour topic")
    img = _decode(msg.data, f"compressed image ({msg.format or 'no format'})")
    if img.dtype != np.uint8:
        raise ConvertError(f"compressed image of {img.dtype} pixels (expected 8-bit colour)")
    if img.ndim == 2:
        img = np.repeat(img[:, :, None], 3, axis=2)
    elif img.shape[2] == 4:
        img = img[:, :, :3]
    stored_rgb = fmt.split("compressed")[-1].strip().startswith("rgb")
    rgb = np.ascontiguousarray(img if stored_rgb else img[:, :, ::-1])
    return Image(topic=topic, stamp_ns=stamp_ns(msg.header), frame_id=frame_name(msg.header.frame_id),
                 rgb=rgb)


def compressed_depth_from_msg(msg: Any, topic: str) -> Depth:
    """sensor_msgs/CompressedImage of compressed_depth_image_transport ("16UC1; compressedDepth png": a
    12-byte header, then a 16-bit png of millimetres; "32FC1; ...": of quantised inverse depth, depth =
    A / (v - B) with A, B from the header, v = 0 no return; "... rvl": the image's size and an RVL stream
    instead of the png) -> Depth in metres."""
    fmt = str(msg.format).lower()
    if "compresseddepth" not in fmt:
        raise ConvertError(f"compressed depth format {msg.format!r}: expected image_transport's "
                           "compressedDepth")
    data = np.asarray(msg.data, np.uint8)
    if data.size <= COMPRESSED_DEPTH_HEADER.size:
        raise ConvertError(f"compressedDepth message of {data.size} bytes: no image after its header")
    _, quant_a, quant_b = COMPRESSED_DEPTH_HEADER.unpack(data[:COMPRESSED_DEPTH_HEADER.size].tobytes())
    body = data[COMPRESSED_DEPTH_HEADER.size:]
    if fmt.endswith("rvl"):  # the image's columns and rows (int32), then the RVL stream
        if body.size < 8:
            raise ConvertError(f"compressedDepth rvl message of {data.size} bytes: no image size")
        cols, rows = (int(v) for v in np.frombuffer(body[:8].tobytes(), "<i4"))
        if not (0 < cols <= 1 << 14 and 0 < rows <= 1 << 14):
            raise ConvertError(f"compressedDepth rvl image of {cols}x{rows} pixels")
        try:
            img = decode_rvl(body[8:], cols * rows).reshape(rows, cols)
        except RvlError as exc:
            raise ConvertError(f"compressedDepth rvl: {exc}") from None
    else:
        img = _decode(body, f"compressedDepth png ({msg.format})")
    if img.dtype != np.uint16 or img.ndim != 2:
        channels = 1 if img.ndim == 2 else img.shape[2]
        raise ConvertError(f"compressedDepth png of {img.dtype} pixels, {channels} channels (expected "
                           "16-bit, one channel)")
    if fmt.startswith("16uc1") or fmt.startswith("mono16"):
        depth = img.astype(np.float32) / np.float32(1000.0)
    elif fmt.startswith("32fc1"):
        v = img.astype(np.float32)
        with np.errstate(divide="ignore", invalid="ignore"):
            depth = np.where(v > 0, np.float32(quant_a) / (v - np.float32(quant_b)), 0.0).astype(np.float32)
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    else:
        raise ConvertError(f"compressedDepth of {msg.format.split(';')[0]!r} (expected 16UC1 or 32FC1)")
    return Depth(topic=topic, stamp_ns=stamp_ns(msg.header), frame_id=frame_name(msg.header.frame_id),
                 depth_m=depth)


def depth_from_msg(msg: Any, topic: str) -> Depth:
    """sensor_msgs/Image 16UC1 (mm) or 32FC1 (m) -> Depth in metres (0 = no return)."""
    enc = str(msg.encoding).upper()
    order = ">" if msg.is_bigendian else "<"
    if enc in ("16UC1", "MONO16"):
        depth = _pixels(msg, np.dtype(order + "u2"), 1).astype(np.float32) / np.float32(1000.0)
    elif enc == "32FC1":
        depth = _pixels(msg, np.dtype(order + "f4"), 1).astype(np.float32)
        depth[~np.isfinite(depth) | (depth < 0)] = 0.0
    else:
        raise ConvertError(f"unsupported encoding {msg.encoding}")
    return Depth(topic=topic, stamp_ns=stamp_ns(msg.header), frame_id=frame_name(msg.header.frame_id),
                 depth_m=depth)


def camera_info_from_msg(msg: Any, topic: str) -> CameraInfo:
    """sensor_msgs/CameraInfo -> CameraInfo (ROS 1 `K`/`D` or ROS 2 `k`/`d`)."""
    k = np.asarray(_field(msg, "k", "K"), dtype=float)
    if k.size != 9:
        raise ConvertError(f"camera matrix has {k.size} values, expected 9")
    if not np.all(np.isfinite(k)) or k[0] <= 0 or k[4] <= 0:
        raise ConvertError("uncalibrated camera matrix (fx and fy must be positive)")
    d = np.array(_field(msg, "d", "D"), dtype=float)
    if not np.all(np.isfinite(d)):
        raise ConvertError("non-finite distortion coefficients")
    if int(msg.width) <= 0 or int(msg.height) <= 0:
        raise ConvertError(f"image size {msg.width}x{msg.height}")
    return CameraInfo(
        topic=topic,
        stamp_ns=stamp_ns(msg.header),
        frame_id=frame_name(msg.header.frame_id),
        width=int(msg.width),
        height=int(msg.height),
        k=k.reshape(3, 3).copy(),
        d=d,
        distortion_model=str(msg.distortion_model),
    )


def _hypothesis(result: Any) -> tuple[str, float]:
    """(class, score) of one ObjectHypothesisWithPose: 4.x `hypothesis.class_id` or 1.x/2.x `id`."""
    hyp = getattr(result, "hypothesis", result)
    cls = getattr(hyp, "class_id", None)
    if cls is None:
        cls = getattr(hyp, "id", None)
    if cls is None:
        raise ConvertError("detection hypothesis has no class_id")
    return str(cls), float(hyp.score)


def detections_from_msg(msg: Any, topic: str) -> Detections:
    """vision_msgs/Detection2DArray -> Detections (best-scoring hypothesis per detection).

    Detections without hypotheses are dropped. The box centre is `center.position.x/y` (4.x) or
    `center.x/y` (geometry_msgs/Pose2D of vision_msgs 1.x-3.x).
    """
    out = []
    for det in msg.detections:
        if not len(det.results):
            continue
        cls, score = max((_hypothesis(r) for r in det.results), key=lambda cs: cs[1])
        center = det.bbox.center
        pos = getattr(center, "position", center)
        size_x, size_y = float(det.bbox.size_x), float(det.bbox.size_y)
        out.append(Detection(cls, score, float(pos.x), float(pos.y), size_x, size_y))
    hdr = msg.header
    return Detections(topic=topic, stamp_ns=stamp_ns(hdr), frame_id=frame_name(hdr.frame_id),
                      detections=tuple(out))


DARKNET_BOXES = "darknet_ros_msgs/msg/BoundingBoxes"


def darknet_boxes_from_msg(msg: Any, topic: str) -> Detections:
    """darknet_ros_msgs/BoundingBoxes -> Detections: each box's pixel edges (xmin, ymin, xmax, ymax), `Class`
    and `probability`; stamped with `image_header` (the image the boxes are of: darknet_ros stamps `header`
    when it publishes), `header` where that is unset."""
    image = msg.image_header
    hdr = image if stamp_ns(image) > 0 else msg.header
    out = []
    for box in msg.bounding_boxes:
        x0, y0, x1, y1 = (float(v) for v in (box.xmin, box.ymin, box.xmax, box.ymax))
        if x1 <= x0 or y1 <= y0:
            continue
        out.append(Detection(str(box.Class), float(box.probability), (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0,
                             y1 - y0))
    frame = frame_name(hdr.frame_id or msg.header.frame_id)
    return Detections(topic=topic, stamp_ns=stamp_ns(hdr), frame_id=frame, detections=tuple(out))


# ---------------------------------------------------------------- record -> message


def _t(ts: Any, name: str) -> Any:
    return ts.types[name]


def header(ts: Any, stamp: int, frame_id: str) -> Any:
    """std_msgs/Header for either store (ROS 1 adds seq = 0)."""
    sec, nsec = divmod(int(stamp), NS)
    time = _t(ts, "builtin_interfaces/msg/Time")(sec=sec, nanosec=nsec)
    cls = _t(ts, "std_msgs/msg/Header")
    if "seq" in cls.__dataclass_fields__:
        return cls(seq=0, stamp=time, frame_id=frame_id)
    return cls(stamp=time, frame_id=frame_id)


def _pose(ts: Any, xyz: Any, quat: Any) -> Any:
    point = _t(ts, "geometry_msgs/msg/Point")(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
    x, y, z, w = (float(v) for v in quat)
    q = _t(ts, "geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)
    return _t(ts, "geometry_msgs/msg/Pose")(position=point, orientation=q)


def _kw(ts: Any, msgtype: str, **fields: Any) -> Any:
    """Build a message, renaming lower-case ROS 2 field names to ROS 1 upper-case ones where needed."""
    cls = _t(ts, msgtype)
    names = cls.__dataclass_fields__
    return cls(**{(k if k in names else k.upper()): v for k, v in fields.items()})


def scan_to_msg(ts: Any, r: Scan) -> Any:
    return _t(ts, "sensor_msgs/msg/LaserScan")(
        header=header(ts, r.stamp_ns, r.frame_id),
        angle_min=float(r.angle_min),
        angle_max=float(r.angle_max),
        angle_increment=float(r.angle_increment),
        time_increment=float(r.time_increment),
        scan_time=0.0,
        range_min=float(r.range_min),
        range_max=float(r.range_max),
        ranges=np.asarray(r.ranges, dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )


def odometry_to_msg(ts: Any, r: Odometry) -> Any:
    cov = np.zeros((6, 6))
    if r.covariance is not None:
        cov[np.ix_(POSE_XY_YAW, POSE_XY_YAW)] = np.asarray(r.covariance, dtype=float).reshape(3, 3)
    pwc = _t(ts, "geometry_msgs/msg/PoseWithCovariance")(
        pose=_pose(ts, (r.x, r.y, 0.0), quat_from_rpy(r.roll, r.pitch, r.yaw)), covariance=cov.reshape(36)
    )
    v3 = _t(ts, "geometry_msgs/msg/Vector3")
    twist = _t(ts, "geometry_msgs/msg/Twist")(linear=v3(x=0.0, y=0.0, z=0.0), angular=v3(x=0.0, y=0.0, z=0.0))
    twc = _t(ts, "geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=np.zeros(36))
    return _t(ts, "nav_msgs/msg/Odometry")(
        header=header(ts, r.stamp_ns, r.frame_id), child_frame_id=r.child_frame_id, pose=pwc, twist=twc
    )


def image_to_msg(ts: Any, r: Image) -> Any:
    rgb = np.ascontiguousarray(r.rgb, dtype=np.uint8)
    h, w = rgb.shape[:2]
    return _t(ts, "sensor_msgs/msg/Image")(
        header=header(ts, r.stamp_ns, r.frame_id), height=h, width=w, encoding="rgb8",
        is_bigendian=0, step=w * 3, data=rgb.reshape(-1),
    )


def depth_to_msg(ts: Any, r: Depth, encoding: str = "32FC1") -> Any:
    """Depth -> Image as 32FC1 metres or 16UC1 millimetres (rounded, clipped to uint16)."""
    d = np.asarray(r.depth_m, dtype=np.float32)
    h, w = d.shape
    if encoding == "32FC1":
        data, step = np.ascontiguousarray(d, dtype="<f4").view(np.uint8).reshape(-1), w * 4
    elif encoding == "16UC1":
        mm = np.clip(np.rint(np.nan_to_num(d, nan=0.0, posinf=0.0, neginf=0.0) * 1000.0), 0, 65535)
        data, step = np.ascontiguousarray(mm, dtype="<u2").view(np.uint8).reshape(-1), w * 2
    else:
        raise ValueError(f"depth encoding {encoding!r}: expected 32FC1 or 16UC1")
    return _t(ts, "sensor_msgs/msg/Image")(
        header=header(ts, r.stamp_ns, r.frame_id), height=h, width=w, encoding=encoding,
        is_bigendian=0, step=step, data=data,
    )


def camera_info_to_msg(ts: Any, r: CameraInfo) -> Any:
    k = np.asarray(r.k, dtype=float).reshape(9)
    p = np.zeros((3, 4))
    p[:, :3] = k.reshape(3, 3)
    roi = _t(ts, "sensor_msgs/msg/RegionOfInterest")(
        x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
    )
    return _kw(
        ts, "sensor_msgs/msg/CameraInfo",
        header=header(ts, r.stamp_ns, r.frame_id), height=int(r.height), width=int(r.width),
        distortion_model=r.distortion_model, d=np.asarray(r.d, dtype=float).reshape(-1), k=k,
        r=np.eye(3).reshape(9), p=p.reshape(12), binning_x=0, binning_y=0, roi=roi,
    )


def detections_to_msg(ts: Any, r: Detections) -> Any:
    hdr = header(ts, r.stamp_ns, r.frame_id)
    cov = _t(ts, "geometry_msgs/msg/PoseWithCovariance")
    dets = []
    for d in r.detections:
        hyp = _t(ts, "vision_msgs/msg/ObjectHypothesis")(class_id=d.class_id, score=float(d.score))
        result = _t(ts, "vision_msgs/msg/ObjectHypothesisWithPose")(
            hypothesis=hyp, pose=cov(pose=_pose(ts, (0, 0, 0), (0, 0, 0, 1)), covariance=np.zeros(36))
        )
        center = _t(ts, "vision_msgs/msg/Pose2D")(
            position=_t(ts, "vision_msgs/msg/Point2D")(x=float(d.cx), y=float(d.cy)), theta=0.0
        )
        bbox = _t(ts, "vision_msgs/msg/BoundingBox2D")(center=center, size_x=float(d.w), size_y=float(d.h))
        dets.append(_t(ts, "vision_msgs/msg/Detection2D")(header=hdr, results=[result], bbox=bbox, id=""))
    return _t(ts, "vision_msgs/msg/Detection2DArray")(header=hdr, detections=dets)


def tf_to_msg(ts: Any, transforms: list[Transform]) -> Any:
    """Several Transforms -> one tf2_msgs/TFMessage."""
    v3, q4 = _t(ts, "geometry_msgs/msg/Vector3"), _t(ts, "geometry_msgs/msg/Quaternion")
    out = []
    for r in transforms:
        t, q = np.asarray(r.translation, dtype=float), np.asarray(r.rotation, dtype=float)
        tf = _t(ts, "geometry_msgs/msg/Transform")(
            translation=v3(x=t[0], y=t[1], z=t[2]), rotation=q4(x=q[0], y=q[1], z=q[2], w=q[3])
        )
        out.append(
            _t(ts, "geometry_msgs/msg/TransformStamped")(
                header=header(ts, r.stamp_ns, r.parent), child_frame_id=r.child, transform=tf
            )
        )
    return _t(ts, "tf2_msgs/msg/TFMessage")(transforms=out)


def record_to_msg(ts: Any, record: Record, depth_encoding: str = "32FC1") -> tuple[str, Any]:
    """Any record -> (msgtype, message) built from typestore `ts`."""
    match record:
        case Scan():
            return MSGTYPES[Scan], scan_to_msg(ts, record)
        case Odometry():
            return MSGTYPES[Odometry], odometry_to_msg(ts, record)
        case Image():
            return MSGTYPES[Image], image_to_msg(ts, record)
        case Depth():
            return MSGTYPES[Depth], depth_to_msg(ts, record, depth_encoding)
        case CameraInfo():
            return MSGTYPES[CameraInfo], camera_info_to_msg(ts, record)
        case Detections():
            return MSGTYPES[Detections], detections_to_msg(ts, record)
        case Transform():
            return MSGTYPES[Transform], tf_to_msg(ts, [record])
    raise TypeError(f"not a record: {type(record).__name__}")
