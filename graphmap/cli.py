"""Thin command-line interface: `graphmap run | info | sim`."""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import sys
import time
from pathlib import Path

from graphmap import __version__
from graphmap.config import Config, load_config
from graphmap.errors import GraphmapError


def _config(args: argparse.Namespace) -> Config:
    return load_config(args.config, args.set)


def _add_config_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path, help="YAML file overriding config/default.yaml")
    parser.add_argument(
        "--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
        help="override one setting (repeatable), e.g. --set semantic.reuse_radius_m=1.0",
    )


def _default_run_dir() -> Path:
    runs = Path("runs")
    stamp = time.strftime("%Y%m%d-%H%M%S")
    out, n = runs / stamp, 1
    while out.exists():
        out, n = runs / f"{stamp}-{n}", n + 1
    return out


def _link_latest(out_dir: Path) -> None:
    """Point runs/latest at this run (atomically replacing the old link)."""
    link = out_dir.parent / "latest"
    tmp = out_dir.parent / f".latest-{os.getpid()}"
    tmp.unlink(missing_ok=True)
    tmp.symlink_to(out_dir.name)
    os.replace(tmp, link)


def cmd_run(args: argparse.Namespace) -> int:
    from graphmap.io.source import open_source
    from graphmap.pipeline import Pipeline
    from graphmap.progress import Progress

    config = _config(args)
    if args.source is None:
        from graphmap.sample import ensure_sample

        source_path = ensure_sample(config, log=lambda m: print(m, file=sys.stderr))
    else:
        source_path = args.source
    source = open_source(source_path, config.topics, config.run.reorder_window_s,
                         config.run.max_reorder_window_s)
    out_dir = args.out if args.out is not None else _default_run_dir()
    total = sum(s.count for s in source.summary())
    show = config.run.progress and not args.no_progress and sys.stderr.isatty()
    with Progress(total=total, enabled=show, desc=source_path.name) as progress:
        result = Pipeline(config).run(source, out_dir, on_record=progress.update)
    if args.out is None:
        _link_latest(out_dir)
    rep = result.report
    rtf = rep["real_time_factor"]
    print(
        f"{source_path}: {rep['records_read']} records read, {rep['records_skipped']} skipped; "
        f"{rep['data_duration_s']:.1f} s of data in {rep['wall_time_s']:.2f} s"
        + (f" ({rtf:.0f}x real time)" if rtf else "")
    )
    print(f"odometry: {len(result.odometry)} poses, {rep['odometry']['path_length_m']:.1f} m")
    for line in _input_notes(rep):
        print(line)
    print(f"wrote {out_dir}/: " + ", ".join(rep["outputs"]))
    return 0


def _input_notes(rep: dict) -> list[str]:
    """What the run did to inputs off the contract (report.json has the counts): odometry of another
    frame, compressed images, a distorted or tilted camera, class labels renamed or left as numeric ids."""
    notes = [f"input: {topic} read from {used}" for topic, used in rep.get("topics_substituted", {}).items()]
    for child, offset in rep["odometry"].get("child_frames", {}).items():
        notes.append(f"odometry: child frame {child} moved onto base_link" if offset is not None else
                     f"odometry: child frame {child} taken for base_link (no transform between them)")
    if rep["odometry"].get("base_frame") in rep["odometry"].get("child_frames", {}):
        notes.append(f"frames: no transform names base_link; the sensors' transforms are looked up in the "
                     f"odometry's child frame {rep['odometry']['base_frame']}")
    camera = rep.get("semantic", {}).get("camera", {})
    if camera.get("unsupported_model"):
        model = camera["distortion_model"]
        notes.append(f"camera: distortion model {model!r} unknown, frames taken as pinhole")
    elif camera.get("rectified_frames"):
        notes.append(f"camera: {camera['distortion_model']} distortion, {camera['rectified_frames']} frames "
                     "rectified")
    attitude = camera.get("body_attitude") or {}
    if attitude.get("frames"):
        notes.append(f"camera: turned by the body's roll and pitch (up to {attitude['max_tilt_deg']:.1f} "
                     f"deg, from the odometry) in {attitude['frames']} frames")
    if attitude.get("ignored_frames"):
        notes.append(f"odometry: roll or pitch beyond {attitude['limit_deg']:g} deg in "
                     f"{attitude['ignored_frames']} frames, taken for an odom frame that is not "
                     "gravity-aligned: not used for the camera")
    if camera.get("levelled_frames"):
        tilt = camera["tilt_deg"]
        notes.append(f"camera: turned {abs(tilt):.1f} deg {'down' if tilt > 0 else 'up'} (or rolled; last "
                     f"frame), {camera['levelled_frames']} frames seen as the level camera")
    labels = rep.get("semantic", {}).get("class_labels", {})
    renamed = sorted(labels.get("renamed", {}).items(), key=lambda kv: -kv[1])
    if renamed:
        shown = ", ".join(f"{k} ({n})" for k, n in renamed[:5]) + (", ..." if len(renamed) > 5 else "")
        notes.append(f"classes: {shown}")
    if labels.get("unnamed_ids"):
        ids = ", ".join(sorted(labels["unnamed_ids"], key=int)[:8])
        notes.append(f"classes: numeric ids {ids} kept as they are: set semantic.class_names (e.g. coco80) "
                     "for the size priors and cutoffs to apply")
    notes += _skip_notes(rep)
    return notes


