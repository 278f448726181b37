"""Log-odds occupancy raster rendered from keyframe scans at their (optimised) poses.

Every beam marks the cells it crosses free and its end cell occupied (a no-return beam only clears, up to
`max_range`). Within one scan a cell is updated at most once, and a cell hit by a scan is not also cleared by it;
across scans the updates add up in log-odds, so the whole raster is a couple of vectorised bincounts and
re-rendering after an optimisation costs the same as the first render.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from graphmap.geometry import se2_compose

UNKNOWN, OCCUPIED, FREE = -1, 100, 0  # nav_msgs/OccupancyGrid values


@dataclass(frozen=True)
class OccupancyParams:
    """Sensor model in log-odds; thresholds as in map_server's trinary mode."""

    resolution: float = 0.05
    log_odds_hit: float = 0.85
    log_odds_miss: float = -0.4
    occupied_thresh: float = 0.65
    free_thresh: float = 0.196
    margin_m: float = 1.0


@dataclass(frozen=True)
class ScanRays:
    """One keyframe's beams: sensor pose in the map (3,), beam end points in the sensor frame (N, 2) and which of
    them are real returns (N,) (False: a no-return beam, cleared up to its end point only)."""

    sensor_pose: np.ndarray
    endpoints: np.ndarray
    hits: np.ndarray


@dataclass
class OccupancyGrid:
    """Log-odds raster: cell (row, col) covers x in origin_x + col*res .. +res, y likewise; row 0 is the lowest y."""

    log_odds: np.ndarray
    origin: tuple[float, float]
    resolution: float

    @property
    def shape(self) -> tuple[int, int]:
        return self.log_odds.shape

    def probabilities(self) -> np.ndarray:
        """Occupancy probability per cell; 0.5 where never observed."""
        return 1.0 - 1.0 / (1.0 + np.exp(self.log_odds))

    def observed(self) -> np.ndarray:
        return self.log_odds != 0.0

    def trinary(self, params: OccupancyParams) -> np.ndarray:
        """int8 raster in nav_msgs/OccupancyGrid convention: 100 occupied, 0 free, -1 unknown."""
        p = self.probabilities()
        out = np.full(self.shape, UNKNOWN, dtype=np.int8)
        out[p > params.occupied_thresh] = OCCUPIED
        out[(p < params.free_thresh) & self.observed()] = FREE
        return out

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """(N, 2) map coordinates -> (N, 2) integer (row, col)."""
        col = np.floor((xy[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=1)


def scan_rays(
    ranges: np.ndarray, angles: np.ndarray, sensor_pose: np.ndarray, range_min: float, range_max: float,
    missing_ray_m: float,
) -> ScanRays:
    """Beams of one scan as ScanRays: valid returns end at their range; NaN, inf and out-of-range beams are
    no-returns that clear `missing_ray_m` (0 drops them)."""
    ranges = np.asarray(ranges, float)
    hits = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    keep = hits | (missing_ray_m > 0)
    length = np.where(hits, ranges, missing_ray_m)[keep]
    a = np.asarray(angles, float)[keep]
    return ScanRays(np.asarray(sensor_pose, float), np.c_[length * np.cos(a), length * np.sin(a)], hits[keep])


def _bounds(scans: Sequence[ScanRays], params: OccupancyParams) -> tuple[tuple[float, float], tuple[int, int]]:
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for s in scans:
        ends = se2_compose(s.sensor_pose, np.c_[s.endpoints, np.zeros(len(s.endpoints))])[:, :2]
        pts = np.vstack([ends, s.sensor_pose[None, :2]])
        lo, hi = np.minimum(lo, pts.min(axis=0)), np.maximum(hi, pts.max(axis=0))
    lo -= params.margin_m
    hi += params.margin_m
    origin = tuple(np.floor(lo / params.resolution) * params.resolution)
    shape = tuple(np.ceil((hi - np.array(origin)) / params.resolution).astype(int))
    return (float(origin[0]), float(origin[1])), (int(shape[1]), int(shape[0]))


def _scan_cells(scan: ScanRays, origin: tuple[float, float], shape: tuple[int, int], res: float):
    """Linear indices of the cells one scan clears and hits (each at most once)."""
    rows, cols = shape
    c, s = np.cos(scan.sensor_pose[2]), np.sin(scan.sensor_pose[2])
    ends = scan.endpoints @ np.array([[c, s], [-s, c]]) + scan.sensor_pose[:2]
    start = scan.sensor_pose[:2]
    lengths = np.linalg.norm(ends - start, axis=1)
    step = res / 2.0
    n_steps = np.maximum((lengths / step).astype(np.int64), 1)
    beam = np.repeat(np.arange(len(ends)), n_steps)
    offsets = np.arange(n_steps.sum()) - np.repeat(np.cumsum(n_steps) - n_steps, n_steps)
    frac = offsets * step / np.maximum(lengths[beam], 1e-9)
    pts = start + frac[:, None] * (ends[beam] - start)

    def linear(xy: np.ndarray) -> np.ndarray:
        col = np.floor((xy[:, 0] - origin[0]) / res).astype(np.int64)
        row = np.floor((xy[:, 1] - origin[1]) / res).astype(np.int64)
        ok = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        return row[ok] * cols + col[ok]

    hit_cells = np.unique(linear(ends[scan.hits]))
    free_cells = np.setdiff1d(np.unique(linear(pts)), hit_cells, assume_unique=True)
    return free_cells, hit_cells


def render_occupancy(scans: Sequence[ScanRays], params: OccupancyParams) -> OccupancyGrid:
    """Log-odds raster of all scans at their poses."""
    if not scans:
        return OccupancyGrid(np.zeros((1, 1)), (0.0, 0.0), params.resolution)
    origin, shape = _bounds(scans, params)
    size = shape[0] * shape[1]
    free_count = np.zeros(size, dtype=np.int64)
    hit_count = np.zeros(size, dtype=np.int64)
    for scan in scans:
        free_cells, hit_cells = _scan_cells(scan, origin, shape, params.resolution)
        free_count[free_cells] += 1
        hit_count[hit_cells] += 1
    log_odds = hit_count * params.log_odds_hit + free_count * params.log_odds_miss
    return OccupancyGrid(log_odds.reshape(shape).astype(np.float64), origin, params.resolution)
