"""A simulated bag rewritten as other robots record the input contract, each variant mapped and scored.

    .venv/bin/python bench/recorded_otherwise.py --out /tmp/recorded_otherwise [--seed 6] [--duration 20]
                                                 [--variants slash tf_odom ...]

The variants: ROS 1 tf's frame names (`/base_link`), odometry only as /tf's odom -> base_link, a base named
`body`, a LiDAR mounted upside down, beams listed clockwise, range_max left 0, boxes logged 0.8 s and 2 s
after their image, a bag logged by the wall clock of stamps from a simulation's zero (with late boxes),
static transforms republished on /tf, the camera's frames named otherwise, camera_info once, another SLAM's
map -> odom on /tf, boxes without a frame. Each row: F1, RMSE and records skipped, against the raw bag's.
"""

from __future__ import annotations

import argparse
import dataclasses as dc
import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from graphmap.config import load_config
from graphmap.io.bag_writer import BagWriter
from graphmap.io.ros_convert import record_to_msg
from graphmap.io.source import open_source
from graphmap.records import CameraInfo, Detections, Odometry, Record, Scan, Transform

T = load_config().topics
GRAPHMAP = str(Path(sys.executable).with_name("graphmap"))
SECOND = 1_000_000_000


def _slash(rec: Record) -> list[Record]:
    if isinstance(rec, Transform):
        return [dc.replace(rec, parent="/" + rec.parent, child="/" + rec.child)]
    if isinstance(rec, Odometry):
        return [dc.replace(rec, frame_id="/" + rec.frame_id, child_frame_id="/" + rec.child_frame_id)]
    return [dc.replace(rec, frame_id="/" + rec.frame_id)]


def _renamed(names: dict[str, str]) -> Callable[[Record], list[Record]]:
    def change(rec: Record) -> list[Record]:
        if isinstance(rec, Transform):
            return [dc.replace(rec, parent=names.get(rec.parent, rec.parent),
                               child=names.get(rec.child, rec.child))]
        if isinstance(rec, Odometry):
            return [dc.replace(rec, child_frame_id=names.get(rec.child_frame_id, rec.child_frame_id))]
        return [dc.replace(rec, frame_id=names.get(rec.frame_id, rec.frame_id))]
    return change


def _scans(**change: Callable[[Scan], dict]) -> Callable[[Record], list[Record]]:
    def apply(rec: Record) -> list[Record]:
        if isinstance(rec, Scan):
            return [dc.replace(rec, **change["scan"](rec))]
        if isinstance(rec, Transform) and rec.child == "laser" and "laser" in change:
            return [dc.replace(rec, rotation=change["laser"](rec.rotation))]
        return [rec]
    return apply


def _last(scan: Scan) -> float:
    """The last beam's angle."""
    return scan.angle_min + scan.angle_increment * (len(scan.ranges) - 1)


def _half_turn_about_x(q: np.ndarray) -> np.ndarray:
    x, y, z, w = q  # q * (1, 0, 0, 0)
    return np.array([w, z, -y, -x])


_static: list[Transform] = []


def _static_at_rate(rec: Record) -> list[Record]:
    if isinstance(rec, Transform) and rec.static:
        _static.append(rec)
        return []
    if isinstance(rec, Odometry):
        return [rec] + [dc.replace(t, topic=T.tf, static=False, stamp_ns=rec.stamp_ns) for t in _static]
    return [rec]


_infos: set[str] = set()


def _info_once(rec: Record) -> list[Record]:
    if isinstance(rec, CameraInfo):
        if rec.topic in _infos:
            return []
        _infos.add(rec.topic)
    return [rec]


def _map_odom(rec: Record) -> list[Record]:
    if isinstance(rec, Odometry):
        q = np.array([0.0, 0.0, np.sin(0.05), np.cos(0.05)])
        return [rec, Transform(T.tf, rec.stamp_ns, "map", "odom", np.array([0.3, -0.2, 0.0]), q)]
    return [rec]


