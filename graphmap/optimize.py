"""2D pose-graph optimisation: chordal initialisation (plain numpy/scipy) + GTSAM nonlinear refinement.

Cost convention (the benchmark README's): GTSAM's `graph.error(values)` = 1/2 sum e^T Lambda e over the
BetweenFactorPose2 edges plus a prior on the first vertex (see `graphmap.io.g2o.to_gtsam`).

Chordal initialisation (Carlone et al., ICRA 2015; Rosen et al., SE-Sync) in two linear least-squares
steps: rotations minimising the relaxed sum kappa ||Rj - Ri Rij||_F^2 over unconstrained 2x2 matrices
(then projected to SO(2)); then translations minimising the full cost with those rotations fixed
(affine in the translations, so exact in one solve). Exact for noise-free graphs. Levenberg-Marquardt
started there avoids the local minima that trap it when started from odometry or noisy guesses (M3500b:
LM from the file's guesses converges at ~9.0e3, from chordal at ~1027.7).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import splu

from graphmap.errors import GraphmapError
from graphmap.io.g2o import (
    Pose, PoseGraphData, from_gtsam, initial_poses, odometry_guess, poses_to_values, to_gtsam,
    values_to_poses,
)

EdgeArrays = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]  # i (m,), j (m,), z (m,3), info (m,3,3)
METHODS = ("robust", "lm", "gn", "dogleg")
INITS = ("chordal", "lago", "file", "odometry")


@dataclass
class Stage:
    """One step of an optimisation: its name, wall time and the cost after it."""

    name: str
    seconds: float
    cost: float
    iterations: int = 0


@dataclass
class OptimizeResult:
    """Optimised poses (dict and gtsam.Values), costs, iterations, timings and the stages run."""

    poses: dict[int, Pose]
    values: object  # gtsam.Values
    initial_cost: float  # cost of the starting estimate the result came from
    final_cost: float
    iterations: int
    seconds: float
    init: str
    method: str
    stages: list[Stage] = field(default_factory=list)
    candidates: dict[str, float] = field(default_factory=dict)  # init -> final cost, when several were tried


# ---------------------------------------------------------------- chordal initialisation (numpy/scipy)

def _solve_anchored(rows: np.ndarray, cols: np.ndarray, vals: np.ndarray, b: np.ndarray, n_unknowns: int,
                    fixed: np.ndarray, fixed_values: np.ndarray) -> np.ndarray:
    """Least squares min ||A x - b|| with x[fixed] = fixed_values; b may have several columns."""
    a = sp.csc_matrix((vals, (rows, cols)), shape=(b.shape[0], n_unknowns))
    free = np.setdiff1d(np.arange(n_unknowns), fixed)
    b = b - a[:, fixed] @ fixed_values
    af = a[:, free]
    normal = (af.T @ af).tocsc()
    x = np.empty((n_unknowns, b.shape[1]))
    x[fixed] = fixed_values
    # normal equations are SPD: symmetric ordering, no pivoting (about 3x faster than the defaults)
    lu = splu(normal, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options={"SymmetricMode": True})
    x[free] = lu.solve(np.asarray(af.T @ b))
    return x


def _rotations(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.stack([np.stack([c, -s], -1), np.stack([s, c], -1)], -2)


def chordal_rotations(edges: EdgeArrays, n: int, anchor: int = 0, anchor_theta: float = 0.0) -> np.ndarray:
    """Angles (n,) minimising sum kappa_ij ||Rj - Ri Rij||_F^2 over 2x2 matrices, projected to SO(2).

    kappa_ij is the marginal information of the edge's rotation (1 / covariance[2, 2]). Each row of the
    2x2 matrices is an independent linear problem; both are solved with one sparse factorisation.
    """
    i, j, z, info = edges
    m = len(i)
    kappa = 1.0 / np.linalg.inv(info)[:, 2, 2]
    w, c, s = np.sqrt(kappa), np.cos(z[:, 2]), np.sin(z[:, 2])
    # residual rows for one matrix row r_k = (a_k, b_k): r_j - r_i Rij
    #   e0 = a_j - (c a_i + s b_i),  e1 = b_j - (-s a_i + c b_i)
    r0, r1 = 2 * np.arange(m), 2 * np.arange(m) + 1
    rows = np.concatenate([r0, r0, r0, r1, r1, r1])
    cols = np.concatenate([2 * j, 2 * i, 2 * i + 1, 2 * j + 1, 2 * i, 2 * i + 1])
    vals = np.concatenate([w, -w * c, -w * s, w, w * s, -w * c])
    ca, sa = math.cos(anchor_theta), math.sin(anchor_theta)
    fixed = np.array([2 * anchor, 2 * anchor + 1])
    fixed_values = np.array([[ca, sa], [-sa, ca]])  # column 0: first matrix row, column 1: second row
    x = _solve_anchored(rows, cols, vals, np.zeros((2 * m, 2)), 2 * n, fixed, fixed_values)
    a1, b1, a2, b2 = x[0::2, 0], x[1::2, 0], x[0::2, 1], x[1::2, 1]
    return np.arctan2(a2 - b1, a1 + b2)  # nearest rotation to [[a1, b1], [a2, b2]]


def _log_v_inverse(w: np.ndarray) -> np.ndarray:
    """(m, 2, 2) matrices mapping a Pose2's translation to the translation part of its Logmap."""
    half = 0.5 * w
    small = np.abs(w) < 1e-6
    a = np.where(small, 1.0 - w * w / 12.0, half / np.tan(np.where(small, 1.0, half)))  # (w/2) cot(w/2)
    return np.stack([np.stack([a, half], -1), np.stack([-half, a], -1)], -2)


