"""`BagSource`: records from a ROS 1 `.bag`, a ROS 2 bag directory, or a bare `.mcap` / `.db3` file.

Only the contract topics (configured names) are converted. Records leave a reorder heap in header-stamp
order once the bag's log time (less the clock offset, below) has moved the reorder window past their stamp;
a record older than the last one emitted is skipped as "out-of-order stamp" (a late static transform is
re-stamped to the last emitted stamp instead, since it holds at any time). The window is `reorder_window_s`,
or longer where a topic is logged later behind its stamps (a detector's boxes, stamped with their image,
published when inference ends; a computer whose clock runs behind): its lag over the bag's first messages
(`log_lags`), up to `max_reorder_window_s`. Lags are counted from the least lagging topic's
(`clock_offset_ns`: a bag logged by the wall clock of messages stamped in simulated time has them all hours
or years behind). Bad messages are counted skips; an unreadable or truncated bag is one InputError naming
the file.
"""

from __future__ import annotations

import dataclasses
import heapq
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
from rosbags.highlevel import AnyReader

from graphmap.config import Topics
from graphmap.errors import InputError
from graphmap.io import ros_convert as rc
from graphmap.io.ros_types import ros1_typestore, ros2_typestore
from graphmap.io.source import SkipCounter, TopicSummary, scan_detail
from graphmap.records import Record, Transform

Converter = Callable[[Any, str], list[Record]]

_CONVERTERS: dict[str, Converter] = {
    "scan": lambda m, t: [rc.scan_from_msg(m, t)],
    "odom": lambda m, t: [rc.odometry_from_msg(m, t)],
    "tf": lambda m, t: list(rc.transforms_from_msg(m, t, static=False)),
    "tf_static": lambda m, t: list(rc.transforms_from_msg(m, t, static=True)),
    "image": lambda m, t: [rc.image_from_msg(m, t)],
    "camera_info": lambda m, t: [rc.camera_info_from_msg(m, t)],
    "depth": lambda m, t: [rc.depth_from_msg(m, t)],
    "detections": lambda m, t: [rc.detections_from_msg(m, t)],
}


FIELD_TYPES: dict[str, tuple[str, str]] = {  # contract topic (Topics field) -> (message type, converter kind)
    "scan": ("sensor_msgs/msg/LaserScan", "scan"),
    "odom": ("nav_msgs/msg/Odometry", "odom"),
    "tf": ("tf2_msgs/msg/TFMessage", "tf"),
    "tf_static": ("tf2_msgs/msg/TFMessage", "tf_static"),
    "color_image": ("sensor_msgs/msg/Image", "image"),
    "camera_info": ("sensor_msgs/msg/CameraInfo", "camera_info"),
    "depth_image": ("sensor_msgs/msg/Image", "depth"),
    "depth_unaligned": ("sensor_msgs/msg/Image", "depth"),
    "depth_camera_info": ("sensor_msgs/msg/CameraInfo", "camera_info"),
    "detections": ("vision_msgs/msg/Detection2DArray", "detections"),
}


def contract_types(topics: Topics) -> dict[str, tuple[str, str]]:
    """Contract topic name -> (expected message type, converter kind)."""
    return {getattr(topics, field): types for field, types in FIELD_TYPES.items()}


ALSO_ACCEPTED: dict[str, frozenset[str]] = {
    "tf2_msgs/msg/TFMessage": frozenset({"tf/msg/tfMessage"}),  # old ROS 1 bags; same layout
    "sensor_msgs/msg/Image": frozenset({rc.COMPRESSED_IMAGE}),  # image_transport's compressed images
    "vision_msgs/msg/Detection2DArray": frozenset({rc.DARKNET_BOXES}),  # darknet_ros's YOLO boxes
}
_OTHER_CONVERTERS: dict[tuple[str, str], Converter] = {  # (kind, another accepted type) -> its converter
    ("image", rc.COMPRESSED_IMAGE): lambda m, t: [rc.compressed_image_from_msg(m, t)],
    ("depth", rc.COMPRESSED_IMAGE): lambda m, t: [rc.compressed_depth_from_msg(m, t)],
    ("detections", rc.DARKNET_BOXES): lambda m, t: [rc.darknet_boxes_from_msg(m, t)],
}
# image_transport's topics of a contract image topic: a bag recorded compressed has these instead
TRANSPORT_SUFFIXES = {"image": "/compressed", "depth": "/compressedDepth"}


