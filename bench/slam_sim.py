"""SLAM on simulated runs: ATE of SLAM vs odometry against the simulator's ground truth, and whether every
accepted loop closure is true (its measurement within 0.15 m of the true relative pose).

    .venv/bin/python bench/slam_sim.py [--duration 120] [--seeds 1 2] [--worlds default twin_rooms]
                                       [--lidar 360|ust-10lx] [--set section.key=value ...]
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.evaluation.load import load_series
from graphmap.evaluation.metrics import associate_and_align, ate
from graphmap.factors.scan_matching import degenerate_directions
from graphmap.geometry import se2_between
from graphmap.io.g2o import read_g2o
from graphmap.io.source import open_source
from graphmap.io.tum import read_tum
from graphmap.pipeline import Pipeline
from graphmap.sim.sensors import LIDARS
from graphmap.sim.simulate import SimParams, simulate
from graphmap.trajectory import interpolate_poses


# a closure's direction with a larger std [m] carries no measurement (a corridor's axis: the graph's own)
FREE_STD_M = 1.0


def loop_errors(sim: Path, run: Path) -> np.ndarray:
    """Per loop-closure edge: the translation error [m] of its measurement against the true relative pose
    of its keyframes, along the directions it constrains (its own frame; a freed corridor axis, std >
    FREE_STD_M, is left out: the measurement there is the graph's estimate at the time, with no weight)."""
    gt_stamps, gt_poses = read_tum(sim / "ground_truth.tum")
    kf_stamps, _ = read_tum(run / "keyframes.tum")
    truth = interpolate_poses(gt_stamps, gt_poses, kf_stamps)
    errors = []
    for e in read_g2o(run / "graph.g2o").edges:
        if e.j == e.i + 1:
            continue
        residual = se2_between(e.measurement, se2_between(truth[e.i], truth[e.j]))[:2]
        free = degenerate_directions(np.linalg.inv(e.information), FREE_STD_M)
        errors.append(float(np.hypot(*(residual - free @ (free.T @ residual)))))
    return np.array(errors)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=120.0)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--worlds", nargs="+", default=["default", "twin_rooms"])
    parser.add_argument("--lidar", default="360", choices=sorted(LIDARS))
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    args = parser.parse_args()
    config = load_config(overrides=args.set)
    print(f"LiDAR {args.lidar}; settings {args.set or 'defaults'}")
    print("| world | seed | odometry ATE rmse [m] | SLAM ATE rmse [m] | ratio | loop closures | false (> 0.15 m) | wall [s] |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for world in args.worlds:
        for seed in args.seeds:
            with tempfile.TemporaryDirectory() as tmp:
                sim, run = Path(tmp) / "sim", Path(tmp) / "run"
                simulate(sim, seed=seed, duration_s=args.duration, config=config, world=world,
                         params=SimParams(lidar=LIDARS[args.lidar]))
                result = Pipeline(config).run(open_source(sim / "sample.mcap", config.topics), run)
                gt = load_series(sim / "ground_truth.tum", config.topics)
                rmse = {}
                for name, path in (("odom", run / "odometry.tum"), ("slam", run)):
                    err = ate(associate_and_align(load_series(path, config.topics), gt, 1_000_000, "none"))["trans"]
                    rmse[name] = float(np.sqrt(np.mean(err**2)))
                loops = loop_errors(sim, run)
                print(f"| {world} | {seed} | {rmse['odom']:.3f} | {rmse['slam']:.4f} | {rmse['slam'] / rmse['odom']:.3f} "
                      f"| {len(loops)} | {int((loops > 0.15).sum())} | {result.report['wall_time_s']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
