"""`CarmenSource`: Scan and Odometry records from a CARMEN log (plain or gzip).

Conventions (those of CARMEN's own log reader, `carmen_laser_guess_fov/angle_increment`, which
GMapping's Freiburg logs follow):
- FLASER carries no angles: the first beam is at -90 deg and the spacing is 1 deg for 180/181 beams,
  0.5 deg for 360/361, 0.25 deg for 400/401, else pi/(n-1). So a 180-beam scan covers -90..+89 deg
  (CARMEN: "last beam ignored") and a 181- or 361-beam scan covers -90..+90 deg.
  Beams >= 80 m (the SICK's 81.83 m "no return") become inf; range_max = 80 m, range_min = 0.
- ROBOTLASER1 uses its own start_angle, angular_res and max_range; beams >= max_range become inf.
- Stamps are the ipc_timestamp, parsed exactly (decimal seconds -> int ns).
- Odometry (frame odom, child base_link): if the file has any ODOM line, the ODOM lines only; else the
  odometry pose of each laser line (FLASER odom_x/y/theta, ROBOTLASER1 robot_x/y/theta).
- Other message names (PARAM, SYNC, TRUEPOS, ...) are counted per name in `ignored`, not as errors.
- Malformed lines are counted skips ("malformed FLASER line", first line numbers kept as examples);
  a stamp going backwards within a stream is a counted "out-of-order stamp" skip.
"""

from __future__ import annotations

import gzip
import math
import zlib
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphmap.config import Topics
from graphmap.errors import InputError
from graphmap.io.source import SkipCounter, TopicSummary, scan_detail
from graphmap.io.tum import parse_stamp
from graphmap.geometry import quat_from_yaw, se2_between
from graphmap.records import Odometry, Record, Scan, Transform

LASER_FRAME, ODOM_FRAME, BASE_FRAME = "laser", "odom", "base_link"
FLASER_MAX_RANGE_M = 80.0
LASER_NAMES = ("FLASER", "ROBOTLASER1")


def flaser_angles(n: int) -> tuple[float, float]:
    """(angle_min, angle_increment) CARMEN assumes for an n-beam FLASER (a SICK LMS)."""
    if n in (180, 181):
        inc = math.pi / 180.0
    elif n in (360, 361):
        inc = math.pi / 360.0
    elif n in (400, 401):
        inc = math.pi / 720.0
    else:
        inc = math.pi / max(n - 1, 1)
    return -math.pi / 2.0, inc


def no_return_to_inf(ranges: np.ndarray, max_range: float) -> np.ndarray:
    """float32 copy of `ranges` with beams at or beyond `max_range` set to inf."""
    out = np.asarray(ranges, dtype=np.float32).copy()
    out[out >= np.float32(max_range)] = np.inf
    return out


class _Malformed(ValueError):
    pass


@dataclass
class _Parsed:
    scans: list[Scan] = field(default_factory=list)
    laser_odom: list[Odometry] = field(default_factory=list)
    laser_pose: list[tuple[float, float, float]] = field(default_factory=list)  # first pose triple
    odom: list[Odometry] = field(default_factory=list)
    laser_names: Counter[str] = field(default_factory=Counter)
    ignored: Counter[str] = field(default_factory=Counter)