def accepts(expected: str, msgtype: str) -> bool:
    """Whether a topic of `msgtype` can be read where the contract expects `expected`."""
    return msgtype == expected or msgtype in ALSO_ACCEPTED.get(expected, ())


# contract topics whose message type no other stream of a robot's bag has: where the name finds none, the
# bag's one topic of that type is taken (a T265's /camera/odom/sample, darknet_ros's bounding_boxes)
SOLE_OF_TYPE = frozenset({"scan", "odom", "detections"})


def resolve_topics(topics: Topics, present: dict[str, str]) -> tuple[Topics, dict[str, str]]:
    """The contract topics, each the bag lacks (`present`: its topic -> type) read from where a bag recorded
    otherwise has it: its image_transport sibling (`TRANSPORT_SUFFIXES`, a CompressedImage), else the same
    name, or that sibling, under a namespace (`/camera/camera/color/image_raw` for `/camera/color/image_raw`,
    as realsense-ros 4 names it; `/spot/scan` for `/scan`), else for the scan, odometry and detections any
    name (`SOLE_OF_TYPE`) -- only where exactly one topic of an accepted type fits. Returns the topics and
    {contract topic: topic used} for each one replaced."""
    used: dict[str, str] = {}
    for field, (expected, kind) in FIELD_TYPES.items():
        topic = getattr(topics, field)
        if topic in present:
            continue
        sibling = topic.rstrip("/") + TRANSPORT_SUFFIXES[kind] if kind in TRANSPORT_SUFFIXES else None
        names = [topic] + ([sibling] if sibling else [])
        tiers = ([sibling] if sibling in present and present[sibling] == rc.COMPRESSED_IMAGE else [],
                 [p for p in present if any(p.endswith(n) and p != n for n in names)],
                 list(present) if field in SOLE_OF_TYPE else [])
        for tier in tiers:
            fits = sorted(p for p in tier if accepts(expected, present[p]) and p not in used.values())
            if len(fits) == 1:
                used[topic] = fits[0]
                break
            if fits:
                break  # ambiguous: several fit, none is taken
    if not used:
        return topics, used
    update = {f: used.get(getattr(topics, f), getattr(topics, f)) for f in FIELD_TYPES}
    return topics.model_copy(update=update), used


def _detail(kind: str, msg: Any) -> str:
    """Short description of one message of a contract topic."""
    if kind == "scan":
        return scan_detail(len(msg.ranges), float(msg.angle_min), float(msg.angle_increment),
                           float(msg.time_increment))
    if kind in ("image", "depth") and hasattr(msg, "format"):
        return f"compressed, {msg.format}"
    if kind in ("image", "depth"):
        return f"{msg.width}x{msg.height} {msg.encoding}"
    if kind == "camera_info":
        return f"{msg.width}x{msg.height} {msg.distortion_model}"
    if kind == "odom":
        return f"{msg.header.frame_id} -> {msg.child_frame_id}"
    if kind in ("tf", "tf_static"):
        pairs = [f"{t.header.frame_id}->{t.child_frame_id}" for t in msg.transforms]
        return f"{len(pairs)} transforms: " + ", ".join(pairs[:4]) + (", ..." if len(pairs) > 4 else "")
    if kind == "detections" and hasattr(msg, "bounding_boxes"):
        return f"darknet_ros boxes, {len(msg.bounding_boxes)} in the first message"
    if kind == "detections":
        return f"{len(msg.detections)} detections in the first message"
    return ""


