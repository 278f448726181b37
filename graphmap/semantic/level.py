"""A camera turned down (or rolled) seen as the level camera at its optical centre, once, at the edge.

The outline steps read a box's depth column by column, as a level camera's columns are vertical planes: a
vertical edge is a column, a box side is the object's side at every row. A camera turned down sees vertical
edges lean (they meet below the image), so at a side border the object leaves its box's upper rows, and a box
side is the object's at one end only. Here such a camera is turned into the level camera with the same optical
centre, focal lengths and heading (optical z the horizontal heading of the real one, y straight down): the
aligned depth is resampled on the level camera's pixel grid (nearest neighbour, each depth converted to the
level camera's optical depth), on a canvas that holds the whole real image, and each box becomes the level box
inscribed in its outline there -- a side the real image's left or right border cuts reaches as far as that
border does on the canvas and is flagged `cut` (the object goes on). The static transform to base_link is the
level camera's.
"""

from __future__ import annotations

from dataclasses import replace

import cv2
import numpy as np

from graphmap.geometry import is_level_camera, pixel_scaling
from graphmap.records import CameraInfo, Depth, Detections
from graphmap.semantic.rectify import BORDER_PX, box_edges_mapped, inner_bounds, with_boxes

MAX_CANVAS = 4  # the level canvas reaches at most this many image widths (heights) either side of its axis
MAX_LEVELLED_TILT_DEG = 75.0  # a camera looking more steeply down or up is left as it is
# a detector's box edges are off by a few per cent of the box: a side this close to the real image's left or
# right border (times the box width, plus BORDER_PX) may be cut by it. Taken as the object's own, the side's
# inner end on the level canvas would cut deep into the object where the view's lean is large (near the sides)
BOX_ERROR = 0.1
_BORDER_SAMPLES = 64  # points per image edge mapped to size the canvas


def needs_levelling(t_base_optical: np.ndarray) -> bool:
    """Whether a camera is seen as its level camera: tilted, but not within 90 - `MAX_LEVELLED_TILT_DEG` deg
    of straight down or up (no level camera shares such a view: it is left as it is)."""
    steep = abs(float(np.asarray(t_base_optical, float)[2, 2])) > np.sin(np.deg2rad(MAX_LEVELLED_TILT_DEG))
    return not is_level_camera(t_base_optical) and not steep


def level_rotation(t_base_optical: np.ndarray) -> np.ndarray:
    """3x3 rotation of the level optical frame in base_link: z the horizontal heading of the optical axis, y
    down, x = y cross z (right)."""
    rot = np.asarray(t_base_optical, float)[:3, :3]
    heading = np.array([rot[0, 2], rot[1, 2], 0.0])
    if np.linalg.norm(heading) < 1e-6:
        raise ValueError("the camera looks straight up or down: no level camera shares its heading")
    z = heading / np.linalg.norm(heading)
    y = np.array([0.0, 0.0, -1.0])
    return np.column_stack([np.cross(y, z), y, z])


