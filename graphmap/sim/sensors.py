"""Robot mounting (from the config's extrinsics), the 2D LiDAR, T265-like odometry and stream timing."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.config import Config, StaticTransform
from graphmap.errors import GraphmapError
from graphmap.geometry import quat_from_rpy, rpy_from_matrix, se2_between, se2_compose, se3, wrap_angle
from graphmap.sim.raycast import cast, unit_directions
from graphmap.sim.world import World

BASE_HEIGHT_M = 0.30  # base_link above the floor (standing quadruped)
MAX_CAMERA_TILT_RAD = np.deg2rad(60.0)  # the simulated camera's optical axis from horizontal, at most
NS = 1_000_000_000


@dataclass(frozen=True)
class Mounting:
    """Sensor poses on the robot, from the config's extrinsics."""

    laser_in_base: np.ndarray  # (3,) x, y, yaw
    laser_z: float  # above the floor
    base_to_optical: np.ndarray  # 4x4 pose of the camera optical frame in base_link
    extrinsics: tuple[StaticTransform, ...]

    @property
    def optical_extrinsic(self) -> StaticTransform:
        """camera_link -> the camera's optical frame (the last of `extrinsics`)."""
        return self.extrinsics[2]

    @property
    def camera_in_base(self) -> np.ndarray:
        """Planar pose (x, y, yaw) of the camera in base_link; yaw = optical axis heading."""
        t = self.base_to_optical
        return np.array([t[0, 3], t[1, 3], np.arctan2(t[1, 2], t[0, 2])])


def _find(config: Config, parent: str, child: str) -> StaticTransform:
    for ext in config.extrinsics:
        if ext.parent == parent and ext.child == child:
            return ext
    raise GraphmapError(f"config extrinsics: no {parent} -> {child} transform; the simulator needs it")


def _matrix(ext: StaticTransform) -> np.ndarray:
    return se3(np.array(ext.xyz, float), quat_from_rpy(*ext.rpy))


def tilt_camera(config: Config, pitch_rad: float) -> Config:
    """The config with its base_link -> camera_link extrinsic turned down by `pitch_rad` (REP-103: a positive
    pitch about y turns x forward towards the floor) on top of its own rotation."""
    f = config.frames
    link = _find(config, f.base_link, f.camera_link)
    rot = _matrix(link)[:3, :3] @ _matrix(StaticTransform(parent="", child="", xyz=[0.0, 0.0, 0.0],
                                                         rpy=[0.0, pitch_rad, 0.0]))[:3, :3]
    tilted = link.model_copy(update={"rpy": list(rpy_from_matrix(rot))})
    return config.model_copy(update={"extrinsics": [tilted if e is link else e for e in config.extrinsics]})


def mounting_from_config(config: Config) -> Mounting:
    """Laser and camera mounting from `config.extrinsics`; the camera may be turned down (or up) and rolled,
    within `MAX_CAMERA_TILT_RAD` of level."""
    f = config.frames
    laser = _find(config, f.base_link, f.laser)
    cam = _find(config, f.base_link, f.camera_link)
    opt = _find(config, f.camera_link, f.camera_optical)
    t_laser = _matrix(laser)
    if abs(t_laser[2, 2] - 1.0) > 1e-6:
        raise GraphmapError(f"config extrinsics: {f.base_link} -> {f.laser} must be level for a 2D LiDAR")
    t_opt = _matrix(cam) @ _matrix(opt)
    if abs(t_opt[2, 2]) > np.sin(MAX_CAMERA_TILT_RAD) or t_opt[2, 1] > 0.0:
        raise GraphmapError(
            f"config extrinsics: the simulated camera must look within {np.rad2deg(MAX_CAMERA_TILT_RAD):.0f} "
            "deg of horizontal, image upright (optical z near horizontal, y downwards)"
        )
    laser_pose = np.array([t_laser[0, 3], t_laser[1, 3], np.arctan2(t_laser[1, 0], t_laser[0, 0])])
    return Mounting(laser_pose, BASE_HEIGHT_M + float(t_laser[2, 3]), t_opt, (laser, cam, opt))


