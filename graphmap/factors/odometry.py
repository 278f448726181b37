"""Odometry between-factors: the T265 (or wheel) motion between two keyframes.

The measurement is the odometry pose of keyframe j in the frame of keyframe i, Z = O_i⁻¹ O_j. Its covariance
is the message covariance when that is meaningful — the pose covariance grew between the two stamps, as an
integrating odometry reports — rotated into keyframe i's frame; otherwise (zero, constant or shrinking
covariances, as the T265 reports) configured sigmas scaled with the distance and the turn travelled.
"""

from __future__ import annotations

import numpy as np

from graphmap.config import OdometryNoise, OdometryScale
from graphmap.geometry import se2_between


def odometry_delta(odom_i: np.ndarray, odom_j: np.ndarray) -> np.ndarray:
    """Relative motion (x, y, yaw) from pose i to pose j of the odometry frame."""
    return se2_between(odom_i, odom_j)


def scaled_covariance(delta: np.ndarray, noise: OdometryNoise) -> np.ndarray:
    """Diagonal covariance growing with the distance and the turn of one motion."""
    dist = float(np.hypot(delta[0], delta[1]))
    sigma_xy = max(noise.sigma_xy_min_m, noise.sigma_xy_per_m * dist)
    sigma_yaw = max(noise.sigma_yaw_min_rad, noise.sigma_yaw_per_rad * abs(float(delta[2])))
    return np.diag([sigma_xy**2, sigma_xy**2, sigma_yaw**2])


def message_covariance(odom_i: np.ndarray, cov_i: np.ndarray | None, cov_j: np.ndarray | None) -> np.ndarray | None:
    """The motion's covariance from the messages' pose covariances, or None when they carry no information
    about this motion (missing, or not grown by a positive-definite amount)."""
    if cov_i is None or cov_j is None:
        return None
    grown = np.asarray(cov_j, float) - np.asarray(cov_i, float)
    grown = (grown + grown.T) / 2
    if np.linalg.eigvalsh(grown).min() <= 1e-12:
        return None
    c, s = np.cos(odom_i[2]), np.sin(odom_i[2])
    rot = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])  # odom frame -> frame of pose i
    return rot @ grown @ rot.T


def odometry_covariance(
    odom_i: np.ndarray, odom_j: np.ndarray, cov_i: np.ndarray | None, cov_j: np.ndarray | None, noise: OdometryNoise
) -> np.ndarray:
    """Covariance of the odometry motion i -> j (see the module doc for which source is used)."""
    from_messages = message_covariance(odom_i, cov_i, cov_j)
    return from_messages if from_messages is not None else scaled_covariance(odometry_delta(odom_i, odom_j), noise)


class OdometryNoiseCalibration:
    """Online calibration of the odometry noise against scan matching.

    Wheel odometry (or a T265 in a bad stretch) can be far worse than the configured sigmas; factors that
    claim too much confidence then pull the graph away from the scans. For every keyframe with a good
    scan match, the odometry motion is compared with the matched one, each component's error whitened by
    its sigma. Each component's variance is scaled so that the recent errors' `quantile` matches that of
    χ²(1) — a high quantile, since odometry errors are heavy-tailed (slip, bumps) — never below 1, so a
    well-modelled odometry is left as configured.
    """

    def __init__(self, window: int = 50, min_samples: int = 5, quantile: float = 0.9) -> None:
        from scipy.stats import chi2

        self.window, self.min_samples, self.quantile = window, min_samples, quantile
        self._chi2_quantile = float(chi2.ppf(quantile, 1))
        self._z2: list[np.ndarray] = []

    def observe(self, odom_motion: np.ndarray, matched_motion: np.ndarray, covariance: np.ndarray) -> None:
        """One comparison of odometry against the scan match for the same keyframe step."""
        err = np.asarray(odom_motion, float) - np.asarray(matched_motion, float)
        err[2] = (err[2] + np.pi) % (2 * np.pi) - np.pi
        self._z2.append(err**2 / np.diag(covariance))
        del self._z2[: -self.window]

    def scale(self) -> np.ndarray:
        """Per-component variance scale (x, y, yaw), each >= 1."""
        if len(self._z2) < self.min_samples:
            return np.ones(3)
        return np.maximum(1.0, np.quantile(np.array(self._z2), self.quantile, axis=0) / self._chi2_quantile)

    def apply(self, covariance: np.ndarray) -> np.ndarray:
        """The covariance with every component's standard deviation scaled by sqrt(scale)."""
        s = np.sqrt(self.scale())
        return covariance * np.outer(s, s)


