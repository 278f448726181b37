"""Benchmark 2D pose-graph optimisers on the g2o files in ../shared/data/posegraph/.

Methods, all in one process, all costs evaluated with GTSAM's graph.error (1/2 sum e^T Lambda e plus a
prior on the first vertex; the README's convention):
- graphmap robust: chordal initialisation, then GTSAM LM (`graphmap.optimize.optimize_pose_graph`);
- GTSAM LM from the file's guesses (odometry chain when the file has no vertices);
- GTSAM LAGO then LM (LAGO on the diagonal of each information matrix);
- g2o LM via g2opy (SparseOptimizer + BlockSolverSE2(LinearSolverEigenSE2) + Levenberg, first vertex
  fixed, same start as GTSAM LM), if g2opy imports.
Wall time: median of --runs runs, from the parsed file to the optimised poses (graph construction,
initialisation and optimisation; file parsing excluded).

    .venv/bin/python bench/posegraph.py [--runs 3] [--out bench/results/posegraph.md]
"""

from __future__ import annotations

import argparse
import platform
import shlex
import statistics
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from importlib.metadata import version
from pathlib import Path

import gtsam
import numpy as np

from graphmap.io.atomic import atomic_write_text
from graphmap.io.g2o import PoseGraphData, initial_poses, poses_to_values, read_g2o, to_gtsam
from graphmap.optimize import lago_guess, optimize_pose_graph

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT.parent / "shared" / "data" / "posegraph"
FILES = ("intel.g2o", "manhattan.g2o", "CSAIL.g2o", "input_M3500b_g2o.g2o")
REL_TOL = ABS_TOL = 1e-5  # GTSAM's defaults; g2o: the same relative gain threshold


@dataclass
class Run:
    initial_cost: float
    final_cost: float
    iterations: int
    seconds: float
    note: str = ""


def _lm(graph, values, max_iterations: int):
    params = gtsam.LevenbergMarquardtParams()
    params.setMaxIterations(max_iterations)
    params.setRelativeErrorTol(REL_TOL)
    params.setAbsoluteErrorTol(ABS_TOL)
    optimizer = gtsam.LevenbergMarquardtOptimizer(graph, values, params)
    return optimizer.optimize(), optimizer.iterations()


def run_robust(data: PoseGraphData, max_iterations: int) -> Run:
    r = optimize_pose_graph(data, "robust", max_iterations=max_iterations)
    stages = ", ".join(f"{s.name} {s.seconds:.3f}" for s in r.stages)
    return Run(r.initial_cost, r.final_cost, r.iterations, r.seconds, stages)


def run_gtsam_lm(data: PoseGraphData, max_iterations: int) -> Run:
    t0 = time.perf_counter()
    graph, values = to_gtsam(data)
    result, iterations = _lm(graph, values, max_iterations)
    seconds = time.perf_counter() - t0
    return Run(graph.error(values), graph.error(result), iterations, seconds)


def run_lago_lm(data: PoseGraphData, max_iterations: int) -> Run:
    t0 = time.perf_counter()
    graph, _ = to_gtsam(data)
    values = poses_to_values(lago_guess(data))
    result, iterations = _lm(graph, values, max_iterations)
    seconds = time.perf_counter() - t0
    return Run(graph.error(values), graph.error(result), iterations, seconds)


def run_g2o(data: PoseGraphData, max_iterations: int) -> Run:
    import g2opy as g2o

    t0 = time.perf_counter()
    poses = initial_poses(data)
    first = data.anchor()
    opt = g2o.SparseOptimizer()
    opt.set_algorithm(g2o.OptimizationAlgorithmLevenberg(g2o.BlockSolverSE2(g2o.LinearSolverEigenSE2())))
    for k, p in poses.items():
        v = g2o.VertexSE2()
        v.set_id(k)
        v.set_estimate(g2o.SE2(*p))
        v.set_fixed(k == first)
        opt.add_vertex(v)
    for e in data.edges:
        edge = g2o.EdgeSE2()
        edge.set_vertex(0, opt.vertex(e.i))
        edge.set_vertex(1, opt.vertex(e.j))
        edge.set_measurement(g2o.SE2(*map(float, e.measurement)))
        edge.set_information(np.asarray(e.information, dtype=float))
        opt.add_edge(edge)
    stop = g2o.SparseOptimizerTerminateAction()
    stop.set_gain_threshold(REL_TOL)
    stop.set_max_iterations(max_iterations)
    opt.add_post_iteration_action(stop)
    opt.initialize_optimization()
    iterations = opt.optimize(max_iterations)
    result = {k: tuple(opt.vertex(k).estimate().to_vector()) for k in poses}
    seconds = time.perf_counter() - t0
    graph, values = to_gtsam(data)  # cost evaluation, outside the timing
    return Run(graph.error(values), graph.error(poses_to_values(result)), int(iterations), seconds)