class BagSource:
    """A rosbag read through rosbags' AnyReader (see module docstring)."""

    LAG_SAMPLE = 100  # messages per topic whose log-time lag is measured ...
    LAG_SPAN_NS = 30 * 1_000_000_000  # ... within the bag's first 30 s
    LAG_MIN_SAMPLE = 20  # a topic with fewer messages there gives no lag (a stray late message is skipped)
    LAG_QUANTILE = 0.95
    LAG_MARGIN_NS = 200_000_000

    def __init__(self, path: Path, topics: Topics, reorder_window_s: float = 0.5,
                 max_reorder_window_s: float = 5.0) -> None:
        self.path = Path(path)
        self.skips = SkipCounter()
        with self._open() as reader:  # fail early on a missing or unreadable bag
            present = {t: i.msgtype or "" for t, i in reader.topics.items()}
            # a bag recorded otherwise: image_transport's compressed images, topics under a namespace
            self.topics, self.substituted_topics = resolve_topics(topics, present)
            self._contract = contract_types(self.topics)
        self._window_limits_s = (reorder_window_s, max_reorder_window_s)
        self._reorder: tuple[int, int, dict[str, float]] | None = None  # measured when first read

    @property
    def window_ns(self) -> int:
        """The reorder window (see module docstring)."""
        return self._reorder_measured()[0]

    @property
    def clock_offset_ns(self) -> int:
        """How far the bag's log clock runs ahead of the stamps: the least lagging topic's lag."""
        return self._reorder_measured()[1]

    @property
    def log_lags(self) -> dict[str, float]:
        """Each contract topic's lag [s] of log time behind its stamps, past the clock offset."""
        return self._reorder_measured()[2]

    def _reorder_measured(self) -> tuple[int, int, dict[str, float]]:
        """(window, clock offset, lags) from the bag's first messages, measured once (`records`, not
        `summary`, needs them)."""
        if self._reorder is None:
            with self._open() as reader:
                lags = self._log_lags(reader)
            # the clock the bag was logged by, against the stamps': the least lagging topic's early messages
            offset = min((int(np.quantile(v, 1.0 - self.LAG_QUANTILE)) for v in lags.values()), default=0)
            log_lags = {t: max(float(np.quantile(v, self.LAG_QUANTILE)) - offset, 0.0) / 1e9
                        for t, v in lags.items()}
            least, most = self._window_limits_s
            lag = max(log_lags.values(), default=0.0)
            window = max(least, min(lag + self.LAG_MARGIN_NS / 1e9, most))
            self._reorder = (int(round(window * 1e9)), offset, log_lags)
        return self._reorder

    def _log_lags(self, reader: AnyReader) -> dict[str, np.ndarray]:
        """Per contract topic (not /tf_static), its first messages' lags [ns] of log time behind stamp."""
        conns = [c for c in reader.connections
                 if c.topic in self._contract and c.topic != self.topics.tf_static]
        if not conns:
            return {}
        lags: dict[str, list[int]] = {c.topic: [] for c in conns}
        counted = dict.fromkeys(lags, 0)
        try:
            stop = reader.start_time + self.LAG_SPAN_NS
            for conn, log_ns, raw in reader.messages(connections=conns, stop=stop):
                if counted[conn.topic] >= self.LAG_SAMPLE:
                    if min(counted.values()) >= self.LAG_SAMPLE:
                        break
                    continue
                counted[conn.topic] += 1
                lags[conn.topic].extend(log_ns - r.stamp_ns for r in self._convert(reader, conn, raw))
        except Exception as exc:
            raise InputError(f"{self.path}: bag is truncated or corrupt ({_oneline(exc)})") from None
        self.skips = SkipCounter()  # the sample's skips are counted when the records are read
        return {t: np.array(v, np.int64) for t, v in sorted(lags.items())
                if counted[t] >= self.LAG_MIN_SAMPLE and v}

    @contextmanager
    def _open(self) -> Iterator[AnyReader]:
        if not self.path.exists():
            raise InputError(f"{self.path}: no such file or directory")
        ts = ros1_typestore() if self.path.suffix == ".bag" else ros2_typestore()
        try:
            reader = AnyReader([self.path], default_typestore=ts)
            reader.open()
        except Exception as exc:  # rosbags raises several kinds on corrupt input
            raise InputError(f"{self.path}: cannot read bag ({_oneline(exc)})") from None
        try:
            yield reader
        finally:
            try:
                reader.close()
            except Exception:
                pass

    def _wrong_type(self, conn: Any) -> str | None:
        expected = self._contract[conn.topic][0]
        if not accepts(expected, conn.msgtype):
            return f"unsupported message type {conn.msgtype} (expected {expected})"
        return None

    def summary(self) -> list[TopicSummary]:
        """Every topic: type, count, first/last *log* time (from the index), detail from its first message."""
        out = []
        with self._open() as reader:
            try:
                for topic, info in sorted(reader.topics.items()):
                    conns = info.connections
                    msgtype = info.msgtype or ",".join(sorted({c.msgtype for c in conns}))
                    first = last = None
                    detail = ""
                    if info.msgcount:
                        first_msg = next(reader.messages(connections=conns), None)
                        if first_msg is not None:
                            first = first_msg[1]
                            last = _last_log_time(reader, conns)
                            detail = self._topic_detail(reader, topic, first_msg)
                    out.append(TopicSummary(topic, msgtype, info.msgcount, first, last, detail))
            except InputError:
                raise
            except Exception as exc:
                raise InputError(f"{self.path}: cannot read bag ({_oneline(exc)})") from None
        return out

    def _topic_detail(self, reader: AnyReader, topic: str, first: tuple[Any, int, bytes]) -> str:
        if topic not in self._contract:
            return ""
        conn, _, raw = first
        if (why := self._wrong_type(conn)) is not None:
            return why
        try:
            return _detail(self._contract[topic][1], reader.deserialize(raw, conn.msgtype))
        except Exception as exc:
            return f"first message unreadable ({_oneline(exc)})"

    def records(self) -> Iterator[Record]:
        """Contract records in nondecreasing header-stamp order (see module docstring).

        Each pass recounts `skips` from zero.
        """
        window_ns, offset_ns, _ = self._reorder_measured()  # before the pass's skip count starts
        self.skips = SkipCounter()
        heap: list[tuple[int, int, Record]] = []
        seq = 0
        last: int | None = None

        def emit(rec: Record) -> Iterator[Record]:
            nonlocal last
            if last is not None and rec.stamp_ns < last:
                if isinstance(rec, Transform) and rec.static:
                    rec = dataclasses.replace(rec, stamp_ns=last)
                else:
                    self.skips.add(rec.topic, "out-of-order stamp")
                    return
            last = rec.stamp_ns
            yield rec

        with self._open() as reader:
            conns = [c for c in reader.connections if c.topic in self._contract]
            if not conns:
                return
            messages = reader.messages(connections=conns)
            while True:
                try:
                    item = next(messages)
                except StopIteration:
                    break
                except Exception as exc:
                    raise InputError(f"{self.path}: bag is truncated or corrupt ({_oneline(exc)})") from None
                conn, log_ns, raw = item
                for rec in self._convert(reader, conn, raw):
                    heapq.heappush(heap, (rec.stamp_ns, seq, rec))
                    seq += 1
                while heap and heap[0][0] < log_ns - offset_ns - window_ns:
                    yield from emit(heapq.heappop(heap)[2])
            while heap:
                yield from emit(heapq.heappop(heap)[2])

    def _convert(self, reader: AnyReader, conn: Any, raw: bytes) -> list[Record]:
        topic = conn.topic
        if (why := self._wrong_type(conn)) is not None:
            self.skips.add(topic, why)
            return []
        try:
            msg = reader.deserialize(raw, conn.msgtype)
        except Exception:
            self.skips.add(topic, "deserialisation failed")
            return []
        kind = self._contract[topic][1]
        convert = _OTHER_CONVERTERS.get((kind, conn.msgtype), _CONVERTERS[kind])
        try:
            return convert(msg, topic)
        except rc.ConvertError as exc:
            self.skips.add(topic, str(exc))
        except Exception as exc:  # wrong sizes/fields in a foreign definition
            self.skips.add(topic, f"bad message ({type(exc).__name__})")
        return []


def _last_log_time(reader: AnyReader, conns: list[Any]) -> int | None:
    """Log time of the last message on `conns`, scanning back from the bag's end in growing windows."""
    end, start = reader.end_time, reader.start_time
    span = 1_000_000_000
    while True:
        lo = max(start, end - span)
        last = None
        for _, t, _ in reader.messages(connections=conns, start=lo):
            last = t
        if last is not None or lo <= start:
            return last
        span *= 4


def _oneline(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= 200 else text[:197] + "..."
