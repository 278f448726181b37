"""The mapping pipeline: one class that composes the stages over a source's record stream.

Data flows one way: source records -> stream monitor, TF buffer, odometry -> SLAM (scan matching, pose
graph, loop closures) -> trajectory, occupancy raster and run report. The pipeline does no I/O of its own
beyond writing the run directory at the end.
"""

from __future__ import annotations

import bisect
import time
from collections import defaultdict, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from graphmap import __version__
from graphmap.config import Config
from graphmap.errors import InputError
from graphmap.deskew import beam_offsets_ns, deskew_beams, sweep_end_ns
from graphmap.geometry import (quat_from_rpy, quat_to_matrix, rpy_from_matrix, se2_between, se2_compose,
                               se2_compose_jacobian, se2_inverse, tilt_matrix)
from graphmap.graph import PoseGraph
from graphmap.io.atomic import atomic_write_json, atomic_write_text
from graphmap.io.g2o import Edge as G2oEdge
from graphmap.io.g2o import PoseGraphData, write_g2o
from graphmap.io.map_files import write_map_png, write_map_server
from graphmap.io.source import Source, TopicSummary, require_topics
from graphmap.io.tum import write_tum
from graphmap.occupancy import OccupancyParams, render_occupancy, scan_rays
from graphmap.records import RECORD_KINDS, CameraInfo, Depth, Detections, Image, Odometry, Record, Scan, Transform
from graphmap.semantic.mapper import SemanticMapper
from graphmap.semantic.objects import objects_to_json
from graphmap.semantic.level import Leveller, needs_levelling
from graphmap.semantic.rectify import SUPPORTED, Rectifier, is_distorted
from graphmap.semantic.register import DepthRegistration
from graphmap.semantic.restored import RestoredObjects
from graphmap.slam import Slam
from graphmap.stats import rate_stats
from graphmap.tf_buffer import TfBuffer, TfLookupError
from graphmap.trajectory import Trajectory, interpolate_poses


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
    """Collects the odometry stream (odom -> base_link) as a trajectory and answers poses at any stamp."""

    stamps: list[int] = field(default_factory=list)
    poses: list[tuple[float, float, float]] = field(default_factory=list)
    covariances: list[np.ndarray | None] = field(default_factory=list)
    attitudes: list[tuple[float, float]] = field(default_factory=list)  # (roll, pitch) of base_link
    child_frame: str = ""  # the latest message's child frame (base_link, or a frame taken for it)

    def add(self, odom: Odometry) -> None:
        self.child_frame = odom.child_frame_id
        self.stamps.append(odom.stamp_ns)
        self.poses.append((odom.x, odom.y, odom.yaw))
        self.covariances.append(odom.covariance)
        self.attitudes.append((odom.roll, odom.pitch))

    def covers(self, stamp_ns: int) -> bool:
        return bool(self.stamps) and self.stamps[-1] >= stamp_ns

    def poses_at(self, stamps_ns: np.ndarray) -> np.ndarray:
        """Odometry poses (n, 3) interpolated at stamps (clamped at the ends), from the messages around
        them only."""
        lo = max(bisect.bisect_right(self.stamps, int(np.min(stamps_ns))) - 1, 0)
        hi = bisect.bisect_left(self.stamps, int(np.max(stamps_ns))) + 1
        return interpolate_poses(np.array(self.stamps[lo:hi]), np.array(self.poses[lo:hi]), stamps_ns)

    def at(self, stamp_ns: int) -> tuple[np.ndarray, np.ndarray | None]:
        """Odometry pose interpolated at a stamp (clamped at the ends) and the nearest message's covariance."""
        n = len(self.stamps)
        hi = min(max(bisect.bisect_right(self.stamps, stamp_ns), 1), n - 1) if n > 1 else 0
        lo = max(hi - 1, 0)
        pose = interpolate_poses(np.array([self.stamps[lo], self.stamps[hi]]),
                                 np.array([self.poses[lo], self.poses[hi]]), np.array([stamp_ns]))[0]
        nearest = lo if abs(stamp_ns - self.stamps[lo]) <= abs(self.stamps[hi] - stamp_ns) else hi
        return pose, self.covariances[nearest]

    def attitude_at(self, stamp_ns: int) -> tuple[float, float]:
        """The base's (roll, pitch) at a stamp, interpolated linearly between the two messages around it
        (clamped at the ends)."""
        n = len(self.stamps)
        if n == 0:
            return 0.0, 0.0
        hi = min(max(bisect.bisect_right(self.stamps, stamp_ns), 1), n - 1) if n > 1 else 0
        lo = max(hi - 1, 0)
        span = self.stamps[hi] - self.stamps[lo]
        f = min(max((stamp_ns - self.stamps[lo]) / span, 0.0), 1.0) if span > 0 else 0.0
        (r0, p0), (r1, p1) = self.attitudes[lo], self.attitudes[hi]
        return r0 + f * (r1 - r0), p0 + f * (p1 - p0)

    def trajectory(self) -> Trajectory:
        return Trajectory(np.array(self.stamps, dtype=np.int64), np.array(self.poses, dtype=float).reshape(-1, 3))


