"""Occupancy rendering speed on the Intel log: every scan of GMapping's corrected log at its corrected pose.

    .venv/bin/python bench/occupancy_speed.py [--runs N]

Reads the 910 scans and laser poses of ../shared/data/slam/intel_kf910_gmapping.clf (graphmap.io.carmen),
builds ScanRays as the pipeline does (max range 20 m, no-returns clear 5 m) and prints the median wall ms of
`render_occupancy` (DDA lines + buffered fancy-index dedup) and of the previous implementation (half-cell
sampling + np.unique per scan, kept below as `render_occupancy_halfcell`), and how much their maps differ.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.geometry import se2_compose
from graphmap.io.carmen import read_laser_poses
from graphmap.io.source import open_source
from graphmap.occupancy import OccupancyGrid, OccupancyParams, ScanRays, render_occupancy, scan_rays
from graphmap.records import Scan
from timing import median_ms  # bench/timing.py

LOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "slam" / "intel_kf910_gmapping.clf"


def intel_rays(path: Path = LOG, max_range: float = 20.0, missing_ray_m: float = 5.0) -> list[ScanRays]:
    stamps, poses = read_laser_poses(path)
    scans = [r for r in open_source(path, load_config().topics).records() if isinstance(r, Scan)]
    by_stamp = dict(zip(stamps.tolist(), poses))
    return [scan_rays(s.ranges, s.angles, by_stamp[s.stamp_ns], s.range_min, min(s.range_max, max_range),
                      missing_ray_m) for s in scans if s.stamp_ns in by_stamp]


# ----------------------------------------------------------------------------- previous implementation


def _bounds_halfcell(scans: Sequence[ScanRays], params: OccupancyParams):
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


def _scan_cells_halfcell(scan: ScanRays, origin, shape, res: float):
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


def render_occupancy_halfcell(scans: Sequence[ScanRays], params: OccupancyParams) -> OccupancyGrid:
    """The renderer before the DDA rewrite: samples every half cell along each beam, np.unique per scan."""
    origin, shape = _bounds_halfcell(scans, params)
    size = shape[0] * shape[1]
    free_count = np.zeros(size, dtype=np.int64)
    hit_count = np.zeros(size, dtype=np.int64)
    for scan in scans:
        free_cells, hit_cells = _scan_cells_halfcell(scan, origin, shape, params.resolution)
        free_count[free_cells] += 1
        hit_count[hit_cells] += 1
    log_odds = hit_count * params.log_odds_hit + free_count * params.log_odds_miss
    return OccupancyGrid(log_odds.reshape(shape).astype(np.float64), origin, params.resolution)




def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=5)
    args = parser.parse_args()
    rays = intel_rays()
    params = OccupancyParams()
    beams = sum(len(r.endpoints) for r in rays)
    mean_beam = np.mean([np.hypot(*r.endpoints.T).mean() for r in rays])
    print(f"{len(rays)} scans, {beams} beams, mean beam {mean_beam:.2f} m")
    new_ms = median_ms(lambda: render_occupancy(rays, params), args.runs)
    old_ms = median_ms(lambda: render_occupancy_halfcell(rays, params), args.runs)
    print(f"render_occupancy (DDA, fancy-index dedup): median {new_ms:7.1f} ms of {args.runs} runs")
    print(f"half-cell sampling + np.unique (before):   median {old_ms:7.1f} ms of {args.runs} runs  "
          f"({old_ms / new_ms:.1f}x)")
    new, old = render_occupancy(rays, params), render_occupancy_halfcell(rays, params)
    assert new.shape == old.shape and new.origin == old.origin
    tn, to = new.trinary(params), old.trinary(params)
    seen = (tn != -1) | (to != -1)
    differ = int((tn != to).sum())
    print(f"raster {new.shape}: trinary cells that differ {differ} of {int(seen.sum())} observed "
          f"({100 * differ / seen.sum():.2f}%); occupied {int((tn == 100).sum())} vs {int((to == 100).sum())}, "
          f"free {int((tn == 0).sum())} vs {int((to == 0).sum())}")


if __name__ == "__main__":
    main()
