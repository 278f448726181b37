"""Detector speed: median FPS of `Detector.detect_arrays` on a 640x480 RGB frame, CPU, 2 cores.

    .venv/bin/python bench/detector_speed.py [--runs N] [--warmup N]

Models from ../shared/data/detector: the real CenterNet (512 input) with intra_op_threads 1 and 2 (and 2
without thread spinning), and the synthetic tiny_yolo (640 input; mostly pre/postprocessing cost). The
frame is coffee.png resized to 640x480. The process is pinned to at most 2 cores. "detect" is the full call
(letterbox + onnxruntime + decode + NMS + unletterbox), "infer" the onnxruntime run alone. Prints a
markdown table; timings depend on what else runs on the cores (the load average is printed).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path

import cv2
import numpy as np
import onnxruntime as ort

from graphmap.semantic.detector import Detector, DetectorConfig

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "detector"


def median_ms(fn: Callable[[], object], runs: int, warmup: int) -> float:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1000 * float(np.median(times))


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=50)
    ap.add_argument("--warmup", type=int, default=5)
    args = ap.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, sorted(os.sched_getaffinity(0))[:2])
    bgr = cv2.imread(str(DATA / "images" / "coffee.png"), cv2.IMREAD_COLOR)
    rgb = cv2.cvtColor(cv2.resize(bgr, (640, 480), interpolation=cv2.INTER_AREA), cv2.COLOR_BGR2RGB)
    cases = [("centernet_mbv3_coco_512.onnx", 1, True), ("centernet_mbv3_coco_512.onnx", 2, True),
             ("centernet_mbv3_coco_512.onnx", 2, False), ("tiny_yolo.onnx", 2, True)]
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    print(f"`.venv/bin/python bench/detector_speed.py --runs {args.runs} --warmup {args.warmup}`  "
          f"(onnxruntime {ort.__version__}, CPUExecutionProvider, {cores} cores, 640x480 input, "
          f"median of {args.runs} runs)\n")
    print(f"load average before: {os.getloadavg()[0]:.2f} (other processes share the cores)\n")
    print("| model | input | intra_op | spinning | detect ms | detect FPS | infer ms | detections |")
    print("| --- | --- | ---: | --- | ---: | ---: | ---: | ---: |")
    for name, threads, spin in cases:
        cfg = DetectorConfig(intra_op_threads=threads, inter_op_threads=1, allow_spinning=spin)
        det = Detector(DATA / name, cfg)
        tensor, _ = det.preprocess(rgb)
        full = median_ms(lambda: det.detect_arrays(rgb), args.runs, args.warmup)
        infer = median_ms(lambda: det.infer(tensor), args.runs, args.warmup)
        n = len(det.detect_arrays(rgb)[0])
        row = [name, det.input_size, threads, "on" if spin else "off", f"{full:.1f}", f"{1000 / full:.1f}",
               f"{infer:.1f}", n]
        print("| " + " | ".join(map(str, row)) + " |")
        sys.stdout.flush()


if __name__ == "__main__":
    main()
