"""Log-odds occupancy raster rendered from keyframe scans at their (optimised) poses.

Every beam marks the cells it crosses free and its end cell occupied (a no-return beam only clears, up
to `max_range`). Within one scan a cell is updated at most once, and a cell hit by a scan is not also
cleared by it; across scans the updates add up in log-odds. Beams are traced as DDA lines (one sample
per cell along the major axis) and the per-scan dedup is a buffered fancy-index update (no sort), so
re-rendering after an optimisation costs the same as the first render (~0.15 s for Intel's 788 scans).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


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


def _world_endpoints(scan: ScanRays) -> np.ndarray:
    """(N, 2) beam end points of one scan in the map frame."""
    c, s = np.cos(scan.sensor_pose[2]), np.sin(scan.sensor_pose[2])
    return scan.endpoints @ np.array([[c, s], [-s, c]]) + scan.sensor_pose[:2]


def _bounds(ends: Sequence[np.ndarray], scans: Sequence[ScanRays],
            params: OccupancyParams) -> tuple[tuple[float, float], tuple[int, int]]:
    lo = np.array([np.inf, np.inf])
    hi = -lo
    for e, s in zip(ends, scans):
        xy = s.sensor_pose[:2]
        if len(e):
            lo = np.minimum(lo, np.minimum(e.min(axis=0), xy))
            hi = np.maximum(hi, np.maximum(e.max(axis=0), xy))
        else:
            lo, hi = np.minimum(lo, xy), np.maximum(hi, xy)
    lo -= params.margin_m
    hi += params.margin_m
    origin = tuple(np.floor(lo / params.resolution) * params.resolution)
    shape = tuple(np.ceil((hi - np.array(origin)) / params.resolution).astype(int))
    return (float(origin[0]), float(origin[1])), (int(shape[1]), int(shape[0]))


def beam_cells(start: np.ndarray, ends: np.ndarray, hits: np.ndarray, origin: tuple[float, float],
               shape: tuple[int, int], res: float) -> tuple[np.ndarray, np.ndarray]:
    """Linear cell indices a scan's beams traverse and hit, with repeats (a cell can appear many times).

    In cell units (u, v) = ((x, y) - origin) / res, beam b from the sensor to its end point is sampled at
    k = 0..n_b with n_b = max(ceil(max(|du|, |dv|)), 1): one sample per cell along the beam's major axis,
    end point included, i.e. a DDA (8-connected, Bresenham-like) line. `traversed` holds every sample's cell
    (end cells included), `hit` the end cells (last samples) of the real returns, so every hit cell is also a
    traversed cell. Samples outside the grid are dropped.
    """
    rows, cols = shape
    u0, v0 = (start[0] - origin[0]) / res, (start[1] - origin[1]) / res
    du = (ends[:, 0] - origin[0]) / res - u0
    dv = (ends[:, 1] - origin[1]) / res - v0
    n = np.maximum(np.ceil(np.maximum(np.abs(du), np.abs(dv))), 1.0)
    su, sv = du / n, dv / n
    counts = n.astype(np.int64) + 1
    first = np.cumsum(counts) - counts
    # sample k of beam b at (u0 + k su_b, v0 + k sv_b); k = i - first_b for the i-th sample overall
    k = np.arange(int(counts.sum()), dtype=np.float64)
    k -= np.repeat(first.astype(np.float64), counts)
    ku = k * np.repeat(su, counts)
    ku += u0
    kv = k * np.repeat(sv, counts)
    kv += v0
    last = (first + counts - 1)[hits]  # the end-point sample of each return
    end_u, end_v = u0 + du, v0 + dv
    lo_u, hi_u = min(u0, float(end_u.min(initial=u0))), max(u0, float(end_u.max(initial=u0)))
    lo_v, hi_v = min(v0, float(end_v.min(initial=v0))), max(v0, float(end_v.max(initial=v0)))
    if lo_u >= 1 and lo_v >= 1 and hi_u < cols - 1 and hi_v < rows - 1:  # all inside: truncation is floor
        it = np.int32 if rows * cols < 2**31 else np.int64
        traversed = kv.astype(it) * it(cols) + ku.astype(it)
        return traversed, traversed[last]
    col, row = np.floor(ku), np.floor(kv)
    ok = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    cells = (row * cols + col).astype(np.int64)
    traversed, hit = cells[ok], cells[last][ok[last]]
    return traversed, hit


def render_occupancy(scans: Sequence[ScanRays], params: OccupancyParams) -> OccupancyGrid:
    """Log-odds raster of all scans at their poses.

    Per scan, every cell a beam traverses (see `beam_cells`) is counted free once and every end cell of a
    return is counted occupied once and not free. Repeats within a scan are collapsed by numpy's buffered
    fancy-index update (`a[idx] += 1` adds 1 once per distinct index), so no sort is needed; each return's
    end cell is also a traversed cell of that scan, so `free[hit] -= 1` removes exactly the hit cells.
    """
    if not scans:
        return OccupancyGrid(np.zeros((1, 1)), (0.0, 0.0), params.resolution)
    ends = [_world_endpoints(s) for s in scans]
    origin, shape = _bounds(ends, scans, params)
    size = shape[0] * shape[1]
    free_count = np.zeros(size, dtype=np.int32)
    hit_count = np.zeros(size, dtype=np.int32)
    for scan, e in zip(scans, ends):
        if not len(e):
            continue
        traversed, hit = beam_cells(scan.sensor_pose[:2], e, np.asarray(scan.hits, bool), origin, shape,
                                    params.resolution)
        free_count[traversed] += 1  # once per distinct cell
        if len(hit):
            free_count[hit] -= 1
            hit_count[hit] += 1
    log_odds = hit_count * params.log_odds_hit + free_count * params.log_odds_miss
    return OccupancyGrid(log_odds.reshape(shape).astype(np.float64), origin, params.resolution)