# name -> (record change, bag format, log delay of the boxes [ns], log clock offset [ns], stamps from zero)
VARIANTS: dict[str, tuple[Callable[[Record], list[Record]], str, int, int, bool]] = {
    "raw": (lambda r: [r], "mcap", 0, 0, False),
    "slash": (_slash, "ros1", 0, 0, False),
    "tf_odom": (lambda r: [] if isinstance(r, Odometry) else [r], "mcap", 0, 0, False),
    "body": (_renamed({"base_link": "body"}), "mcap", 0, 0, False),
    "upside_down": (_scans(scan=lambda s: {"angle_min": -_last(s), "ranges": s.ranges[::-1].copy()},
                           laser=_half_turn_about_x), "mcap", 0, 0, False),
    "clockwise": (_scans(scan=lambda s: {"angle_min": _last(s), "angle_increment": -s.angle_increment,
                                         "ranges": s.ranges[::-1].copy()}), "mcap", 0, 0, False),
    "no_range_max": (_scans(scan=lambda s: {"range_max": 0.0}), "mcap", 0, 0, False),
    "late_0.8s": (lambda r: [r], "mcap", 8 * SECOND // 10, 0, False),
    "late_2s": (lambda r: [r], "mcap", 2 * SECOND, 0, False),
    "wall_clock_late": (lambda r: [r], "mcap", 8 * SECOND // 10, 1_700_000_000 * SECOND + 123_456_789, True),
    "static_on_tf": (_static_at_rate, "mcap", 0, 0, False),
    "camera_renamed": (_renamed({"camera_link": "d435_link", "camera_color_optical_frame": "d435_optical",
                                 "laser": "base_scan"}), "mcap", 0, 0, False),
    "info_once": (_info_once, "mcap", 0, 0, False),
    "map_odom_on_tf": (_map_odom, "mcap", 0, 0, False),
    "boxes_without_frame": (lambda r: [dc.replace(r, frame_id="")] if isinstance(r, Detections) else [r],
                            "mcap", 0, 0, False),
}


def write_variant(sim_bag: Path, out: Path, name: str) -> Path:
    change, fmt, late_ns, clock_ns, from_zero = VARIANTS[name]
    bag = out / (f"{name}.bag" if fmt == "ros1" else name)
    if bag.exists():
        return bag
    records = list(open_source(sim_bag, T).records())
    t0 = records[0].stamp_ns - 1000 if from_zero else 0
    with BagWriter(bag, fmt, T) as w:
        for rec in records:
            for new in change(rec):
                new = dc.replace(new, stamp_ns=new.stamp_ns - t0)
                log = new.stamp_ns + clock_ns + (late_ns if isinstance(new, Detections) else 0)
                msgtype, msg = record_to_msg(w.ts, new, w.depth_encoding)
                w._write_msg(new.topic, msgtype, log, msg, getattr(new, "static", False))
    return bag


def score(bag: Path, run: Path, gt: Path) -> dict:
    done = subprocess.run([GRAPHMAP, "run", str(bag), "--out", str(run), "--no-progress"],
                          capture_output=True, text=True)
    if done.returncode:
        return {"error": (done.stderr.strip().splitlines() or ["?"])[-1][:100]}
    subprocess.run([GRAPHMAP, "eval", str(run), "--gt", str(gt)], capture_output=True, check=True)
    report = json.loads((run / "report.json").read_text())
    overall = report["objects_eval"]["static"]["overall"]
    return {"f1": overall["f1"], "rmse_m": overall["rmse_m"], "skipped": report["records_skipped"]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--seed", type=int, default=6)
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), default=list(VARIANTS))
    args = ap.parse_args(argv)
    sim = args.out / f"sim-{args.seed}-{args.duration:g}"
    if not (sim / "sample.mcap").exists():
        subprocess.run([GRAPHMAP, "sim", "--out", str(sim), "--seed", str(args.seed), "--duration",
                        str(args.duration)], check=True, capture_output=True)
    print("| variant | static F1 | RMSE [m] | records skipped |\n|---|---|---|---|")
    for name in ["raw"] + [v for v in args.variants if v != "raw"]:
        bag = write_variant(sim / "sample.mcap", args.out, name)
        got = score(bag, args.out / f"run-{name}", sim / "ground_truth.json")
        if "error" in got:
            print(f"| {name} | error: {got['error']} | | |")
        else:
            rmse = "-" if got["rmse_m"] is None else f"{got['rmse_m']:.4f}"
            print(f"| {name} | {got['f1']:.3f} | {rmse} | {got['skipped']} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
