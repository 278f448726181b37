"""Run the simulator: records in stamp order, written to a ROS 2 bag (mcap) plus ground truth.

`Simulation` generates every message on demand (each frame has its own seeded random stream, so any
frame can be regenerated alone); `simulate` writes them atomically into an output directory.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from graphmap.config import Config, load_config
from graphmap.deskew import beam_offsets_ns
from graphmap.errors import GraphmapError
from graphmap.geometry import quat_from_rpy, tilt_matrix
from graphmap.io.atomic import atomic_write_json, atomic_write_text
from graphmap.io.tum import write_tum
from graphmap.records import CameraInfo, Depth, Detections, Image, Odometry, Record, Scan, Transform
from graphmap.sim.camera import CameraModel, colour_image, measured_depth
from graphmap.sim.detector import DetectorModel, FrameTruth, detect
from graphmap.sim.sensors import (
    BASE_HEIGHT_M, NS, BodySway, LidarModel, OdometryModel, add_range_noise, draw_odometry_errors,
    integrate_odometry, laser_ranges_clean, mounting_from_config, sensor_pose, stream_stamps,
)
from graphmap.sim.trajectory import MotionLimits, build_trajectory
from graphmap.sim.views import render_view
from graphmap.sim.office import corridor_loop_world, office_world
from graphmap.sim.world import World, default_world, twin_rooms_world

T0_NS = 1_700_000_000 * NS
BAG_NAME = "sample.mcap"
DEPTH_CAMERA = CameraModel(hfov_deg=87.0)  # a D435's depth camera: the colour one's resolution, a wider view
DEPTH_BASELINE_M = 0.015  # its optical centre to the left of the colour camera's (REP-103 +y of camera_link)
DEPTH_FRAME = "camera_depth_optical_frame"
MAX_SWAY_RAD = float(np.deg2rad(15.0))  # the body's roll and pitch at most (a walking quadruped's: a few deg)
MIN_FRAMES_IN_VIEW = 10  # an object in view fewer frames is "observable": false in the ground truth
WORLDS = {"default": default_world, "twin_rooms": twin_rooms_world, "office": office_world,
          "corridor_loop": corridor_loop_world}


@dataclass(frozen=True)
class SimParams:
    """Everything the simulation depends on besides the seed, duration, world and config."""

    t0_ns: int = T0_NS
    lidar: LidarModel = LidarModel()
    odometry: OdometryModel = OdometryModel()
    camera: CameraModel = CameraModel()
    detector: DetectorModel = DetectorModel()
    sway: BodySway = BodySway()
    # the depth stream: None, aligned to colour (`topics.depth_image`, as the driver's align_depth); a
    # camera model: the depth camera's own image (`topics.depth_unaligned`, the left infrared camera's view,
    # DEPTH_BASELINE_M beside the colour camera) and its camera_info
    depth_camera: CameraModel | None = None
    limits: MotionLimits = MotionLimits()
    trajectory_rate_hz: float = 200.0
    odom_offset_s: float = 0.003
    lidar_offset_s: float = 0.041
    camera_offset_s: float = 0.017
    jitter_s: float = 0.002
    compress: bool = True  # zstd chunk compression of the mcap


@dataclass(frozen=True)
class TfMessage:
    """One tf2_msgs/TFMessage: several transforms under one stamp."""

    topic: str
    stamp_ns: int
    transforms: tuple[Transform, ...]
    static: bool


Message = Record | TfMessage


@dataclass(frozen=True)
class CameraFrame:
    """The four messages of one camera frame (same stamp) and the detections' truth."""

    info: CameraInfo
    image: Image
    depth: Depth
    detections: Detections
    truth: FrameTruth
    depth_info: CameraInfo | None = None  # the depth camera's, when the depth is its own (unaligned)


@dataclass(frozen=True)
class SimResult:
    """What `simulate` wrote."""

    out_dir: Path
    bag_path: Path
    ground_truth_tum: Path
    ground_truth_json: Path
    detections_truth_json: Path
    message_counts: dict[str, int]  # messages per topic (a TFMessage counts once)
    duration_s: float
    seed: int
    elapsed_s: float = 0.0
    bag_bytes: int = 0