class OdometryScaleCalibration:
    """Online estimate of the odometry's linear scale against scan matching.

    A T265 (like wheel odometry) measures distance with a scale error of a few percent. Where the scans
    constrain the motion the graph corrects it, but along a corridor the tracker keeps the odometry's
    prediction and the error goes straight into the map. Each keyframe step whose scan match pins the
    direction of motion (std along it ≤ `max_std_m`, not degenerate, within `max_ratio_error` of the
    odometry) contributes its odometry distance d and the matched distance m along the same direction; the
    scale is the least-squares ratio Σ m·d / Σ d² over the last ~`window_m` of such motion (exponential
    forgetting), used once `min_distance_m` has been seen and clamped to [min_scale, max_scale]. Odometry
    deltas are multiplied by it before prediction and before they become between-factors.
    """

    def __init__(self, config: OdometryScale) -> None:
        self.config = config
        self._md = 0.0  # Σ m·d, forgotten with the distance travelled
        self._dd = 0.0  # Σ d²
        self._distance = 0.0  # Σ d (forgotten the same way)
        self._steps = 0

    def observe(self, odom_motion: np.ndarray, matched_motion: np.ndarray, matched_cov: np.ndarray,
                degenerate: bool) -> bool:
        """One keyframe step: raw odometry motion vs the scan-matched one (same frame); True if used."""
        cfg = self.config
        d = float(np.hypot(odom_motion[0], odom_motion[1]))
        if not cfg.enabled or degenerate or d < cfg.min_step_m:
            return False
        u = np.asarray(odom_motion[:2], float) / d
        std_along = float(np.sqrt(max(u @ np.asarray(matched_cov, float)[:2, :2] @ u, 0.0)))
        m = float(u @ np.asarray(matched_motion[:2], float))
        if std_along > cfg.max_std_m or abs(m / d - 1.0) > cfg.max_ratio_error:
            return False
        keep = float(np.exp(-d / cfg.window_m))
        self._md = keep * self._md + m * d
        self._dd = keep * self._dd + d * d
        self._distance = keep * self._distance + d
        self._steps += 1
        return True

    def _estimate(self) -> float:
        """The least-squares ratio, unclamped (1 before any step was used)."""
        return self._md / self._dd if self._dd > 0 else 1.0

    def calibrated(self) -> bool:
        """Whether enough motion has been seen for the estimate to be used."""
        return self.config.enabled and self._distance >= self.config.min_distance_m and self._dd > 0

    def scale(self) -> float:
        """The current linear scale (1 until enough motion has been seen)."""
        if not self.calibrated():
            return 1.0
        return float(np.clip(self._estimate(), self.config.min_scale, self.config.max_scale))

    def covariance(self, motion: np.ndarray, cov: np.ndarray) -> np.ndarray:
        """An odometry factor's covariance (body frame) with the scale's uncertainty while it is not yet
        calibrated: + (prior_std d)^2 along the direction of the motion d. Without it, the tracker's scan
        factors of the first metres (measured from a keyframe the raw odometry has pulled along) take up
        the scale error, and re-scaling the odometry later cannot undo it."""
        out = np.array(cov, float)
        d = float(np.hypot(motion[0], motion[1]))
        if self.config.enabled and not self.calibrated() and d > 1e-9:
            u = np.asarray(motion[:2], float) / d
            out[:2, :2] += (self.config.prior_std * d) ** 2 * np.outer(u, u)
        return out

    def summary(self) -> dict[str, float | int | bool]:
        """For report.json: the scale in use, the raw estimate and the (forgotten) motion behind it."""
        return {"enabled": self.config.enabled, "scale": self.scale(), "estimate": float(self._estimate()),
                "distance_m": float(self._distance), "steps_used": self._steps}

    def state(self) -> np.ndarray:
        """The running sums (Σ m·d, Σ d², Σ d, steps), to save with the SLAM state."""
        return np.array([self._md, self._dd, self._distance, self._steps], float)

    def restore(self, state: np.ndarray) -> None:
        """Resume from `state()`."""
        md, dd, distance, steps = (float(v) for v in np.asarray(state, float).reshape(4))
        self._md, self._dd, self._distance, self._steps = md, dd, distance, int(steps)

    def apply(self, motion: np.ndarray) -> np.ndarray:
        """The motion (x, y, yaw) with its translation scaled."""
        out = np.asarray(motion, float).copy()
        out[:2] *= self.scale()
        return out
