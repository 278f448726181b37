"""SLAM on the Intel log: relation error (Kümmerle et al.), wall time, per-keyframe latency, stage times.

    .venv/bin/python bench/slam_intel.py [--runs N] [--set section.key=value ...]

Runs `graphmap run` in-process on ../shared/data/slam/intel_kf910_rawodom.clf N times (median wall time),
scores the trajectory with the 97 scoreable relations, and splits them into consecutive-scan relations
(local accuracy) and the rest (global consistency).
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.evaluation.load import load_series
from graphmap.evaluation.metrics import nearest
from graphmap.evaluation.relations import read_relations, relation_errors
from graphmap.io.source import open_source
from graphmap.pipeline import Pipeline

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "slam"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=3)
    parser.add_argument("--set", action="append", default=[])
    args = parser.parse_args()
    config = load_config(overrides=args.set)
    relations = read_relations(DATA / "intel.relations")
    walls, reports = [], []
    for _ in range(args.runs):
        with tempfile.TemporaryDirectory() as tmp:
            source = open_source(DATA / "intel_kf910_rawodom.clf", config.topics)
            t0 = time.perf_counter()
            result = Pipeline(config).run(source, Path(tmp) / "run")
            walls.append(time.perf_counter() - t0)
            reports.append(result.report)
            est = load_series(Path(tmp) / "run", config.topics)
    scored = relation_errors(est, relations)
    stamps = np.sort(est.stamps_ns)
    i1 = nearest(stamps, relations.t1_ns, 999_999)
    i2 = nearest(stamps, relations.t2_ns, 999_999)
    ok = (i1 >= 0) & (i2 >= 0)
    consecutive = np.abs(i2[ok] - i1[ok]) == 1
    t, r = scored["trans"], scored["rot_deg"]
    rep = reports[-1]
    print(f"relations scored: {scored['scored']} of {scored['relations']}")
    print(f"all:         {t.mean():.4f} ± {t.std(ddof=1):.4f} m   {r.mean():.3f} ± {r.std(ddof=1):.3f} deg")
    print(f"consecutive: {t[consecutive].mean():.4f} m  {r[consecutive].mean():.3f} deg  (n={consecutive.sum()})")
    print(f"other:       {t[~consecutive].mean():.4f} m  {r[~consecutive].mean():.3f} deg  (n={(~consecutive).sum()})")
    print(f"worst 5 m:   {np.round(np.sort(t)[-5:], 3)}")
    print(f"wall time:   median {statistics.median(walls):.2f} s of {args.runs} runs ({', '.join(f'{w:.2f}' for w in walls)})")
    print(f"keyframes:   {rep['slam']['keyframes']}, loops accepted {rep['slam']['loops_accepted']}, "
          f"latency p50 {rep['slam']['keyframe_latency_ms']['p50']:.1f} ms, p95 {rep['slam']['keyframe_latency_ms']['p95']:.1f} ms")
    print("stages [s]:  " + ", ".join(f"{k} {v:.2f}" for k, v in rep["timings_s"].items()))
    print(f"loops rejected: {rep['slam']['loops_rejected']}; matches rejected: {rep['slam']['matches_rejected']}")
    scale = rep["slam"]["odometry_scale"]
    print(f"odometry scale: {scale['scale']:.4f} in use "
          f"(estimate {scale['estimate']:.4f}, {scale['steps_used']} steps)")


if __name__ == "__main__":
    main()
