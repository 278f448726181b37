"""Local-map build speed on the Intel log: merged-points LocalMap vs per-keyframe KeyframeClouds.

    .venv/bin/python bench/local_map_speed.py [--window 10] [--step 3]

Keyframes = the scans of ../shared/data/slam/intel_kf910_gmapping.clf at GMapping's poses (points within 20 m,
voxel-filtered at 5 cm as Slam does). For every `step`-th keyframe k the local map of keyframes k-window..k-1
is built both ways -- `build_submap(points...)` (voxel filter + normal estimate of the merged points) and
`build_local_map(clouds...)` (normals computed once per keyframe in its own frame, cost included below) --
and scan k is matched against each from GMapping's pose perturbed by (5 cm, -4 cm, 2 deg).
Prints median ms per map build and per match_scan, and how far the two matches land apart.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.factors.loop_closure import build_submap
from graphmap.factors.scan_matching import (
    KeyframeCloud,
    MatchParams,
    build_local_map,
    match_scan,
    scan_points,
    voxel_downsample,
)
from graphmap.geometry import se2_compose
from graphmap.io.carmen import read_laser_poses
from graphmap.io.source import open_source
from graphmap.records import Scan

LOG = Path(__file__).resolve().parents[2] / "shared" / "data" / "slam" / "intel_kf910_gmapping.clf"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--window", type=int, default=10)
    parser.add_argument("--step", type=int, default=3)
    args = parser.parse_args()
    stamps, poses = read_laser_poses(LOG)
    by_stamp = dict(zip(stamps.tolist(), poses))
    scans = [r for r in open_source(LOG, load_config().topics).records() if isinstance(r, Scan)]
    points = [voxel_downsample(scan_points(s, max_range=20.0), 0.05) for s in scans]
    poses = np.array([by_stamp[s.stamp_ns] for s in scans])
    t0 = time.perf_counter()
    clouds = [KeyframeCloud.from_points(p, 0.05) for p in points]
    cloud_ms = 1e3 * (time.perf_counter() - t0) / len(points)
    params = MatchParams()
    old_ms, new_ms, old_match, new_match, apart, err_old, err_new = [], [], [], [], [], [], []
    for k in range(args.window, len(points), args.step):
        idx = list(range(k - args.window, k))
        t = time.perf_counter()
        old = build_submap([points[i] for i in idx], poses[idx], 0.05)
        old_ms.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        new = build_local_map([clouds[i] for i in idx], poses[idx], 0.05)
        new_ms.append(1e3 * (time.perf_counter() - t))
        guess = se2_compose(poses[k], np.array([0.05, -0.04, np.radians(2.0)]))
        t = time.perf_counter()
        a = match_scan(points[k], old, guess, params)
        old_match.append(1e3 * (time.perf_counter() - t))
        t = time.perf_counter()
        b = match_scan(points[k], new, guess, params)
        new_match.append(1e3 * (time.perf_counter() - t))
        apart.append(np.hypot(*(a.pose[:2] - b.pose[:2])))
        err_old.append(np.hypot(*(a.pose[:2] - poses[k, :2])))
        err_new.append(np.hypot(*(b.pose[:2] - poses[k, :2])))
    apart = np.array(apart)
    print(f"{len(old_ms)} local maps of {args.window} keyframes ({len(points)} keyframe clouds, "
          f"{cloud_ms:.2f} ms each, once per keyframe)")
    print(f"build_submap(points):     median {np.median(old_ms):.2f} ms; "
          f"match_scan on it {np.median(old_match):.2f} ms")
    print(f"build_local_map(clouds):  median {np.median(new_ms):.2f} ms (+{cloud_ms:.2f} ms cloud); "
          f"match_scan on it {np.median(new_match):.2f} ms")
    print(f"match poses apart: median {1e3 * np.median(apart):.2f} mm, "
          f"95th pct {1e3 * np.percentile(apart, 95):.2f} mm, max {1e3 * apart.max():.1f} mm")
    for name, e in (("merged normals", err_old), ("keyframe clouds", err_new)):
        e = 1e3 * np.array(e)
        print(f"distance to GMapping's pose, {name:15s}: median {np.median(e):.2f} mm, "
              f"mean {e.mean():.2f} mm, 95th pct {np.percentile(e, 95):.2f} mm")


if __name__ == "__main__":
    main()
