"""Scan-matching micro-benchmark and naive scan-to-map chaining on the Intel log.

    .venv/bin/python bench/scan_matching.py          # chaining relation error, timings, loop rates
    .venv/bin/python bench/scan_matching.py --chain  # only the chaining
    .venv/bin/python bench/scan_matching.py --loops  # only the loop-verification rates

Timings: median wall ms over many runs on Intel keyframes, against local maps / submaps built from
the chained trajectory (single process; numpy/OpenCV as installed).
Chaining: every scan matched (match_scan) against a local map of the previous `--window` keyframes
placed at their estimated poses, initial guess = previous estimate ⊕ odometry increment, composed
into a trajectory with no loop closures, then scored with the Kümmerle et al. relation metric.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.evaluation.metrics import nearest
from graphmap.evaluation.poses import PoseSeries, se3_from_planar
from graphmap.evaluation.relations import read_relations, relation_errors
from graphmap.factors.loop_closure import build_submap, global_match, verify_loop
from graphmap.factors.scan_matching import LocalMap, MatchParams, match_scan, scan_points, transform_points
from graphmap.geometry import se2_between, se2_compose
from graphmap.io.source import open_source
from graphmap.records import Odometry, Scan
from timing import median_ms  # bench/timing.py

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "slam"
LOG, RELATIONS = DATA / "intel_kf910_rawodom.clf", DATA / "intel.relations"


def load_intel(path: Path = LOG) -> tuple[list[Scan], np.ndarray]:
    """Scans and the odometry pose (x, y, yaw) at each scan (CARMEN: one odometry per laser line)."""
    scans, odom = [], []
    for rec in open_source(path, load_config().topics).records():
        if isinstance(rec, Scan):
            scans.append(rec)
        elif isinstance(rec, Odometry):
            odom.append((rec.stamp_ns, rec.x, rec.y, rec.yaw))
    o = np.array(odom)
    stamps = np.array([s.stamp_ns for s in scans])
    idx = np.searchsorted(o[:, 0], stamps).clip(0, len(o) - 1)
    return scans, o[idx, 1:].astype(float)




def chain(
    scans: list[Scan],
    odom: np.ndarray,
    window: int = 8,
    params: MatchParams | None = None,
) -> tuple[np.ndarray, dict]:
    """Naive sequential scan-to-local-map chaining (no loop closures); returns poses and counters."""
    params = MatchParams() if params is None else params
    pts = [scan_points(s) for s in scans]
    poses = np.zeros((len(scans), 3))
    poses[0] = odom[0]
    invalid, t_build, t_match = 0, 0.0, 0.0
    for k in range(1, len(scans)):
        guess = se2_compose(poses[k - 1], se2_between(odom[k - 1], odom[k]))
        lo = max(0, k - window)
        t0 = time.perf_counter()
        local = LocalMap.from_points(
            np.concatenate([transform_points(pts[i], poses[i]) for i in range(lo, k)]),
            params.resolution,
            params.sigma,
        )
        t1 = time.perf_counter()
        res = match_scan(pts[k], local, guess, params)
        t2 = time.perf_counter()
        t_build += t1 - t0
        t_match += t2 - t1
        poses[k] = res.pose if res.valid else guess
        invalid += not res.valid
    n = len(scans) - 1
    return poses, {"invalid": invalid, "build_ms": 1e3 * t_build / n, "match_ms": 1e3 * t_match / n}


def run_chain(scans: list[Scan], odom: np.ndarray, window: int) -> np.ndarray:
    t = time.perf_counter()
    poses, info = chain(scans, odom, window)
    wall = time.perf_counter() - t
    stamps = np.array([s.stamp_ns for s in scans], np.int64)
    rel = read_relations(RELATIONS)
    i1, i2 = nearest(stamps, rel.t1_ns, 999_999), nearest(stamps, rel.t2_ns, 999_999)
    ok = (i1 >= 0) & (i2 >= 0)
    consecutive = np.abs(i2 - i1)[ok] == 1  # same order as relation_errors' per-relation arrays
    print(
        f"\nIntel log, {len(scans)} scans, sequential matching only (no loop closures); wall {wall:.2f} s "
        f"(local map {info['build_ms']:.2f} ms + match_scan {info['match_ms']:.2f} ms per scan), "
        f"{info['invalid']} matches flagged invalid (odometry increment used)\n"
    )
    print(
        "| estimate | all 97 relations [m] | [deg] | consecutive keyframes "
        f"({consecutive.sum()}) [m] | [deg] | long-range ({(~consecutive).sum()}) [m] | [deg] |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for name, p in (("raw odometry", odom), (f"scan-to-map chaining ({window} keyframes)", poses)):
        e = relation_errors(PoseSeries(name, stamps, se3_from_planar(p)), rel)
        s = e["stats"]
        cells = [
            f"{s['trans_m']['mean']:.4f} ± {s['trans_m']['std_sample']:.4f}",
            f"{s['rot_deg']['mean']:.3f}",
        ]
        for sel in (consecutive, ~consecutive):
            cells += [f"{e['trans'][sel].mean():.4f}", f"{e['rot_deg'][sel].mean():.3f}"]
        print(f"| {name} | " + " | ".join(cells) + " |")
    return poses


def run_timings(scans: list[Scan], odom: np.ndarray, poses: np.ndarray, runs: int, window: int) -> None:
    """Timings on the chained trajectory's own local maps (what the pipeline sees)."""
    pts = [scan_points(s) for s in scans]
    params = MatchParams()
    ks = np.random.default_rng(0).choice(np.arange(window + 5, len(scans) - 6), size=10, replace=False)
    build, seq, glob_small, glob_large = [], [], [], []
    for k in ks:
        local_pts = np.concatenate([transform_points(pts[i], poses[i]) for i in range(k - window, k)])
        guess = se2_compose(poses[k - 1], se2_between(odom[k - 1], odom[k]))
        build.append(
            median_ms(partial(LocalMap.from_points, local_pts, params.resolution, params.sigma), runs)
        )
        local = LocalMap.from_points(local_pts, params.resolution, params.sigma)
        seq.append(median_ms(partial(match_scan, pts[k], local, guess, params), runs))
        others = [i for i in range(k - 5, k + 6) if i != k]
        sub = build_submap([pts[i] for i in others], poses[others])
        sub.grid_at(0.1).pyramid(6)  # cached per submap by the caller: not timed
        wrong = se2_compose(poses[k], np.array([2.0, -1.5, np.radians(35.0)]))
        glob_small.append(
            median_ms(partial(global_match, pts[k], sub, wrong, 3.0, np.radians(40.0)), max(5, runs // 5))
        )
        glob_large.append(
            median_ms(partial(global_match, pts[k], sub, wrong, 6.0, np.pi), max(3, runs // 10))
        )
    rows = [
        (f"LocalMap.from_points ({window} keyframes: voxel, normals, 0.05 m grid, KD-tree)", build),
        ("match_scan (±0.3 m, ±15°, 1° steps: B&B + ICP + covariance)", seq),
        ("global_match, 10-scan submap (±3 m, ±40°, 0.1 m grid: B&B + 2nd peak + ICP)", glob_small),
        ("global_match, 10-scan submap (±6 m, ±180°)", glob_large),
    ]
    print(
        f"\n`{' '.join(['python', *sys.argv])}`: median over {runs} runs at each of 10 Intel keyframes "
        "(median of medians; max of medians)\n"
    )
    print("| operation | median [ms] | worst keyframe [ms] |\n| --- | --- | --- |")
    for name, ms in rows:
        print(f"| {name} | {np.median(ms):.2f} | {np.max(ms):.2f} |")


def run_loops(
    scans: list[Scan], window_m: float = 3.0, window_deg: float = 30.0, min_score: float = 0.6
) -> None:
    """Loop-verification rates on Intel: GMapping's poses (evaluation only, never an input) label
    true revisits (< 1 m apart, > 60 keyframes apart) and false pairs (> 6 m apart), and place the
    11-scan candidate submaps; the guess is off by N(0, 1 m) / N(0, 0.2 rad)."""
    _, gm = load_intel(DATA / "intel_kf910_gmapping.clf")
    pts = [scan_points(s) for s in scans]
    rng = np.random.default_rng(0)
    n = len(gm)
    pairs = []
    for i in range(0, n, 7):
        d = np.hypot(*(gm[:, :2] - gm[i, :2]).T)
        near = np.where((d < 1.0) & (np.abs(np.arange(n) - i) > 60))[0]
        if len(near):
            pairs.append((True, i, int(rng.choice(near))))
        pairs.append((False, i, int(rng.choice(np.where(d > 6.0)[0]))))
    counts = {True: [0, 0, 0, 0], False: [0, 0, 0, 0]}  # pairs, found, accepted, accepted within 0.1 m
    times = []
    for is_true, i, j in pairs:
        lo, hi = max(0, j - 5), min(n, j + 6)
        sub = build_submap(pts[lo:hi], gm[lo:hi])
        base = gm[i] if is_true else gm[j]
        guess = se2_compose(base, np.array([rng.normal(0, 1.0), rng.normal(0, 1.0), rng.normal(0, 0.2)]))
        t = time.perf_counter()
        m = global_match(pts[i], sub, guess, window_m, np.radians(window_deg), min_score)
        times.append(time.perf_counter() - t)
        c = counts[is_true]
        c[0] += 1
        if m is None:
            continue
        c[1] += 1
        ok, _, _ = verify_loop(pts[i], sub, m.pose, m)
        c[2] += ok
        c[3] += ok and np.hypot(*se2_between(gm[i], m.pose)[:2]) < 0.1
    print(
        f"\nLoop candidates on Intel (global_match ±{window_m} m, ±{window_deg}°, min_score {min_score}, "
        f"then verify_loop defaults); global_match median {1e3 * np.median(times):.1f} ms, "
        f"max {1e3 * np.max(times):.1f} ms\n"
    )
    print(
        "| pairs | n | match found | accepted | accepted within 0.1 m of GMapping |\n"
        "| --- | --- | --- | --- | --- |"
    )
    for is_true, c in counts.items():
        name = "true revisits (< 1 m)" if is_true else "false (> 6 m apart)"
        print(f"| {name} | {c[0]} | {c[1]} | {c[2]} | {c[3] if is_true else '-'} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--timings", action="store_true", help="(default) chaining, then timings")
    ap.add_argument("--chain", action="store_true")
    ap.add_argument("--loops", action="store_true", help="only the loop-verification rates")
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--window", type=int, default=8, help="keyframes in the sequential local map")
    a = ap.parse_args()
    scans, odom = load_intel()
    if a.loops:
        run_loops(scans)
        return
    poses = run_chain(scans, odom, a.window)
    if a.timings or not a.chain:
        run_timings(scans, odom, poses, a.runs, a.window)
        run_loops(scans)


if __name__ == "__main__":
    main()