class Leveller:
    """Turns one tilted camera's boxes, aligned depth, intrinsics and mounting into the level camera's."""

    def __init__(self, info: CameraInfo, t_base_optical: np.ndarray) -> None:
        self.info = info
        k = np.asarray(info.k, float)
        self.k_inv = np.linalg.inv(k)
        rot = np.asarray(t_base_optical, float)[:3, :3]
        self.r_level_base = level_rotation(t_base_optical)
        self.r_level_optical = self.r_level_base.T @ rot  # real optical coordinates -> level ones
        self.t_base_level = np.array(t_base_optical, float, copy=True)
        self.t_base_level[:3, :3] = self.r_level_base
        fx, fy = k[0, 0], k[1, 1]
        w, h = info.width, info.height
        t = np.linspace(0.0, 1.0, _BORDER_SAMPLES)
        edge = np.concatenate([np.column_stack([t * (w - 1), np.zeros_like(t)]),
                               np.column_stack([t * (w - 1), np.full_like(t, h - 1.0)]),
                               np.column_stack([np.zeros_like(t), t * (h - 1)]),
                               np.column_stack([np.full_like(t, w - 1.0), t * (h - 1)])])
        ray = self._level_rays(edge)
        ahead = ray[:, 2] > 1e-3
        xn, yn = ray[ahead, 0] / ray[ahead, 2], ray[ahead, 1] / ray[ahead, 2]
        lo = np.array([max(fx * xn.min(), -MAX_CANVAS * w), max(fy * yn.min(), -MAX_CANVAS * h)])
        hi = np.array([min(fx * xn.max(), MAX_CANVAS * w), min(fy * yn.max(), MAX_CANVAS * h)])
        c = np.ceil(-lo)
        size = np.ceil(hi + c).astype(int) + 1
        self.level_k = np.array([[fx, 0.0, c[0]], [0.0, fy, c[1]], [0.0, 0.0, 1.0]])
        self.level_info = replace(info, width=int(size[0]), height=int(size[1]), k=self.level_k,
                                  d=np.zeros_like(np.asarray(info.d, float)))

    def _level_rays(self, uv: np.ndarray) -> np.ndarray:
        """Real colour pixels (n, 2) -> their rays (n, 3) in the level optical frame (real optical z = 1)."""
        uv = np.asarray(uv, float).reshape(-1, 2)
        pix = np.column_stack([uv, np.ones(len(uv))])
        return (pix @ self.k_inv.T) @ self.r_level_optical.T

    def to_level(self, uv: np.ndarray) -> np.ndarray:
        """Real colour pixels (n, 2) -> the level camera's pixels (n, 2) (NaN: behind it)."""
        ray = self._level_rays(uv)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = ray[:, :2] / ray[:, 2:3]
        p = np.where(ray[:, 2:3] > 1e-6, p, np.nan)
        return p * np.diag(self.level_k)[:2] + self.level_k[:2, 2]

    def _canvas_to_depth(self, height: int, width: int) -> np.ndarray:
        """3x3 homography from level canvas pixels to the pixels of an aligned depth image of this size (a
        pure rotation about the optical centre: K_depth R^T K_level^-1)."""
        colour_to_depth = pixel_scaling(width / self.info.width, height / self.info.height)
        k = np.asarray(self.info.k, float)
        return colour_to_depth @ k @ self.r_level_optical.T @ np.linalg.inv(self.level_k)

    def depth(self, depth: Depth) -> Depth:
        """The depth image on the level camera's canvas (colour resolution; 0 where the real image does not
        reach), as the level camera's optical depth: each canvas pixel takes the nearest real depth pixel,
        times the level depth of that pixel's ray (real optical depth 1)."""
        img = np.asarray(depth.depth_m, np.float32)
        height, width = img.shape
        su, sv = width / self.info.width, height / self.info.height
        # level depth per unit real depth, linear in the depth pixel (c, r): the ray's level z
        r3 = self.r_level_optical[2] @ self.k_inv
        fu, fv = r3[0] / su, r3[1] / sv
        f0 = r3[2] + r3[0] * (0.5 / su - 0.5) + r3[1] * (0.5 / sv - 0.5)
        factor = (np.arange(height, dtype=np.float32)[:, None] * np.float32(fv)
                  + (np.arange(width, dtype=np.float32) * np.float32(fu) + np.float32(f0)))
        h = self._canvas_to_depth(height, width)
        size = (self.level_info.width, self.level_info.height)
        # no return (0, NaN, inf), or a ray behind the level camera (factor <= 0): 0. A canvas ray behind the
        # real camera meets the real image plane at its antipode's pixel, whose ray is behind the level
        # camera: it too samples 0
        src = img * factor
        cv2.patchNaNs(src, 0.0)
        cv2.threshold(src, 0.0, 0.0, cv2.THRESH_TOZERO, dst=src)
        cv2.threshold(src, float(np.finfo(np.float32).max), 0.0, cv2.THRESH_TOZERO_INV, dst=src)
        z = cv2.warpPerspective(src, h, size, flags=cv2.INTER_NEAREST | cv2.WARP_INVERSE_MAP,
                                borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)
        return replace(depth, depth_m=z)

    def detections(self, detections: Detections) -> Detections:
        """Each box as the level box inscribed in its outline on the canvas (`rectify.inscribed_boxes`'
        rule); a side the real image's left or right border cuts (within `BORDER_PX` and `BOX_ERROR` of the
        box width) reaches as far as that border does in the level view, and is flagged `cut` (the object
        goes on past it). A box the level camera cannot see at all (straight below it, from a camera turned
        far down) is dropped."""
        dets = detections.detections
        if not dets:
            return detections
        box = np.array([(d.cx, d.cy, d.w, d.h) for d in dets], float)
        uv = box_edges_mapped(box, self.to_level)
        lo, hi = inner_bounds(uv)  # points the level camera cannot see (NaN) bound nothing
        outer_l, outer_r = np.fmin.reduce(uv[2, :, :, 0], axis=1), np.fmax.reduce(uv[3, :, :, 0], axis=1)
        margin = BORDER_PX + BOX_ERROR * box[:, 2]  # within the box's own error of the border: may go on
        cut_l = box[:, 0] - box[:, 2] / 2 <= margin
        cut_r = box[:, 0] + box[:, 2] / 2 >= self.info.width - 1.0 - margin
        lo[:, 0] = np.where(cut_l, outer_l, lo[:, 0])
        hi[:, 0] = np.where(cut_r, outer_r, hi[:, 0])
        size = np.array([self.level_info.width - 1.0, self.level_info.height - 1.0])
        lo, hi = np.clip(lo, 0.0, size), np.clip(hi, 0.0, size)
        out = with_boxes(detections, lo, np.maximum(hi, lo), np.column_stack([cut_l, cut_r]))
        seen = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)  # not all behind the level camera
        if seen.all():
            return out
        return replace(out, detections=tuple(d for d, ok in zip(out.detections, seen) if ok))
