"""Write records to a ROS 2 bag (mcap or sqlite3) or a ROS 1 bag with rosbags."""

from __future__ import annotations

from pathlib import Path
from types import TracebackType
from typing import Any, Literal

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag1 import Writer as Writer1
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer as Writer2

from graphmap.config import Topics
from graphmap.errors import GraphmapError
from graphmap.io.ros_convert import MSGTYPES, record_to_msg, tf_to_msg
from graphmap.io.ros_types import ros1_typestore, ros2_typestore
from graphmap.records import Record, Transform

BagFormat = Literal["mcap", "sqlite3", "ros1"]

_INF = QosTime(2147483647, 4294967295)  # rclcpp's "infinite" duration as stored by rosbag2
TF_STATIC_QOS = Qos(
    QosHistory.KEEP_LAST, 1, QosReliability.RELIABLE, QosDurability.TRANSIENT_LOCAL,
    _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False,
)
DEFAULT_QOS = Qos(
    QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
    _INF, _INF, QosLiveliness.AUTOMATIC, _INF, False,
)


class BagWriteError(GraphmapError):
    """The bag cannot be written (target exists, bad format, write failure); names the path."""


class BagWriter:
    """Context manager writing records as ROS messages; log time = record stamp.

    `fmt` "mcap"/"sqlite3" write a ROS 2 bag directory (`path` must not exist), "ros1" a ROS 1 `.bag`
    file. Depth is written as `depth_encoding` (32FC1 metres or 16UC1 millimetres). Connections are
    created on first use per (topic, message type); `topics.tf_static` is transient-local (ROS 2) or
    latched (ROS 1). `compress`: zstd mcap chunks (mcap), zstd per message (sqlite3), lz4 chunks (ROS 1).
    """

    def __init__(
        self, path: Path, fmt: BagFormat, topics: Topics, depth_encoding: str = "32FC1", compress: bool = False
    ) -> None:
        self.path = Path(path)
        self.compress = compress
        self.fmt = fmt
        self.topics = topics
        self.depth_encoding = depth_encoding
        if fmt not in ("mcap", "sqlite3", "ros1"):
            raise BagWriteError(f"{self.path}: unknown bag format {fmt!r}; expected mcap, sqlite3 or ros1")
        if self.path.exists():
            raise BagWriteError(f"{self.path}: already exists; bags are never overwritten (remove it first)")
        if fmt == "ros1" and self.path.suffix != ".bag":
            raise BagWriteError(f"{self.path}: a ROS 1 bag must be named *.bag")
        self.ts = ros1_typestore() if fmt == "ros1" else ros2_typestore()
        self._writer: Any = None
        self._conns: dict[tuple[str, str], Any] = {}

    def __enter__(self) -> BagWriter:
        self.open()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        self.close()

    def open(self) -> None:
        """Create the bag."""
        try:
            if self.fmt == "ros1":
                self._writer = Writer1(self.path)
                if self.compress:
                    self._writer.set_compression(Writer1.CompressionFormat.LZ4)
            else:
                plugin = StoragePlugin.MCAP if self.fmt == "mcap" else StoragePlugin.SQLITE3
                self._writer = Writer2(self.path, version=9, storage_plugin=plugin)
                if self.compress:
                    mode = CompressionMode.STORAGE if self.fmt == "mcap" else CompressionMode.MESSAGE
                    self._writer.set_compression(mode, CompressionFormat.ZSTD)
            self._writer.open()
        except Exception as exc:  # rosbags WriterError, OSError
            raise BagWriteError(f"{self.path}: cannot create bag ({exc})") from None

    def close(self) -> None:
        """Finish the bag (writes the index/metadata)."""
        if self._writer is not None:
            writer, self._writer = self._writer, None
            writer.close()

    def _connection(self, topic: str, msgtype: str, static: bool = False) -> Any:
        key = (topic, msgtype)
        if (conn := self._conns.get(key)) is None:
            static = static or topic == self.topics.tf_static
            if self.fmt == "ros1":
                conn = self._writer.add_connection(
                    topic, msgtype, typestore=self.ts, callerid="/graphmap", latching=1 if static else None
                )
            else:
                qos = [TF_STATIC_QOS if static else DEFAULT_QOS]
                conn = self._writer.add_connection(
                    topic, msgtype, typestore=self.ts, offered_qos_profiles=qos
                )
            self._conns[key] = conn
        return conn

    def _write_msg(self, topic: str, msgtype: str, stamp_ns: int, msg: Any, static: bool = False) -> None:
        if self._writer is None:
            raise BagWriteError(f"{self.path}: bag is not open (use BagWriter as a context manager)")
        if self.fmt == "ros1":
            data = self.ts.serialize_ros1(msg, msgtype)
        else:
            data = self.ts.serialize_cdr(msg, msgtype)
        self._writer.write(self._connection(topic, msgtype, static), int(stamp_ns), data)

    def write(self, record: Record) -> None:
        """Write one record on its own topic (`record.topic`)."""
        msgtype, msg = record_to_msg(self.ts, record, self.depth_encoding)
        static = isinstance(record, Transform) and record.static
        self._write_msg(record.topic, msgtype, record.stamp_ns, msg, static)

    def write_transforms(self, topic: str, stamp_ns: int, transforms: list[Transform], static: bool) -> None:
        """Several transforms as one TFMessage on `topic` at log time `stamp_ns` (static: latched QoS)."""
        msg = tf_to_msg(self.ts, list(transforms))
        self._write_msg(topic, MSGTYPES[Transform], stamp_ns, msg, static)

    def write_message(self, topic: str, msgtype: str, stamp_ns: int, msg: Any) -> None:
        """Write an arbitrary message built from `self.ts` (for tests and tools)."""
        self._write_msg(topic, msgtype, stamp_ns, msg)
