"""Between-factors on keyframe poses, shared by odometry, scan matching and loop closure."""

from __future__ import annotations

import gtsam
import numpy as np

ROBUST_KERNELS = ("none", "huber", "cauchy", "dcs")


def robust_kernel(name: str, width: float) -> gtsam.noiseModel.mEstimator.Base | None:
    """An M-estimator by name: huber, cauchy, dcs (dynamic covariance scaling), or none."""
    kernels = {
        "huber": gtsam.noiseModel.mEstimator.Huber.Create,
        "cauchy": gtsam.noiseModel.mEstimator.Cauchy.Create,
        "dcs": gtsam.noiseModel.mEstimator.DCS.Create,
    }
    if name == "none":
        return None
    if name not in kernels:
        raise ValueError(f"unknown robust kernel {name!r}; expected one of {', '.join(ROBUST_KERNELS)}")
    return kernels[name](width)


def between_factor(key_i: int, key_j: int, delta: np.ndarray, covariance: np.ndarray,
                   robust: gtsam.noiseModel.mEstimator.Base | None = None) -> gtsam.BetweenFactorPose2:
    """Z = X_i⁻¹ X_j with a Gaussian noise model from `covariance` (x, y, yaw), optionally robust."""
    model = gtsam.noiseModel.Gaussian.Covariance(np.asarray(covariance, float))
    if robust is not None:
        model = gtsam.noiseModel.Robust.Create(robust, model)
    return gtsam.BetweenFactorPose2(key_i, key_j, gtsam.Pose2(*map(float, delta)), model)