# event kinds, in the order they are emitted at equal stamps
_ODOM, _SCAN, _CAMERA = 0, 1, 2


class Simulation:
    """A deterministic robot run through a world; generates the input-contract messages."""

    def __init__(self, world: World, config: Config, duration_s: float, seed: int = 0,
                 params: SimParams = SimParams()) -> None:
        if not duration_s > 0:
            raise GraphmapError(f"simulation duration must be positive, got {duration_s}")
        if not 0.0 <= params.sway.amplitude_rad <= MAX_SWAY_RAD:
            raise GraphmapError(f"body sway must be within 0 .. {np.rad2deg(MAX_SWAY_RAD):.0f} deg, got "
                                f"{np.rad2deg(params.sway.amplitude_rad):g}")
        self.world, self.config, self.params = world, config, params
        self.duration_s, self.seed = duration_s, seed
        self.topics, self.frames = config.topics, config.frames
        self.mounting = mounting_from_config(config)
        self.trajectory = build_trajectory(world.route, duration_s, params.limits, params.trajectory_rate_hz)
        p, t0 = params, params.t0_ns
        self.odom_stamps = stream_stamps(t0, duration_s, p.odometry.rate_hz, p.odom_offset_s, p.jitter_s,
                                         np.random.default_rng([seed, 0, 0]))
        self.scan_stamps = stream_stamps(t0, duration_s, p.lidar.rate_hz, p.lidar_offset_s, p.jitter_s,
                                         np.random.default_rng([seed, 0, 1]))
        self.camera_stamps = stream_stamps(t0, duration_s, p.camera.rate_hz, p.camera_offset_s, p.jitter_s,
                                           np.random.default_rng([seed, 0, 2]))
        self.true_odom_poses = self.true_pose(self.odom_stamps)
        odom_rng = np.random.default_rng([seed, 1])
        self.odometry_errors = draw_odometry_errors(p.odometry, odom_rng)
        self.odom_poses = integrate_odometry(self.true_odom_poses, self.odom_stamps, p.odometry,
                                             self.odometry_errors, odom_rng)
        sway_rng = np.random.default_rng([seed, 5])
        self.sway_phases = sway_rng.uniform(0.0, 2.0 * np.pi, 4)
        self.attitude_bias = (sway_rng.normal(0.0, p.sway.attitude_bias_sigma_rad, 2)
                              if p.sway.amplitude_rad > 0 else np.zeros(2))

    def seconds(self, stamp_ns: int | np.ndarray) -> float | np.ndarray:
        return (np.asarray(stamp_ns) - self.params.t0_ns) / NS

    def true_pose(self, stamp_ns: int | np.ndarray) -> np.ndarray:
        """True base_link pose(s) (x, y, yaw) in the map at stamps."""
        return self.trajectory.pose_at(self.seconds(stamp_ns))

    def true_attitude(self, stamp_ns: int) -> tuple[float, float]:
        """True (roll, pitch) of base_link at a stamp (0, 0 for a level body)."""
        if self.params.sway.amplitude_rad <= 0:
            return 0.0, 0.0
        roll, pitch = self.params.sway.attitude(float(self.seconds(stamp_ns)), self.sway_phases)
        return float(roll), float(pitch)

    # ------------------------------------------------------------------ messages

    def static_transforms(self) -> TfMessage:
        """base_link->laser, base_link->camera_link, camera_link->optical, from the config's extrinsics."""
        t0 = self.params.t0_ns
        tfs = tuple(
            Transform(self.topics.tf_static, t0, e.parent, e.child, np.array(e.xyz, float),
                      quat_from_rpy(*e.rpy), True)
            for e in self.mounting.extrinsics
        )
        if self.params.depth_camera is not None:  # camera_link -> the depth camera's optical frame
            optical = self.mounting.optical_extrinsic
            tfs += (Transform(self.topics.tf_static, t0, optical.parent, DEPTH_FRAME,
                              np.array(optical.xyz, float) + [0.0, DEPTH_BASELINE_M, 0.0],
                              quat_from_rpy(*optical.rpy), True),)
        return TfMessage(self.topics.tf_static, t0, tfs, True)

    def odometry(self, i: int) -> tuple[Odometry, TfMessage]:
        """The i-th odometry message and its odom->base_link transform on /tf."""
        stamp = int(self.odom_stamps[i])
        x, y, yaw = (float(v) for v in self.odom_poses[i])
        roll, pitch = np.array(self.true_attitude(stamp)) + self.attitude_bias
        cov = np.diag(self.params.odometry.covariance_diag)
        odom = Odometry(self.topics.odom, stamp, self.frames.odom, self.frames.base_link, x, y, yaw, cov,
                        float(roll), float(pitch))
        tf = Transform(self.topics.tf, stamp, self.frames.odom, self.frames.base_link, np.array([x, y, 0.0]),
                       quat_from_rpy(float(roll), float(pitch), yaw))
        return odom, TfMessage(self.topics.tf, stamp, (tf,), False)

    def scan(self, i: int) -> Scan:
        """The i-th laser scan: instantaneous at its stamp, or swept (beam k at stamp + k time_increment,
        the world's objects where they were at the stamp)."""
        stamp = int(self.scan_stamps[i])
        lidar = self.params.lidar
        beams = stamp + beam_offsets_ns(lidar.n_beams, lidar.time_increment)
        laser = sensor_pose(self.true_pose(beams if lidar.sweep else stamp), self.mounting.laser_in_base)
        t_s = float(self.seconds(stamp))
        clean = laser_ranges_clean(self.world, laser, self.mounting.laser_z, t_s, lidar)
        ranges = add_range_noise(clean, lidar, np.random.default_rng([self.seed, 2, i]))
        return Scan(self.topics.scan, stamp, self.frames.laser, float(lidar.angle_min),
                    float(lidar.angle_increment), lidar.range_min, lidar.range_max, ranges,
                    float(lidar.time_increment))

    def map_to_optical(self, stamp_ns: int) -> np.ndarray:
        """4x4 pose of the camera optical frame in the map at a stamp."""
        x, y, yaw = self.true_pose(stamp_ns)
        t = np.eye(4)
        c, s = np.cos(yaw), np.sin(yaw)
        t[:2, :2] = [[c, -s], [s, c]]
        t[:3, 3] = (x, y, BASE_HEIGHT_M)
        roll, pitch = self.true_attitude(stamp_ns)
        if roll or pitch:
            t = t @ tilt_matrix(roll, pitch)
        return t @ self.mounting.base_to_optical

    def camera_frame(self, i: int) -> CameraFrame:
        """CameraInfo, colour, aligned depth and detections of the i-th camera frame (one stamp)."""
        stamp = int(self.camera_stamps[i])
        cam, frame = self.params.camera, self.frames.camera_optical
        t_s = float(self.seconds(stamp))
        map_to_optical = self.map_to_optical(stamp)
        r = render_view(self.world, map_to_optical, t_s, cam)
        dets, truth = detect(self.world, r, map_to_optical, t_s, cam, self.params.detector,
                             np.random.default_rng([self.seed, 4, i]))
        depth_cam, depth_info = self.params.depth_camera, None
        if depth_cam is None:
            depth = measured_depth(r, cam, np.random.default_rng([self.seed, 3, i]))
            depth_msg = Depth(self.topics.depth_image, stamp, frame, depth)
        else:  # the depth camera's own view, beside the colour camera (same orientation)
            beside = np.eye(4)
            beside[0, 3] = -DEPTH_BASELINE_M  # optical x is to the right
            rd = render_view(self.world, map_to_optical @ beside, t_s, depth_cam)
            depth_msg = Depth(self.topics.depth_unaligned, stamp, DEPTH_FRAME,
                              measured_depth(rd, depth_cam, np.random.default_rng([self.seed, 3, i])))
            depth_info = CameraInfo(self.topics.depth_camera_info, stamp, DEPTH_FRAME, depth_cam.width,
                                    depth_cam.height, depth_cam.k, np.zeros(5))
        return CameraFrame(
            CameraInfo(self.topics.camera_info, stamp, frame, cam.width, cam.height, cam.k, np.zeros(5)),
            Image(self.topics.color_image, stamp, frame, colour_image(self.world, r)),
            depth_msg,
            Detections(self.topics.detections, stamp, frame, dets),
            truth,
            depth_info,
        )

    def events(self) -> list[tuple[int, int, int]]:
        """(stamp, kind, index) of every sensor event, in emission order."""
        ev = [(int(s), _ODOM, i) for i, s in enumerate(self.odom_stamps)]
        ev += [(int(s), _SCAN, i) for i, s in enumerate(self.scan_stamps)]
        ev += [(int(s), _CAMERA, i) for i, s in enumerate(self.camera_stamps)]
        return sorted(ev)

    def messages(self, truths: list[tuple[int, FrameTruth]] | None = None) -> Iterator[Message]:
        """Every message in stamp order (static TF first); camera-frame truths go to `truths` if given."""
        yield self.static_transforms()
        for _, kind, i in self.events():
            if kind == _ODOM:
                yield from self.odometry(i)
            elif kind == _SCAN:
                yield self.scan(i)
            else:
                f = self.camera_frame(i)
                if truths is not None:
                    truths.append((f.info.stamp_ns, f.truth))
                yield from (f.info, f.image)
                if f.depth_info is not None:
                    yield f.depth_info
                yield from (f.depth, f.detections)