SKIP_NOTE_FRACTION = 0.1  # a topic whose skips are at least this fraction of its messages is named


def _skip_notes(rep: dict) -> list[str]:
    """A topic that lost a good part of its messages, with the commonest reason (a frame no transform
    names, an encoding not read, ...): report.json has every reason."""
    notes = []
    for topic, entry in sorted(rep.get("topics", {}).items()):
        skipped = entry.get("skipped") or {}
        total = max(entry.get("in_source", 0), entry.get("read", 0))
        count = sum(skipped.values())
        if count and count >= SKIP_NOTE_FRACTION * total:
            reason, n = max(skipped.items(), key=lambda kv: kv[1])
            notes.append(f"skipped: {count} of {total} on {topic}, {n} for {reason!r}")
    return notes


def cmd_info(args: argparse.Namespace) -> int:
    from graphmap.io.source import open_source

    config = _config(args)
    source = open_source(args.source, config.topics, config.run.reorder_window_s,
                         config.run.max_reorder_window_s)
    summaries = source.summary()
    stamps = [(s.first_ns, s.last_ns) for s in summaries if s.first_ns is not None]
    print(f"source:   {source.path}")
    if stamps:
        first, last = min(a for a, _ in stamps), max(b for _, b in stamps)
        print(f"duration: {(last - first) / 1e9:.3f} s  ({first / 1e9:.6f} .. {last / 1e9:.6f})")
    print(f"messages: {sum(s.count for s in summaries)}")
    width = max([len(s.topic) for s in summaries] + [5])
    twidth = max([len(s.msgtype) for s in summaries] + [4])
    print(f"{'topic':<{width}}  {'type':<{twidth}}  {'count':>7}  {'rate Hz':>8}  detail")
    for s in summaries:
        rate = ""
        if s.count > 1 and s.first_ns is not None and s.last_ns > s.first_ns:
            rate = f"{(s.count - 1) / ((s.last_ns - s.first_ns) / 1e9):.3f}"
        print(f"{s.topic:<{width}}  {s.msgtype:<{twidth}}  {s.count:>7}  {rate:>8}  {s.detail}")
    return 0


def cmd_sim(args: argparse.Namespace) -> int:
    from graphmap.sim.detector import DetectorModel
    from graphmap.sim.sensors import LIDARS, BodySway, tilt_camera
    from graphmap.sim.simulate import DEPTH_CAMERA, SimParams, simulate

    config = _config(args)
    if args.camera_pitch:
        config = tilt_camera(config, math.radians(args.camera_pitch))
    start = time.perf_counter()
    lidar = dataclasses.replace(LIDARS[args.lidar], sweep=args.lidar_sweep)
    params = SimParams(lidar=lidar, detector=DetectorModel(boxes=args.boxes),
                       sway=BodySway(amplitude_rad=math.radians(args.body_sway)),
                       depth_camera=DEPTH_CAMERA if args.depth == "unaligned" else None)
    result = simulate(args.out, seed=args.seed, duration_s=args.duration, config=config, world=args.world,
                      params=params)
    print(f"simulated {args.duration:g} s (seed {args.seed}, world {args.world}) in {time.perf_counter() - start:.1f} s")
    print(f"bag: {result.bag_path}")
    for topic, count in sorted(result.message_counts.items()):
        print(f"  {topic}: {count}")
    print(f"ground truth: {result.ground_truth_tum}, {result.ground_truth_json}")
    return 0


def cmd_bench(args: argparse.Namespace) -> int:
    import json

    from graphmap.errors import InputError
    from graphmap.evaluation.bench import BenchOptions, format_table, score_estimate
    from graphmap.evaluation.load import load_series
    from graphmap.evaluation.relations import read_relations
    from graphmap.io.atomic import atomic_write_json

    if args.gt is None and args.relations is None:
        raise InputError("nothing to score against: give --gt GROUND_TRUTH and/or --relations FILE")
    topics = _config(args).topics
    opts = BenchOptions(
        align=args.align,
        scale=args.scale,
        max_diff_ns=round(args.max_diff * 1e9),
        delta=args.delta,
        delta_unit=args.delta_unit,
        segments_m=tuple(args.segments),
        relation_max_diff_ns=round(args.relation_max_diff * 1e9),
    )
    gt = load_series(args.gt, topics) if args.gt is not None else None
    relations = read_relations(args.relations) if args.relations is not None else None
    results = [score_estimate(load_series(spec, topics), gt, relations, opts) for spec in args.estimates]
    print(format_table(results))
    if args.json is not None:
        atomic_write_json(args.json, {
            "ground_truth": args.gt, "relations": str(args.relations) if args.relations else None,
            "options": {**opts.__dict__, "segments_m": list(opts.segments_m)},
            "results": [r.summary for r in results],
        })
        print(f"wrote {args.json}")
    if args.plot is not None:
        from graphmap.evaluation.plots import plot_result

        for r in results:
            for path in plot_result(r, args.plot):
                print(f"wrote {path}")
    return 0