class BaseOdometry:
    """The odometry of base_link from the source's: a stream whose child frame is another body frame (a
    T265's `camera_pose_frame`) is moved onto base_link through the transform between them, P_base =
    P_child * T_child_base (in 3D, so a sensor mounted pitched gives the base's heading and attitude), so
    its motions are the base's (a turn swings a sensor mounted ahead of the base on an arc). Decided per
    child frame at its first message: without a transform then (a bag's `base_footprint`, or a frame no TF
    names), the child is taken for base_link (but its roll and pitch are not: a sensor frame's include its
    unknown mounting, unless the child is the base under another name, `names_the_base`); `summary` says
    which. The message's pose covariance moves with it (first order, in
    the plane: a yaw uncertainty swings the base about the sensor)."""

    def __init__(self, tf: TfBuffer, base_link: str) -> None:
        self.tf, self.base_link = tf, base_link
        self._offsets: dict[str, np.ndarray | None] = {}  # child -> 4x4 pose of base_link in the child frame

    def convert(self, odom: Odometry) -> Odometry:
        child = odom.child_frame_id
        if not child or child == self.base_link:
            return odom
        if child not in self._offsets:
            try:
                self._offsets[child] = np.linalg.inv(self.tf.lookup(self.base_link, child, odom.stamp_ns))
            except TfLookupError:
                self._offsets[child] = None
        child_base = self._offsets[child]
        if child_base is None:  # its position and heading are taken for base_link's; its attitude, of a
            if names_the_base(self.tf, self.base_link, child):  # sensor mounted who knows how, is not the
                return odom  # body's -- unless the child is the base itself, under another name
            return replace(odom, roll=0.0, pitch=0.0)
        r_child = quat_to_matrix(quat_from_rpy(odom.roll, odom.pitch, odom.yaw))
        roll, pitch, yaw = rpy_from_matrix(r_child @ child_base[:3, :3])
        x, y = np.array([odom.x, odom.y]) + (r_child @ child_base[:3, 3])[:2]
        cov = odom.covariance
        if cov is not None:
            jac = se2_compose_jacobian(np.array([odom.x, odom.y, odom.yaw]), planar_pose(child_base))
            cov = jac @ np.asarray(cov, float) @ jac.T
        return replace(odom, child_frame_id=self.base_link, x=float(x), y=float(y), yaw=yaw, roll=roll,
                       pitch=pitch, covariance=cov)

    def summary(self) -> dict[str, Any]:
        """For report.json: each child frame other than base_link and the base's planar pose in it (None:
        taken for base_link, no transform)."""
        return {child: None if off is None else [float(v) for v in planar_pose(off)]
                for child, off in self._offsets.items()}


class TfOdometry:
    """Odometry from /tf where the source has no odometry topic (a robot that publishes its odometry only as
    the transform odom -> base_link): each dynamic transform out of the odom frame is an odometry message of
    its child, without covariance. The first child seen is kept (another would interleave two bodies)."""

    def __init__(self, odom_frame: str) -> None:
        self.odom_frame, self.child = odom_frame, None
        self.count = 0

    def convert(self, transform: Transform) -> Odometry | None:
        if transform.static or transform.parent != self.odom_frame:
            return None
        if self.child is None:
            self.child = transform.child
        if transform.child != self.child:
            return None
        self.count += 1
        roll, pitch, yaw = rpy_from_matrix(quat_to_matrix(transform.rotation))
        x, y = (float(v) for v in transform.translation[:2])
        return Odometry(transform.topic, transform.stamp_ns, transform.parent, transform.child, x, y, yaw,
                        roll=roll, pitch=pitch)

    def summary(self) -> dict[str, Any]:
        return {"topic": None, "transform": f"{self.odom_frame} -> {self.child}", "messages": self.count}


def names_the_base(tf: TfBuffer, base_link: str, child: str) -> bool:
    """Whether the odometry's child frame is the base under another name (a Spot's `body`): no transform
    names base_link, and one names the child."""
    if not child or child == base_link:
        return False
    known = tf.frames()
    return base_link not in known and child in known


