"""Issue 5's simulated-run bars per run and pooled over each world's seeds (reads `semantic_sim.py` output).

    .venv/bin/python bench/bars_by_world.py --out /tmp/semantic_sim [--suffix=-truesizes]

For every world variant in OUT (the run name without its seed and duration: world, LiDAR, box kind) with
`graphmap` and `frozen` runs: the graphmap runs' static objects pooled over the seeds -- F1 from the summed
TP/FP/FN, RMSE over every match, duplicates -- the frozen runs' pooled RMSE and the ratio graphmap / frozen,
next to how many runs miss each bar alone (static: `evaluation.objects.BAR`; ratio <= 0.5).
Reads the runs' outputs only (no run is repeated).
"""

from __future__ import annotations

import argparse
import re
import sys
from collections import defaultdict
from pathlib import Path

from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth, pool_static

RATIO_BAR = 0.5  # graphmap / frozen static RMSE


def _f(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True, help="a bench/semantic_sim.py --out directory")
    ap.add_argument("--suffix", default="", help="the runs' name suffix: =-truesizes for semantic_sim.py "
                    "--true-sizes runs")
    args = ap.parse_args(argv)
    worlds: dict[str, list[tuple[str, dict, dict]]] = defaultdict(list)
    for run in sorted(args.out.glob(f"run-*-graphmap{args.suffix}")):
        name = run.name[len("run-"):-len(f"-graphmap{args.suffix}")]
        sim, frozen = args.out / f"sim-{name}", args.out / f"run-{name}-frozen{args.suffix}"
        if not ((sim / "ground_truth.json").exists() and (frozen / "objects.json").exists()
                and (run / "objects.json").exists()):
            continue
        truth = load_ground_truth(sim / "ground_truth.json")
        graphmap_r, frozen_r = (evaluate_objects(load_estimates(r), truth) for r in (run, frozen))
        match = re.fullmatch(r"(.+)-(\d+)-[\d.]+", name)
        world, seed = (match.group(1), match.group(2)) if match else (name, "?")
        worlds[world].append((seed, graphmap_r, frozen_r))
    print("| world (LiDAR, boxes) | seeds | static F1 pooled | RMSE [m] graphmap / frozen | ratio | duplicates "
          "| runs missing the static bar | runs missing the ratio |")
    print("|---|---|---|---|---|---|---|---|")
    for world, runs in worlds.items():
        g, f = pool_static([r[1] for r in runs]), pool_static([r[2] for r in runs])
        static_misses = sum(not r[1]["bar"]["pass"] for r in runs)
        ratio_misses = sum(r[1]["static"]["overall"]["rmse_m"] > RATIO_BAR * r[2]["static"]["overall"]["rmse_m"]
                           for r in runs)
        seeds = " ".join(sorted((r[0] for r in runs), key=lambda s: (len(s), s)))
        ratio = g["rmse_m"] / f["rmse_m"] if g["rmse_m"] is not None and f["rmse_m"] else None
        print(f"| {world} | {seeds} | {_f(g['f1'])} | {_f(g['rmse_m'])} / {_f(f['rmse_m'])} | "
              f"{_f(ratio, 2)} | {g['duplicates']} | {static_misses} of {len(runs)} | "
              f"{ratio_misses} of {len(runs)} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
