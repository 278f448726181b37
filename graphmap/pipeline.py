"""The mapping pipeline: one class that composes the stages over a source's record stream.

Data flows one way: source records -> stream monitor and odometry (-> pose graph, map and
semantic layer as they land) -> outputs. The pipeline does no I/O of its own beyond writing
the run directory at the end.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from graphmap import __version__
from graphmap.config import Config
from graphmap.errors import InputError
from graphmap.io.atomic import atomic_write_json, atomic_write_text
from graphmap.io.source import Source, require_topics
from graphmap.io.tum import write_tum
from graphmap.records import RECORD_KINDS, Odometry, Record, Scan
from graphmap.stats import rate_stats
from graphmap.trajectory import Trajectory


@dataclass
class StreamMonitor:
    """Counts records and keeps their stamps per topic, for rates and gaps."""

    stamps: dict[str, list[int]] = field(default_factory=lambda: defaultdict(list))
    kinds: dict[str, str] = field(default_factory=dict)

    def add(self, record: Record) -> None:
        self.stamps[record.topic].append(record.stamp_ns)
        self.kinds.setdefault(record.topic, RECORD_KINDS[type(record)])

    def span_ns(self) -> tuple[int, int] | None:
        firsts = [s[0] for s in self.stamps.values() if s]
        lasts = [max(s) for s in self.stamps.values() if s]
        return (min(firsts), max(lasts)) if firsts else None


@dataclass
class OdometryIntegrator:
    """Collects the odometry stream (odom -> base_link) as a trajectory."""

    stamps: list[int] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)

    def add(self, odom: Odometry) -> None:
        self.stamps.append(odom.stamp_ns)
        self.poses.append((odom.x, odom.y, odom.yaw))

    def trajectory(self) -> Trajectory:
        return Trajectory(np.array(self.stamps, dtype=np.int64), np.array(self.poses, dtype=float).reshape(-1, 3))


@dataclass
class RunResult:
    """What a run produced: the estimated trajectories and the report written beside them."""

    out_dir: Path
    odometry: Trajectory
    trajectory: Trajectory
    report: dict[str, Any]


class Pipeline:
    """Runs every stage over one source and writes the run directory."""

    def __init__(self, config: Config) -> None:
        self.config = config

    def run(
        self,
        source: Source,
        out_dir: Path,
        on_record: Callable[[Record], None] | None = None,
    ) -> RunResult:
        """Process the whole source; `on_record` is called after each record (progress display)."""
        topics = self.config.topics
        require_topics(source, [topics.odom])
        wall_start = time.perf_counter()
        monitor = StreamMonitor()
        odometry = OdometryIntegrator()
        scan_stamps: list[int] = []
        timings: dict[str, float] = defaultdict(float)

        records: Iterable[Record] = source.records()
        read_start = time.perf_counter()
        for record in records:
            t0 = time.perf_counter()
            monitor.add(record)
            if isinstance(record, Odometry) and record.topic == topics.odom:
                odometry.add(record)
            elif isinstance(record, Scan) and record.topic == topics.scan:
                scan_stamps.append(record.stamp_ns)
            timings["stages"] += time.perf_counter() - t0
            if on_record is not None:
                on_record(record)
        timings["read"] = time.perf_counter() - read_start - timings["stages"]

        odom_traj = odometry.trajectory()
        if len(odom_traj) == 0:
            raise InputError(f"{source.path}: topic {topics.odom} has no readable odometry message")
        t0 = time.perf_counter()
        trajectory = self._best_estimate(odom_traj, np.array(scan_stamps, dtype=np.int64))
        timings["estimate"] = time.perf_counter() - t0

        t0 = time.perf_counter()
        out_dir.mkdir(parents=True, exist_ok=True)
        write_tum(out_dir / "odometry.tum", odom_traj.stamps_ns, odom_traj.poses)
        write_tum(out_dir / "trajectory.tum", trajectory.stamps_ns, trajectory.poses)
        atomic_write_text(out_dir / "config.yaml", yaml.safe_dump(self.config.model_dump(), sort_keys=False))
        timings["write"] = time.perf_counter() - t0
        wall = time.perf_counter() - wall_start

        report = self._report(source, monitor, odom_traj, trajectory, dict(timings), wall)
        atomic_write_json(out_dir / "report.json", report)
        return RunResult(out_dir, odom_traj, trajectory, report)

    @staticmethod
    def _best_estimate(odom: Trajectory, scan_stamps: np.ndarray) -> Trajectory:
        """The best trajectory available: odometry, at every odometry and scan stamp within its span.

        Until the pose graph lands this is the odometry itself.
        """
        first, last = odom.stamps_ns[0], odom.stamps_ns[-1]
        inside = scan_stamps[(scan_stamps >= first) & (scan_stamps <= last)]
        stamps = np.unique(np.concatenate([odom.stamps_ns, inside]))
        return Trajectory(stamps, odom.at(stamps))

    def _report(
        self,
        source: Source,
        monitor: StreamMonitor,
        odom: Trajectory,
        trajectory: Trajectory,
        timings: dict[str, float],
        wall: float,
    ) -> dict[str, Any]:
        summaries = {s.topic: s for s in source.summary()}
        skips = source.skips.as_dict()
        topics: dict[str, Any] = {}
        for topic in sorted(set(summaries) | set(monitor.stamps) | set(skips)):
            entry: dict[str, Any] = {}
            if topic in summaries:
                entry["msgtype"] = summaries[topic].msgtype
                entry["in_source"] = summaries[topic].count
            entry["read"] = len(monitor.stamps.get(topic, []))
            entry["skipped"] = skips.get(topic, {})
            if topic in monitor.stamps:
                entry["kind"] = monitor.kinds[topic]
                entry.update(rate_stats(np.array(monitor.stamps[topic]), self.config.run.gap_factor))
            topics[topic] = entry
        span = monitor.span_ns()
        duration = (span[1] - span[0]) / 1e9 if span else 0.0
        return {
            "graphmap_version": __version__,
            "source": str(source.path),
            "topics": topics,
            "records_read": int(sum(len(s) for s in monitor.stamps.values())),
            "records_skipped": int(source.skips.total()),
            "data_duration_s": duration,
            "wall_time_s": wall,
            "real_time_factor": duration / wall if wall > 0 else None,
            "timings_s": timings,
            "odometry": {"poses": len(odom), "path_length_m": odom.path_length()},
            "trajectory": {"poses": len(trajectory), "estimator": "odometry"},
            "outputs": ["odometry.tum", "trajectory.tum", "config.yaml", "report.json"],
        }
