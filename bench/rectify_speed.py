"""Cost of seeing a distorted camera as its pinhole, or a tilted one as the level camera: one frame's depth
image and boxes remapped.

    .venv/bin/python bench/rectify_speed.py [--frames 200] [--boxes 20] [--width 640 --height 480]
                                            [--tilt DEG] [--sway DEG] [--register]

A plumb_bob camera (k1 = -0.25, the simulator's intrinsics' focal length and size by default): the
`semantic.rectify.Rectifier`'s one-off map build, then per frame the nearest-neighbour resampling of a
float32 depth image and the undistortion of `--boxes` detection boxes. With `--tilt`, a pinhole camera turned
down that many degrees through `semantic.level.Leveller` instead (its canvas built once); with `--sway`, a
new Leveller every frame, the camera turned by a body attitude drawn within that many degrees (as the pipeline
does for a swaying body), its build counted in the frame's depth time. With `--register`, the depth of the
simulator's D435-like depth camera (87 deg, 15 mm aside, the same size) registered to the colour camera
(`semantic.register`) instead. Prints the medians [ms].
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from graphmap.geometry import quat_from_rpy, se3, tilt_matrix
from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.semantic.level import Leveller
from graphmap.semantic.rectify import Rectifier
from graphmap.semantic.register import depth_rays, footprint_px, register_depth
from graphmap.sim.camera import CameraModel


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--boxes", type=int, default=20)
    ap.add_argument("--width", type=int, default=CameraModel().width)
    ap.add_argument("--height", type=int, default=CameraModel().height)
    ap.add_argument("--tilt", type=float, default=0.0, metavar="DEG", help="a pinhole camera turned down")
    ap.add_argument("--sway", type=float, default=0.0, metavar="DEG",
                    help="the body under it rolling and pitching up to this (a new level camera per frame)")
    ap.add_argument("--register", action="store_true", help="an unaligned depth image registered to colour")
    args = ap.parse_args()
    if args.register:
        return register_speed(args.width, args.height, args.frames)
    w, h = args.width, args.height
    f = CameraModel().fx * w / CameraModel().width
    k = np.array([[f, 0.0, (w - 1) / 2], [0.0, f, (h - 1) / 2], [0.0, 0.0, 1.0]])
    info = CameraInfo("/camera_info", 0, "cam", w, h, k, np.array([-0.25, 0.08, 0.0005, -0.0005, 0.0]))
    t0 = time.perf_counter()
    pinhole = CameraInfo("/camera_info", 0, "cam", w, h, k, np.zeros(5))
    optical = se3(np.zeros(3), quat_from_rpy(-np.pi / 2, 0.0, -np.pi / 2))
    t_bo = se3(np.array([0.3, 0.0, 0.25]), quat_from_rpy(0.0, np.deg2rad(args.tilt), 0.0)) @ optical
    if args.tilt or args.sway:
        rect = Leveller(pinhole, t_bo)
    else:
        rect = Rectifier(info)
    build_ms = 1e3 * (time.perf_counter() - t0)
    rng = np.random.default_rng(0)
    depth_ms, boxes_ms = [], []
    for i in range(args.frames):
        depth = Depth("/depth", i, "cam", rng.uniform(0.3, 5.0, (h, w)).astype(np.float32))
        size = rng.uniform(20, 200, (args.boxes, 2))
        centre = rng.uniform(size / 2, [w, h] - size / 2)
        boxes = tuple(Detection("chair", 0.9, *c, *s) for c, s in zip(centre, size))
        dets = Detections("/detections", i, "cam", boxes)
        attitude = np.deg2rad(args.sway) * rng.uniform(-1.0, 1.0, 2)
        t0 = time.perf_counter()
        if args.sway:
            rect = Leveller(pinhole, tilt_matrix(*attitude) @ t_bo)
        rect.depth(depth)
        t1 = time.perf_counter()
        rect.detections(dets)
        t2 = time.perf_counter()
        depth_ms.append(1e3 * (t1 - t0))
        boxes_ms.append(1e3 * (t2 - t1))
    kind = (f"turned down {args.tilt:g} deg, level canvas" if args.tilt
            else "level" if args.sway else "plumb_bob")
    kind += f", body swaying up to {args.sway:g} deg (a level camera per frame)" if args.sway else ""
    print(f"{kind} {w}x{h}, {args.boxes} boxes, {args.frames} frames: built once in {build_ms:.1f} ms; "
          f"per frame depth {statistics.median(depth_ms):.2f} ms, boxes {statistics.median(boxes_ms):.2f} ms "
          "(medians)")


def register_speed(w: int, h: int, frames: int) -> None:
    """Depth registration's cost per frame (its rays built once)."""
    colour, depth_cam = CameraModel(width=w, height=h), CameraModel(width=w, height=h, hfov_deg=87.0)
    colour_info = CameraInfo("/camera_info", 0, "colour", w, h, colour.k, np.zeros(5))
    depth_info = CameraInfo("/depth/camera_info", 0, "depth", w, h, depth_cam.k, np.zeros(5))
    t0 = time.perf_counter()
    rays = depth_rays(depth_info, h, w)
    build_ms = 1e3 * (time.perf_counter() - t0)
    beside = np.eye(4)
    beside[0, 3] = -0.015
    footprint = footprint_px(depth_info, w, colour_info)
    rng = np.random.default_rng(0)
    times = []
    for _ in range(frames):
        depth = rng.uniform(0.3, 5.0, (h, w)).astype(np.float32)
        t0 = time.perf_counter()
        register_depth(depth, rays, beside, colour_info, footprint)
        times.append(1e3 * (time.perf_counter() - t0))
    print(f"depth registration {w}x{h}, footprint {footprint} px, {frames} frames: rays built once in "
          f"{build_ms:.1f} ms; per frame {statistics.median(times):.2f} ms (median)")


if __name__ == "__main__":
    main()