class CarmenSource:
    """A CARMEN log as a Source (see module docstring). Parsed once, on first use."""

    def __init__(self, path: Path, topics: Topics) -> None:
        self.path = Path(path)
        self.topics = topics
        self.skips = SkipCounter()
        self.ignored: dict[str, int] = {}
        self._parsed: _Parsed | None = None
        self._records: list[Record] | None = None

    # ------------------------------------------------------------ reading

    def _read_lines(self) -> list[str]:
        try:
            if self.path.name.lower().endswith(".gz"):
                with gzip.open(self.path, "rt", encoding="utf-8", errors="replace") as fh:
                    return fh.read().splitlines()
            return self.path.read_text(encoding="utf-8", errors="replace").splitlines()
        except FileNotFoundError:
            raise InputError(f"{self.path}: no such file") from None
        except (EOFError, gzip.BadGzipFile, zlib.error) as exc:
            raise InputError(f"{self.path}: truncated or corrupt gzip ({exc})") from None
        except OSError as exc:
            raise InputError(f"{self.path}: cannot read ({exc.strerror or exc})") from None

    def _parse(self) -> _Parsed:
        if self._parsed is not None:
            return self._parsed
        p = _Parsed()
        last: dict[str, int] = {}
        for lineno, line in enumerate(self._read_lines(), 1):
            f = line.split()
            if not f or f[0].startswith("#"):
                continue
            name = f[0]
            topic = self.topics.odom if name == "ODOM" else self.topics.scan
            try:
                pose = None
                if name == "FLASER":
                    scan, odom, pose = self._flaser(f)
                elif name == "ROBOTLASER1":
                    scan, odom, pose = self._robotlaser(f)
                elif name == "ODOM":
                    scan, odom = None, self._odom(f)
                else:
                    p.ignored[name] += 1
                    continue
            except (_Malformed, ValueError, IndexError):
                self.skips.add(topic, f"malformed {name} line", example=f"line {lineno}")
                continue
            stream = "laser" if scan is not None else "ODOM"
            stamp = odom.stamp_ns
            if stream in last and stamp < last[stream]:
                self.skips.add(topic, "out-of-order stamp", example=f"line {lineno}")
                continue
            last[stream] = stamp
            if scan is not None:
                p.scans.append(scan)
                p.laser_odom.append(odom)
                p.laser_pose.append(pose)
                p.laser_names[name] += 1
            else:
                p.odom.append(odom)
        self.ignored = dict(p.ignored)
        self._parsed = p
        return p

    def _odometry(self, stamp: int, x: str, y: str, theta: str) -> Odometry:
        return Odometry(self.topics.odom, stamp, ODOM_FRAME, BASE_FRAME, float(x), float(y), float(theta))

    def _flaser(self, f: list[str]) -> tuple[Scan, Odometry, tuple[float, float, float]]:
        n = int(f[1])
        if n < 1 or len(f) != n + 11:
            raise _Malformed
        ranges = np.array(f[2 : 2 + n], dtype=np.float64)
        tail = f[2 + n :]  # x y theta odom_x odom_y odom_theta ipc host logger
        stamp = parse_stamp(tail[6])
        amin, inc = flaser_angles(n)
        scan = Scan(self.topics.scan, stamp, LASER_FRAME, amin, inc, 0.0, FLASER_MAX_RANGE_M,
                    no_return_to_inf(ranges, FLASER_MAX_RANGE_M))
        pose = (float(tail[0]), float(tail[1]), float(tail[2]))
        return scan, self._odometry(stamp, tail[3], tail[4], tail[5]), pose

    def _robotlaser(self, f: list[str]) -> tuple[Scan, Odometry, tuple[float, float, float]]:
        start, res, max_range = float(f[2]), float(f[4]), float(f[5])
        n = int(f[8])
        if n < 1 or len(f) < 10 + n:
            raise _Malformed
        ranges = np.array(f[9 : 9 + n], dtype=np.float64)
        nrem = int(f[9 + n])
        tail = f[10 + n + nrem :]  # laser x y th, robot x y th, tv rv fsd ssd turn, ipc host logger
        if nrem < 0 or len(tail) != 14 or not (math.isfinite(res) and math.isfinite(max_range)):
            raise _Malformed
        stamp = parse_stamp(tail[11])
        scan = Scan(self.topics.scan, stamp, LASER_FRAME, start, res, 0.0, max_range,
                    no_return_to_inf(ranges, max_range))
        pose = (float(tail[0]), float(tail[1]), float(tail[2]))
        return scan, self._odometry(stamp, tail[3], tail[4], tail[5]), pose

    def _odom(self, f: list[str]) -> Odometry:
        if len(f) != 10:
            raise _Malformed
        return self._odometry(parse_stamp(f[7]), f[1], f[2], f[3])

    def _odometry_records(self, p: _Parsed) -> tuple[list[Odometry], str]:
        if p.odom:
            return p.odom, "ODOM"
        return p.laser_odom, " + ".join(f"{n} odometry" for n in sorted(p.laser_names)) or "FLASER odometry"

    # ------------------------------------------------------------ Source API

    def summary(self) -> list[TopicSummary]:
        """Scan and odometry streams (and ignored message names) with counts, stamps and beam layout."""
        p = self._parse()
        out = []
        if p.scans:
            s = p.scans[0]
            detail = scan_detail(len(s.ranges), s.angle_min, s.angle_increment)
            out.append(TopicSummary(self.topics.scan, "+".join(sorted(p.laser_names)), len(p.scans),
                                    p.scans[0].stamp_ns, p.scans[-1].stamp_ns, detail))
        odom, kind = self._odometry_records(p)
        if odom:
            out.append(TopicSummary(self.topics.odom, kind, len(odom), odom[0].stamp_ns, odom[-1].stamp_ns,
                                    f"{ODOM_FRAME} -> {BASE_FRAME}"))
        for name, count in sorted(p.ignored.items()):
            out.append(TopicSummary(name, name, count, None, None, "ignored"))
        return out

    def laser_extrinsic(self, stamp_ns: int) -> Transform | None:
        """Static base_link -> laser transform: identity for FLASER (its poses are the laser's); for
        ROBOTLASER1 the offset of the laser pose from the robot pose on the first line."""
        p = self._parse()
        if not p.scans:
            return None
        offset = np.zeros(3)
        if p.laser_names.get("ROBOTLASER1") and p.laser_pose:
            robot = p.laser_odom[0]
            offset = se2_between(np.array([robot.x, robot.y, robot.yaw]), np.array(p.laser_pose[0]))
        return Transform(self.topics.tf_static, stamp_ns, BASE_FRAME, LASER_FRAME, np.array([offset[0], offset[1], 0.0]),
                         quat_from_yaw(float(offset[2])), static=True)

    def records(self) -> Iterator[Record]:
        """The laser extrinsic, then odometry and scans merged in nondecreasing stamp order (odometry first
        on equal stamps)."""
        if self._records is None:
            p = self._parse()
            odom, _ = self._odometry_records(p)
            merged: list[Record] = [*odom, *p.scans]  # odometry first on equal stamps
            merged.sort(key=lambda r: r.stamp_ns)
            extrinsic = self.laser_extrinsic(merged[0].stamp_ns) if merged else None
            self._records = ([extrinsic] if extrinsic is not None else []) + merged
        return iter(self._records)


def read_laser_poses(path: Path) -> tuple[np.ndarray, np.ndarray]:
    """Stamps (int64 ns) and the first pose triple (x, y, theta) of every laser line of a CARMEN log.

    That is FLASER's `x y theta` and ROBOTLASER1's `laser_x laser_y laser_theta` (in a corrected log
    such as GMapping's, the corrected poses). Malformed and out-of-order lines are skipped.
    """
    topics = Topics(scan="/scan", odom="/odom", tf="/tf", tf_static="/tf_static", color_image="/image",
                    camera_info="/camera_info", depth_image="/depth", detections="/detections")
    p = CarmenSource(Path(path), topics)._parse()
    stamps = np.array([s.stamp_ns for s in p.scans], dtype=np.int64)
    return stamps, np.array(p.laser_pose, dtype=float).reshape(-1, 3)
