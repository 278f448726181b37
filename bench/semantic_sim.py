"""Semantic layer on simulated runs: paper mode vs graphmap mode, several seeds.

    .venv/bin/python bench/semantic_sim.py [--seeds 1 2 3] [--duration 240] [--world default]
                                           [--lidar 360] [--boxes amodal] [--out /tmp/semantic_sim] [--jobs 2]
                                           [--reuse] [--true-sizes] [--camera-pitch DEG] [--body-sway DEG]
                                           [--lidar-sweep] [--set KEY=VALUE ... --tag NAME]

Per seed: `graphmap sim` (reused with --reuse when OUT/sim-WORLD-LIDAR[-modal]-SEED-DURATION exists), then
`graphmap run` in each mode (paper; frozen = graphmap mode with the paper's frozen objects; graphmap) and
`graphmap eval`
against the simulator's ground truth. Prints a markdown table: seed, mode, static F1, RMSE, duplicates,
person linger (mean / max over the estimates attributed to the walking person; ">=" when some are still in
the final map, i.e. lower bounds), and whether the static bar (F1 >= 0.95, RMSE <= 0.10 m, 0 duplicates)
passes; then the final-map RMSE of the objects confirmed before the first loop closure, anchored vs frozen.

With --true-sizes (a diagnosis, not a mode: an oracle the sensors do not have), every class's size prior
is the median true footprint of the world's objects of that class: what of the objects' error is their
sizes' (the run directories and results file end in -truesizes).

--set adds config overrides to every mode's (e.g. `semantic.body_attitude=false`); its run directories
and results file end in -NAME (--tag).

The run is in-process (the Pipeline of `graphmap run`); objects.json's "removed" list gives the linger times.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from pathlib import Path
from typing import Any

MODES = ("paper", "frozen", "refined", "graphmap")
DEFAULT_MODES = ("paper", "frozen", "graphmap")
TRUE_SIZES_SUFFIX = "-truesizes"  # run directories and results of --true-sizes runs end in this
# each mode's settings: "frozen" is graphmap mode (same detections, centres, LiDAR, memory) with the paper's
# frozen objects: the map-frame pose never changes after promotion (no anchoring, no refinement), so the
# pair frozen / graphmap measures what objects gain from living in the pose graph; "refined" (on request)
# keeps the refinement and drops only the anchoring
MODE_SETTINGS = {"paper": ["semantic.mode=paper"],
                 "frozen": ["semantic.mode=graphmap", "semantic.anchoring=frozen",
                            "semantic.refine_positions=false"],
                 "refined": ["semantic.mode=graphmap", "semantic.anchoring=frozen"],
                 "graphmap": ["semantic.mode=graphmap"]}


@dataclass(frozen=True)
class Sensors:
    """The simulated sensors' variant (graphmap sim's options)."""

    lidar: str = "360"
    boxes: str = "amodal"
    pitch_deg: float = 0.0  # --camera-pitch
    sway_deg: float = 0.0  # --body-sway
    sweep: bool = False  # --lidar-sweep

    @property
    def name(self) -> str:
        """The LiDAR, '-modal' for modal detection boxes, '-pitchN' for a camera turned down N deg, '-swayN'
        for a body swaying up to N deg, '-sweep' for a sweeping LiDAR."""
        name = self.lidar if self.boxes == "amodal" else f"{self.lidar}-{self.boxes}"
        name = name if not self.pitch_deg else f"{name}-pitch{self.pitch_deg:g}"
        name = name if not self.sway_deg else f"{name}-sway{self.sway_deg:g}"
        return name if not self.sweep else f"{name}-sweep"


def _simulate(out: Path, seed: int, duration: float, world: str, reuse: bool, sensors: Sensors) -> Path:
    import dataclasses
    import math

    from graphmap.config import load_config
    from graphmap.sim.detector import DetectorModel
    from graphmap.sim.sensors import LIDARS, BodySway, tilt_camera
    from graphmap.sim.simulate import SimParams, simulate

    sim_dir = out / f"sim-{world}-{sensors.name}-{seed}-{duration:g}"
    if reuse and (sim_dir / "sample.mcap").exists() and (sim_dir / "ground_truth.json").exists():
        return sim_dir
    if sim_dir.exists():
        import shutil

        shutil.rmtree(sim_dir)
    pitch = math.radians(sensors.pitch_deg)
    config = tilt_camera(load_config(), pitch) if pitch else None
    lidar = dataclasses.replace(LIDARS[sensors.lidar], sweep=sensors.sweep)
    simulate(sim_dir, seed=seed, duration_s=duration, world=world, config=config,
             params=SimParams(lidar=lidar, detector=DetectorModel(boxes=sensors.boxes),
                              sway=BodySway(amplitude_rad=math.radians(sensors.sway_deg))))
    return sim_dir


def true_size_priors(ground_truth: Path) -> list[str]:
    """Config overrides setting each class's footprint prior to the median true size (length >= width) of
    the world's static objects of that class (`ground_truth.json`: "size" [length, width, height], "shape"),
    a box near square as a box (else it would be placed as round: `centre.ROUND_RATIO`)."""
    from graphmap.semantic.centre import ROUND_RATIO

    sizes: dict[str, list[list[float]]] = {}
    boxes: dict[str, bool] = {}
    for obj in json.loads(ground_truth.read_text())["objects"]:
        if obj.get("static", True) and "size" in obj:
            sizes.setdefault(obj["class"], []).append(sorted(obj["size"][:2], reverse=True))
            boxes[obj["class"]] = boxes.get(obj["class"], True) and obj.get("shape") == "box"
    out = []
    for cls, dims in sorted(sizes.items()):
        length, width = statistics.median(d[0] for d in dims), statistics.median(d[1] for d in dims)
        box = ", box: true" if boxes[cls] and length < ROUND_RATIO * width else ""
        out.append(f"semantic.centre.priors.{cls}={{length: {length:.4f}, width: {width:.4f}{box}}}")
    return out


def _run(sim_dir: Path, run_dir: Path, mode: str, true_sizes: bool = False,
         overrides: tuple[str, ...] = ()) -> dict[str, Any]:
    """`graphmap run` in one mode, in-process (the CLI's Pipeline); objects.json has the removed list.
    `true_sizes`: with `true_size_priors` (a diagnosis); `overrides` on top of the mode's settings."""
    import shutil

    from graphmap.config import load_config
    from graphmap.io.source import open_source
    from graphmap.pipeline import Pipeline

    oracle = true_size_priors(sim_dir / "ground_truth.json") if true_sizes else []
    cfg = load_config(overrides=MODE_SETTINGS[mode] + oracle + list(overrides))
    if run_dir.exists():
        shutil.rmtree(run_dir)
    source = open_source(sim_dir / "sample.mcap", cfg.topics, cfg.run.reorder_window_s,
                         cfg.run.max_reorder_window_s)
    t0 = time.perf_counter()
    result = Pipeline(cfg).run(source, run_dir)
    return {"wall_s": time.perf_counter() - t0, "semantic": result.report.get("semantic", {})}


def _evaluate(sim_dir: Path, run_dir: Path) -> dict[str, Any]:
    from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth

    return evaluate_objects(load_estimates(run_dir), load_ground_truth(sim_dir / "ground_truth.json"))


def before_closure(run_dir: Path, res: dict[str, Any]) -> dict[str, Any]:
    """Matched static objects confirmed before the run's first accepted loop closure: their final-map
    RMSE and median error (what anchoring is for), how many, and the largest move of a keyframe by a
    closure."""
    report = json.loads((run_dir / "report.json").read_text())
    closures = report["slam"].get("loop_closures", [])
    doc = json.loads((run_dir / "objects.json").read_text())
    confirmed = {o["id"]: o.get("confirmed_ns") for o in doc["objects"]}
    if not closures:
        return {"n": 0, "rmse_m": None, "median_m": None, "max_moved_m": 0.0}
    first = min(c["stamp_ns"] for c in closures)
    errs = [m["error_m"] for m in res["static"]["matches"]
            if confirmed.get(m["est_id"]) is not None and confirmed[m["est_id"]] < first]
    rmse = float(sum(e * e for e in errs) / len(errs)) ** 0.5 if errs else None
    return {"n": len(errs), "rmse_m": rmse, "median_m": _median(errs),
            "max_moved_m": max(c["moved_m"] for c in closures)}


def _median(values: list[float]) -> float | None:
    return float(statistics.median(values)) if values else None


def one_seed(out: Path, seed: int, duration: float, world: str, reuse: bool, sensors: Sensors = Sensors(),
             modes: tuple[str, ...] = DEFAULT_MODES, true_sizes: bool = False,
             overrides: tuple[str, ...] = (), tag: str = "") -> list[dict[str, Any]]:
    sim_dir = _simulate(out, seed, duration, world, reuse, sensors)
    rows = []
    for mode in modes:
        suffix = (TRUE_SIZES_SUFFIX if true_sizes else "") + (f"-{tag}" if tag else "")
        run_dir = out / f"run-{world}-{sensors.name}-{seed}-{duration:g}-{mode}{suffix}"
        info = _run(sim_dir, run_dir, mode, true_sizes, overrides)
        res = _evaluate(sim_dir, run_dir)
        early = before_closure(run_dir, res)
        o, dyn = res["static"]["overall"], res["dynamic"]
        rows.append({"seed": seed, "world": world, "mode": mode, "f1": o["f1"], "rmse_m": o["rmse_m"],
                     "duplicates": o["duplicates"], "tp": o["tp"], "fp": o["fp"], "fn": o["fn"],
                     "linger_mean_s": dyn["linger_mean_s"], "linger_max_s": dyn["linger_max_s"],
                     "linger_censored": dyn["n_censored"], "n_linger": dyn["n_linger"],
                     "unobservable": res["static"].get("unobservable_true", 0),
                     "median_m": _median([m["error_m"] for m in res["static"]["matches"]]),
                     "early_n": early["n"], "early_rmse_m": early["rmse_m"],
                     "early_median_m": early["median_m"],
                     "closure_max_moved_m": early["max_moved_m"],
                     "footprints": res["static"]["footprints"],
                     "pass": res["bar"]["pass"], "wall_s": info["wall_s"], "run_dir": str(run_dir),
                     "depth_scale": info["semantic"].get("depth_scale")})
    return rows


def _f(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _pair(anchored: float | None, frozen: float | None) -> str:
    """'anchored / frozen = ratio'."""
    ratio = f" = {anchored / frozen:.2f}" if anchored is not None and frozen else ""
    return f"{_f(anchored)} / {_f(frozen)}{ratio}"


def table(rows: list[dict[str, Any]]) -> str:
    out = ["| world | seed | mode | static F1 | RMSE [m] | duplicates | TP/FP/FN (never in view) "
           "| person linger mean / max [s] | bar |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lb = ">= " if r["linger_censored"] else ""
        linger = "-" if r["linger_mean_s"] is None else \
            f"{lb}{_f(r['linger_mean_s'], 1)} / {lb}{_f(r['linger_max_s'], 1)}"
        out.append(f"| {r['world']} | {r['seed']} | {r['mode']} | {_f(r['f1'])} | {_f(r['rmse_m'])} | "
                   f"{r['duplicates']} | {r['tp']}/{r['fp']}/{r['fn']} ({r.get('unobservable', 0)}) | "
                   f"{linger} | "
                   f"{'pass' if r['pass'] else 'FAIL'} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    from graphmap.sim.detector import BOX_KINDS

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--duration", type=float, default=240.0)
    ap.add_argument("--world", default="default", help="default, twin_rooms, office, corridor_loop")
    ap.add_argument("--lidar", default="360", help="simulated LiDAR: 360 or ust-10lx")
    ap.add_argument("--boxes", default="amodal", choices=BOX_KINDS,
                    help="simulated detection boxes: whole projected object, or its visible pixels")
    ap.add_argument("--out", type=Path, default=Path("/tmp/semantic_sim"))
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--reuse", action="store_true", help="reuse simulated bags already in --out")
    ap.add_argument("--modes", nargs="+", choices=MODES, default=list(DEFAULT_MODES),
                    help="refined = frozen objects that are still refined (anchoring alone)")
    ap.add_argument("--camera-pitch", type=float, default=0.0, metavar="DEG",
                    help="simulated camera turned down this many degrees (graphmap sim --camera-pitch)")
    ap.add_argument("--body-sway", type=float, default=0.0, metavar="DEG",
                    help="simulated body rolling and pitching up to this many degrees "
                         "(graphmap sim --body-sway)")
    ap.add_argument("--lidar-sweep", action="store_true",
                    help="simulated LiDAR measuring its beams through each revolution "
                         "(graphmap sim --lidar-sweep)")
    ap.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="a config override for every mode (needs --tag)")
    ap.add_argument("--tag", default="", help="the runs' and results' name suffix for --set")
    ap.add_argument("--true-sizes", action="store_true",
                    help="diagnosis: each class's size prior is its true median size in the world")
    args = ap.parse_args(argv)
    if args.overrides and not args.tag:
        ap.error("--set needs --tag (the runs would overwrite the untagged ones)")
    args.out.mkdir(parents=True, exist_ok=True)
    sensors = Sensors(args.lidar, args.boxes, args.camera_pitch, args.body_sway, args.lidar_sweep)
    rows: list[dict[str, Any]] = []
    with ProcessPoolExecutor(max_workers=max(args.jobs, 1)) as pool:
        futures = [pool.submit(one_seed, args.out, s, args.duration, args.world, args.reuse, sensors,
                               tuple(args.modes), args.true_sizes, tuple(args.overrides), args.tag)
                   for s in args.seeds]
        for f in futures:
            rows += f.result()
    rows.sort(key=lambda r: (r["world"], r["seed"], MODES.index(r["mode"])))
    suffix = (TRUE_SIZES_SUFFIX if args.true_sizes else "") + (f"-{args.tag}" if args.tag else "")
    results = args.out / f"results-{args.world}-{sensors.name}{suffix}.json"
    results.write_text(json.dumps(rows, indent=2))
    print(table(rows))
    print("\npublished footprints of elongated objects: direction error median / max [deg], length error "
          "median [m] (signed) / max |error| [m]")
    for r in rows:
        fp = r["footprints"]
        if fp["n"]:
            print(f"  {r['world']} seed {r['seed']} {r['mode']}: {fp['n']} objects, "
                  f"{fp['orientation_median_deg']:.1f} / {fp['orientation_max_deg']:.1f} deg, "
                  f"{fp['length_error_median_m']:+.2f} / {fp['length_abs_error_max_m']:.2f} m")
    print("\nobjects confirmed before the first loop closure, final-map RMSE and median error [m] "
          "(anchored vs frozen):")
    for r in rows:
        a = next((x for x in rows if x["mode"] == "graphmap" and x["seed"] == r["seed"]), None)
        if r["mode"] not in ("frozen", "refined") or a is None:
            continue
        early = _pair(a["early_rmse_m"], r["early_rmse_m"]), _pair(a["early_median_m"], r["early_median_m"])
        every = _pair(a["rmse_m"], r["rmse_m"]), _pair(a["median_m"], r["median_m"])
        print(f"  seed {r['seed']} vs {r['mode']}: {a['early_n']} objects confirmed before it: RMSE {early[0]}, "
              f"median {early[1]}; all objects: RMSE {every[0]}, median {every[1]}; "
              f"largest keyframe move by a closure {a['closure_max_moved_m']:.3f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