def cmd_optimize(args: argparse.Namespace) -> int:
    from graphmap.errors import InputError
    from graphmap.io.g2o import read_g2o, to_gtsam, write_g2o
    from graphmap.optimize import optimize_pose_graph

    source = args.input
    if source.is_dir():
        from graphmap.offline import optimize_run

        run_config = source / "config.yaml"  # the run's own settings, then --config / --set on top
        config = load_config(args.config or (run_config if run_config.exists() else None), args.set)
        summary = optimize_run(source, args.out or source, config)
        print(summary)
        return 0
    if source.suffix != ".g2o":
        raise InputError(f"{source}: expected a .g2o pose graph or a run directory written by graphmap run")
    data = read_g2o(source)
    result = optimize_pose_graph(data, method=args.method, init=args.init, max_iterations=args.max_iterations)
    out = args.out or Path(f"{source.stem}-optimized.g2o")
    write_g2o(out, data.with_poses(result.poses))
    graph, guess = to_gtsam(data)
    origin = "its vertices" if data.vertices else "the odometry chain"
    print(f"{source}: {len(data.node_ids())} poses, {len(data.edges)} edges; "
          f"cost of the input guess ({origin}) {graph.error(guess):.6g}")
    for st in result.stages:
        cost = "" if st.cost != st.cost else f"  cost {st.cost:.6g}"
        its = f"  {st.iterations} iterations" if st.iterations else ""
        print(f"  {st.name:<24} {st.seconds:7.3f} s{cost}{its}")
    print(f"initial cost {result.initial_cost:.6g} (init {result.init}), final cost {result.final_cost:.6g}, "
          f"{result.iterations} iterations, {result.seconds:.3f} s")
    print(f"wrote {out}")
    return 0


def cmd_eval(args: argparse.Namespace) -> int:
    import json

    from graphmap.evaluation.objects import evaluate_objects, format_eval, load_estimates, load_ground_truth
    from graphmap.io.atomic import atomic_write_json

    result = evaluate_objects(load_estimates(args.run), load_ground_truth(args.gt), match_radius=args.match_radius,
                              duplicate_radius=args.duplicate_radius)
    print(format_eval(result))
    report_path = args.run / "report.json" if args.run.is_dir() else None
    if report_path is not None and report_path.exists():
        report = json.loads(report_path.read_text())
        report["objects_eval"] = {"ground_truth": str(args.gt), **result}
        atomic_write_json(report_path, report)
        print(f"wrote objects_eval into {report_path}")
    if args.json is not None:
        atomic_write_json(args.json, result)
    return 0


