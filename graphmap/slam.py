"""The SLAM front-end: every scan matched against a local map, keyframes into the pose graph, loop closures.

Per scan: predict with odometry from the last tracked pose, match against the local map of the last
keyframes (correlative search + ICP), and keep the pose relative to the current keyframe. When the motion
since the last keyframe passes the keyframe policy, the scan becomes a keyframe: a node in the pose graph
with an odometry factor and a scan-matching factor to the previous keyframe, then a loop-closure search
against older keyframes near the current estimate (window growing with the path since the last closure),
verified geometrically and added under a robust kernel.
"""

from __future__ import annotations

import io
import re
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from graphmap.config import Slam as SlamConfig
from graphmap.errors import InputError
from graphmap.factors.loop_closure import build_submap, constrained_closure, global_match, verify_loop
from graphmap.factors.odometry import (
    OdometryNoiseCalibration, OdometryScaleCalibration, odometry_covariance, odometry_delta,
)
from graphmap.factors.scan_matching import (
    KeyframeCloud,
    LocalMap,
    MatchParams,
    MatchResult,
    covariance_to_local,
    match_scan,
    matching_points,
    relative_measurement,
    scan_factor_covariance,
)
from graphmap.geometry import se2_between, se2_compose, se2_inverse
from graphmap.graph import Constraint, PoseGraph
from graphmap.io.atomic import atomic_write_bytes
from graphmap.keyframes import is_keyframe
from graphmap.records import Scan


@dataclass
class Keyframe:
    """A keyframe's scan and where it was taken."""

    stamp_ns: int
    odom: np.ndarray  # odometry pose (odom frame) at the scan
    odom_cov: np.ndarray | None
    points: np.ndarray  # matching points in base_link (voxel-filtered)
    scan: Scan
    laser_in_base: np.ndarray  # (3,)
    path_m: float  # path length travelled up to this keyframe


@dataclass
class SlamStats:
    """Counters and timings of one run."""

    scans: int = 0
    matches_valid: int = 0
    matches_rejected: dict[str, int] = field(default_factory=dict)
    loop_searches: int = 0
    loop_candidates: int = 0
    loops_accepted: int = 0
    loops_along_line: int = 0  # of those, ambiguous along one line (a corridor): measuring across it only
    loops_rejected: dict[str, int] = field(default_factory=dict)
    timings_s: dict[str, float] = field(default_factory=dict)
    keyframe_latency_s: list[float] = field(default_factory=list)
    # accepted online closures: stamp of the closing keyframe, its index, how far the update moved it [m]
    loop_closures: list[tuple[int, int, float]] = field(default_factory=list)

    def count(self, table: dict[str, int], reason: str) -> None:
        """Count a rejection under its reason with the numbers taken out ("low score 0.31 < 0.35" -> "low score")."""
        key = re.sub(r"\s+", " ", re.sub(r"[-+]?\d[\d.]*|[<>=()]|\bm\b|\bdeg\b", "", reason.split(":")[0])).strip()
        table[key] = table.get(key, 0) + 1

    def time(self, stage: str, seconds: float) -> None:
        self.timings_s[stage] = self.timings_s.get(stage, 0.0) + seconds


def match_params(cfg: SlamConfig) -> MatchParams:
    """Sequential matcher settings from the config (the rest keep the matcher's defaults)."""
    sm = cfg.scan_matching
    return MatchParams(resolution=sm.resolution_m, sigma=sm.resolution_m, linear_window_m=sm.linear_window_m,
                       angular_window_rad=sm.angular_window_rad, max_range=cfg.max_laser_range_m,
                       min_std=(sm.min_std_m, sm.min_std_m, sm.min_std_rad))


