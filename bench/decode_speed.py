"""Cost of decoding image_transport's compressedDepth images: png (OpenCV) and rvl (by hand).

    .venv/bin/python bench/decode_speed.py [--width 320 --height 240] [--holes 0.05] [--frames 20]

A depth-like image (a slanted plane in millimetres with 5 mm noise and `--holes` of its pixels without a
return) encoded once per codec; prints the medians [ms] of decoding it into metres, and the encoded sizes.
"""

from __future__ import annotations

import argparse
import statistics
import time
from types import SimpleNamespace

import cv2
import numpy as np

from graphmap.io.ros_convert import COMPRESSED_DEPTH_HEADER, compressed_depth_from_msg
from graphmap.io.rvl import encode_rvl


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=240)
    ap.add_argument("--holes", type=float, default=0.05)
    ap.add_argument("--frames", type=int, default=20)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    v, u = np.mgrid[0:args.height, 0:args.width]
    mm = (1500 + 2 * u + 3 * v + rng.normal(0.0, 5.0, u.shape)).astype(np.uint16)
    mm[rng.random(u.shape) < args.holes] = 0
    header = SimpleNamespace(stamp=SimpleNamespace(sec=0, nanosec=0), frame_id="depth")
    size = np.array([args.width, args.height], "<i4").tobytes()
    payloads = {"png": cv2.imencode(".png", mm)[1].tobytes(), "rvl": size + encode_rvl(mm)}
    for codec, payload in payloads.items():
        data = np.frombuffer(COMPRESSED_DEPTH_HEADER.pack(0, 0.0, 0.0) + payload, np.uint8)
        msg = SimpleNamespace(header=header, format=f"16UC1; compressedDepth {codec}", data=data)
        times = []
        for _ in range(args.frames):
            t0 = time.perf_counter()
            depth = compressed_depth_from_msg(msg, "/depth")
            times.append(1e3 * (time.perf_counter() - t0))
        assert np.array_equal(np.round(depth.depth_m * 1000.0).astype(np.uint16), mm)
        print(f"compressedDepth {codec} {args.width}x{args.height}, {args.holes:.0%} holes: {data.size} "
              f"bytes, decoded in {statistics.median(times):.2f} ms (median of {args.frames})")


if __name__ == "__main__":
    main()