def stream_stamps(t0_ns: int, duration_s: float, rate_hz: float, offset_s: float, jitter_s: float,
                  rng: np.random.Generator) -> np.ndarray:
    """Stamps (int64 ns) of a periodic stream: phase offset plus uniform jitter, in [t0, t0 + duration)."""
    n = int(np.floor((duration_s - offset_s - jitter_s) * rate_hz)) + 1
    nominal = offset_s + np.arange(max(n, 0)) / rate_hz
    jittered = nominal + rng.uniform(-jitter_s, jitter_s, len(nominal))
    stamps = t0_ns + np.round(jittered * NS).astype(np.int64)
    return stamps[(stamps >= t0_ns) & (stamps < t0_ns + int(round(duration_s * NS)))]


# ------------------------------------------------------------------------------------------ LiDAR


@dataclass(frozen=True)
class LidarModel:
    """A 360-degree planar LiDAR (RPLidar-like)."""

    rate_hz: float = 10.0
    n_beams: int = 360
    fov_rad: float = 2 * np.pi
    range_min: float = 0.1
    range_max: float = 20.0
    sigma_m: float = 0.015
    dropout: float = 0.02  # fraction of beams returned as NaN
    sweep: bool = False  # beams measured in turn through one revolution (time_increment); False: at the stamp

    @property
    def angle_min(self) -> float:
        return -self.fov_rad / 2

    @property
    def angle_increment(self) -> float:
        full = abs(self.fov_rad - 2 * np.pi) < 1e-9
        return self.fov_rad / (self.n_beams if full else self.n_beams - 1)

    def angles(self) -> np.ndarray:
        return self.angle_min + self.angle_increment * np.arange(self.n_beams)

    @property
    def time_increment(self) -> float:
        """[s] between beams: one revolution per scan period (0 without `sweep`)."""
        return 1.0 / (self.rate_hz * 2 * np.pi / self.angle_increment) if self.sweep else 0.0


LIDARS: dict[str, LidarModel] = {
    "360": LidarModel(),  # RPLidar S2 / A3-class: 360 degrees, long range
    "ust-10lx": LidarModel(n_beams=1081, fov_rad=np.deg2rad(270.0), range_max=10.0, sigma_m=0.02),
    # Hokuyo UST-10LX-class: 270 degrees, 0.25 degree steps, 10 m (published at the default 10 Hz)
}


def laser_ranges_clean(world: World, laser_pose: np.ndarray, laser_z: float, t_s: float,
                       lidar: LidarModel) -> np.ndarray:
    """Noise-free ranges from a laser pose (x, y, yaw) in the map, or one pose per beam (n_beams, 3: a
    sweeping LiDAR's); inf beyond range_max."""
    segs, _, circles, _ = world.primitives(t_s, min_height=laser_z)
    laser_pose = np.asarray(laser_pose, float)
    dirs = unit_directions(laser_pose[..., 2] + lidar.angles())
    dist, _ = cast(laser_pose[..., :2], dirs, np.concatenate([world.walls, segs]), circles, lidar.range_max)
    return dist


def add_range_noise(ranges: np.ndarray, lidar: LidarModel, rng: np.random.Generator) -> np.ndarray:
    """Gaussian range noise, NaN dropouts, inf outside [range_min, range_max]; float32."""
    noisy = ranges + rng.normal(0.0, lidar.sigma_m, len(ranges))
    noisy[~np.isfinite(ranges) | (noisy > lidar.range_max)] = np.inf
    noisy[noisy < lidar.range_min] = np.nan
    noisy[rng.random(len(ranges)) < lidar.dropout] = np.nan
    return noisy.astype(np.float32)


# --------------------------------------------------------------------------------------- odometry


@dataclass(frozen=True)
class OdometryModel:
    """T265-like visual-inertial odometry errors.

    The linear scale error magnitude is drawn per run from [scale_error_min, scale_error_max] with a
    random sign; the yaw-rate bias has a random sign. Per-step white noise grows with the step.
    Covariance is what realsense-ros reports at tracker confidence 3 (high): 0.01 m^2 position, 1e-4
    rad^2 orientation.
    """

    rate_hz: float = 50.0
    scale_error_min: float = 0.015
    scale_error_max: float = 0.025
    yaw_bias_deg_per_min: float = 0.5
    sigma_xy_step_m: float = 0.0002  # per step, plus a distance-proportional part
    sigma_xy_per_m: float = 0.02
    sigma_yaw_step_rad: float = 0.0001
    sigma_yaw_per_rad: float = 0.01
    covariance_diag: tuple[float, float, float] = (0.01, 0.01, 1e-4)