def _floats_list(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected comma-separated lengths in metres, got {text!r}") from None
    if not values or any(v <= 0 for v in values):
        raise argparse.ArgumentTypeError(f"segment lengths must be positive, got {text!r}")
    return values


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="graphmap", description=__doc__)
    parser.add_argument("--version", action="version", version=f"graphmap {__version__}")
    sub = parser.add_subparsers(dest="command", required=True)

    run = sub.add_parser("run", help="map a log or bag (default: the built-in sample)")
    run.add_argument("source", nargs="?", type=Path, help="ROS 1/2 bag, .mcap, .db3 or CARMEN log")
    run.add_argument("--out", type=Path, help="run directory (default runs/<timestamp>, linked as runs/latest)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    _add_config_options(run)
    run.set_defaults(func=cmd_run)

    info = sub.add_parser("info", help="topics, types, counts, duration and rates of a source")
    info.add_argument("source", type=Path)
    _add_config_options(info)
    info.set_defaults(func=cmd_info)

    sim = sub.add_parser("sim", help="simulate a run: ROS 2 bag (mcap) plus ground truth")
    sim.add_argument("--out", type=Path, required=True, help="output directory (must not exist or be empty)")
    sim.add_argument("--seed", type=int, default=0)
    sim.add_argument("--duration", type=float, default=120.0, help="seconds of simulated time")
    sim.add_argument("--lidar", default="360", choices=["360", "ust-10lx"],
                     help="LiDAR model: 360 (360 deg, 20 m) or ust-10lx (270 deg, 10 m)")
    sim.add_argument("--lidar-sweep", action="store_true",
                     help="the LiDAR measures its beams in turn through one revolution per scan (its "
                          "time_increment), as a spinning one does, instead of all at the stamp")
    sim.add_argument("--world", default="default",
                     help="default, twin_rooms; procedural, a new floor per seed: office, corridor_loop")
    # the choices are sim.detector.BOX_KINDS, not imported here: the simulator loads lazily
    sim.add_argument("--camera-pitch", type=float, default=0.0, metavar="DEG",
                     help="turn the camera down this many degrees (on top of the config's mounting; "
                          "at most 60 from level)")
    sim.add_argument("--body-sway", type=float, default=0.0, metavar="DEG",
                     help="the walking body rolls and pitches up to this many degrees (gait and lean; the "
                          "camera turns with it, the odometry reports it)")
    sim.add_argument("--depth", default="aligned", choices=["aligned", "unaligned"],
                     help="the depth stream: aligned to colour, or the depth camera's own (wider, 15 mm "
                          "beside it) with its camera_info, as a RealSense without align_depth records")
    sim.add_argument("--boxes", default="amodal", choices=["amodal", "modal"],
                     help="detection boxes: the whole projected object (amodal) or its visible pixels "
                          "(modal, as a COCO-trained detector draws them)")
    _add_config_options(sim)
    sim.set_defaults(func=cmd_sim)

    optimize = sub.add_parser("optimize", help="optimise a g2o pose graph, or a whole run offline")
    optimize.add_argument("input", type=Path, metavar="RUN_DIR|GRAPH.g2o")
    optimize.add_argument("--out", type=Path, help="output g2o file (default ./<name>-optimized.g2o) or run directory "
                                                   "(default: the run directory itself)")
    optimize.add_argument("--method", choices=["robust", "lm", "gn", "dogleg"], default="robust",
                          help="robust: chordal initialisation then Levenberg-Marquardt (default)")
    optimize.add_argument("--init", choices=["chordal", "lago", "file", "odometry"],
                          help="initial guess (default: chordal for robust, the file's vertices otherwise)")
    optimize.add_argument("--max-iterations", type=int, default=100)
    _add_config_options(optimize)
    optimize.set_defaults(func=cmd_optimize)

    evaluate = sub.add_parser("eval", help="score a run's confirmed objects against ground-truth objects")
    evaluate.add_argument("run", type=Path, metavar="RUN_DIR", help="run directory (its objects.json) or a file")
    evaluate.add_argument("--gt", type=Path, required=True, help="ground_truth.json (e.g. from graphmap sim)")
    evaluate.add_argument("--match-radius", type=float, default=0.5, help="Hungarian matching radius [m]")
    evaluate.add_argument("--duplicate-radius", type=float, default=1.0, help="duplicate radius [m]")
    evaluate.add_argument("--json", type=Path, metavar="FILE", help="also write the results here")
    evaluate.set_defaults(func=cmd_eval)

    bench = sub.add_parser("bench", help="drift of estimated trajectories against ground truth or relations")
    bench.add_argument("estimates", nargs="+", metavar="ESTIMATE",
                       help="TUM, KITTI, CARMEN log, run directory or bag:/topic (several: one comparison table)")
    bench.add_argument("--gt", help="ground truth trajectory (same formats)")
    bench.add_argument("--relations", type=Path, help="Kümmerle et al. relations file (t1 t2 x y z roll pitch yaw)")
    bench.add_argument("--align", choices=["se2", "se3", "none"], default="se3", help="alignment before ATE")
    bench.add_argument("--scale", action="store_true", help="also estimate a scale in the alignment (Sim(3))")
    bench.add_argument("--max-diff", type=float, default=0.01, help="timestamp association tolerance [s]")
    bench.add_argument("--delta", type=float, default=1.0, help="RPE pose-pair spacing")
    bench.add_argument("--delta-unit", choices=["m", "f"], default="m", help="RPE spacing in metres or frames")
    bench.add_argument("--segments", type=_floats_list, default=[1.0, 2.0, 5.0, 10.0, 20.0, 50.0],
                       help="drift segment lengths [m], comma-separated")
    bench.add_argument("--relation-max-diff", type=float, default=0.001,
                       help="tolerance matching relation stamps to poses [s]")
    bench.add_argument("--plot", type=Path, metavar="DIR", help="write PNG plots into DIR")
    bench.add_argument("--json", type=Path, metavar="FILE", help="write all results as JSON")
    _add_config_options(bench)
    bench.set_defaults(func=cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.func(args)
    except GraphmapError as exc:
        print(f"graphmap {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("graphmap: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # output piped into `head` and the like
        sys.stderr.close()
        return 0


if __name__ == "__main__":
    sys.exit(main())
