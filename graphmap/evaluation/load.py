"""Read a trajectory for evaluation from any of the formats users bring.

- TUM (`t x y z qx qy qz qw`), detected by 8 fields a line;
- KITTI poses (12 numbers: a row-major 3x4 matrix a line; no timestamps, associated by index);
- a CARMEN log: the pose triple (x y theta) of each FLASER / ROBOTLASER1 line;
- a run directory written by `graphmap run` (its `trajectory.tum`);
- a bag topic, `bag.mcap:/odom` (nav_msgs/Odometry, flattened to the plane).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from graphmap.config import Topics
from graphmap.errors import InputError
from graphmap.evaluation.poses import PoseSeries, se3_from_planar, se3_from_quaternions
from graphmap.io.carmen import read_laser_poses
from graphmap.io.source import open_source
from graphmap.io.tum import parse_stamp
from graphmap.records import Odometry

CARMEN_SUFFIXES = (".clf", ".log", ".clf.gz", ".log.gz", ".gfs")
BAG_SUFFIXES = (".mcap", ".db3", ".bag")


def _split_topic(spec: str) -> tuple[Path, str | None]:
    """`file.mcap:/odom` -> (file.mcap, /odom); plain paths have no topic."""
    head, sep, topic = spec.rpartition(":/")
    if sep and head and not Path(spec).exists():
        return Path(head), "/" + topic
    return Path(spec), None


def _read_text_table(path: Path) -> list[tuple[int, list[str]]]:
    try:
        text = path.read_text()
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text trajectory file") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot read ({exc.strerror})") from None
    rows = []
    for lineno, line in enumerate(text.splitlines(), 1):
        fields = line.replace(",", " ").split()
        if fields and not fields[0].startswith("#"):
            rows.append((lineno, fields))
    if not rows:
        raise InputError(f"{path}: no poses")
    return rows


def _floats(path: Path, lineno: int, fields: list[str]) -> np.ndarray:
    try:
        values = np.array([float(f) for f in fields])
    except ValueError:
        raise InputError(f"{path}:{lineno}: unparsable number in {' '.join(fields)!r}") from None
    if not np.all(np.isfinite(values)):
        raise InputError(f"{path}:{lineno}: NaN or inf in {' '.join(fields)!r}")
    return values


def read_tum_series(path: Path, name: str | None = None) -> PoseSeries:
    """A TUM file with its full 3D poses; errors name the file and line."""
    rows = _read_text_table(path)
    stamps, values = [], []
    for lineno, fields in rows:
        if len(fields) != 8:
            raise InputError(f"{path}:{lineno}: expected 8 fields 't x y z qx qy qz qw', got {len(fields)}")
        try:
            stamps.append(parse_stamp(fields[0]))
        except ValueError:
            raise InputError(f"{path}:{lineno}: unparsable timestamp {fields[0]!r}") from None
        row = _floats(path, lineno, fields[1:])
        if np.linalg.norm(row[3:]) < 1e-9:
            raise InputError(f"{path}:{lineno}: zero quaternion")
        values.append(row)
    v = np.array(values)
    return _sorted(PoseSeries(name or str(path), np.array(stamps, np.int64), se3_from_quaternions(v[:, :3], v[:, 3:])),
                   path)


def read_kitti_series(path: Path, name: str | None = None) -> PoseSeries:
    """A KITTI pose file: a row-major 3x4 matrix a line, associated by frame index."""
    poses = []
    for lineno, fields in _read_text_table(path):
        if len(fields) != 12:
            raise InputError(f"{path}:{lineno}: expected 12 numbers of a 3x4 pose matrix, got {len(fields)}")
        pose = np.eye(4)
        pose[:3, :] = _floats(path, lineno, fields).reshape(3, 4)
        poses.append(pose)
    return PoseSeries(name or str(path), np.arange(len(poses), dtype=np.int64), np.array(poses), indexed=True)


def _sorted(series: PoseSeries, path: Path) -> PoseSeries:
    order = np.argsort(series.stamps_ns, kind="stable")
    stamps = series.stamps_ns[order]
    dup = np.nonzero(np.diff(stamps) == 0)[0]
    if len(dup):
        raise InputError(f"{path}: duplicate timestamp {stamps[dup[0]] / 1e9:.9f}")
    return series.subset(order)


def load_series(spec: str | Path, topics: Topics) -> PoseSeries:
    """Load a trajectory from a file, run directory or `bag:/topic` spec (see the module doc)."""
    path, topic = _split_topic(str(spec))
    name = str(spec)
    if not path.exists():
        raise InputError(f"{path}: no such file or directory")
    if topic is not None:
        return _bag_topic(path, topic, name, topics)
    if path.is_dir():
        if (path / "trajectory.tum").exists():
            return read_tum_series(path / "trajectory.tum", name)
        raise InputError(f"{path}: a directory without trajectory.tum (a bag needs a topic: {path}:/odom)")
    lower = path.name.lower()
    if lower.endswith(CARMEN_SUFFIXES):
        stamps, planar = read_laser_poses(path)
        if len(stamps) == 0:
            raise InputError(f"{path}: no FLASER or ROBOTLASER1 line with a pose")
        return _sorted(PoseSeries(name, stamps, se3_from_planar(planar)), path)
    if lower.endswith(BAG_SUFFIXES):
        raise InputError(f"{path}: a bag needs a topic, e.g. {path}:{topics.odom}")
    first = _read_text_table(path)[0][1]
    if len(first) == 12:
        return read_kitti_series(path, name)
    return read_tum_series(path, name)


def _bag_topic(path: Path, topic: str, name: str, topics: Topics) -> PoseSeries:
    source = open_source(path, topics.model_copy(update={"odom": topic}))
    if topic not in {s.topic for s in source.summary()}:
        raise InputError(f"{path}: no topic {topic}")
    stamps, planar = [], []
    for record in source.records():
        if isinstance(record, Odometry) and record.topic == topic:
            stamps.append(record.stamp_ns)
            planar.append((record.x, record.y, record.yaw))
    if not stamps:
        raise InputError(f"{path}: topic {topic} has no nav_msgs/msg/Odometry message")
    return _sorted(PoseSeries(name, np.array(stamps, np.int64), se3_from_planar(np.array(planar))), path)
