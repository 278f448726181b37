"""A distorted camera seen as its pinhole: detection boxes and aligned depth undistorted once, at the edge.

Every step after this one (projection, outlines, negative evidence) uses the pinhole K of CameraInfo. A camera
whose CameraInfo carries lens distortion (`plumb_bob` / `rational_polynomial`, OpenCV's Brown-Conrady with 5
or 8 coefficients; `equidistant`, OpenCV's fisheye with 4) is turned into that pinhole camera here, as
image_proc's `image_rect` does: the aligned depth image is resampled on the rectified pixel grid (nearest
neighbour: depths from either side of an edge are never blended into one between them) and each box becomes
the pinhole box inscribed in its undistorted outline, within the image, an edge cut by the border still at the
border. The D435's colour stream reports zero coefficients, for which nothing is done.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace

import cv2
import numpy as np

from graphmap.records import CameraInfo, Depth, Detections

BROWN_CONRADY = ("plumb_bob", "rational_polynomial")
FISHEYE = ("equidistant", "fisheye")
SUPPORTED = BROWN_CONRADY + FISHEYE
BORDER_PX = 1.5  # a box edge this close to the image border is cut by it (the mapper's EDGE_PX)
EDGE_SAMPLES = 9  # points undistorted along each edge of a box


def is_distorted(info: CameraInfo) -> bool:
    """True when the intrinsics carry non-zero distortion coefficients."""
    return bool(np.any(np.abs(np.asarray(info.d, float)) > 0.0))


def undistort_pixels(uv: np.ndarray, info: CameraInfo) -> np.ndarray:
    """Pixels (N, 2) of the distorted image -> where the pinhole camera with the same K sees them (N, 2)."""
    k = np.asarray(info.k, float)
    pts = np.asarray(uv, np.float64).reshape(-1, 1, 2)
    if info.distortion_model in FISHEYE:
        out = cv2.fisheye.undistortPoints(pts, k, np.asarray(info.d, float)[:4].reshape(4, 1), P=k)
    else:
        out = cv2.undistortPoints(pts, k, np.asarray(info.d, float), P=k)
    return out.reshape(-1, 2)


class Rectifier:
    """Undistorts one camera's boxes and depth images (maps built once per depth image size)."""

    def __init__(self, info: CameraInfo) -> None:
        if info.distortion_model not in SUPPORTED:
            raise ValueError(f"distortion model {info.distortion_model!r} not supported "
                             f"(supported: {', '.join(SUPPORTED)})")
        self.info = info
        self.pinhole = replace(info, d=np.zeros_like(np.asarray(info.d, float)))
        self._maps: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}

    def _maps_for(self, height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
        """Rectification maps for an aligned depth image of this size: the colour intrinsics scaled to it
        (pixel centres as the mapper's `scale_uv`: u_depth = (u + 0.5) s - 0.5)."""
        if (height, width) not in self._maps:
            su, sv = width / self.info.width, height / self.info.height
            scale = np.array([[su, 0.0, 0.5 * su - 0.5], [0.0, sv, 0.5 * sv - 0.5], [0.0, 0.0, 1.0]])
            k, d = scale @ np.asarray(self.info.k, float), np.asarray(self.info.d, float)
            if self.info.distortion_model in FISHEYE:
                maps = cv2.fisheye.initUndistortRectifyMap(k, d[:4].reshape(4, 1), np.eye(3), k,
                                                           (width, height), cv2.CV_32FC1)
            else:
                maps = cv2.initUndistortRectifyMap(k, d, np.eye(3), k, (width, height), cv2.CV_32FC1)
            self._maps[(height, width)] = maps
        return self._maps[(height, width)]

    def depth(self, depth: Depth) -> Depth:
        """The depth image on the pinhole camera's pixel grid (0 where no distorted pixel maps); an aligned
        depth image of another resolution than the colour's (same field of view) on its own grid."""
        maps = self._maps_for(*depth.depth_m.shape)
        rect = cv2.remap(depth.depth_m.astype(np.float32), *maps, interpolation=cv2.INTER_NEAREST,
                         borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return replace(depth, depth_m=rect)

    def detections(self, detections: Detections) -> Detections:
        """Each box as the pinhole box inscribed in its undistorted outline (`inscribed_boxes`)."""
        size = (self.info.width - 1.0, self.info.height - 1.0)
        return inscribed_boxes(detections, lambda uv: undistort_pixels(uv, self.info), size, size)


def box_edges_mapped(box: np.ndarray, to_target: Callable[[np.ndarray], np.ndarray]) -> np.ndarray:
    """`EDGE_SAMPLES` points along each edge of boxes (n, 4: cx, cy, w, h) mapped by `to_target` (pixels
    (k, 2) -> pixels (k, 2)): (4, n, EDGE_SAMPLES, 2) for the top, bottom, left and right edges."""
    t = np.linspace(-0.5, 0.5, EDGE_SAMPLES)
    n, m = len(box), EDGE_SAMPLES
    along_u = box[:, :1] + t * box[:, 2:3]  # (n, m): u along the top and bottom edges
    along_v = box[:, 1:2] + t * box[:, 3:4]
    top, bottom = box[:, 1:2] - box[:, 3:4] / 2, box[:, 1:2] + box[:, 3:4] / 2
    left, right = box[:, :1] - box[:, 2:3] / 2, box[:, :1] + box[:, 2:3] / 2
    edges = [(along_u, np.broadcast_to(top, (n, m))), (along_u, np.broadcast_to(bottom, (n, m))),
             (np.broadcast_to(left, (n, m)), along_v), (np.broadcast_to(right, (n, m)), along_v)]
    points = np.concatenate([np.stack([u, v], -1).reshape(-1, 2) for u, v in edges])
    return to_target(points).reshape(4, n, m, 2)


def inner_bounds(uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners (n, 2) of the boxes inscribed in mapped box edges (`box_edges_mapped`): the left edge's
    largest u, the top's largest v, the right's smallest u, the bottom's smallest v; a point the map cannot
    place (NaN) bounds nothing."""
    lo = np.column_stack([np.fmax.reduce(uv[2, :, :, 0], axis=1), np.fmax.reduce(uv[0, :, :, 1], axis=1)])
    hi = np.column_stack([np.fmin.reduce(uv[3, :, :, 0], axis=1), np.fmin.reduce(uv[1, :, :, 1], axis=1)])
    return lo, hi


def inscribed_boxes(detections: Detections, to_target: Callable[[np.ndarray], np.ndarray],
                    size_in: tuple[float, float], size_out: tuple[float, float]) -> Detections:
    """Each box as the box inscribed in its outline mapped by `to_target` (pixels (n, 2) -> pixels (n, 2)):
    the detector's box touches the object's outline once on each edge and holds the object, so its top edge,
    mapped (a curve), runs above the target box's top edge but where it touches it: the top is the curve's
    largest v, the bottom its smallest, and so on (a box-shaped outline to 0.1 px through a k1 = -0.25 lens).
    An edge within `BORDER_PX` of the source image's border (`size_in`: last column and row) stays at the
    target's (`size_out`): the object goes on."""
    dets = detections.detections
    if not dets:
        return detections
    box = np.array([(d.cx, d.cy, d.w, d.h) for d in dets], float)
    lo, hi = inner_bounds(box_edges_mapped(box, to_target))
    src, dst = np.array(size_in), np.array(size_out)
    lo = np.where(box[:, :2] - box[:, 2:] / 2 <= BORDER_PX, 0.0, np.clip(lo, 0.0, dst))
    hi = np.where(box[:, :2] + box[:, 2:] / 2 >= src - BORDER_PX, dst, np.clip(hi, 0.0, dst))
    return with_boxes(detections, lo, np.maximum(hi, lo))  # a sliver of a box never turns inside out


def with_boxes(detections: Detections, lo: np.ndarray, hi: np.ndarray,
               cut: np.ndarray | None = None) -> Detections:
    """The detections with their boxes' corners (n, 2) replaced (and their sides' `cut` flags (n, 2))."""
    out = tuple(replace(d, cx=float((a[0] + b[0]) / 2), cy=float((a[1] + b[1]) / 2), w=float(b[0] - a[0]),
                        h=float(b[1] - a[1]), **({} if cut is None else {"cut": (bool(c[0]), bool(c[1]))}))
                for d, a, b, c in zip(detections.detections, lo, hi,
                                      cut if cut is not None else [None] * len(lo)))
    return replace(detections, detections=out)
