"""Object error on simulated runs split into the map's and the objects' own (reads `semantic_sim.py` output).

    .venv/bin/python bench/object_error_split.py --out /tmp/semantic_sim [--suffix=-truesizes]

For every floor in OUT with both a `graphmap` and a `frozen` run (`bench/semantic_sim.py --out OUT`): the
static RMSE of each mode and their ratio (the anchoring bar: <= 0.5), the position error of the matched
objects' anchor keyframes on the final map (against the simulator's trajectory at their stamps), and the
graphmap RMSE with every anchor keyframe at its true pose (`graphmap.evaluation.anchors`): the objects' own
error, which the map's adds to. Reads the runs' outputs only (no run is repeated).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from graphmap.evaluation.anchors import at_true_anchors
from graphmap.evaluation.metrics import error_stats
from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth
from graphmap.io.tum import read_tum
from graphmap.trajectory import interpolate_poses


def _rms(distances: np.ndarray) -> float:
    return float(error_stats(distances).get("rmse", float("nan")))


def split(sim: Path, graphmap_run: Path, frozen_run: Path) -> dict[str, float]:
    """One floor: RMSE per mode, anchors' map error, RMSE with true anchors."""
    truth = load_ground_truth(sim / "ground_truth.json")
    graphmap, frozen = (evaluate_objects(load_estimates(run), truth)["static"]
                        for run in (graphmap_run, frozen_run))
    matches = graphmap["matches"]
    objects = {o["id"]: o for o in json.loads((graphmap_run / "objects.json").read_text())["objects"]}
    true_xy = {t.id: (t.x, t.y) for t in truth}
    kf_stamps, kf_poses = read_tum(graphmap_run / "keyframes.tum")
    gt_stamps, gt_poses = read_tum(sim / "ground_truth.tum")
    anchored = [m for m in matches if objects[m["est_id"]].get("anchor")]
    kf = np.array([objects[m["est_id"]]["anchor"]["keyframe"] for m in anchored], int)
    rel = np.array([objects[m["est_id"]]["anchor"]["relative"] for m in anchored], float).reshape(-1, 3)
    own = at_true_anchors(rel, kf_stamps[kf], gt_stamps, gt_poses)
    target = np.array([true_xy[m["true_id"]] for m in anchored], float).reshape(-1, 2)
    kf_err = kf_poses[kf, :2] - interpolate_poses(gt_stamps, gt_poses, kf_stamps[kf])[:, :2]
    return {"graphmap_rmse_m": graphmap["overall"]["rmse_m"], "frozen_rmse_m": frozen["overall"]["rmse_m"],
            "anchor_map_rmse_m": _rms(np.hypot(kf_err[:, 0], kf_err[:, 1])),
            "own_rmse_m": _rms(np.hypot(*(own - target).T)), "n": len(anchored)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="a bench/semantic_sim.py --out directory")
    ap.add_argument("--suffix", default="", help="the runs' name suffix: =-truesizes for semantic_sim.py "
                    "--true-sizes runs")
    args = ap.parse_args(argv)
    print("| floor | frozen RMSE [m] | graphmap RMSE [m] | ratio | anchors' map error RMSE [m] "
          "| graphmap RMSE, true anchors [m] | frozen / 2 [m] |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for run in sorted(args.out.glob(f"run-*-graphmap{args.suffix}")):
        name = run.name[len("run-"):-len(f"-graphmap{args.suffix}")]
        sim, frozen = args.out / f"sim-{name}", args.out / f"run-{name}-frozen{args.suffix}"
        if not (sim.is_dir() and (frozen / "objects.json").exists() and (run / "objects.json").exists()):
            continue
        r = split(sim, run, frozen)
        rows.append(r)
        print(f"| {name} | {r['frozen_rmse_m']:.3f} | {r['graphmap_rmse_m']:.3f} | "
              f"{r['graphmap_rmse_m'] / r['frozen_rmse_m']:.2f} | {r['anchor_map_rmse_m']:.3f} | "
              f"{r['own_rmse_m']:.3f} | {r['frozen_rmse_m'] / 2:.3f} |")
    if rows:
        passing = sum(r["graphmap_rmse_m"] <= r["frozen_rmse_m"] / 2 for r in rows)
        own = sum(r["own_rmse_m"] <= r["frozen_rmse_m"] / 2 for r in rows)
        print(f"\n{len(rows)} floors: ratio <= 0.5 on {passing}; the objects' own error (true anchors) "
              f"<= half the frozen RMSE on {own}; median anchors' map error "
              f"{np.median([r['anchor_map_rmse_m'] for r in rows]):.3f} m, median own error "
              f"{np.median([r['own_rmse_m'] for r in rows]):.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