def chordal_translations(edges: EdgeArrays, theta: np.ndarray, anchor: int = 0,
                         anchor_xy: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """Positions (n, 2) minimising the full cost 1/2 sum e^T Lambda e with the rotations fixed.

    With theta fixed, each edge's error e = Log(Z^-1 Xi^-1 Xj) is affine in the positions:
    e_t = V(d)^-1 Rz^T (Ri^T (tj - ti) - tz), e_theta = d = wrap(theta_j - theta_i - theta_z); the
    cost in t is ||L (e_t + Lambda_tt^-1 Lambda_ttheta d)||^2 with L^T L = Lambda_tt: one linear solve.
    """
    i, j, z, info = edges
    m, n = len(i), len(theta)
    d = np.angle(np.exp(1j * (theta[j] - theta[i] - z[:, 2])))
    chol = np.linalg.cholesky(info[:, :2, :2])  # C C^T = Lambda_tt, so L = C^T
    lmat = np.transpose(chol, (0, 2, 1))
    vz = _log_v_inverse(d) @ np.transpose(_rotations(z[:, 2]), (0, 2, 1))  # V^-1 Rz^T
    wmat = lmat @ vz @ np.transpose(_rotations(theta[i]), (0, 2, 1))  # (m, 2, 2)
    offset = np.linalg.solve(info[:, :2, :2], info[:, :2, 2:3] * d[:, None, None])  # (m, 2, 1)
    b = (lmat @ (vz @ z[:, :2, None] - offset)).reshape(2 * m, 1)
    shape = (m, 2, 2)  # edge, residual row r, coordinate c: entry W[r, c]
    rows = np.broadcast_to(2 * np.arange(m)[:, None, None] + np.arange(2)[None, :, None], shape).ravel()
    cj = np.broadcast_to(2 * j[:, None, None] + np.arange(2)[None, None, :], shape).ravel()
    ci = np.broadcast_to(2 * i[:, None, None] + np.arange(2)[None, None, :], shape).ravel()
    rows, cols = np.concatenate([rows, rows]), np.concatenate([cj, ci])
    vals = np.concatenate([wmat.ravel(), -wmat.ravel()])
    fixed = np.array([2 * anchor, 2 * anchor + 1])
    x = _solve_anchored(rows, cols, vals, b, 2 * n, fixed, np.array(anchor_xy, dtype=float).reshape(2, 1))
    return x[:, 0].reshape(n, 2)


def chordal_initialization(edges: EdgeArrays, n: int, anchor: int = 0,
                           anchor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """Poses (n, 3) x, y, theta: chordal rotations, then the translations best for them.

    `edges` = (i, j, measurement (m, 3), information (m, 3, 3)) with node indices 0..n-1; `anchor` is
    held at `anchor_pose`. Exact for noise-free measurements. Raises GraphmapError if the graph is not
    connected.
    """
    i, j, z, info = (np.asarray(a) for a in edges)
    i, j = i.astype(np.int64), j.astype(np.int64)
    z, info = z.astype(float).reshape(-1, 3), info.astype(float).reshape(-1, 3, 3)
    if n <= 0:
        return np.zeros((0, 3))
    if len(i) and (min(i.min(), j.min()) < 0 or max(i.max(), j.max()) >= n):
        raise GraphmapError(f"chordal initialisation: edge endpoints must be in 0..{n - 1}")
    adjacency = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    n_parts, _ = connected_components(adjacency, directed=False)
    if n_parts != 1:
        raise GraphmapError(f"chordal initialisation: the pose graph has {n_parts} disconnected parts")
    poses = np.zeros((n, 3))
    poses[anchor] = anchor_pose
    if n == 1:
        return poses
    arrays = (i, j, z, info)
    theta = chordal_rotations(arrays, n, anchor, float(anchor_pose[2]))
    theta[anchor] = anchor_pose[2]
    poses[:, 2] = theta
    poses[:, :2] = chordal_translations(arrays, theta, anchor, (float(anchor_pose[0]), float(anchor_pose[1])))
    return poses


def chordal_guess(data: PoseGraphData) -> dict[int, Pose]:
    """Chordal initialisation of a g2o graph, anchored at the first vertex's initial pose."""
    ids = data.node_ids()
    index = {k: n for n, k in enumerate(ids)}  # any keys (gtsam Symbols too) -> 0..n-1
    _, _, z, info = data.edge_arrays()
    i = np.fromiter((index[e.i] for e in data.edges), dtype=np.int64, count=len(data.edges))
    j = np.fromiter((index[e.j] for e in data.edges), dtype=np.int64, count=len(data.edges))
    first = data.anchor()
    anchor_pose = data.vertices.get(first, (0.0, 0.0, 0.0))
    poses = chordal_initialization((i, j, z, info), len(ids), index[first], anchor_pose)
    return {k: (float(p[0]), float(p[1]), float(p[2])) for k, p in zip(ids, poses)}


def chordal_values(graph, anchor_pose: tuple[float, float, float] | None = None):
    """Chordal initial gtsam.Values for the Pose2 keys of a GTSAM graph (e.g. a keyframe graph).

    Uses its BetweenFactorPose2 factors (Gaussian or Robust noise); the anchor is the first
    PriorFactorPose2's key at its prior mean (else the lowest key at `anchor_pose` or the origin).
    """
    import gtsam

    data = from_gtsam(graph)
    anchor = data.anchor()
    if anchor_pose is None:
        for idx in range(graph.size()):
            f = graph.at(idx)
            if isinstance(f, gtsam.PriorFactorPose2) and int(f.keys()[0]) == anchor:
                p = f.prior()
                anchor_pose = (p.x(), p.y(), p.theta())
                break
    data.vertices = {anchor: tuple(anchor_pose or (0.0, 0.0, 0.0))}
    return poses_to_values(chordal_guess(data))


# ---------------------------------------------------------------- GTSAM refinement

def lago_guess(data: PoseGraphData) -> dict[int, Pose]:
    """gtsam.lago initialisation. LAGO accepts only diagonal noise, so it runs on a copy of the graph with
    each information matrix reduced to its diagonal (only the guess is affected, not the cost)."""
    import gtsam

    graph = gtsam.NonlinearFactorGraph()
    for e in data.edges:
        noise = gtsam.noiseModel.Diagonal.Precisions(np.diag(np.asarray(e.information, dtype=float)).copy())
        graph.add(gtsam.BetweenFactorPose2(e.i, e.j, gtsam.Pose2(*map(float, e.measurement)), noise))
    start, first = initial_poses(data), data.anchor()
    prior = gtsam.noiseModel.Diagonal.Sigmas(np.full(3, 1e-3))
    graph.add(gtsam.PriorFactorPose2(first, gtsam.Pose2(*start[first]), prior))
    return values_to_poses(gtsam.lago.initialize(graph))


def initial_guess(data: PoseGraphData, init: str) -> tuple[str, dict[int, Pose]]:
    """(init actually used, poses). "file" without vertices falls back to "odometry"."""
    if init == "chordal":
        return init, chordal_guess(data)
    if init == "lago":
        return init, lago_guess(data)
    if init == "file" and data.vertices:
        return init, dict(data.vertices)
    if init in ("file", "odometry"):
        return "odometry", odometry_guess(data)
    raise GraphmapError(f"unknown initialisation {init!r} (choose from {', '.join(INITS)})")


def _run_optimizer(graph, values, method: str, max_iterations: int, relative_tol: float, absolute_tol: float):
    """(optimised Values, iterations) of GTSAM's LM, Gauss-Newton or Dogleg."""
    import gtsam

    if method == "gn":
        params, cls = gtsam.GaussNewtonParams(), gtsam.GaussNewtonOptimizer
    elif method == "dogleg":
        params, cls = gtsam.DoglegParams(), gtsam.DoglegOptimizer
    else:
        params, cls = gtsam.LevenbergMarquardtParams(), gtsam.LevenbergMarquardtOptimizer
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(relative_tol)
    params.setAbsoluteErrorTol(absolute_tol)
    optimizer = cls(graph, values, params)
    result = optimizer.optimize()
    return result, int(optimizer.iterations())


def optimize_pose_graph(data: PoseGraphData, method: str = "robust", init: str | None = None,
                        max_iterations: int = 100, relative_tol: float = 1e-5, absolute_tol: float = 1e-5,
                        ) -> OptimizeResult:
    """Optimise a 2D pose graph; cost = GTSAM graph.error with a prior on the first vertex.

    method: "robust" (default: chordal initialisation, then LM; the file's guess is tried too when it
    starts lower than the chordal estimate, and the lower final cost wins), "lm", "gn" or "dogleg".
    init: "chordal", "lago", "file" (falls back to "odometry" without vertices) or "odometry"; default
    "chordal" for "robust", "file" otherwise.
    """
    if method not in METHODS:
        raise GraphmapError(f"unknown optimisation method {method!r} (choose from {', '.join(METHODS)})")
    if not data.node_ids():
        raise GraphmapError("pose graph is empty: no vertices and no edges")
    start = time.perf_counter()
    stages: list[Stage] = []

    def stage(name: str, t0: float, cost: float, iterations: int = 0) -> None:
        stages.append(Stage(name, time.perf_counter() - t0, float(cost), iterations))

    t0 = time.perf_counter()
    graph, _ = to_gtsam(data)  # prior at the first vertex's file pose (or the origin)
    stage("build graph", t0, float("nan"))
    init = init or ("chordal" if method == "robust" else "file")
    starts: list[tuple[str, object, float]] = []  # (init, gtsam.Values, cost)
    t0 = time.perf_counter()
    used, poses = initial_guess(data, init)
    values = poses_to_values(poses)
    cost0 = graph.error(values)
    stage(f"init {used}", t0, cost0)
    starts.append((used, values, cost0))
    if method == "robust" and used != "file" and data.vertices:
        file_values = poses_to_values(data.vertices)
        file_cost = graph.error(file_values)
        if file_cost < cost0:  # e.g. a warm start from an earlier optimisation
            starts.append(("file", file_values, file_cost))
    nonlinear = "lm" if method == "robust" else method
    best: tuple[float, str, object, float, int] | None = None
    candidates = {}
    for name, values, cost0 in starts:
        t0 = time.perf_counter()
        result, iterations = _run_optimizer(graph, values, nonlinear, max_iterations, relative_tol,
                                            absolute_tol)
        cost = graph.error(result)
        stage(f"{nonlinear} from {name}", t0, cost, iterations)
        candidates[name] = float(cost)
        if best is None or cost < best[0]:
            best = (float(cost), name, result, float(cost0), iterations)
    assert best is not None
    cost, name, result, cost0, iterations = best
    return OptimizeResult(
        poses=values_to_poses(result), values=result, initial_cost=cost0, final_cost=cost,
        iterations=iterations, seconds=time.perf_counter() - start, init=name, method=method,
        stages=stages, candidates=candidates if len(candidates) > 1 else {},
    )