@dataclass(frozen=True)
class OdometryErrors:
    """The errors drawn for one run."""

    scale_error: float
    yaw_bias_rad_per_s: float


def draw_odometry_errors(model: OdometryModel, rng: np.random.Generator) -> OdometryErrors:
    sign = rng.choice([-1.0, 1.0], 2)
    scale = sign[0] * rng.uniform(model.scale_error_min, model.scale_error_max)
    bias = sign[1] * np.deg2rad(model.yaw_bias_deg_per_min) / 60.0
    return OdometryErrors(float(scale), float(bias))


def integrate_odometry(true_poses: np.ndarray, stamps_ns: np.ndarray, model: OdometryModel,
                       errors: OdometryErrors, rng: np.random.Generator) -> np.ndarray:
    """Odometry poses (N, 3) from true poses (N, 3) at the odometry stamps; starts at the true first pose."""
    true_poses = np.asarray(true_poses, float)
    delta = se2_between(true_poses[:-1], true_poses[1:])
    dt = np.diff(stamps_ns) / NS
    step = np.linalg.norm(delta[:, :2], axis=1)
    sig_xy = model.sigma_xy_step_m * (step > 1e-6) + model.sigma_xy_per_m * step
    sig_yaw = model.sigma_yaw_step_rad * (step > 1e-6) + model.sigma_yaw_per_rad * np.abs(delta[:, 2])
    d_xy = delta[:, :2] * (1.0 + errors.scale_error) + rng.normal(size=(len(delta), 2)) * sig_xy[:, None]
    d_yaw = delta[:, 2] + errors.yaw_bias_rad_per_s * dt + rng.normal(size=len(delta)) * sig_yaw
    yaw = true_poses[0, 2] + np.concatenate([[0.0], np.cumsum(d_yaw)])
    c, s = np.cos(yaw[:-1]), np.sin(yaw[:-1])
    step_map = np.stack([c * d_xy[:, 0] - s * d_xy[:, 1], s * d_xy[:, 0] + c * d_xy[:, 1]], axis=1)
    xy = true_poses[0, :2] + np.concatenate([np.zeros((1, 2)), np.cumsum(step_map, axis=0)])
    return np.column_stack([xy, wrap_angle(yaw)])


def sensor_pose(base_pose: np.ndarray, in_base: np.ndarray) -> np.ndarray:
    """Map pose of a sensor mounted at `in_base` (x, y, yaw) on a robot at `base_pose`."""
    return se2_compose(base_pose, in_base)


# ------------------------------------------------------------------------------------ body sway


@dataclass(frozen=True)
class BodySway:
    """A walking quadruped's body roll and pitch, as a T265 on it reports them: a gait oscillation (roll at
    the step frequency, pitch at twice it) and a slow lean, peaking at `amplitude_rad` each; 0: a level
    body. The camera turns with the body; the simulated LiDAR stays level (not modelled: a real one's scan
    plane tilts with the body, 0.5 m up or down 10 m away at 3 deg). The odometry's attitude is off by a
    per-run bias drawn with `attitude_bias_sigma_rad` (the VIO's gravity estimate)."""

    amplitude_rad: float = 0.0
    gait_hz: float = 1.8
    lean_hz: tuple[float, float] = (0.11, 0.07)  # the slow lean's roll and pitch frequencies
    attitude_bias_sigma_rad: float = 0.003

    def attitude(self, t_s: np.ndarray | float, phases: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(roll, pitch) [rad] at times `t_s` for four phases [rad] (drawn per run)."""
        t, a, w = np.asarray(t_s, float), self.amplitude_rad, 2.0 * np.pi
        roll = a * (0.75 * np.sin(w * self.gait_hz * t + phases[0])
                    + 0.25 * np.sin(w * self.lean_hz[0] * t + phases[1]))
        pitch = a * (0.5 * np.sin(2.0 * w * self.gait_hz * t + phases[2])
                     + 0.5 * np.sin(w * self.lean_hz[1] * t + phases[3]))
        return roll, pitch

