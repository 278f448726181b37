"""LiDAR scan matching on numpy arrays: scan points, likelihood grids, correlative search, ICP.

Conventions: a pose is (x, y, yaw) of base_link in the map frame; `points_base` are (N, 2) points in
base_link (apply the laser extrinsic with `transform_points` first); map points are (M, 2) in the map
frame. Covariances are 3x3 over (x, y, yaw) in the map frame unless a name says `local`
(GTSAM Pose2 tangent = body frame; see `covariance_to_local`).

The correlative search is exact on the grid (the argmax an exhaustive search over rotations x cell
offsets would return) but computed by branch-and-bound on a max-pooled pyramid (Olson 2009,
Hess et al. 2016), so one code path serves both the small sequential window and the large loop window.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import cv2
import numpy as np
from scipy.spatial import cKDTree

from graphmap.geometry import se2_between, wrap_angle
from graphmap.records import Scan

MAX_GATHER = 4_000_000  # candidate x point lookups per batch (bounds memory of the vectorised search)


# ----------------------------------------------------------------------------- points


def scan_points(
    scan: Scan | tuple[np.ndarray, np.ndarray],
    max_range: float | None = None,
    min_range: float | None = None,
) -> np.ndarray:
    """(N, 2) float64 points in the sensor frame of the valid beams of a scan (any field of view).

    `scan` is a Scan or (ranges, angles). NaN/inf, <= range_min / min_range and >= range_max /
    max_range beams (no-returns) are dropped.
    """
    if isinstance(scan, Scan):
        ranges, angles = np.asarray(scan.ranges, float), scan.angles
        lo = scan.range_min if min_range is None else max(min_range, scan.range_min)
        hi = scan.range_max if max_range is None else min(max_range, scan.range_max)
    else:
        ranges, angles = np.asarray(scan[0], float), np.asarray(scan[1], float)
        lo = 0.0 if min_range is None else min_range
        hi = np.inf if max_range is None else max_range
    with np.errstate(invalid="ignore"):
        ok = np.isfinite(ranges) & (ranges > lo) & (ranges < hi)
    r, a = ranges[ok], angles[ok]
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def transform_points(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Points (N, 2) expressed in the frame whose pose (x, y, yaw) is given -> parent frame."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    p = np.asarray(points, float)
    return np.column_stack([c * p[:, 0] - s * p[:, 1] + pose[0], s * p[:, 0] + c * p[:, 1] + pose[1]])


def _cell_keys(points: np.ndarray, voxel: float) -> np.ndarray:
    """One int64 key per point: the `voxel`-sized square cell it falls in."""
    keys = np.floor(points / voxel).astype(np.int64)
    return keys[:, 0] * 2_000_003 + keys[:, 1]


def voxel_indices(points: np.ndarray, voxel: float) -> np.ndarray:
    """Indices of `voxel_downsample`'s points: the first point of each `voxel`-sized cell, ascending."""
    if len(points) == 0 or voxel <= 0:
        return np.arange(len(points))
    _, first = np.unique(_cell_keys(points, voxel), return_index=True)
    return np.sort(first)


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the first) per `voxel`-sized square cell; keeps order of first occurrence."""
    if len(points) == 0 or voxel <= 0:
        return points
    return points[voxel_indices(points, voxel)]


def voxel_sample(points: np.ndarray, voxel: float, seed: int = 0) -> np.ndarray:
    """One point per `voxel`-sized square cell, drawn at random among the cell's points (`seed`: the same
    points and seed give the same sample); the points kept stay in their order.

    Unlike `voxel_downsample` the point kept does not depend on the direction the beams sweep: with beams
    finer than the cell, the first point of a cell lies at the edge the beams enter it by -- a bias the
    matcher reads as a turn (+0.03 deg per match on a 0.25 deg LiDAR along a plain corridor, 0.004 deg
    drawn at random). A rule tied to the cell (its centre's point, the centroid) is unbiased too but puts
    the points on the grid of the robot's frame, which a scan taken a few cm on then matches best at no
    motion. The point is one measurement: its noise, which the match covariance reflects, is the sensor's."""
    if len(points) == 0 or voxel <= 0:
        return points
    cell = _cell_keys(points, voxel)
    order = np.argsort(cell, kind="stable")
    _, start, counts = np.unique(cell[order], return_index=True, return_counts=True)
    draw = (np.random.default_rng(seed).random(len(start)) * counts).astype(np.int64)
    return points[np.sort(order[start + draw])]


def matching_points(scan: Scan, laser_in_base: np.ndarray, max_range: float, voxel: float) -> np.ndarray:
    """A scan's points for matching: valid beams within `max_range`, in base_link, one per `voxel` cell
    (`voxel_sample`, seeded with the scan's stamp)."""
    points = transform_points(scan_points(scan, max_range=max_range), laser_in_base)
    return voxel_sample(points, voxel, seed=scan.stamp_ns)


def covariance_to_local(cov_map: np.ndarray, yaw: float) -> np.ndarray:
    """Map-frame (x, y, yaw) covariance of a pose -> body-frame (GTSAM Pose2 tangent) covariance."""
    r = np.eye(3)
    c, s = np.cos(yaw), np.sin(yaw)
    r[:2, :2] = [[c, s], [-s, c]]  # R(yaw)^T
    return r @ cov_map @ r.T


def relative_measurement(
    anchor_pose: np.ndarray, pose: np.ndarray, cov_map: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Between-factor measurement anchor ⊖ pose and its body-frame covariance (anchor held fixed)."""
    return se2_between(anchor_pose, pose), covariance_to_local(cov_map, float(pose[2]))


# ----------------------------------------------------------------------------- grids


@dataclass
class LikelihoodGrid:
    """exp(-d^2 / 2 sigma^2) of the distance d to the nearest map point, on a square grid.

    values[iy, ix] is the cell [x0 + ix*res, x0 + (ix+1)*res) x [y0 + iy*res, ...); a zero border
    cell surrounds the map so out-of-map lookups read 0.
    """

    values: np.ndarray  # float32 (H, W)
    origin: np.ndarray  # (2,) map coordinates of the lower-left corner of cell (0, 0)
    resolution: float
    sigma: float
    _pyramids: dict[int, GridPyramid] = field(default_factory=dict, repr=False)
    _cache: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @classmethod
    def from_points(
        cls,
        points_world: np.ndarray,
        resolution: float = 0.05,
        sigma: float = 0.05,
        margin: float | None = None,
    ) -> LikelihoodGrid:
        """Rasterise map points and distance-transform them (cv2, 5x5-mask Euclidean)."""
        pts = np.asarray(points_world, float)
        if len(pts) == 0:
            raise ValueError("LikelihoodGrid needs at least one map point")
        margin = 3.0 * sigma + 2 * resolution if margin is None else margin
        lo = pts.min(0) - margin
        size = np.ceil((pts.max(0) + margin - lo) / resolution).astype(int) + 1
        ij = np.floor((pts - lo) / resolution).astype(np.int64)
        img = np.ones((size[1], size[0]), np.uint8)
        img[ij[:, 1], ij[:, 0]] = 0
        values = cv2.distanceTransform(img, cv2.DIST_L2, 5)  # 5x5 mask: ~1% distance error, 2x faster
        k = -0.5 * (resolution / sigma) ** 2
        np.multiply(values, values, out=values)  # in place: exp(d * d * k) as float32
        values *= np.float32(k)
        np.exp(values, out=values)
        values[[0, -1], :] = 0.0
        values[:, [0, -1]] = 0.0
        return cls(values, lo, resolution, sigma)

    @property
    def log_values(self) -> np.ndarray:
        """log(max(values, 0.05)): per-point log-likelihood with an outlier floor (built on first use)."""
        if "log" not in self._cache:
            self._cache["log"] = np.log(np.maximum(self.values, np.float32(0.05)))
        return self._cache["log"]

    def lookup(self, points_world: np.ndarray, bilinear: bool = True) -> np.ndarray:
        """Grid value at each point (N,) (or (..., N) for (..., N, 2)); 0 outside the grid."""
        u = (points_world[..., 0] - self.origin[0]) / self.resolution
        v = (points_world[..., 1] - self.origin[1]) / self.resolution
        h, w = self.values.shape
        flat = self.values.ravel()
        if not bilinear:
            iu = np.clip(u.astype(np.int64), 0, w - 1)
            iv = np.clip(v.astype(np.int64), 0, h - 1)
            return flat[iv * w + iu]
        u, v = np.clip(u - 0.5, 0, w - 1.001), np.clip(v - 0.5, 0, h - 1.001)
        iu, iv = u.astype(np.int64), v.astype(np.int64)
        fu, fv = u - iu, v - iv
        i00 = iv * w + iu
        top = flat[i00] * (1 - fu) + flat[i00 + 1] * fu
        bot = flat[i00 + w] * (1 - fu) + flat[i00 + w + 1] * fu
        return top * (1 - fv) + bot * fv

    def score(self, points_base: np.ndarray, pose: np.ndarray, bilinear: bool = True) -> float:
        """Mean grid value of the points placed at `pose`: the correlative match score in [0, 1]."""
        return (
            float(self.lookup(transform_points(points_base, pose), bilinear).mean())
            if len(points_base)
            else 0.0
        )

    def pyramid(self, depth: int, margin: int = 0) -> GridPyramid:
        """The max-pooled pyramid of this grid (built once per depth and margin, then cached)."""
        key = depth if margin == 0 else (depth, margin)
        if key not in self._pyramids:
            self._pyramids[key] = GridPyramid.from_grid(self, depth, margin)
        return self._pyramids[key]


@dataclass
class GridPyramid:
    """Branch-and-bound precomputation grids (Cartographer style), all at the base resolution.

    levels[h][iy, ix] = max of the base grid over cells [ix, ix + 2^h) x [iy, iy + 2^h), on a copy of
    the base grid padded with 2^depth zero cells below/left and one above/right, so any clipped
    lookup outside reads a valid upper bound (0 far out). `origin` is the map position of that
    padded grid's cell (0, 0). With `margin` > 0 every level carries `margin` more zero cells on each
    side: cell (iy, ix) above is levels[h][iy + margin, ix + margin] (the values are the same), which
    lets a small-window search gather without clipping (see `_make_search`).
    """

    levels: list[np.ndarray]
    origin: np.ndarray
    resolution: float
    margin: int = 0

    @classmethod
    def from_grid(cls, grid: LikelihoodGrid, depth: int, margin: int = 0) -> GridPyramid:
        pad = 2**depth
        base = cv2.copyMakeBorder(grid.values, pad + margin, 1 + margin, pad + margin, 1 + margin,
                                  cv2.BORDER_CONSTANT, value=0.0)
        levels = [base]
        for h in range(1, depth + 1):
            k = 2**h
            levels.append(
                cv2.dilate(
                    base,
                    np.ones((k, k), np.uint8),
                    anchor=(0, 0),
                    borderType=cv2.BORDER_CONSTANT,
                    borderValue=0.0,
                )
            )
        return cls(levels, grid.origin - pad * grid.resolution, grid.resolution, margin)

    @property
    def depth(self) -> int:
        return len(self.levels) - 1


# ----------------------------------------------------------------------------- results


@dataclass
class MatchResult:
    """A scan-to-map match: pose of base_link in the map, its score and covariance (map frame)."""

    pose: np.ndarray  # (3,)
    score: float  # mean likelihood of the points at `pose`, in [0, 1]
    covariance: np.ndarray  # 3x3 (x, y, yaw), map frame
    valid: bool = True
    reason: str = "ok"
    n_points: int = 0
    inlier_fraction: float = float("nan")
    rmse: float = float("nan")
    degenerate: bool = False
    second_best_score: float = 0.0  # best score of a distinct peak (loop matches only)
    second_best_pose: np.ndarray | None = None
    stats: dict = field(default_factory=dict)

    @property
    def local_covariance(self) -> np.ndarray:
        """Covariance in the body frame at `pose` (GTSAM Pose2 tangent convention)."""
        return covariance_to_local(self.covariance, float(self.pose[2]))


# ----------------------------------------------------------------------------- correlative search


def default_angular_step(points_base: np.ndarray, resolution: float, percentile: float = 90.0) -> float:
    """Rotation step that moves a typical far point by about one cell (Hess et al. 2016, eq. 7)."""
    r = np.percentile(np.hypot(points_base[:, 0], points_base[:, 1]), percentile) if len(points_base) else 1.0
    r = max(float(r), 2 * resolution)
    return float(np.arccos(1.0 - resolution**2 / (2.0 * r * r)))


def _depth_for_window(window_cells: int, max_depth: int = 7) -> int:
    return int(min(max_depth, max(1, np.ceil(np.log2(max(2 * window_cells + 1, 2))) - 1)))


@dataclass
class _Search:
    """The discretised problem: rotated scans as base cell indices, offsets in cells."""

    pyr: GridPyramid
    angles: np.ndarray  # (R,)
    bx: np.ndarray  # (R, N) int32 base cell x of each rotated point at zero offset
    by: np.ndarray
    wx: int
    wy: int
    center: np.ndarray
    prior: tuple[float, float] | None = None  # (translation std [m], rotation std [rad]) of the score penalty
    rot_penalty: np.ndarray | None = None  # (R,) float32
    # (R, N) flat index into the margin-padded levels at zero offset, valid for offsets in [-reach, reach]
    # (points far outside moved to where every such offset reads 0, as the clipped lookup does); None: clip
    flat_base: np.ndarray | None = None
    reach: int = 0

    def evaluate(self, level: int, r: np.ndarray, ox: np.ndarray, oy: np.ndarray) -> np.ndarray:
        """Mean max-pooled value at `level` for candidates (r, ox, oy); exact score at level 0."""
        grid = self.pyr.levels[level]
        h, w = grid.shape
        flat = grid.ravel()
        n = self.bx.shape[1]
        out = np.empty(len(r), np.float32)
        step = max(1, MAX_GATHER // max(n, 1))
        direct = (
            self.flat_base is not None
            and len(r) > 0
            and -self.reach <= min(ox.min(), oy.min())
            and max(ox.max(), oy.max()) <= self.reach
        )
        m = self.pyr.margin
        for s in range(0, len(r), step):
            sl = slice(s, s + step)
            if direct:  # one gather, no clipping (same cells, same values)
                y = self.flat_base[r[sl]] + (oy[sl] * w + ox[sl])[:, None]
            else:
                x = self.bx[r[sl]] + (ox[sl, None] + m)
                y = self.by[r[sl]] + (oy[sl, None] + m)
                np.minimum(np.maximum(x, 0, out=x), w - 1, out=x)  # = np.clip, without its Python overhead
                np.minimum(np.maximum(y, 0, out=y), h - 1, out=y)
                y *= w
                y += x
            out[sl] = flat[y].sum(1) / n
        if self.prior is not None:  # penalty at the node's offset nearest the centre: still an upper bound
            span = 2**level - 1
            nx = np.minimum(np.maximum(ox, 0), ox + span).astype(np.float32)  # np.clip(0, ox, ox + span)
            ny = np.minimum(np.maximum(oy, 0), oy + span).astype(np.float32)
            res = self.pyr.resolution
            out *= np.exp(-0.5 * ((nx * nx + ny * ny) * (res / self.prior[0]) ** 2)) * self.rot_penalty[r]
        return out

    def pose(self, r: int, ox: int, oy: int) -> np.ndarray:
        res = self.pyr.resolution
        return np.array([self.center[0] + ox * res, self.center[1] + oy * res, wrap_angle(self.angles[r])])


def _make_search(
    points_base: np.ndarray,
    pyr: GridPyramid,
    center: np.ndarray,
    linear_window_m: float,
    angular_window_rad: float,
    angular_step_rad: float,
    prior_std: tuple[float, float] | None = None,
) -> _Search:
    n_rot = int(np.floor(angular_window_rad / angular_step_rad + 1e-9))
    if angular_window_rad >= np.pi - 1e-9:  # full circle: no duplicate at +-pi
        n_rot = int(np.ceil(np.pi / angular_step_rad))
        angles = center[2] + angular_step_rad * np.arange(-n_rot, n_rot)
    else:
        angles = center[2] + angular_step_rad * np.arange(-n_rot, n_rot + 1)
    c, s = np.cos(angles)[:, None], np.sin(angles)[:, None]
    px, py = points_base[:, 0][None], points_base[:, 1][None]
    res = pyr.resolution
    bx = np.floor((c * px - s * py + center[0] - pyr.origin[0]) / res).astype(np.int32)
    by = np.floor((s * px + c * py + center[1] - pyr.origin[1]) / res).astype(np.int32)
    w = int(np.ceil(linear_window_m / res - 1e-9))
    rot_pen = None
    if prior_std is not None:
        rot_pen = np.exp(-0.5 * (wrap_angle(angles - center[2]) / prior_std[1]) ** 2).astype(np.float32)
    search = _Search(pyr, angles, bx, by, w, w, np.asarray(center, float), prior_std, rot_pen)
    reach = _search_reach(w, pyr.depth)
    m = pyr.margin
    if m > 0 and m >= 2 * reach - 1:
        # Clamp the cells so every offset in [-reach, reach] stays inside the padded levels. A clamped point
        # lies >= margin - reach cells outside the grid: all its lookups, before and after clamping, read the
        # zero padding (as the clipped lookup does), so scores are unchanged.
        hm, wm = pyr.levels[0].shape
        it = np.int32 if hm * wm < 2**31 else np.int64
        fx = np.clip(bx.astype(it) + m, reach, wm - 1 - reach)
        fy = np.clip(by.astype(it) + m, reach, hm - 1 - reach)
        search.flat_base = fy * it(wm) + fx
        search.reach = reach
    return search


def _search_reach(window_cells: int, depth: int) -> int:
    """Largest |offset| branch_and_bound evaluates: the window plus the greedy descent's overshoot."""
    return window_cells + (2 ** (depth - 1) if depth > 0 else 0)


def search_margin(window_cells: int, depth: int) -> int:
    """Pyramid margin (GridPyramid.margin) that lets `_Search.evaluate` gather without clipping."""
    return 2 * _search_reach(window_cells, depth) - 1


def search_pyramid(grid: LikelihoodGrid, window_cells: int, depth: int, max_margin: int = 64) -> GridPyramid:
    """The grid's pyramid for a +-window_cells search: padded for clip-free gathers when that costs at most
    `max_margin` cells a side (rounded up to a multiple of 8, so nearby windows share one cached pyramid)."""
    margin = -(-search_margin(window_cells, depth) // 8) * 8
    return grid.pyramid(depth, margin if margin <= max_margin else 0)


class Exclusion(NamedTuple):
    """Poses a peak search skips: within `radius_m` of `pose` (of the line through it along the unit vector
    `along`, if given) and within `radius_rad` of its yaw."""

    pose: np.ndarray
    radius_m: float
    radius_rad: float
    along: np.ndarray | None = None

    def contains(self, x: np.ndarray, y: np.ndarray, yaw: np.ndarray) -> np.ndarray:
        dx, dy = x - self.pose[0], y - self.pose[1]
        dist = np.hypot(dx, dy) if self.along is None else np.abs(dx * self.along[1] - dy * self.along[0])
        return (dist <= self.radius_m) & (np.abs(wrap_angle(yaw - self.pose[2])) <= self.radius_rad)


def branch_and_bound(
    search: _Search,
    lower_bound: float,
    exclude: tuple[np.ndarray, float, float] | Sequence[Exclusion] | None = None,
    n_probes: int = 6,
) -> tuple[float, np.ndarray, int] | None:
    """Best (score, (r, ox, oy), nodes evaluated) with score > lower_bound, or None.

    Level-synchronous B&B: every surviving node of a level is scored at once (vectorised); nodes whose
    max-pooled bound is <= the best exact score found so far are pruned; the incumbent is improved at
    each level by a greedy descent from the best few nodes to a leaf. Exact on the grid.
    `exclude = (pose, radius_m, radius_rad)` drops solutions near a pose (second-best-peak search); a
    sequence of `Exclusion`s drops those in any of them.
    """
    if exclude is not None and len(exclude) and not isinstance(exclude[0], Exclusion):
        exclude = [Exclusion(*exclude)]
    depth = search.pyr.depth
    step = 2**depth
    wx, wy = search.wx, search.wy
    gx = np.arange(-wx, wx + 1, step, dtype=np.int32)
    gy = np.arange(-wy, wy + 1, step, dtype=np.int32)
    n_rot = len(search.angles)
    r, ox, oy = (a.ravel() for a in np.meshgrid(np.arange(n_rot, dtype=np.int32), gx, gy, indexing="ij"))
    best, best_node, evaluated = lower_bound, None, 0

    def allowed(rr: np.ndarray, xx: np.ndarray, yy: np.ndarray) -> np.ndarray:
        ok = np.ones(len(rr), bool)
        res = search.pyr.resolution
        x, y, yaw = search.center[0] + xx * res, search.center[1] + yy * res, search.angles[rr]
        for region in exclude or ():
            ok &= ~region.contains(x, y, yaw)
        return ok

    def mask(vals: np.ndarray, rr: np.ndarray, xx: np.ndarray, yy: np.ndarray) -> None:
        if exclude is not None:
            vals[~allowed(rr, xx, yy)] = -1.0

    quad_x, quad_y = np.array([0, 1, 0, 1], np.int32), np.array([0, 0, 1, 1], np.int32)
    for level in range(depth, -1, -1):
        if len(r) == 0:
            break
        scores = search.evaluate(level, r, ox, oy)
        evaluated += len(r)
        if level == 0:
            mask(scores, r, ox, oy)
            i = int(np.argmax(scores))
            if scores[i] > best:
                best, best_node = float(scores[i]), (int(r[i]), int(ox[i]), int(oy[i]))
            break
        # incumbent: greedy descent (best child at each level) from the most promising nodes
        top = np.argsort(-scores)[:n_probes]
        pr, px, py = r[top], ox[top], oy[top]
        rows4 = 4 * np.arange(len(pr))
        for sub in range(level - 1, -1, -1):
            h = 2**sub
            kids_x = (px[:, None] + h * quad_x).ravel()
            kids_y = (py[:, None] + h * quad_y).ravel()
            kids_r = np.repeat(pr, 4)
            val = search.evaluate(sub, kids_r, kids_x, kids_y)
            val[(kids_x > wx) | (kids_y > wy)] = -1.0
            if sub == 0:
                mask(val, kids_r, kids_x, kids_y)
            pick = np.argmax(val.reshape(-1, 4), axis=1) + rows4
            pr, px, py = kids_r[pick], kids_x[pick], kids_y[pick]
        exact = search.evaluate(0, pr, px, py)
        exact[(px > wx) | (py > wy)] = -1.0
        mask(exact, pr, px, py)
        j = int(np.argmax(exact))
        if exact[j] > best:
            best, best_node = float(exact[j]), (int(pr[j]), int(px[j]), int(py[j]))
        keep = scores > best
        r, ox, oy = r[keep], ox[keep], oy[keep]
        # children: split the 2^level square into four 2^(level-1) squares inside the window
        half = 2 ** (level - 1)
        cr = np.repeat(r, 4)
        cx = (ox[:, None] + half * quad_x).ravel()
        cy = (oy[:, None] + half * quad_y).ravel()
        inside = (cx <= wx) & (cy <= wy)
        r, ox, oy = cr[inside], cx[inside], cy[inside]
    if best_node is None:
        return None
    return best, np.array(best_node), evaluated


def response_covariance(
    points_base: np.ndarray,
    grid: LikelihoodGrid,
    pose: np.ndarray,
    linear_half_m: float,
    linear_step_m: float,
    angular_half_rad: float,
    angular_step_rad: float,
    effective_points: float = 20.0,
    min_std: tuple[float, float, float] = (0.01, 0.01, 0.003),
) -> np.ndarray:
    """Olson (2009) covariance: weighted second moments of the match response on a lattice around `pose`.

    The response of a pose is exp(sum_i log v_i * effective_points / N) (v_i: likelihood of point i,
    floored at 0.05): the points are treated as `effective_points` independent measurements, since
    neighbouring beams are strongly correlated. A flat response (corridor) spreads the weight over the
    lattice and gives a large variance along that direction. Floored by adding diag(min_std^2).
    """
    res = grid.resolution
    k = max(1, round(linear_step_m / res))  # lattice on whole cells: pure integer gathers
    nl = max(1, round(linear_half_m / (k * res)))
    na = max(1, round(angular_half_rad / angular_step_rad))
    cells = k * np.arange(-nl, nl + 1)
    ang = angular_step_rad * np.arange(-na, na + 1)
    th = pose[2] + ang
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    px, py = points_base[:, 0][None], points_base[:, 1][None]
    ix = np.floor((c * px - s * py + pose[0] - grid.origin[0]) / res).astype(np.int64)  # (A, N)
    iy = np.floor((s * px + c * py + pose[1] - grid.origin[1]) / res).astype(np.int64)
    h, w = grid.values.shape
    x = np.clip(ix[:, None, None, :] + cells[None, :, None, None], 0, w - 1)  # (A, Tx, 1, N)
    y = np.clip(iy[:, None, None, :] + cells[None, None, :, None], 0, h - 1)  # (A, 1, Ty, N)
    idx = y * w + x
    if "log" in grid._cache:  # a reused grid (loop submaps): the cached log raster
        logs = grid.log_values.ravel()[idx]
    else:  # a grid used once (sequential local map): log of the gathered values only, same numbers
        logs = np.log(np.maximum(grid.values.ravel()[idx], np.float32(0.05)))
    ll = logs.mean(-1).reshape(len(ang), -1) * effective_points  # (A, T)
    wgt = np.exp(ll - ll.max()).ravel()
    dx, dy = np.meshgrid(cells * res, cells * res, indexing="ij")
    offs = np.stack([dx.ravel(), dy.ravel()], -1)  # (T, 2)
    samples = np.column_stack([np.tile(offs, (len(ang), 1)), np.repeat(ang, len(offs))])
    wsum = wgt.sum()
    mean = wgt @ samples / wsum
    d = samples - mean
    cov = (d * wgt[:, None]).T @ d / wsum
    return cov + np.diag(np.square(min_std))


def correlative_match(
    points_base: np.ndarray,
    grid: LikelihoodGrid,
    initial: np.ndarray,
    linear_window_m: float = 0.3,
    angular_window_rad: float = np.radians(15.0),
    angular_step_rad: float | None = None,
    min_score: float = 0.0,
    depth: int | None = None,
    covariance: bool = True,
    effective_points: float = 20.0,
    prior_std: tuple[float, float] | None = None,
) -> MatchResult:
    """Best pose within +-linear_window_m, +-angular_window_rad of `initial` (exact on the grid).

    With `prior_std = (sigma_t, sigma_r)` the score is multiplied by
    exp(-|dt|^2 / 2 sigma_t^2 - dyaw^2 / 2 sigma_r^2)
    of the offset from `initial` (as Cartographer's / Karto's delta penalties), so where the geometry
    leaves a direction free the peak stays near the initial guess. `score` is the unpenalised score.

    The step in translation is the grid resolution; `angular_step_rad` defaults to
    `default_angular_step`. Covariance: `response_covariance` over the search window (coarsely
    sampled: 7x7 translations x 5 rotations), so a corridor gives a large variance along it.
    """
    initial = np.asarray(initial, float)
    n = len(points_base)
    if n == 0:
        return MatchResult(initial, 0.0, np.diag([1e2, 1e2, 1e1]), False, "no points", 0)
    step = (
        default_angular_step(points_base, grid.resolution) if angular_step_rad is None else angular_step_rad
    )
    w_cells = int(np.ceil(linear_window_m / grid.resolution))
    depth = _depth_for_window(w_cells) if depth is None else depth
    search = _make_search(points_base, search_pyramid(grid, w_cells, depth), initial, linear_window_m,
                          angular_window_rad, step, prior_std)
    found = branch_and_bound(search, min_score)
    if found is None:
        return MatchResult(
            initial,
            grid.score(points_base, initial),
            np.diag([1e2, 1e2, 1e1]),
            False,
            f"no pose scores above {min_score:.2f}",
            n,
        )
    _, (r, ox, oy), evaluated = found
    pose = search.pose(r, ox, oy)
    score = grid.score(points_base, pose, bilinear=False)
    cov = (
        response_covariance(
            points_base,
            grid,
            pose,
            linear_window_m,
            max(linear_window_m / 3, grid.resolution),
            min(angular_window_rad, np.radians(4.0)),
            max(step, np.radians(2.0)),
            effective_points,
        )
        if covariance
        else np.diag([1e-4, 1e-4, 1e-5])
    )
    return MatchResult(
        pose, score, cov, True, "ok", n, stats={"evaluated": evaluated, "n_rotations": len(search.angles)}
    )


# ----------------------------------------------------------------------------- ICP


@dataclass
class LocalMap:
    """Map points with normals, a KD-tree and a likelihood grid: what both matchers need.

    Treat it as immutable and cache it; pyramids and other grids are built lazily and cached on it.
    """

    points: np.ndarray  # (M, 2) map frame, with a line-like neighbourhood (used by ICP)
    normals: np.ndarray  # (M, 2) unit
    tree: cKDTree  # over `points`
    grid: LikelihoodGrid
    all_points: np.ndarray  # (K, 2) every voxel-filtered map point (used by the grids)
    _grids: dict[tuple[float, float], LikelihoodGrid] = field(default_factory=dict, repr=False)
    _all_tree: cKDTree | None = field(default=None, repr=False)
    _lines: np.ndarray | None = field(default=None, repr=False)

    @property
    def lines(self) -> np.ndarray:
        """(M + 1, 3) rows (n_x, n_y, n . p) of the ICP points' lines, then a zero row: indexing it with
        a KD-tree answer (M = no neighbour) gives a zero normal, so a zero residual and Jacobian (cached)."""
        if self._lines is None:
            lines = np.zeros((len(self.points) + 1, 3))
            lines[:-1, :2] = self.normals
            lines[:-1, 2] = (self.points * self.normals).sum(1)
            self._lines = lines
        return self._lines

    @property
    def all_tree(self) -> cKDTree:
        """KD-tree over `all_points` (built on first use)."""
        if self._all_tree is None:
            self._all_tree = cKDTree(self.all_points)
        return self._all_tree

    def grid_at(self, resolution: float, sigma: float | None = None) -> LikelihoodGrid:
        """A likelihood grid of the same points at another resolution (sigma defaults to it); cached."""
        sigma = resolution if sigma is None else sigma
        if np.isclose(resolution, self.grid.resolution) and np.isclose(sigma, self.grid.sigma):
            return self.grid
        key = (round(resolution, 6), round(sigma, 6))
        if key not in self._grids:
            self._grids[key] = LikelihoodGrid.from_points(self.all_points, resolution, sigma)
        return self._grids[key]

    @classmethod
    def from_points(
        cls,
        points_world: np.ndarray,
        resolution: float = 0.05,
        sigma: float = 0.05,
        voxel: float | None = None,
        normal_radius: float = 0.25,
        center: np.ndarray | None = None,
        max_radius: float | None = None,
    ) -> LocalMap:
        """Voxel-filter (default resolution/2), optionally crop to `max_radius` around `center`, build."""
        pts = np.asarray(points_world, float)
        if center is not None and max_radius is not None:
            pts = pts[np.hypot(pts[:, 0] - center[0], pts[:, 1] - center[1]) < max_radius]
        pts = voxel_downsample(pts, resolution / 2 if voxel is None else voxel)
        normals, ok = estimate_normals(pts, normal_radius)
        grid = LikelihoodGrid.from_points(pts, resolution, sigma)
        return cls(pts[ok], normals[ok], cKDTree(pts[ok]), grid, pts)


@dataclass(frozen=True)
class KeyframeCloud:
    """One keyframe's matching points with their normals, in the keyframe's own (base_link) frame.

    Built once per keyframe (`from_points`); a LocalMap of several keyframes is then a rigid transform of each
    cloud, a concatenation, one voxel filter, one distance transform and one KD-tree (`build_local_map`),
    instead of a normal estimate over the merged points every time the map is rebuilt.
    """

    points: np.ndarray  # (N, 2) keyframe frame, voxel-filtered
    normals: np.ndarray  # (N, 2) unit, keyframe frame
    ok: np.ndarray  # (N,) bool: line-like neighbourhood (see estimate_normals)

    @classmethod
    def from_points(
        cls, points_base: np.ndarray, resolution: float = 0.05, voxel: float | None = None,
        normal_radius: float = 0.25,
    ) -> KeyframeCloud:
        """Voxel-filter (default resolution/2, as LocalMap.from_points); normals in the keyframe's frame."""
        pts = np.asarray(points_base, float).reshape(-1, 2)
        pts = voxel_downsample(pts, resolution / 2 if voxel is None else voxel)
        normals, ok = estimate_normals(pts, normal_radius)
        return cls(pts, normals, ok)


def build_local_map(
    clouds: list[KeyframeCloud] | tuple[KeyframeCloud, ...],
    poses: np.ndarray,
    resolution: float = 0.05,
    sigma: float | None = None,
    voxel: float | None = None,
) -> LocalMap:
    """A LocalMap of keyframe clouds, one (3,) pose of each keyframe in the map frame.

    Points and normals are rotated into the map with their keyframe's pose and concatenated (in order:
    the first cloud wins a shared voxel, as in `LocalMap.from_points`), voxel-filtered (default
    resolution/2), then rasterised into one likelihood grid (sigma defaults to the resolution) and one
    KD-tree over the line-like points. Unlike `LocalMap.from_points` the normals come from each
    keyframe's own points, not from the merged set.
    """
    poses = np.atleast_2d(np.asarray(poses, float))
    if len(clouds) != len(poses):
        raise ValueError(f"{len(clouds)} clouds but {len(poses)} poses")
    if not clouds:
        raise ValueError("build_local_map needs at least one keyframe cloud")
    n = sum(len(c.points) for c in clouds)
    world, normals, ok = np.empty((n, 2)), np.empty((n, 2)), np.empty(n, bool)
    i = 0
    for c, q in zip(clouds, poses):
        j = i + len(c.points)
        cq, sq = np.cos(q[2]), np.sin(q[2])
        rot = np.array([[cq, sq], [-sq, cq]])  # row vectors: p @ rot = R(q) p
        np.matmul(c.points, rot, out=world[i:j])
        world[i:j] += q[:2]
        np.matmul(c.normals, rot, out=normals[i:j])
        ok[i:j] = c.ok
        i = j
    keep = voxel_indices(world, resolution / 2 if voxel is None else voxel)
    world, normals, ok = world[keep], normals[keep], ok[keep]
    grid = LikelihoodGrid.from_points(world, resolution, resolution if sigma is None else sigma)
    line = world[ok]
    return LocalMap(line, normals[ok], cKDTree(line), grid, world)


def estimate_normals(
    points: np.ndarray, radius: float = 0.25, k: int = 8, max_flatness: float = 0.35
) -> tuple[np.ndarray, np.ndarray]:
    """Unit normals from the PCA of each point's k nearest neighbours within `radius`, and a mask
    of points whose neighbourhood is line-like (>= 3 neighbours, sqrt(l_min/l_max) <= max_flatness)."""
    m = len(points)
    if m < 3:
        return np.zeros((m, 2)), np.zeros(m, bool)
    k = min(k, m)
    dist, idx = cKDTree(points).query(points, k=k, distance_upper_bound=radius)
    valid = np.isfinite(dist)
    nb = points[np.minimum(idx, m - 1)]  # (M, k, 2); invalid neighbours masked below
    cnt = valid.sum(1)
    wv = valid[..., None].astype(float)
    mean = (nb * wv).sum(1) / np.maximum(cnt, 1)[:, None]
    d = (nb - mean[:, None, :]) * wv
    sxx, syy, sxy = (d[..., 0] ** 2).sum(1), (d[..., 1] ** 2).sum(1), (d[..., 0] * d[..., 1]).sum(1)
    phi = 0.5 * np.arctan2(2 * sxy, sxx - syy)  # direction of the line
    normals = np.column_stack([-np.sin(phi), np.cos(phi)])
    tr, det = sxx + syy, sxx * syy - sxy**2
    disc = np.sqrt(np.maximum(tr**2 / 4 - det, 0))
    lmax, lmin = tr / 2 + disc, np.maximum(tr / 2 - disc, 0)
    ok = (cnt >= 3) & (np.sqrt(lmin / np.maximum(lmax, 1e-12)) <= max_flatness)
    return normals, ok


@dataclass
class IcpResult:
    pose: np.ndarray
    covariance: np.ndarray  # map frame, sigma^2 (J^T W J)^-1
    inlier_fraction: float  # fraction of scan points within inlier_dist of a map point
    rmse: float  # point-to-line RMS over inliers [m]
    iterations: int
    hessian: np.ndarray


def icp_refine(
    points_base: np.ndarray,
    ref: LocalMap,
    initial: np.ndarray,
    max_iterations: int = 20,
    max_correspondence_dist: float = 0.3,
    robust_scale: float = 0.05,
    inlier_dist: float = 0.1,
    min_sigma: float = 0.01,
    tol: float = 1e-5,
    prior_std: tuple[float, float, float] | None = (0.1, 0.1, 0.1),
) -> IcpResult:
    """Point-to-line ICP (Gauss-Newton, Cauchy weights with scale `robust_scale`) against map points
    with normals; the gate `max_correspondence_dist` shrinks towards 3*robust_scale as it converges.

    `prior_std` is a weak Gaussian pull towards `initial` (residuals weighted 1/robust_scale^2) so a
    direction the geometry leaves free (corridor) stays at the correlative peak instead of sliding;
    it only matters where the scan carries (almost) no information. Covariance sigma^2 (J^T W J)^-1
    from the data alone, sigma the weighted residual std (at least `min_sigma`)."""
    pose0 = np.asarray(initial, float)
    pose = pose0.copy()
    prior = np.zeros((3, 3)) if prior_std is None else np.diag(robust_scale**2 / np.square(prior_std))
    damped = prior + 1e-9 * np.eye(3)
    n = len(points_base)
    px = np.ascontiguousarray(points_base[:, 0], dtype=float)
    py = np.ascontiguousarray(points_base[:, 1], dtype=float)
    pw = np.empty((n, 2))
    hess = np.zeros((3, 3))
    it = 0
    gate = max_correspondence_dist
    lines = ref.lines
    n_ref = len(ref.points)
    jac = np.empty((3, n))  # rows: d residual / d (x, y, yaw); zero for points without a neighbour
    for it in range(1, max_iterations + 1):
        c, s = np.cos(pose[2]), np.sin(pose[2])
        rx = c * px - s * py
        ry = s * px + c * py
        np.add(rx, pose[0], out=pw[:, 0])
        np.add(ry, pose[1], out=pw[:, 1])
        _, j = ref.tree.query(pw, k=1, distance_upper_bound=gate)
        if np.count_nonzero(j < n_ref) < 3:
            break
        ln = lines[j].T  # (3, n): n_x, n_y, n . p
        res = pw[:, 0] * ln[0]
        res += pw[:, 1] * ln[1]
        res -= ln[2]  # point-to-line distance (n . (p_w - q)); 0 without a neighbour
        jac[:2] = ln[:2]
        np.subtract(ln[1] * rx, ln[0] * ry, out=jac[2])
        w = 1.0 / (1.0 + (res / robust_scale) ** 2)
        jw = jac * w
        hess = jw @ jac.T
        grad = jw @ res
        diff = pose - pose0
        diff[2] = wrap_angle(diff[2])
        try:
            delta = -np.linalg.solve(hess + damped, grad + prior @ diff)
        except np.linalg.LinAlgError:
            break
        pose = pose + delta
        pose[2] = wrap_angle(pose[2])
        small = abs(delta[0]) + abs(delta[1]) < tol and abs(delta[2]) < tol
        if small and gate <= 3 * robust_scale + 1e-9:
            break
        if small or it >= 3:
            gate = max(3 * robust_scale, gate * 0.7)
    pw = transform_points(points_base, pose)
    dist, j = ref.tree.query(pw, k=1, distance_upper_bound=max(inlier_dist, gate))
    inl = dist < inlier_dist
    res = ((pw[inl] - ref.points[j[inl]]) * ref.normals[j[inl]]).sum(1) if inl.any() else np.zeros(0)
    rmse = float(np.sqrt(np.mean(res**2))) if len(res) else float("inf")
    w = 1.0 / (1.0 + (res / robust_scale) ** 2)
    dof = max(float(w.sum()) - 3.0, 1.0)
    sigma2 = max(float((w * res**2).sum()) / dof, min_sigma**2)
    try:
        cov = sigma2 * np.linalg.inv(hess + 1e-9 * np.eye(3))
    except np.linalg.LinAlgError:
        cov = np.diag([1e2, 1e2, 1e1])
    return IcpResult(pose, cov, float(inl.mean()) if n else 0.0, rmse, it, hess)


# ----------------------------------------------------------------------------- sequential matcher


# Noise floor (std x, y [m], yaw [rad]) added to every scan match's covariance, sequential and loop closure
# alike: the same scans, matcher and grid, so the pose graph weighs a closure against the chain it closes by
# their geometry, not by which matcher made them. (A 0.5 deg yaw floor for sequential matches only, 3x the
# closures', let a closure bend the chain where no closure held it: a late closure rotated a floor's whole
# middle about its first keyframes. Intel's relation error is the same with either: 0.0185 / 0.0186 m.)
MATCH_MIN_STD: tuple[float, float, float] = (0.015, 0.015, 0.003)


@dataclass(frozen=True)
class MatchParams:
    """Sequential matcher settings. Windows cover the Intel log's odometry error between keyframes
    (worst 0.22 m / 10.6 deg against GMapping's poses) with margin."""

    resolution: float = 0.05
    sigma: float = 0.05
    linear_window_m: float = 0.3
    angular_window_rad: float = float(np.radians(15.0))
    angular_step_rad: float | None = float(np.radians(1.0))  # ICP absorbs the rest
    # branch-and-bound pyramid depth (None: from the window). The search is exact at any depth; for the
    # +-6-cell window 2 beats the default 3 (a 4x4 top level prunes as well and the 8x8 max-pool is not built)
    search_depth: int | None = 2
    max_range: float = 30.0
    min_points: int = 40
    # weak-but-right matches (a new area in view) beat odometry on Intel: keep them, with their covariance
    min_score: float = 0.25
    min_inlier_fraction: float = 0.25
    icp_iterations: int = 20
    max_correspondence_dist: float = 0.3
    robust_scale: float = 0.03  # Cauchy scale of the point-to-line residuals (best of 0.03-0.05 on Intel)
    # mild correlative penalty (translation m, rotation rad) on the offset from `initial`
    prior_std: tuple[float, float] | None = (0.3, 0.35)
    max_icp_shift_m: float = 0.2  # ICP farther than this from the correlative peak -> keep the peak
    effective_points: float = 20.0
    degenerate_std_m: float = 0.1  # largest translational std above this flags the match as degenerate
    reject_degenerate: bool = False
    min_std: tuple[float, float, float] = MATCH_MIN_STD


def keep_prediction_along_degenerate(pose: np.ndarray, predicted: np.ndarray, cov: np.ndarray,
                                     max_std_m: float) -> np.ndarray:
    """Solution remapping (Zhang et al., ICRA 2016) in translation: along each eigenvector of the match's
    translational covariance whose std exceeds `max_std_m` the scan carries no position information, so the
    matched translation is replaced there by the predicted (odometry) one; the constrained directions and
    the yaw keep the match. Without it a corridor lets the matcher drift against the map's range edge."""
    free = degenerate_directions(cov, max_std_m)
    out = np.asarray(pose, float).copy()
    out[:2] += free @ (free.T @ (np.asarray(predicted, float)[:2] - out[:2]))
    return out


def degenerate_directions(cov: np.ndarray, max_std_m: float) -> np.ndarray:
    """(2, k) unit vectors: eigenvectors of the translational covariance whose std exceeds `max_std_m`."""
    values, vectors = np.linalg.eigh(np.asarray(cov, float)[:2, :2])
    return vectors[:, values > max_std_m**2]


# variance [m^2] a scan factor gets along a direction its match left to the odometry prediction
PREDICTED_VAR_M2 = 1e2


def scan_factor_covariance(match: MatchResult, params: MatchParams) -> np.ndarray:
    """The match's map-frame covariance, made uninformative along the directions a degenerate match took
    from the odometry prediction (`keep_prediction_along_degenerate`): there the scan measured nothing, and
    a factor repeating the raw odometry would hold its scale error against the calibrated odometry."""
    if not match.degenerate:
        return match.covariance
    free = degenerate_directions(match.covariance, params.degenerate_std_m)
    cov = np.array(match.covariance, float)
    cov[:2, :2] += PREDICTED_VAR_M2 * free @ free.T
    return cov


def match_scan(
    points_base: np.ndarray,
    local_map: LocalMap | np.ndarray,
    initial: np.ndarray,
    params: MatchParams = MatchParams(),
) -> MatchResult:
    """Sequential keyframe match: correlative B&B search around `initial`, then point-to-line ICP.

    `local_map` is a prebuilt LocalMap (cache it) or the recent keyframes' points in the map frame.
    Covariance = ICP Hessian covariance + Olson response covariance over the search window (map
    frame), so it is large along a corridor. `valid` is False (with `reason`) for too few points, a
    low correlative score, a low ICP inlier fraction, or (with reject_degenerate) degenerate geometry.
    """
    initial = np.asarray(initial, float)
    pts = (
        points_base[np.hypot(points_base[:, 0], points_base[:, 1]) < params.max_range]
        if len(points_base)
        else points_base
    )
    n = len(pts)
    if n < params.min_points:
        return MatchResult(initial, 0.0, np.diag([1e2, 1e2, 1e1]), False, f"too few points ({n})", n)
    if not isinstance(local_map, LocalMap):
        local_map = LocalMap.from_points(
            local_map,
            params.resolution,
            params.sigma,
            center=initial[:2],
            max_radius=params.max_range + params.linear_window_m,
        )
    grid = local_map.grid
    coarse = correlative_match(
        voxel_downsample(pts, params.resolution),
        grid,
        initial,
        params.linear_window_m,
        params.angular_window_rad,
        params.angular_step_rad,
        covariance=False,
        prior_std=params.prior_std,
        depth=params.search_depth,
    )
    if not coarse.valid:
        return coarse
    icp = icp_refine(
        pts,
        local_map,
        coarse.pose,
        params.icp_iterations,
        params.max_correspondence_dist,
        params.robust_scale,
    )
    pose = icp.pose
    if np.hypot(*(pose[:2] - coarse.pose[:2])) > params.max_icp_shift_m:  # ICP ran away: keep the grid peak
        pose = coarse.pose
    score = grid.score(pts, pose)
    olson = response_covariance(
        pts,
        grid,
        pose,
        params.linear_window_m,
        params.linear_window_m / 3,
        np.radians(4.0),
        np.radians(2.0),
        params.effective_points,
        (0.0, 0.0, 0.0),
    )
    cov = icp.covariance + olson + np.diag(np.square(params.min_std))
    std_max = float(np.sqrt(np.linalg.eigvalsh(cov[:2, :2])[-1]))
    degenerate = std_max > params.degenerate_std_m
    if degenerate:  # what the geometry leaves free (along a corridor) stays where the prediction put it
        pose = keep_prediction_along_degenerate(pose, initial, cov, params.degenerate_std_m)
    valid, reason = True, "ok"
    if score < params.min_score:
        valid, reason = False, f"low score {score:.2f} < {params.min_score:.2f}"
    elif icp.inlier_fraction < params.min_inlier_fraction:
        valid, reason = (
            False,
            f"low inlier fraction {icp.inlier_fraction:.2f} < {params.min_inlier_fraction:.2f}",
        )
    elif degenerate:
        reason = f"degenerate geometry (std {std_max:.2f} m along the weakest direction)"
        valid = not params.reject_degenerate
    return MatchResult(
        pose,
        score,
        cov,
        valid,
        reason,
        n,
        icp.inlier_fraction,
        icp.rmse,
        degenerate,
        stats={
            "coarse_pose": coarse.pose,
            "coarse_score": coarse.score,
            "icp_iterations": icp.iterations,
            "icp_covariance": icp.covariance,
            "response_covariance": olson,
            **coarse.stats,
        },
    )


__all__ = [
    "GridPyramid",
    "IcpResult",
    "degenerate_directions",
    "Exclusion",
    "keep_prediction_along_degenerate",
    "KeyframeCloud",
    "LikelihoodGrid",
    "LocalMap",
    "MatchParams",
    "MatchResult",
    "branch_and_bound",
    "build_local_map",
    "correlative_match",
    "covariance_to_local",
    "default_angular_step",
    "estimate_normals",
    "icp_refine",
    "match_scan",
    "matching_points",
    "relative_measurement",
    "response_covariance",
    "scan_factor_covariance",
    "scan_points",
    "transform_points",
    "voxel_downsample",
    "voxel_indices",
    "voxel_sample",
]