def base_frame(tf: TfBuffer, base_link: str, odometry: OdometryIntegrator) -> str:
    """The frame the sensors' transforms are looked up in: base_link, or the odometry's child frame where
    that is the base under another name."""
    child = odometry.child_frame
    return child if names_the_base(tf, base_link, child) else base_link


def planar_pose(matrix: np.ndarray) -> np.ndarray:
    """(x, y, yaw) of a 4x4 transform (z, roll and pitch dropped)."""
    return np.array([matrix[0, 3], matrix[1, 3], np.arctan2(matrix[1, 0], matrix[0, 0])])


# a body rolled or pitched further than this (from the odometry) is taken for an odom frame that is not
# gravity-aligned: a legged robot on a floor does not lean 30 deg
MAX_BODY_TILT_RAD = float(np.deg2rad(30.0))
HALF_TURN_ABOUT_X = np.diag([1.0, -1.0, -1.0, 1.0])
STATE_FILE = "slam_state.npz"
OBJECTS_FILE = "objects.json"


class ScanStage:
    """Feeds scans to SLAM once odometry covers their stamp, with the laser's pose from TF."""

    def __init__(self, config: Config, slam: Slam, odometry: OdometryIntegrator, tf: TfBuffer,
                 skip: Callable[[str, str], None]) -> None:
        self.config, self.slam, self.odometry, self.tf, self.skip = config, slam, odometry, tf, skip
        self.waiting: deque[Scan] = deque()
        self.upside_down = 0  # scans of a LiDAR mounted upside down (mirrored onto the upright frame)
        self.unbounded = 0  # scans whose range_max is not above range_min (taken as no bound)
        self.deskewed = 0  # scans of a sweeping LiDAR moved to their stamp (`slam.deskew`)

    def add(self, scan: Scan) -> None:
        self.waiting.append(scan)
        self.flush()

    def waiting_at(self, stamp_ns: int) -> bool:
        """Whether a scan stamped at or before `stamp_ns` still waits (a sweep's odometry to its end)."""
        return bool(self.waiting) and self.waiting[0].stamp_ns <= stamp_ns

    def flush(self, final: bool = False) -> None:
        while self.waiting and (final or self.odometry.covers(sweep_end_ns(self.waiting[0]))):
            scan = self.waiting.popleft()
            if not self.odometry.stamps or scan.stamp_ns < self.odometry.stamps[0]:
                self.skip(scan.topic, "scan before the first odometry message")
                continue
            base = base_frame(self.tf, self.config.frames.base_link, self.odometry)
            try:
                laser_in_base = self.tf.lookup(base, scan.frame_id, scan.stamp_ns)
            except TfLookupError:
                self.skip(scan.topic, f"no transform {base} <- {scan.frame_id}")
                continue
            scan, laser_in_base, offsets = self._upright(scan, laser_in_base)
            laser = planar_pose(laser_in_base)
            odom, cov = self.odometry.at(scan.stamp_ns)
            if scan.time_increment and self.config.slam.deskew:
                scan = self._deskewed(scan, offsets, laser, odom)
            self.slam.process_scan(scan, odom, cov, laser)

    def _upright(self, scan: Scan, laser_in_base: np.ndarray) -> tuple[Scan, np.ndarray, np.ndarray]:
        """The scan counter-clockwise in an upright laser frame, bounded, and its beams' times after the
        stamp (in their new order)."""
        offsets = beam_offsets_ns(len(scan.ranges), abs(scan.time_increment))
        if scan.angle_increment < 0:  # listed clockwise: reversed
            scan, offsets = scan.ascending(), offsets[::-1]
        if laser_in_base[2, 2] < 0:  # mounted upside down: its scan is an upright frame's, mirrored
            laser_in_base, scan, offsets = laser_in_base @ HALF_TURN_ABOUT_X, scan.mirrored(), offsets[::-1]
            self.upside_down += 1
        if not scan.range_max > scan.range_min:  # unset (0): no bound but the SLAM's max_laser_range_m
            scan = replace(scan, range_max=float("inf"))
            self.unbounded += 1
        return scan, laser_in_base, offsets

    def _deskewed(self, scan: Scan, offsets: np.ndarray, laser: np.ndarray, odom: np.ndarray) -> Scan:
        """The scan as the laser saw it at its stamp (`deskew`): each beam moved by the odometry's motion
        between the stamp and its own time (`offsets` after the stamp)."""
        beam_poses = se2_between(odom, self.odometry.poses_at(scan.stamp_ns + offsets))
        ranges = np.asarray(scan.ranges, float)
        with np.errstate(invalid="ignore"):
            valid = np.isfinite(ranges) & (ranges > scan.range_min) & (ranges < scan.range_max)
        self.deskewed += 1
        moved, angles = deskew_beams(ranges, scan.angles, laser, beam_poses, valid)
        return replace(scan, time_increment=0.0, ranges=moved, beam_angles=angles)


