"""Association cost per frame: 20 observations against 10,000 confirmed objects.

    .venv/bin/python bench/association_speed.py [--objects 10000] [--detections 20] [--frames 3000]

Seeds `SemanticMemory` with confirmed objects (uniform over a square at `--density` objects per m^2,
`--classes` classes) and times `SemanticMemory.update` per frame (15 Hz stamps). Scenarios: every
observation re-sees an object (steady state); 25 % are new sightings that go to the short-term buffer
(half of them new objects that get promoted, half one-off false positives that expire); all objects of
one class (densest grid cells); re-seen objects that keep their sightings (promoted from candidates
10-200 hits ago: each sighting is kept, and the object refitted from them when due). For reference, a
cKDTree rebuilt per frame; also the per-frame filters (cutoffs + near-duplicate suppression) and depth
fusion of a 640x480 frame.
Prints the median and 95th percentile wall ms per frame.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.spatial import cKDTree

from graphmap.config import load_config
from graphmap.geometry import quat_from_rpy, se3
from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.semantic.filters import filter_by_confidence, suppress_near_duplicates
from graphmap.semantic.memory import SemanticMemory
from graphmap.semantic.objects import ConfirmedObject, ObjectObservation
from graphmap.semantic.projection import project_detections

NS = 1_000_000_000


def seeded_memory(n: int, n_classes: int, side_m: float, rng: np.random.Generator, kept: bool = False
                  ) -> tuple[SemanticMemory, np.ndarray, np.ndarray]:
    """`kept`: every object as if promoted from a candidate some time ago (10-200 hits, that many
    sightings kept, refitted when due), else as restored from a map (10 hits, no kept sightings)."""
    mem = SemanticMemory(load_config().semantic)
    xy = rng.uniform(0.0, side_m, (n, 2))
    cls = rng.integers(0, n_classes, n)
    hits = rng.integers(10, 201, n) if kept else np.full(n, 10)
    for i in range(n):
        mem.insert(ConfirmedObject(id=i + 1, class_id=f"c{cls[i]}", x=float(xy[i, 0]), y=float(xy[i, 1]),
                                   yaw=0.0, confidence=0.8, hits=int(hits[i]), first_seen_ns=0,
                                   last_seen_ns=0))
        if kept:
            seen = ObjectObservation(0, f"c{cls[i]}", 0.8, float(xy[i, 0]), float(xy[i, 1]), 0.0, 2.0, 0.0,
                                     (0.0, 0.0, 10.0, 10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
            mem.long_term.keep_sightings(i + 1, [seen] * int(hits[i]))
    return mem, xy, cls


def frames(xy: np.ndarray, cls: np.ndarray, n_frames: int, n_det: int, new_fraction: float, side_m: float,
           rng: np.random.Generator) -> list[list[ObjectObservation]]:
    out = []
    n_new = int(round(new_fraction * n_det))
    n_spots = n_new // 2  # the other new sightings are one-off false positives
    for f in range(n_frames):
        stamp = f * NS // 15
        if f % 45 == 0:  # every 3 s the robot sees a new set of unmapped objects (promoted after 10 frames)
            spots = rng.uniform(0.0, side_m, (n_spots, 2))
        pick = rng.integers(0, len(xy), n_det - n_new)
        pts = np.vstack([xy[pick] + rng.normal(0.0, 0.1, (len(pick), 2)),
                         spots + rng.normal(0.0, 0.05, (n_spots, 2)),
                         rng.uniform(0.0, side_m, (n_new - n_spots, 2))])
        names = [f"c{c}" for c in cls[pick]] + ["new"] * n_new
        out.append([ObjectObservation(stamp, names[i], 0.8, float(pts[i, 0]), float(pts[i, 1]), 0.0, 2.0, 0.0,
                                      (0.0, 0.0, 10.0, 10.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))
                    for i in range(n_det)])
    return out


def time_ms(fn, items) -> np.ndarray:  # type: ignore[no-untyped-def]
    t = np.empty(len(items))
    for i, item in enumerate(items):
        t0 = time.perf_counter_ns()
        fn(item)
        t[i] = (time.perf_counter_ns() - t0) / 1e6
    return t


def report(name: str, t: np.ndarray) -> None:
    print(f"{name:<58s} median {np.median(t):.4f} ms   p95 {np.percentile(t, 95):.4f} ms")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", type=int, default=10_000)
    ap.add_argument("--detections", type=int, default=20)
    ap.add_argument("--frames", type=int, default=3000)
    ap.add_argument("--classes", type=int, default=10)
    ap.add_argument("--density", type=float, default=1.0, help="confirmed objects per m^2")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    side = float(np.sqrt(args.objects / args.density))
    print(f"{args.objects} objects ({args.classes} classes, {args.density}/m^2), {args.detections} "
          f"observations per frame, {args.frames} frames")
    for name, n_classes, new_fraction, kept in (
            ("re-seen objects only", args.classes, 0.0, False),
            ("25 % new (short-term buffer, promotions)", args.classes, 0.25, False),
            ("one class (densest cells), 25 % new", 1, 0.25, False),
            ("re-seen, sightings kept (10-200 hits, refits)", args.classes, 0.0, True)):
        mem, xy, cls = seeded_memory(args.objects, n_classes, side, rng, kept)
        fr = frames(xy, cls, args.frames, args.detections, new_fraction, side, rng)
        time_ms(mem.update, fr[:200])  # warm-up
        n0 = len(mem.long_term)
        t = time_ms(mem.update, fr[200:])
        report(f"association: {name}", t)
        print(f"    {len(mem.long_term) - n0} promoted, {len(mem.short_term)} candidates at the end")
    tree_t = time_ms(lambda q: cKDTree(xy).query(q, distance_upper_bound=0.8), [xy[:args.detections]] * 200)
    report("reference: cKDTree rebuilt per frame + query", tree_t)
    cfg = load_config().semantic
    fr = frames(xy, cls, 500, args.detections, 0.0, side, rng)
    report("filters: cutoffs + near-duplicate suppression",
           time_ms(lambda f: suppress_near_duplicates(filter_by_confidence(f, cfg), cfg.merge_radius_m), fr))
    k = np.array([[615.0, 0.0, 319.5], [0.0, 615.0, 239.5], [0.0, 0.0, 1.0]])
    info = CameraInfo("/ci", 0, "cam", 640, 480, k, np.zeros(5))
    depth = Depth("/d", 0, "cam", rng.uniform(0.5, 4.0, (480, 640)).astype(np.float32))
    uv = rng.uniform((0, 0), (640, 480), (500, args.detections, 2))
    dets = [Detections("/det", i, "cam", tuple(Detection("chair", 0.9, u, v, 40.0, 60.0) for u, v in f))
            for i, f in enumerate(uv.tolist())]
    t_bo = se3(np.array([0.3, 0.0, 0.25]), quat_from_rpy(-np.pi / 2, 0.0, -np.pi / 2))
    pose = np.array([1.0, 2.0, 0.3])
    report("depth fusion: project_detections (640x480)",
           time_ms(lambda d: project_detections(d, depth, info, t_bo, pose, cfg.depth), dets))


if __name__ == "__main__":
    main()