class Slam:
    """Online pose-graph SLAM over one scan stream (see the module doc)."""

    def __init__(self, config: SlamConfig) -> None:
        self.config = config
        self.graph = PoseGraph()
        self.keyframes: list[Keyframe] = []
        self.stats = SlamStats()
        self._params = match_params(config)
        self._local_map: LocalMap | None = None
        self._submaps: dict[int, LocalMap] = {}
        self._clouds: dict[int, KeyframeCloud] = {}  # keyframe -> points + normals in its frame (built once)
        self._last_pose: np.ndarray | None = None
        self._last_odom: np.ndarray | None = None
        self._path_m = 0.0
        self._path_since_closure = 0.0
        self._cooldown = 0
        self.odometry_calibration = OdometryNoiseCalibration()
        self.odometry_scale = OdometryScaleCalibration(config.odometry_scale)
        self._odometry_raw: dict[int, np.ndarray] = {}  # constraint index -> unscaled odometry motion
        self._odometry_cov: dict[int, np.ndarray] = {}  # ... and its covariance without the scale's uncertainty
        self.graph_version = 0  # bumped whenever optimisation may have moved old keyframes
        self.latest_scan: tuple[Scan, np.ndarray] | None = None  # last processed scan and laser pose in base_link
        # every processed scan: stamp, keyframe it hangs off, pose relative to that keyframe, odometry
        self.scan_stamps: list[int] = []
        self.scan_keyframe: list[int] = []
        self.scan_relative: list[np.ndarray] = []
        self.scan_odom: list[np.ndarray] = []

    # ------------------------------------------------------------------ per scan

    def process_scan(self, scan: Scan, odom: np.ndarray, odom_cov: np.ndarray | None,
                     laser_in_base: np.ndarray) -> None:
        """Track one scan, given the odometry pose at its stamp and the laser's pose in base_link."""
        start = time.perf_counter()
        self.stats.scans += 1
        self.latest_scan = (scan, np.asarray(laser_in_base, float))
        odom = np.asarray(odom, float)
        points = self._points(scan, laser_in_base)
        if not self.keyframes:
            self._add_keyframe(scan, odom, odom_cov, points, laser_in_base, odom.copy(), None)
            self._record_scan(scan.stamp_ns, odom)
            self.stats.keyframe_latency_s.append(time.perf_counter() - start)
            return
        odom_motion = self.odometry_scale.apply(odometry_delta(self._last_odom, odom))
        predicted = se2_compose(self._last_pose, odom_motion)
        t0 = time.perf_counter()
        match = match_scan(points, self._local_map, predicted, self._params) if self._local_map else None
        self.stats.time("scan_matching", time.perf_counter() - t0)
        if match is not None and match.valid:
            self.stats.matches_valid += 1
            pose = match.pose
        else:
            self.stats.count(self.stats.matches_rejected, match.reason if match else "no local map")
            pose = predicted
        self._path_m += float(np.hypot(*(pose[:2] - self._last_pose[:2])))
        kf = self.keyframes[-1]
        kf_pose = self.graph.pose(len(self.keyframes) - 1)
        motion = se2_between(kf_pose, pose)
        if is_keyframe(motion, (scan.stamp_ns - kf.stamp_ns) / 1e9, self.config.keyframes):
            self._add_keyframe(scan, odom, odom_cov, points, laser_in_base, pose, match)
            self._record_scan(scan.stamp_ns, odom)
            self.stats.keyframe_latency_s.append(time.perf_counter() - start)
        else:
            self._last_pose, self._last_odom = pose, odom
            self._record_scan(scan.stamp_ns, odom, motion)

    def _points(self, scan: Scan, laser_in_base: np.ndarray) -> np.ndarray:
        """Matching points of a scan in base_link (one per voxel cell)."""
        return matching_points(scan, laser_in_base, self.config.max_laser_range_m,
                               self.config.scan_matching.voxel_m)

    def _record_scan(self, stamp_ns: int, odom: np.ndarray, relative: np.ndarray | None = None) -> None:
        self.scan_stamps.append(stamp_ns)
        self.scan_keyframe.append(len(self.keyframes) - 1)
        self.scan_relative.append(np.zeros(3) if relative is None else relative)
        self.scan_odom.append(odom)

    def pose_at(self, odom: np.ndarray) -> tuple[np.ndarray, int, np.ndarray] | None:
        """Map pose for an odometry pose near the tracked present (the current map->odom correction applied),
        with the keyframe it is tracked from and that keyframe's pose; None before the first keyframe."""
        if not self.keyframes:
            return None
        correction = se2_compose(self._last_pose, se2_inverse(self._last_odom))
        index = len(self.keyframes) - 1
        return se2_compose(correction, np.asarray(odom, float)), index, self.graph.pose(index)

    # ------------------------------------------------------------------ keyframes

    def _add_keyframe(self, scan: Scan, odom: np.ndarray, odom_cov: np.ndarray | None, points: np.ndarray,
                      laser_in_base: np.ndarray, pose: np.ndarray, match: MatchResult | None) -> None:
        t0 = time.perf_counter()
        index = self.graph.add_keyframe(pose)
        if index > 0:
            prev = self.keyframes[-1]
            self._path_since_closure += self._path_m - prev.path_m
            raw_delta = odometry_delta(prev.odom, odom)
            delta = self.odometry_scale.apply(raw_delta)
            noise = self.config.odometry_noise
            cov = odometry_covariance(prev.odom, odom, prev.odom_cov, odom_cov, noise)
            if match is not None and match.valid:
                measurement, local_cov = relative_measurement(self.graph.pose(index - 1), match.pose,
                                                              scan_factor_covariance(match, self._params))
                self.odometry_scale.observe(raw_delta, measurement, local_cov, match.degenerate)
                self.odometry_calibration.observe(delta, measurement, cov)
                self.graph.add_constraint(Constraint(index - 1, index, measurement, local_cov, "scan"))
            k = len(self.graph.constraints)
            self._odometry_raw[k], self._odometry_cov[k] = raw_delta, self.odometry_calibration.apply(cov)
            cov_factor = self.odometry_scale.covariance(raw_delta, self._odometry_cov[k])
            self.graph.add_constraint(Constraint(index - 1, index, delta, cov_factor,
                                                 "odometry", noise.kernel, noise.kernel_width))
        self.keyframes.append(Keyframe(scan.stamp_ns, odom, odom_cov, points, scan,
                                       np.asarray(laser_in_base, float), self._path_m))
        self.graph.update()
        self.stats.time("graph", time.perf_counter() - t0)
        if index > 0 and self.config.loop_closure.enabled:
            t0 = time.perf_counter()
            closed = self._close_loops(index)
            self.stats.time("loop_closure", time.perf_counter() - t0)
            if closed:
                t0 = time.perf_counter()
                before = self.graph.pose(index)
                self.graph.update(refresh_all=True, extra_iterations=2)
                self.graph_version += 1
                moved = float(np.hypot(*(self.graph.pose(index)[:2] - before[:2])))
                self.stats.loop_closures.append((int(scan.stamp_ns), index, moved))
                self.stats.time("graph", time.perf_counter() - t0)
        self._last_pose, self._last_odom = self.graph.pose(index), odom
        t0 = time.perf_counter()
        self._local_map = self._build_local_map()
        self.stats.time("local_map", time.perf_counter() - t0)

    def _build_local_map(self) -> LocalMap | None:
        """The recent keyframes' points in the map frame; None while they have none (no LiDAR return in
        range: an open hall, or a scan without range_max)."""
        recent = range(max(0, len(self.keyframes) - self.config.scan_matching.local_map_keyframes),
                       len(self.keyframes))
        if not any(len(self.keyframes[i].points) for i in recent):
            return None
        poses = self.graph.poses()
        return build_submap([self._cloud(i) for i in recent], poses[list(recent)],
                            self.config.scan_matching.resolution_m)

    def _cloud(self, index: int) -> KeyframeCloud:
        """Keyframe `index`'s matching points with normals in its own frame, built on first use: a local
        map or submap is then a transform + one distance transform + one KD-tree (no normal estimate)."""
        if index not in self._clouds:
            self._clouds[index] = KeyframeCloud.from_points(self.keyframes[index].points,
                                                            self.config.scan_matching.resolution_m)
        return self._clouds[index]

    # ------------------------------------------------------------------ loop closure

    def _candidates(self, current: int, poses: np.ndarray, radius: float) -> list[int]:
        cfg = self.config.loop_closure
        last = current - cfg.min_separation_keyframes
        if last < 0:
            return []
        path = np.array([k.path_m for k in self.keyframes[: last + 1]])
        dist = np.hypot(*(poses[: last + 1, :2] - poses[current, :2]).T)
        ok = np.nonzero((dist <= radius) & (self.keyframes[current].path_m - path >= cfg.min_separation_m))[0]
        chosen: list[int] = []
        for j in ok[np.argsort(dist[ok], kind="stable")]:
            if all(abs(int(j) - c) > cfg.submap_keyframes for c in chosen):
                chosen.append(int(j))
            if len(chosen) == cfg.max_candidates:
                break
        return chosen

    def _submap(self, center: int, current: int, poses: np.ndarray) -> LocalMap | None:
        """Keyframes around `center` in `center`'s frame (None: they have no points); cached (a submap is
        frozen once built)."""
        if center not in self._submaps:
            cfg = self.config.loop_closure
            last = current - cfg.min_separation_keyframes
            members = range(max(0, center - cfg.submap_keyframes), min(last, center + cfg.submap_keyframes) + 1)
            rel = se2_between(poses[center], poses[list(members)])
            self._submaps[center] = (build_submap([self._cloud(k) for k in members], rel,
                                                  self.config.scan_matching.resolution_m)
                                     if any(len(self.keyframes[k].points) for k in members) else None)
        return self._submaps[center]

    def _close_loops(self, current: int) -> int:
        cfg = self.config.loop_closure
        if self._cooldown > 0:
            self._cooldown -= 1
            return 0
        poses = self.graph.poses()
        drift = cfg.drift_per_m * self._path_since_closure
        candidates = self._candidates(current, poses, cfg.search_radius_m + drift)
        if not candidates:
            return 0
        self.stats.loop_searches += 1
        window = min(cfg.max_window_m, 0.5 + drift)
        accepted = sum(self._try_loop(j, current, poses, window) for j in candidates)
        if accepted:
            self.stats.loops_accepted += accepted
            self._path_since_closure = 0.0
            self._cooldown = cfg.cooldown_keyframes
        return accepted

    def _try_loop(self, j: int, current: int, poses: np.ndarray, window_m: float) -> bool:
        """Match keyframe `current` in the submap around `j` within ±window_m of the graph's relative pose;
        add a robust loop constraint when it passes verification."""
        cfg = self.config.loop_closure
        self.stats.loop_candidates += 1
        points = self.keyframes[current].points
        submap = self._submap(j, current, poses)
        if submap is None or len(points) == 0:
            self.stats.count(self.stats.loops_rejected, "no points")
            return False
        center = se2_between(poses[j], poses[current])
        match = global_match(points, submap, center, window_m, cfg.angular_window_rad, cfg.min_score,
                             min_std=self._params.min_std)
        if match is None:
            self.stats.count(self.stats.loops_rejected, "no match above min_score")
            return False
        ok, reason, checks = verify_loop(points, submap, match.pose, match,
                                         min_inlier_fraction=cfg.min_inlier_fraction, min_score=cfg.min_score,
                                         max_ambiguity=cfg.max_ambiguity)
        if not ok:
            self.stats.count(self.stats.loops_rejected, reason)
            return False
        along = checks["free_direction"]  # ambiguous along one line: measures only across it (and the yaw)
        if along is not None:
            self.stats.loops_along_line += 1
        measurement, cov_map = constrained_closure(match.pose, center, match.covariance, cfg.max_std_m,
                                                   along=along)
        cov = covariance_to_local(cov_map, float(measurement[2]))
        self.graph.add_constraint(Constraint(j, current, measurement, cov, "loop", cfg.kernel, cfg.kernel_width))
        return True

    def global_loop_pass(self) -> int:
        """Offline: try every keyframe against every older keyframe near it (not only the online
        candidates), skipping pairs already joined; returns the number of closures added."""
        cfg = self.config.loop_closure
        poses = self.graph.poses()
        joined = {(c.i, c.j) for c in self.graph.constraints if c.kind == "loop"}
        added = 0
        for current in range(len(self.keyframes)):
            for j in self._candidates(current, poses, cfg.search_radius_m):
                if any((k, current) in joined for k in range(j - cfg.submap_keyframes, j + cfg.submap_keyframes + 1)):
                    continue
                added += self._try_loop(j, current, poses, window_m=1.0)
        if added:
            self.stats.loops_accepted += added
            self.graph.update(refresh_all=True, extra_iterations=2)
            self.graph_version += 1
        return added

    # ------------------------------------------------------------------ results

    def finish(self, chordal: bool = False) -> tuple[float, float] | None:
        """End of the stream: a final batch optimisation of the whole graph (when configured); with `chordal`
        also from a chordal-relaxation start. Returns the (initial, final) cost."""
        if not (self.config.batch_optimize and len(self.graph) > 1):
            return None
        t0 = time.perf_counter()
        if self.config.odometry_scale.rescale_batch:
            self._rescale_odometry()
        costs = self.graph.optimize_batch(chordal=chordal)
        self.graph_version += 1
        self.stats.time("batch_optimize", time.perf_counter() - t0)
        return costs

    def _rescale_odometry(self) -> None:
        """Odometry factors with the final scale estimate: those added before the scale was known (or while
        it was still converging) carry the odometry's raw error, e.g. along the first corridor, and, before
        it was known, the scale's uncertainty, which the final estimate no longer has."""
        for k, raw in self._odometry_raw.items():
            z = self.odometry_scale.apply(raw)
            base = self._odometry_cov.get(k)
            cov = None if base is None else self.odometry_scale.covariance(raw, base)
            self.graph.replace_measurement(k, z, cov)

    # ------------------------------------------------------------------ persistence

    def save(self, path: Path) -> None:
        """Everything needed to resume offline (keyframe scans, constraints, tracked scans) as one .npz."""
        kfs, cons = self.keyframes, self.graph.constraints
        offsets = np.cumsum([0] + [len(k.scan.ranges) for k in kfs])
        nan_cov = np.full((3, 3), np.nan)
        arrays = {
            "kf_stamp": np.array([k.stamp_ns for k in kfs], np.int64),
            "kf_odom": np.array([k.odom for k in kfs]).reshape(-1, 3),
            "kf_odom_cov": np.array([nan_cov if k.odom_cov is None else k.odom_cov for k in kfs]).reshape(-1, 3, 3),
            "kf_laser": np.array([k.laser_in_base for k in kfs]).reshape(-1, 3),
            "kf_path": np.array([k.path_m for k in kfs]),
            "kf_pose": self.graph.poses(),
            "scan_ranges": np.concatenate([k.scan.ranges for k in kfs]) if kfs else np.zeros(0, np.float32),
            "scan_offsets": offsets,
            "scan_params": np.array([[k.scan.angle_min, k.scan.angle_increment, k.scan.range_min, k.scan.range_max]
                                     for k in kfs]).reshape(-1, 4),
            "scan_meta": np.array([[k.scan.topic, k.scan.frame_id] for k in kfs], dtype=str).reshape(-1, 2),
            # de-skewed keyframe scans' own beam angles (NaN for a uniform scan's beams)
            "scan_beam_angles": np.concatenate([np.zeros(0)] + [
                np.full(len(k.scan.ranges), np.nan) if k.scan.beam_angles is None else k.scan.beam_angles
                for k in kfs]),
            "c_ij": np.array([[c.i, c.j] for c in cons], np.int64).reshape(-1, 2),
            "c_measurement": np.array([c.measurement for c in cons]).reshape(-1, 3),
            "c_covariance": np.array([c.covariance for c in cons]).reshape(-1, 3, 3),
            "c_kind": np.array([[c.kind, c.robust] for c in cons], dtype=str).reshape(-1, 2),
            "c_width": np.array([c.robust_width for c in cons]),
            "s_stamp": np.array(self.scan_stamps, np.int64),
            "s_keyframe": np.array(self.scan_keyframe, np.int64),
            "s_relative": np.array(self.scan_relative).reshape(-1, 3),
            "s_odom": np.array(self.scan_odom).reshape(-1, 3),
            "odom_scale_state": self.odometry_scale.state(),
            "c_odom_raw": np.array([self._odometry_raw.get(k, np.full(3, np.nan)) for k in range(len(cons))]
                                   ).reshape(-1, 3),
            "c_odom_cov": np.array([self._odometry_cov.get(k, nan_cov) for k in range(len(cons))]
                                   ).reshape(-1, 3, 3),
        }
        buffer = io.BytesIO()
        np.savez_compressed(buffer, **arrays)
        atomic_write_bytes(Path(path), buffer.getvalue())

    @classmethod
    def load(cls, path: Path, config: SlamConfig) -> Slam:
        """A Slam restored from `save` (keyframe points recomputed with this config's matching settings)."""
        try:
            data = np.load(Path(path), allow_pickle=False)
            slam = cls(config)
            for k, stamp in enumerate(data["kf_stamp"]):
                a, b = data["scan_offsets"][k], data["scan_offsets"][k + 1]
                amin, inc, rmin, rmax = data["scan_params"][k]
                topic, frame = data["scan_meta"][k]
                angles = data["scan_beam_angles"][a:b] if "scan_beam_angles" in data else None
                angles = None if angles is None or np.isnan(angles).any() else angles  # a uniform scan
                scan = Scan(str(topic), int(stamp), str(frame), float(amin), float(inc), float(rmin), float(rmax),
                            data["scan_ranges"][a:b], beam_angles=angles)
                cov = data["kf_odom_cov"][k]
                slam.keyframes.append(Keyframe(int(stamp), data["kf_odom"][k], None if np.isnan(cov).any() else cov,
                                               slam._points(scan, data["kf_laser"][k]), scan, data["kf_laser"][k],
                                               float(data["kf_path"][k])))
                slam.graph.add_keyframe(data["kf_pose"][k])
            for (i, j), z, cov, (kind, robust), width in zip(data["c_ij"], data["c_measurement"],
                                                             data["c_covariance"], data["c_kind"], data["c_width"]):
                slam.graph.add_constraint(Constraint(int(i), int(j), z, cov, str(kind), str(robust), float(width)))
            slam.graph.update(refresh_all=True)
            slam.scan_stamps = [int(v) for v in data["s_stamp"]]
            slam.scan_keyframe = [int(v) for v in data["s_keyframe"]]
            slam.scan_relative = list(data["s_relative"])
            slam.scan_odom = list(data["s_odom"])
            if "odom_scale_state" in data:  # states saved before the calibration have neither
                slam.odometry_scale.restore(data["odom_scale_state"])
                slam._odometry_raw = {k: raw for k, raw in enumerate(data["c_odom_raw"])
                                      if not np.isnan(raw).any()}
            if "c_odom_cov" in data:  # nor (saved before it) the covariances without the scale's uncertainty
                slam._odometry_cov = {k: cov for k, cov in enumerate(data["c_odom_cov"])
                                      if not np.isnan(cov).any()}
        except (OSError, KeyError, ValueError, zipfile.BadZipFile) as exc:
            raise InputError(f"{path}: not a readable SLAM state ({exc})") from None
        return slam

    def keyframe_poses(self) -> np.ndarray:
        return self.graph.poses()

    def scan_poses(self) -> np.ndarray:
        """Map pose of every processed scan: its keyframe's optimised pose composed with the tracked offset."""
        if not self.scan_stamps:
            return np.zeros((0, 3))
        kf = self.graph.poses()[np.array(self.scan_keyframe)]
        return se2_compose(kf, np.array(self.scan_relative))