class CameraStage:
    """Pairs each frame's detections (from /detections, or the detector on the colour image) with its aligned
    depth, the intrinsics and the robot pose at the image stamp, and feeds the semantic mapper."""

    DEPTH_TOLERANCE_NS = 20_000_000  # aligned depth carries the colour stamp; allow small re-stamping
    DEPTH_KEEP_NS = 2_000_000_000

    def __init__(self, config: Config, slam: Slam, odometry: OdometryIntegrator, tf: TfBuffer,
                 mapper: SemanticMapper, skip: Callable[[str, str], None], detector=None) -> None:
        self.config, self.slam, self.odometry, self.tf, self.mapper = config, slam, odometry, tf, mapper
        self.skip, self.detector = skip, detector
        self.scans: ScanStage | None = None  # a frame waits for the scans before it (its LiDAR returns)
        self.info: CameraInfo | None = None
        self.depths: deque[Depth] = deque()
        self.waiting: deque[Detections] = deque()
        self._graph_version = 0
        self.detector_s = 0.0
        self._rectifier: tuple[tuple, Rectifier | None] | None = None  # (intrinsics key, rectifier)
        self.rectified_frames = 0
        self._leveller: tuple[tuple, Leveller] | None = None  # (intrinsics and mounting key, leveller)
        self.levelled_frames = 0
        self.tilt_deg: float | None = None  # the camera's optical axis below level (last frame), degrees
        self.depth_info: CameraInfo | None = None  # the depth camera's (unaligned depth)
        self.register_unaligned = False  # the source has no aligned depth: register the depth camera's
        self._registration = DepthRegistration()
        self.registered_frames = 0
        self.attitude_frames = 0  # frames whose camera was turned by the body's roll and pitch
        self.attitude_ignored_frames = 0  # ... whose attitude was beyond MAX_BODY_TILT_RAD, not used
        self.max_body_tilt_rad = 0.0

    def add_image(self, image: Image) -> None:
        if self.detector is None:
            return
        t0 = time.perf_counter()
        self.add_detections(self.detector.detect(image.rgb, image.stamp_ns, image.frame_id,
                                                 self.config.topics.detections))
        self.detector_s += time.perf_counter() - t0

    def add_detections(self, detections: Detections) -> None:
        self.waiting.append(detections)
        self.flush()

    def add_unaligned_depth(self, depth: Depth) -> None:
        """A depth camera's own depth image, registered to the colour camera (`semantic.register`) where the
        source has no aligned depth; needs both cameras' intrinsics and the transform between them."""
        if not self.register_unaligned:
            return
        if self.info is None or self.depth_info is None:
            return self.skip(depth.topic, "no camera_info of the colour or depth camera yet")
        frame = depth.frame_id or self.depth_info.frame_id
        try:
            t_colour_depth = self.tf.lookup(self.info.frame_id, frame, depth.stamp_ns)
        except TfLookupError:
            return self.skip(depth.topic, f"no transform {self.info.frame_id} <- {frame}")
        self.registered_frames += 1
        self.add_depth(self._registration(depth, self.depth_info, self.info, t_colour_depth))

    def add_depth(self, depth: Depth) -> None:
        self.depths.append(depth)
        while self.depths and self.depths[0].stamp_ns < depth.stamp_ns - self.DEPTH_KEEP_NS:
            self.depths.popleft()
        self.flush()

    def _depth_for(self, stamp_ns: int) -> Depth | None:
        best = min(self.depths, key=lambda d: abs(d.stamp_ns - stamp_ns), default=None)
        return best if best is not None and abs(best.stamp_ns - stamp_ns) <= self.DEPTH_TOLERANCE_NS else None

    def flush(self, final: bool = False) -> None:
        self.reanchor_if_moved()
        while self.waiting:
            dets = self.waiting[0]
            depth = self._depth_for(dets.stamp_ns)
            depth_passed = bool(self.depths) and self.depths[-1].stamp_ns > dets.stamp_ns + self.DEPTH_TOLERANCE_NS
            ready = (self.odometry.covers(dets.stamp_ns) and (depth is not None or depth_passed)
                     and not (self.scans is not None and self.scans.waiting_at(dets.stamp_ns)))
            if not (ready or final):
                return
            self.waiting.popleft()
            self._process(dets, depth)

    def _process(self, dets: Detections, depth: Depth | None) -> None:
        topic = dets.topic
        if depth is None:
            return self.skip(topic, "no aligned depth image")
        if self.info is None:
            return self.skip(topic, "no camera_info yet")
        if not self.odometry.stamps or dets.stamp_ns < self.odometry.stamps[0]:
            return self.skip(topic, "frame before the first odometry message")
        odom, _ = self.odometry.at(dets.stamp_ns)
        located = self.slam.pose_at(odom)
        if located is None:
            return self.skip(topic, "frame before the first keyframe")
        frame = dets.frame_id or self.info.frame_id
        base = base_frame(self.tf, self.config.frames.base_link, self.odometry)
        try:
            t_base_optical = self.tf.lookup(base, frame, dets.stamp_ns)
        except TfLookupError:
            return self.skip(topic, f"no transform {base} <- {frame}")
        base_pose, keyframe, keyframe_pose = located
        t_base_optical = self._with_body_attitude(t_base_optical, dets.stamp_ns)
        info, rectifier = self.info, self.rectifier()
        if rectifier is not None:  # a distorted camera, seen as its pinhole from here on
            dets, depth, info = rectifier.detections(dets), rectifier.depth(depth), rectifier.pinhole
            self.rectified_frames += 1
        self.tilt_deg = float(np.degrees(np.arcsin(np.clip(-t_base_optical[2, 2], -1.0, 1.0))))
        leveller = self.leveller(info, t_base_optical) if needs_levelling(t_base_optical) else None
        if leveller is not None:  # a camera turned down, seen as the level one from here on
            dets, depth, info, t_base_optical = (leveller.detections(dets), leveller.depth(depth),
                                                 leveller.level_info, leveller.t_base_level)
            self.levelled_frames += 1
        self.mapper.add_frame(dets, depth, info, t_base_optical, base_pose, keyframe, keyframe_pose,
                              self.slam.latest_scan)

    def _with_body_attitude(self, t_base_optical: np.ndarray, stamp_ns: int) -> np.ndarray:
        """The camera in the gravity-aligned frame of base_link's heading at its origin: the static transform
        turned by the base's roll and pitch from the odometry at the image stamp (`semantic.body_attitude`; a
        VIO's odom frame is gravity-aligned). An attitude beyond `MAX_BODY_TILT_RAD` is taken for an odom
        frame that is not, and not used (counted)."""
        if not self.config.semantic.body_attitude:
            return t_base_optical
        roll, pitch = self.odometry.attitude_at(stamp_ns)
        if roll == 0.0 and pitch == 0.0:
            return t_base_optical
        tilt = max(abs(roll), abs(pitch))
        if not tilt <= MAX_BODY_TILT_RAD:
            self.attitude_ignored_frames += 1
            return t_base_optical
        self.attitude_frames += 1
        self.max_body_tilt_rad = max(self.max_body_tilt_rad, tilt)
        return tilt_matrix(roll, pitch) @ t_base_optical

    def rectifier(self) -> Rectifier | None:
        """The current intrinsics' rectifier (built once per set of intrinsics); None for a pinhole camera or
        a distortion model OpenCV does not model (then taken as pinhole: `camera_summary` says so)."""
        info = self.info
        if info is None or not is_distorted(info):
            return None
        key = (info.distortion_model, info.width, info.height, *np.ravel(info.k), *np.ravel(info.d))
        if self._rectifier is None or self._rectifier[0] != key:
            self._rectifier = (key, Rectifier(info) if info.distortion_model in SUPPORTED else None)
        return self._rectifier[1]

    def leveller(self, info: CameraInfo, t_base_optical: np.ndarray) -> Leveller:
        """The level camera of these intrinsics and this mounting (built once per pair)."""
        key = (info.width, info.height, *np.ravel(info.k), *np.round(np.ravel(t_base_optical[:3, :3]), 9))
        if self._leveller is None or self._leveller[0] != key:
            self._leveller = (key, Leveller(info, t_base_optical))
        return self._leveller[1]

    def camera_summary(self) -> dict[str, Any]:
        """For report.json: the distortion model, whether frames were rectified, and how many."""
        info = self.info
        distorted = info is not None and is_distorted(info)
        return {"distortion_model": None if info is None else info.distortion_model,
                "distorted": distorted, "rectified_frames": self.rectified_frames,
                "tilt_deg": self.tilt_deg, "levelled_frames": self.levelled_frames,
                "registered_depth_frames": self.registered_frames,
                "body_attitude": {"enabled": self.config.semantic.body_attitude,
                                  "frames": self.attitude_frames,
                                  "max_tilt_deg": float(np.degrees(self.max_body_tilt_rad)),
                                  "ignored_frames": self.attitude_ignored_frames,
                                  "limit_deg": float(np.degrees(MAX_BODY_TILT_RAD))},
                "unsupported_model": distorted and info.distortion_model not in SUPPORTED}

    def reanchor_if_moved(self) -> None:
        """Objects ride on their keyframes: re-express them whenever the graph was re-optimised."""
        if self.slam.graph_version != self._graph_version:
            self._graph_version = self.slam.graph_version
            self.mapper.reanchor(self.slam.keyframe_poses())


