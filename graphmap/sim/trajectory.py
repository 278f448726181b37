"""A smooth legged-robot trajectory along a waypoint loop: forward loop, then back-tracking, repeated.

Corners are rounded with quadratic Bezier fillets; the speed profile respects a top speed, a yaw-rate
limit (v <= w_max / curvature) and an acceleration limit; sharp reversals become turns in place.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.geometry import wrap_angle

PATH_STEP_M = 0.01
SHARP_TURN_RAD = 2.0  # turns sharper than this stop and rotate in place


@dataclass(frozen=True)
class MotionLimits:
    """Legged-robot motion limits."""

    v_max: float = 0.7  # m/s
    yaw_rate_max: float = 0.6  # rad/s
    accel: float = 0.4  # m/s^2
    yaw_accel: float = 1.0  # rad/s^2
    corner_radius: float = 0.8  # m, fillet leg length at each waypoint
    start_pause_s: float = 1.0  # standing still before moving


@dataclass(frozen=True)
class Trajectory:
    """Uniformly sampled true base_link poses (x, y, yaw) in the map frame; yaw is unwrapped."""

    t_s: np.ndarray  # (N,) seconds since start
    poses: np.ndarray  # (N, 3)
    rate_hz: float

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1])

    def pose_at(self, t_s: np.ndarray | float) -> np.ndarray:
        """Interpolated poses (..., 3) at times [s]; yaw wrapped to [-pi, pi)."""
        t = np.asarray(t_s, float)
        out = np.stack([np.interp(t, self.t_s, self.poses[:, k]) for k in range(3)], axis=-1)
        out[..., 2] = wrap_angle(out[..., 2])
        return out

    def speeds(self) -> tuple[np.ndarray, np.ndarray]:
        """(linear speed, yaw rate) per sample by finite differences."""
        dt = 1.0 / self.rate_hz
        v = np.linalg.norm(np.gradient(self.poses[:, :2], dt, axis=0), axis=1)
        w = np.gradient(self.poses[:, 2], dt)
        return v, w

    def path_length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.poses[:, :2], axis=0), axis=1)))


def split_sharp_turns(route: np.ndarray) -> list[np.ndarray]:
    """Split a polyline at waypoints where it turns by more than SHARP_TURN_RAD."""
    route = np.asarray(route, float)
    legs, start = [], 0
    for i in range(1, len(route) - 1):
        a, b = route[i] - route[i - 1], route[i + 1] - route[i]
        turn = abs(wrap_angle(np.arctan2(b[1], b[0]) - np.arctan2(a[1], a[0])))
        if turn > SHARP_TURN_RAD:
            legs.append(route[start:i + 1])
            start = i
    legs.append(route[start:])
    return legs


def smooth_path(waypoints: np.ndarray, corner_radius: float, step: float = PATH_STEP_M) -> np.ndarray:
    """Dense (M, 2) path through the polyline with Bezier-rounded corners, points ~`step` apart."""
    w = np.asarray(waypoints, float)
    pieces = [w[:1]]
    current = w[0]
    for i in range(1, len(w) - 1):
        d_in, d_out = w[i] - w[i - 1], w[i + 1] - w[i]
        l_in, l_out = np.linalg.norm(d_in), np.linalg.norm(d_out)
        r = min(corner_radius, 0.45 * l_in, 0.45 * l_out)
        a, b = w[i] - r * d_in / l_in, w[i] + r * d_out / l_out
        pieces.append(_line(current, a, step))
        n = max(int(np.ceil(2 * r / step)), 2)
        s = np.linspace(0, 1, n + 1)[1:, None]
        pieces.append((1 - s) ** 2 * a + 2 * s * (1 - s) * w[i] + s**2 * b)
        current = b
    pieces.append(_line(current, w[-1], step))
    path = np.concatenate(pieces)
    keep = np.concatenate([[True], np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-9])
    return path[keep]


def _line(a: np.ndarray, b: np.ndarray, step: float) -> np.ndarray:
    n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
    return a + np.linspace(0, 1, n + 1)[1:, None] * (b - a)


def time_parametrise(path: np.ndarray, limits: MotionLimits) -> tuple[np.ndarray, np.ndarray]:
    """Times (M,) and unwrapped headings (M,) along a dense path, starting and ending at rest."""
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    d = np.gradient(path, axis=0)
    heading = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    curvature = np.abs(np.gradient(heading, s))
    curvature = np.maximum.reduce([curvature, np.roll(curvature, 1), np.roll(curvature, -1)])
    v_lim = np.minimum(limits.v_max, limits.yaw_rate_max / np.maximum(curvature, 1e-9))
    v_lim[0] = v_lim[-1] = 0.0
    v2 = v_lim**2
    a2 = 2.0 * limits.accel
    v2 = np.minimum(v2, a2 * s + np.minimum.accumulate(v2 - a2 * s))  # forward: acceleration limit
    s_rev = s[-1] - s
    v2 = np.minimum(v2, (a2 * s_rev + np.minimum.accumulate((v2 - a2 * s_rev)[::-1])[::-1]))  # backward
    v = np.sqrt(np.maximum(v2, 0.0))
    v_mid = np.maximum(0.5 * (v[1:] + v[:-1]), 1e-3)
    t = np.concatenate([[0.0], np.cumsum(seg / v_mid)])
    return t, heading


def turn_in_place(yaw0: float, yaw1: float, limits: MotionLimits,
                  rate_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and yaws of a trapezoidal-profile rotation from yaw0 to yaw1 (unwrapped values)."""
    delta = yaw1 - yaw0
    w, a = limits.yaw_rate_max, limits.yaw_accel
    ang = abs(delta)
    t_acc = min(w / a, np.sqrt(ang / a))
    w_peak = a * t_acc
    t_cruise = max(ang - a * t_acc**2, 0.0) / w_peak if w_peak > 0 else 0.0
    total = 2 * t_acc + t_cruise
    t = np.linspace(0.0, total, max(int(np.ceil(total * rate_hz)), 1) + 1)
    prog = np.where(
        t < t_acc, 0.5 * a * t**2,
        np.where(t < t_acc + t_cruise, 0.5 * a * t_acc**2 + w_peak * (t - t_acc),
                 ang - 0.5 * a * np.clip(total - t, 0, None) ** 2),
    )
    return t, yaw0 + np.sign(delta) * prog