def g2opy_status() -> tuple[bool, str]:
    try:
        import g2opy
    except ImportError as exc:
        return False, f"g2opy not importable ({exc}); install with `.venv/bin/pip install g2opy`"
    return True, f"g2opy {version('g2opy')} (PyPI wheel, module `{g2opy.__name__}`)"


def median_run(fn: Callable[[PoseGraphData, int], Run], data: PoseGraphData, runs: int,
               max_iterations: int) -> Run:
    results = [fn(data, max_iterations) for _ in range(runs)]
    last = results[-1]
    return Run(last.initial_cost, last.final_cost, last.iterations,
               statistics.median(r.seconds for r in results), last.note)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--data", type=Path, default=DATA)
    parser.add_argument("--runs", type=int, default=3, help="runs per method and file (median time)")
    parser.add_argument("--max-iterations", type=int, default=1000, help="iteration cap, every method")
    parser.add_argument("--out", type=Path, default=ROOT / "bench" / "results" / "posegraph.md")
    args = parser.parse_args(argv)

    have_g2o, g2o_note = g2opy_status()
    methods: list[tuple[str, Callable[[PoseGraphData, int], Run]]] = [
        ("graphmap robust (chordal + LM)", run_robust),
        ("GTSAM LM from file guess", run_gtsam_lm),
        ("GTSAM LAGO + LM", run_lago_lm),
    ]
    if have_g2o:
        methods.append(("g2o LM (g2opy)", run_g2o))
    rows, stage_rows = [], []
    for name in FILES:
        data = read_g2o(args.data / name)
        for label, fn in methods:
            if fn is run_gtsam_lm and not data.vertices:
                label = "GTSAM LM from odometry chain"
            r = median_run(fn, data, args.runs, args.max_iterations)
            rows.append(f"| `{name}` | {label} | {r.initial_cost:.6g} | {r.final_cost:.6g} | {r.iterations} "
                        f"| {r.seconds:.3f} |")
            print(rows[-1], flush=True)
            if r.note:
                stage_rows.append(f"| `{name}` | {r.note} |")

    passed = sys.argv[1:] if argv is None else argv
    command = shlex.join([".venv/bin/python", "bench/posegraph.py", *passed])
    versions = (f"Python {platform.python_version()}, numpy {np.__version__}, gtsam {version('gtsam')}, "
                f"{g2o_note if have_g2o else 'g2o: not run — ' + g2o_note}")
    table = "\n".join([
        "## 2D pose-graph optimisation (g2o benchmark files)",
        "",
        "```sh",
        f"cd /work/main && {command}",
        "```",
        "",
        f"{versions}.",
        "",
        "- Cost: GTSAM `graph.error` (½ Σ eᵀΛe, prior on the first vertex) for every method, g2o included.",
        f"- Iteration cap {args.max_iterations}; GTSAM relative and absolute error tolerance {REL_TOL:g}; "
        f"g2o stops at a relative chi² gain below {REL_TOL:g} or when its LM step fails.",
        f"- Wall time: median of {args.runs} runs; graph construction + initialisation + optimisation "
        "(file parsing excluded).",
        "- g2o starts from the same guess as GTSAM LM (file vertices, else the odometry chain), first vertex "
        "fixed. Its EDGE_SE2 error is the translation of Z⁻¹Xi⁻¹Xj rather than GTSAM's Logmap, so its "
        "optimum scores slightly higher under GTSAM's cost (CSAIL 20.285 vs 20.275).",
        "- M3500b: the data README quotes ≈ 1117.5 as the best known minimum; chordal + LM reaches a lower "
        "1027.69, the same under `gtsam.readG2o`'s own graph (checked in `tests/test_g2o_optimize.py`).",
        "",
        "| file | method | initial cost | final cost | iterations | wall time [s] |",
        "| --- | --- | --- | --- | --- | --- |",
        *rows,
        "",
        "Stages of the robust method (seconds, last run):",
        "",
        "| file | stages |",
        "| --- | --- |",
        *stage_rows,
        "",
    ])
    atomic_write_text(args.out, table)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