@dataclass
class RunResult:
    """What a run produced: the estimated trajectories and the report written beside them."""

    out_dir: Path
    odometry: Trajectory
    trajectory: Trajectory
    keyframes: Trajectory
    report: dict[str, Any]


def corrected_trajectory(odom: Trajectory, scan_stamps: np.ndarray, scan_poses: np.ndarray,
                         scan_odom: np.ndarray, query_ns: np.ndarray) -> np.ndarray:
    """Map poses at the query stamps: the map->odom correction C = T_map ⊕ O⁻¹ known at every scan is
    interpolated between scans and applied to the odometry there (REP-105's map -> odom -> base_link)."""
    if len(scan_stamps) == 0:
        return odom.at(query_ns)
    corrections = se2_compose(scan_poses, se2_inverse(scan_odom))
    order = np.argsort(scan_stamps, kind="stable")
    c = interpolate_poses(scan_stamps[order], corrections[order], query_ns)
    return se2_compose(c, odom.at(query_ns))


def graph_as_g2o(graph: PoseGraph) -> PoseGraphData:
    """The pose graph in g2o terms: optimised vertices and every constraint with its information matrix."""
    poses = graph.poses()
    return PoseGraphData({i: tuple(map(float, p)) for i, p in enumerate(poses)},
                         [G2oEdge(c.i, c.j, c.measurement, c.information) for c in graph.constraints], fixed=[0])


