"""The pose graph over keyframes: gtsam.Pose2 of base_link in the map, iSAM2 online, batch LM offline.

Keyframe i is variable X(i). Constraints are between-factors (odometry, scan matching, loop closure); the
first keyframe carries a tight prior (the gauge). Every constraint is also kept as a plain `Constraint` so the
whole graph can be written to g2o, re-optimised in batch, or inspected in tests.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import gtsam
import numpy as np
from gtsam.symbol_shorthand import X

from graphmap.factors.between import between_factor, robust_kernel

PRIOR_SIGMAS = np.array([1e-3, 1e-3, 1e-4])


@dataclass(frozen=True)
class Constraint:
    """One between-constraint: measurement Z = X_i⁻¹ X_j (x, y, yaw), its covariance, kind and robust kernel."""

    i: int
    j: int
    measurement: np.ndarray
    covariance: np.ndarray
    kind: str  # "odometry" | "scan" | "loop"
    robust: str = "none"
    robust_width: float = 1.0

    @property
    def information(self) -> np.ndarray:
        return np.linalg.inv(self.covariance)


@dataclass
class PoseGraph:
    """Keyframe poses and their constraints, optimised incrementally with iSAM2."""

    relinearize_threshold: float = 0.01
    _isam: gtsam.ISAM2 = field(init=False, repr=False)
    _pending: gtsam.NonlinearFactorGraph = field(init=False, repr=False)
    _pending_values: gtsam.Values = field(init=False, repr=False)
    _poses: list[np.ndarray] = field(default_factory=list, init=False)
    constraints: list[Constraint] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        params = gtsam.ISAM2Params()
        params.setRelinearizeThreshold(self.relinearize_threshold)
        params.relinearizeSkip = 1
        self._isam = gtsam.ISAM2(params)
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()

    def __len__(self) -> int:
        return len(self._poses)

    def add_keyframe(self, initial: np.ndarray) -> int:
        """A new keyframe variable with an initial guess; the first one is anchored by a prior."""
        index = len(self._poses)
        pose = np.asarray(initial, float).copy()
        self._poses.append(pose)
        self._pending_values.insert(X(index), gtsam.Pose2(*pose))
        if index == 0:
            noise = gtsam.noiseModel.Diagonal.Sigmas(PRIOR_SIGMAS)
            self._pending.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*pose), noise))
        return index

    def add_constraint(self, edge: Constraint) -> None:
        """Queue a between-constraint for the next update."""
        if not (0 <= edge.i < len(self) and 0 <= edge.j < len(self)):
            raise IndexError(f"edge {edge.i}->{edge.j} refers to a keyframe that does not exist ({len(self)} exist)")
        self.constraints.append(edge)
        kernel = robust_kernel(edge.robust, edge.robust_width)
        self._pending.add(between_factor(X(edge.i), X(edge.j), edge.measurement, edge.covariance, kernel))

    def replace_measurement(self, index: int, measurement: np.ndarray,
                            covariance: np.ndarray | None = None) -> None:
        """Give constraint `index` a new measurement (and covariance) for the batch pass and the written graph
        (the online iSAM2 solution keeps the factor it was given)."""
        old = self.constraints[index]
        cov = old.covariance if covariance is None else np.asarray(covariance, float)
        self.constraints[index] = replace(old, measurement=np.asarray(measurement, float), covariance=cov)

    def update(self, refresh_all: bool = False, extra_iterations: int = 0) -> None:
        """Run iSAM2 on what was queued. Refreshes the latest pose, or every pose when asked (after a loop
        closure every pose may move)."""
        self._isam.update(self._pending, self._pending_values)
        for _ in range(extra_iterations):
            self._isam.update()
        self._pending = gtsam.NonlinearFactorGraph()
        self._pending_values = gtsam.Values()
        if refresh_all:
            estimate = self._isam.calculateEstimate()
            for i in range(len(self._poses)):
                self._poses[i] = _pose_array(estimate.atPose2(X(i)))
        elif self._poses:
            last = len(self._poses) - 1
            self._poses[last] = _pose_array(self._isam.calculateEstimatePose2(X(last)))

    def pose(self, index: int) -> np.ndarray:
        """Current estimate of keyframe `index` (x, y, yaw)."""
        return self._poses[index].copy()

    def poses(self) -> np.ndarray:
        """All current estimates (N, 3)."""
        return np.array(self._poses).reshape(-1, 3)

    def marginal_covariance(self, index: int) -> np.ndarray:
        """Marginal covariance of a keyframe (in its own frame, gtsam's convention)."""
        return np.asarray(self._isam.marginalCovariance(X(index)))

    def factor_graph(self) -> tuple[gtsam.NonlinearFactorGraph, gtsam.Values]:
        """The whole graph (prior + every edge) and the current estimate, for batch optimisation."""
        graph = gtsam.NonlinearFactorGraph()
        graph.add(gtsam.PriorFactorPose2(X(0), gtsam.Pose2(*self._poses[0]),
                                         gtsam.noiseModel.Diagonal.Sigmas(PRIOR_SIGMAS)))
        for e in self.constraints:
            graph.add(between_factor(X(e.i), X(e.j), e.measurement, e.covariance,
                                     robust_kernel(e.robust, e.robust_width)))
        values = gtsam.Values()
        for i, p in enumerate(self._poses):
            values.insert(X(i), gtsam.Pose2(*p))
        return graph, values

    def optimize_batch(self, max_iterations: int = 100, chordal: bool = False) -> tuple[float, float]:
        """Levenberg–Marquardt over the whole graph from the current estimate — and, with `chordal`, also
        from the chordal-relaxation estimate, keeping the lower final cost. Returns (initial, final) cost."""
        graph, values = self.factor_graph()
        params = gtsam.LevenbergMarquardtParams()
        params.setMaxIterations(max_iterations)
        starts = [values]
        if chordal:
            from graphmap.optimize import chordal_values

            starts.append(chordal_values(graph))
        results = [gtsam.LevenbergMarquardtOptimizer(graph, v, params).optimize() for v in starts]
        best = min(results, key=graph.error)
        for i in range(len(self._poses)):
            self._poses[i] = _pose_array(best.atPose2(X(i)))
        return graph.error(values), graph.error(best)


def _pose_array(pose: gtsam.Pose2) -> np.ndarray:
    return np.array([pose.x(), pose.y(), pose.theta()])