# ---------------------------------------------------------------------- output


def _default_mode() -> int:
    """Directory mode the umask gives (mkdtemp/mkstemp create private 0700/0600 entries)."""
    umask = os.umask(0o022)
    os.umask(umask)
    return 0o777 & ~umask


def _prepare_out_dir(out_dir: Path) -> None:
    if out_dir.exists() and (not out_dir.is_dir() or any(out_dir.iterdir())):
        raise GraphmapError(
            f"{out_dir}: output directory exists and is not empty; remove it or pick another path"
        )


def _ground_truth(sim: Simulation, counts: dict[str, int], truths: list[tuple[int, FrameTruth]]) -> dict:
    w, p, t0 = sim.world, sim.params, sim.params.t0_ns
    end_ns = t0 + int(round(sim.duration_s * NS))
    depth = sim.config.semantic.depth
    in_view: Counter[int] = Counter(  # frames with the object in view: visible enough, within the depth gate
        j for _, t in truths for j, (_, z, _, _) in t.visible.items() if depth.min_m <= z <= depth.max_m)
    objects = []
    for o in w.objects:
        entry = {"id": o.id, "class": o.class_id, "x": o.x, "y": o.y, "z": o.height / 2, "yaw": o.yaw,
                 "shape": o.shape, "size": [o.length, o.width, o.height], "radius": o.radius,
                 "colour": list(o.colour), "static": o.static, "frames_in_view": in_view[o.id],
                 "observable": in_view[o.id] >= MIN_FRAMES_IN_VIEW}
        if not o.static:
            entry.update(path=[list(q) for q in o.path], speed_mps=o.speed_mps, motion="ping-pong",
                         t_start_ns=t0, t_end_ns=end_ns)
        objects.append(entry)
    artefacts = Counter(d.kind for _, t in truths for d in t.detections)
    artefacts["missed"] = sum(len(t.missed) for _, t in truths)
    cam = p.camera
    return {
        "format": "graphmap-sim-ground-truth/1",
        "world": w.name, "seed": sim.seed, "duration_s": sim.duration_s, "t0_ns": t0,
        "frame_note": "map = odom at t0 = world frame; the robot starts at the origin heading +x",
        "walls": w.walls.tolist(), "wall_height_m": w.wall_height,
        "rooms": {k: list(v) for k, v in w.rooms.items()},
        "route": w.route.tolist(), "objects": objects,
        "robot": {"base_height_m": BASE_HEIGHT_M,
                  "extrinsics": [e.model_dump() for e in sim.mounting.extrinsics]},
        "sensors": {
            "lidar": dataclasses.asdict(p.lidar),
            "odometry": {**dataclasses.asdict(p.odometry), **dataclasses.asdict(sim.odometry_errors)},
            "camera": {**dataclasses.asdict(cam), "k": cam.k.tolist()},
            "detector": dataclasses.asdict(p.detector),
            "body_sway": {**dataclasses.asdict(p.sway), "phases_rad": sim.sway_phases.tolist(),
                          "attitude_bias_rad": sim.attitude_bias.tolist()},
            "depth_camera": None if p.depth_camera is None else {  # None: depth aligned to colour
                **dataclasses.asdict(p.depth_camera), "k": p.depth_camera.k.tolist(),
                "baseline_m": DEPTH_BASELINE_M, "frame": DEPTH_FRAME},
            "motion_limits": dataclasses.asdict(p.limits),
        },
        "streams": {
            topic: {"rate_hz": rate, "offset_s": offset, "jitter_s": p.jitter_s}
            for topic, rate, offset in (
                (sim.topics.odom, p.odometry.rate_hz, p.odom_offset_s),
                (sim.topics.scan, p.lidar.rate_hz, p.lidar_offset_s),
                (sim.topics.color_image, cam.rate_hz, p.camera_offset_s),
            )
        },
        "message_counts": counts,
        "detection_artefacts": dict(sorted(artefacts.items())),
        "trajectory_length_m": sim.trajectory.path_length(),
    }