@dataclass
class Outputs:
    """What `write_outputs` wrote and computed."""

    files: list[str]
    trajectory: Trajectory
    keyframes: Trajectory
    timings: dict[str, float]
    costs: tuple[float, float] | None  # (initial, final) of the batch optimisation


def write_outputs(out_dir: Path, cfg: Config, slam: Slam, odom: Trajectory,
                  mapper: SemanticMapper | RestoredObjects | None = None, chordal: bool = False) -> Outputs:
    """Finish the SLAM run (batch optimisation, also from a chordal start with `chordal`), re-anchor the
    objects, and write the trajectory, keyframes, map, graph, state and objects. Shared by `graphmap run`
    and `graphmap optimize RUN_DIR`."""
    timings: dict[str, float] = {}
    t0 = time.perf_counter()
    costs = slam.finish(chordal=chordal)
    timings["slam_finish"] = time.perf_counter() - t0
    scan_stamps = np.array(slam.scan_stamps, dtype=np.int64)
    stamps = np.unique(np.concatenate([odom.stamps_ns, scan_stamps]))
    trajectory = Trajectory(stamps, corrected_trajectory(odom, scan_stamps, slam.scan_poses(),
                                                         np.array(slam.scan_odom).reshape(-1, 3), stamps))
    keyframes = Trajectory(np.array([k.stamp_ns for k in slam.keyframes], dtype=np.int64), slam.keyframe_poses())
    objects = []
    if mapper is not None:
        mapper.reanchor(keyframes.poses)
        objects = mapper.objects()

    t0 = time.perf_counter()
    occ_cfg = cfg.slam.occupancy
    occupancy = OccupancyParams(cfg.slam.map_resolution_m, occ_cfg.log_odds_hit, occ_cfg.log_odds_miss,
                                occ_cfg.occupied_thresh, occ_cfg.free_thresh)
    rays = [scan_rays(k.scan.ranges, k.scan.angles, se2_compose(pose, k.laser_in_base), k.scan.range_min,
                      min(k.scan.range_max, cfg.slam.max_laser_range_m), occ_cfg.missing_ray_m)
            for k, pose in zip(slam.keyframes, keyframes.poses)]
    grid = render_occupancy(rays, occupancy)
    timings["occupancy"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    write_tum(out_dir / "trajectory.tum", trajectory.stamps_ns, trajectory.poses)
    write_tum(out_dir / "keyframes.tum", keyframes.stamps_ns, keyframes.poses)
    trinary = grid.trinary(occupancy)
    write_map_server(out_dir / "map", trinary, grid.resolution, grid.origin, occupancy.occupied_thresh,
                     occupancy.free_thresh)
    write_map_png(out_dir / "map.png", trinary, grid.resolution, grid.origin, trajectory.poses[:, :2],
                  keyframes.poses[:, :2], objects=[(o.x, o.y, f"{o.class_id} {o.hits}") for o in objects],
                  footprints=[(o.x, o.y, f.yaw, f.length, f.width) for o in objects
                              if (f := o.footprint) is not None])
    write_g2o(out_dir / "graph.g2o", graph_as_g2o(slam.graph))
    slam.save(out_dir / STATE_FILE)
    files = ["trajectory.tum", "keyframes.tum", "map.pgm", "map.yaml", "map.png", "graph.g2o", STATE_FILE]
    if mapper is not None:
        stamp = int(trajectory.stamps_ns[-1]) if len(trajectory) else 0
        atomic_write_json(out_dir / OBJECTS_FILE, objects_to_json(objects, stamp, mapper.removed()))
        files.append(OBJECTS_FILE)
    timings["write"] = time.perf_counter() - t0
    return Outputs(files, trajectory, keyframes, timings, costs)


class Pipeline:
    """Runs every stage over one source and writes the run directory."""

    def __init__(self, config: Config) -> None:
        self.config = config

    def run(self, source: Source, out_dir: Path, on_record: Callable[[Record], None] | None = None) -> RunResult:
        """Process the whole source; `on_record` is called after each record (progress display)."""
        cfg = self.config
        topics = getattr(source, "topics", cfg.topics)  # a bag's, with image_transport topics it records
        summary = source.summary()  # the bag's index: read once
        present = {s.topic for s in summary if s.count > 0}
        # no odometry topic: the transform odom -> base_link on /tf is the odometry
        from_tf = topics.odom not in present and topics.tf in present
        tf_odometry = TfOdometry(cfg.frames.odom) if from_tf else None
        require_topics(source, [topics.tf if tf_odometry else topics.odom], summary)
        wall_start = time.perf_counter()
        monitor, odometry = StreamMonitor(), OdometryIntegrator()
        tf = TfBuffer(cache_duration_ns=None)
        for ext in cfg.extrinsics:  # fallback; the source's /tf_static overrides
            tf.add_static(ext.parent, ext.child, ext.xyz, ext.rpy)
        base_odometry = BaseOdometry(tf, cfg.frames.base_link)
        slam = Slam(cfg.slam)
        def skip(topic: str, reason: str) -> None:
            source.skips.add(topic, reason)  # the counter of the pass being read: each pass has its own

        scans = ScanStage(cfg, slam, odometry, tf, skip)
        mapper = SemanticMapper(cfg.semantic)
        detector = None
        if cfg.detector.model is not None:
            from graphmap.semantic.detector import Detector

            detector = Detector(Path(cfg.detector.model), cfg.detector)
        camera = CameraStage(cfg, slam, odometry, tf, mapper, skip, detector)
        camera.scans = scans
        camera.register_unaligned = topics.depth_image not in present and topics.depth_unaligned in present
        timings: dict[str, float] = defaultdict(float)

        read_start = time.perf_counter()
        for record in source.records():
            t0 = time.perf_counter()
            monitor.add(record)
            as_odometry = (tf_odometry.convert(record) if tf_odometry is not None
                           and isinstance(record, Transform) and record.topic == topics.tf else None)
            if as_odometry is not None or isinstance(record, Odometry) and record.topic == topics.odom:
                if as_odometry is not None:
                    tf.add(record)
                odometry.add(base_odometry.convert(as_odometry or record))
                scans.flush()
                camera.flush()
            elif isinstance(record, Scan) and record.topic == topics.scan:
                scans.add(record)
            elif isinstance(record, Transform) and record.topic in (topics.tf, topics.tf_static):
                tf.add(record)
            elif isinstance(record, Detections) and record.topic == topics.detections and detector is None:
                camera.add_detections(record)
            elif isinstance(record, Depth) and record.topic == topics.depth_image:
                camera.add_depth(record)
            elif isinstance(record, CameraInfo) and record.topic == topics.camera_info:
                camera.info = record
            elif isinstance(record, Depth) and record.topic == topics.depth_unaligned:
                camera.add_unaligned_depth(record)
            elif isinstance(record, CameraInfo) and record.topic == topics.depth_camera_info:
                camera.depth_info = record
            elif isinstance(record, Image) and record.topic == topics.color_image:
                camera.add_image(record)
            timings["slam_online"] += time.perf_counter() - t0
            if on_record is not None:
                on_record(record)
        scans.flush(final=True)
        camera.flush(final=True)
        timings["read"] = time.perf_counter() - read_start - timings["slam_online"]
        odom_traj = odometry.trajectory()
        if len(odom_traj) == 0 and tf_odometry is not None:
            raise InputError(f"{source.path}: no topic {topics.odom}, and {topics.tf} has no transform out "
                             f"of frame {cfg.frames.odom!r} to take for odometry")
        if len(odom_traj) == 0:
            raise InputError(f"{source.path}: topic {topics.odom} has no readable odometry message")

        out = write_outputs(out_dir, cfg, slam, odom_traj, mapper)
        timings.update(out.timings)
        if detector is not None:
            timings["detector"] = camera.detector_s
        write_tum(out_dir / "odometry.tum", odom_traj.stamps_ns, odom_traj.poses)
        wall = time.perf_counter() - wall_start

        report = self._report(source, summary, monitor, odom_traj, out.trajectory, slam, dict(timings), wall)
        report["odometry"]["child_frames"] = base_odometry.summary()
        report["odometry"]["base_frame"] = base_frame(tf, cfg.frames.base_link, odometry)
        report["slam"]["upside_down_scans"] = scans.upside_down
        report["slam"]["scans_without_range_max"] = scans.unbounded
        report["slam"]["deskewed_scans"] = scans.deskewed
        report["odometry"]["source"] = tf_odometry.summary() if tf_odometry else {"topic": topics.odom}
        report["semantic"] = {**asdict(mapper.stats), "class_labels": mapper.vocabulary.summary(),
                              "camera": camera.camera_summary(), "objects": len(mapper.objects()),
                              "anchoring": cfg.semantic.anchoring, "mode": cfg.semantic.mode,
                              "detections_from": "detector" if detector is not None else topics.detections}
        report["outputs"] = ["odometry.tum", *out.files, "config.yaml", "report.json"]
        atomic_write_text(out_dir / "config.yaml", yaml.safe_dump(cfg.model_dump(), sort_keys=False))
        atomic_write_json(out_dir / "report.json", report)
        return RunResult(out_dir, odom_traj, out.trajectory, out.keyframes, report)

    def _report(self, source: Source, summary: list[TopicSummary], monitor: StreamMonitor, odom: Trajectory,
                trajectory: Trajectory, slam: Slam, timings: dict[str, float], wall: float) -> dict[str, Any]:
        summaries = {s.topic: s for s in summary}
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
        st = slam.stats
        return {
            "graphmap_version": __version__,
            "source": str(source.path),
            "topics": topics,
            "topics_substituted": dict(getattr(source, "substituted_topics", {})),
            "reorder": ({"window_s": source.window_ns / 1e9, "log_lag_s": source.log_lags,
                         "clock_offset_s": source.clock_offset_ns / 1e9}
                        if hasattr(source, "log_lags") else None),
            "records_read": int(sum(len(s) for s in monitor.stamps.values())),
            "records_skipped": int(source.skips.total()),
            "data_duration_s": duration,
            "wall_time_s": wall,
            "real_time_factor": duration / wall if wall > 0 else None,
            "timings_s": {**timings, **{f"slam.{k}": v for k, v in st.timings_s.items()}},
            "odometry": {"poses": len(odom), "path_length_m": odom.path_length()},
            "trajectory": {"poses": len(trajectory), "estimator": "pose graph" if len(slam.graph) else "odometry",
                           "path_length_m": trajectory.path_length()},
            "slam": slam_summary(slam),
        }


def slam_summary(slam: Slam) -> dict[str, Any]:
    """Counters of the SLAM run for report.json."""
    st = slam.stats
    latency = np.array(st.keyframe_latency_s) if st.keyframe_latency_s else np.zeros(1)
    constraints: dict[str, int] = defaultdict(int)
    for c in slam.graph.constraints:
        constraints[c.kind] += 1
    return {
                "scans": st.scans,
                "keyframes": len(slam.keyframes),
                "matches_valid": st.matches_valid,
                "matches_rejected": st.matches_rejected,
                "constraints": dict(constraints),
                "loop_searches": st.loop_searches,
                "loop_candidates": st.loop_candidates,
                "loops_accepted": st.loops_accepted,
                "loops_along_line": st.loops_along_line,
                "loops_rejected": st.loops_rejected,
                "loop_closures": [{"stamp_ns": t, "keyframe": k, "moved_m": m} for t, k, m in st.loop_closures],
                "odometry_scale": slam.odometry_scale.summary(),
                "keyframe_latency_ms": {"p50": float(np.percentile(latency, 50) * 1e3),
                                        "p95": float(np.percentile(latency, 95) * 1e3),
                                        "max": float(latency.max() * 1e3)},
    }
