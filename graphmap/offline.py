"""`graphmap optimize RUN_DIR`: offline optimisation of a whole run.

Restores the run's SLAM state, searches loop closures between every keyframe and the older keyframes near
it (not only the candidates the online pass had time for), optimises the whole graph in batch from the
current and from a chordal-relaxation estimate, and rewrites the trajectory, map, graph and report, and the
objects (re-expressed from their anchor keyframes) when the run has an objects.json.
"""

from __future__ import annotations

import json
import shutil
import time
from pathlib import Path

from graphmap.config import Config
from graphmap.errors import InputError
from graphmap.io.atomic import atomic_write_json
from graphmap.io.tum import read_tum
from graphmap.pipeline import OBJECTS_FILE, STATE_FILE, slam_summary, write_outputs
from graphmap.semantic.restored import RestoredObjects
from graphmap.slam import Slam
from graphmap.trajectory import Trajectory


def optimize_run(run_dir: Path, out_dir: Path, config: Config) -> str:
    """Optimise the run in `run_dir` and write the results to `out_dir` (may be the same); returns a summary."""
    state = run_dir / STATE_FILE
    if not state.exists():
        raise InputError(f"{run_dir}: no {STATE_FILE} (not a run directory written by graphmap run)")
    start = time.perf_counter()
    slam = Slam.load(state, config.slam)
    stamps, poses = read_tum(run_dir / "odometry.tum")
    odom = Trajectory(stamps, poses)
    loops_before = sum(c.kind == "loop" for c in slam.graph.constraints)
    t0 = time.perf_counter()
    added = slam.global_loop_pass()
    loop_s = time.perf_counter() - t0
    slam.config = slam.config.model_copy(update={"batch_optimize": True})
    objects_path = run_dir / OBJECTS_FILE
    layer = RestoredObjects.load(objects_path, config.semantic.dynamic_classes) if objects_path.exists() else None
    out = write_outputs(out_dir, config, slam, odom, layer, chordal=True)
    if out_dir.resolve() != run_dir.resolve():
        for name in ("odometry.tum", "config.yaml"):
            shutil.copy2(run_dir / name, out_dir / name)
    initial, final = out.costs if out.costs else (float("nan"), float("nan"))
    report_path = run_dir / "report.json"
    report = json.loads(report_path.read_text()) if report_path.exists() else {}
    report["offline"] = {
        "loops_online": loops_before,
        "loops_added": added,
        "initial_cost": initial,
        "final_cost": final,
        "timings_s": {"global_loop_pass": loop_s, **out.timings},
        "wall_time_s": time.perf_counter() - start,
        "slam": slam_summary(slam),
    }
    atomic_write_json(out_dir / "report.json", report)
    return (f"{run_dir}: {len(slam.keyframes)} keyframes, {loops_before} loop closures online, {added} added by the "
            f"global pass; cost {initial:.6g} -> {final:.6g}; {time.perf_counter() - start:.2f} s\n"
            f"wrote {out_dir}/: " + ", ".join(out.files + ["report.json"]))