def _truth_json(truths: list[tuple[int, FrameTruth]]) -> str:
    frames = [
        {"stamp_ns": s, "detections": [[d.kind, d.object_id] for d in t.detections], "missed": list(t.missed)}
        for s, t in truths
    ]
    return json.dumps({"frames": frames}, separators=(",", ":")) + "\n"


def _open_writer(path: Path, config: Config, compress: bool) -> Any:
    """A BagWriter for a ROS 2 mcap bag with 16UC1 depth; zstd chunk compression when asked."""
    from graphmap.io.bag_writer import BagWriter

    return BagWriter(path, "mcap", config.topics, depth_encoding="16UC1", compress=compress)


def simulate(out_dir: Path, seed: int = 0, duration_s: float = 120.0, config: Config | None = None,
             world: str = "default", params: SimParams | None = None) -> SimResult:
    """Simulate a run and write, atomically, `out_dir/sample.mcap` (ROS 2 messages, zstd-chunked mcap),
    `ground_truth.tum` (true base_link in the map at every odometry stamp), `ground_truth.json` (world,
    objects, parameters) and `detections_truth.json` (kind and object of every detection, misses)."""
    started = time.perf_counter()
    out_dir = Path(out_dir)
    _prepare_out_dir(out_dir)
    if world not in WORLDS:
        raise GraphmapError(f"unknown simulated world {world!r}; expected one of {', '.join(WORLDS)}")
    config = config or load_config()
    params = params or SimParams()
    sim = Simulation(WORLDS[world](seed), config, duration_s, seed, params)
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out_dir.name}.tmp-", dir=out_dir.parent))
    mode = _default_mode()
    try:
        counts: Counter[str] = Counter()
        truths: list[tuple[int, FrameTruth]] = []
        bag_dir = tmp / "bag"
        with _open_writer(bag_dir, config, params.compress) as writer:
            for msg in sim.messages(truths):
                if isinstance(msg, TfMessage):
                    writer.write_transforms(msg.topic, msg.stamp_ns, list(msg.transforms), msg.static)
                else:
                    writer.write(msg)
                counts[msg.topic] += 1
        counts_d = dict(sorted(counts.items()))
        (mcap,) = bag_dir.glob("*.mcap")  # keep the bare .mcap; rosbag2's metadata.yaml is not needed
        os.replace(mcap, tmp / BAG_NAME)
        shutil.rmtree(bag_dir)
        write_tum(tmp / "ground_truth.tum", sim.odom_stamps, sim.true_odom_poses)
        atomic_write_json(tmp / "ground_truth.json", _ground_truth(sim, counts_d, truths))
        atomic_write_text(tmp / "detections_truth.json", _truth_json(truths))
        for name in (BAG_NAME, "ground_truth.tum", "ground_truth.json", "detections_truth.json"):
            os.chmod(tmp / name, mode & 0o666)
        os.chmod(tmp, mode)
        if out_dir.exists():
            out_dir.rmdir()
        os.replace(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return SimResult(
        out_dir, out_dir / BAG_NAME, out_dir / "ground_truth.tum", out_dir / "ground_truth.json",
        out_dir / "detections_truth.json", counts_d, duration_s, seed, time.perf_counter() - started,
        (out_dir / BAG_NAME).stat().st_size,
    )