def build_trajectory(route: np.ndarray, duration_s: float, limits: MotionLimits = MotionLimits(),
                     rate_hz: float = 200.0) -> Trajectory:
    """Forward loop, reversed loop, forward, ... until `duration_s`; sampled at `rate_hz`."""
    route = np.asarray(route, float)
    legs_cycle = split_sharp_turns(route) + split_sharp_turns(route[::-1])
    first = smooth_path(legs_cycle[0], limits.corner_radius)
    yaw = float(np.arctan2(*(first[1] - first[0])[::-1]))
    t_end = limits.start_pause_s
    knots_t = [np.array([0.0, t_end])]
    knots_xy = [np.repeat(route[:1], 2, axis=0)]
    knots_yaw = [np.array([yaw, yaw])]
    i = 0
    while t_end < duration_s:
        leg = legs_cycle[i % len(legs_cycle)]
        i += 1
        path = smooth_path(leg, limits.corner_radius)
        t, heading = time_parametrise(path, limits)
        heading = heading + np.round((yaw - heading[0]) / (2 * np.pi)) * 2 * np.pi
        if abs(heading[0] - yaw) > 1e-6:  # rotate in place to the leg's initial heading
            target = yaw + wrap_angle(heading[0] - yaw + 1e-9)
            tt, yy = turn_in_place(yaw, target, limits, rate_hz)
            knots_t.append(t_end + tt[1:])
            knots_xy.append(np.repeat(path[:1], len(tt) - 1, axis=0))
            knots_yaw.append(yy[1:])
            t_end += tt[-1]
            heading = heading + (target - heading[0])
        knots_t.append(t_end + t[1:])
        knots_xy.append(path[1:])
        knots_yaw.append(heading[1:])
        t_end += t[-1]
        yaw = heading[-1]
    kt = np.concatenate(knots_t)
    kxy = np.concatenate(knots_xy)
    kyaw = np.concatenate(knots_yaw)
    n = int(np.floor(duration_s * rate_hz + 1e-9)) + 1
    ts = np.arange(n) / rate_hz
    poses = np.column_stack([np.interp(ts, kt, v) for v in (kxy[:, 0], kxy[:, 1], kyaw)])
    return Trajectory(ts, poses, rate_hz)
