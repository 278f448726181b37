"""Depth of a depth camera seen from the colour camera (depth registration), for bags without aligned depth.

A RealSense records its depth in the left infrared camera's frame (`/camera/depth/image_rect_raw`, its own
intrinsics, a wider view, 15 mm beside the colour camera) unless the driver aligns it to colour
(`align_depth`). Each depth pixel's point, z K_d^-1 (u, v, 1) (its ray undistorted when the depth camera
reports distortion), is moved through the static transform from the depth optical frame to the colour optical
frame and projected with the colour camera's intrinsics (and its distortion, so the result is aligned as the
driver's is: on the colour camera's own pixels); per colour pixel the nearest point wins (a z-buffer). Where
the colour camera has more pixels per radian than the depth camera, each depth pixel covers a square of
colour pixels (`footprint_px`) so that surfaces have no holes; surfaces the depth camera does not see from its
side (behind an object's edge) stay without depth, as in the driver's aligned image.
"""

from __future__ import annotations

import math
from dataclasses import replace

import cv2
import numpy as np

from graphmap.geometry import pixel_scaling
from graphmap.records import CameraInfo, Depth
from graphmap.semantic.rectify import FISHEYE, is_distorted, undistort_pixels


def depth_rays(info: CameraInfo, height: int, width: int) -> np.ndarray:
    """(2, height, width) float32: the x, y of a depth image's pixel rays at optical depth 1 (its intrinsics
    scaled to the image's size, pixel centres as u' = (u + 0.5) s - 0.5; undistorted when it reports
    distortion)."""
    k = pixel_scaling(width / info.width, height / info.height) @ np.asarray(info.k, float)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    if is_distorted(info):  # where the pinhole camera of the same (scaled) K sees each pixel
        uv = undistort_pixels(np.stack([u.ravel(), v.ravel()], -1), replace(info, k=k))
        u, v = uv[:, 0].reshape(height, width), uv[:, 1].reshape(height, width)
    return np.stack([(u - k[0, 2]) / k[0, 0], (v - k[1, 2]) / k[1, 1]]).astype(np.float32)


def footprint_px(depth_info: CameraInfo, depth_width: int, colour_info: CameraInfo) -> int:
    """Side of the square of colour pixels one depth pixel covers: the colour camera's pixels per radian
    over the depth image's, rounded up (1 when the depth image is the denser)."""
    f_depth = float(np.asarray(depth_info.k, float)[0, 0]) * depth_width / depth_info.width
    f_colour = float(np.asarray(colour_info.k, float)[0, 0])
    return max(1, math.ceil(f_colour / f_depth - 1e-6))


def register_depth(depth_m: np.ndarray, rays: np.ndarray, t_colour_depth: np.ndarray, colour: CameraInfo,
                   footprint: int = 1) -> np.ndarray:
    """The depth image (metres, 0 = no return; `rays` from `depth_rays`) as the colour camera's optical
    depth on its pixels (colour.height x colour.width, float32, 0 where no point lands); `t_colour_depth`:
    4x4 pose of the depth optical frame in the colour optical frame."""
    z = np.asarray(depth_m, np.float32).ravel()
    ok = (z > 0) & (z < np.inf)
    z = np.where(ok, z, np.float32(0.0))
    px, py = rays[0].ravel() * z, rays[1].ravel() * z  # the depth camera's points, one coordinate each
    t = np.asarray(t_colour_depth, np.float32)
    x, y, zc = (t[i, 0] * px + t[i, 1] * py + t[i, 2] * z + t[i, 3] for i in range(3))  # in colour optical
    ok &= zc > 1e-3
    x, y, zc = x[ok], y[ok], zc[ok]
    k = np.asarray(colour.k, float)
    if is_distorted(colour):
        d = np.asarray(colour.d, float)
        zero = np.zeros(3)
        cloud = np.stack([x, y, zc], -1).reshape(-1, 1, 3).astype(np.float64)
        if colour.distortion_model in FISHEYE:
            uv, _ = cv2.fisheye.projectPoints(cloud, zero, zero, k, d[:4].reshape(4, 1))
        else:
            uv, _ = cv2.projectPoints(cloud, zero, zero, k, d)
        u, v = uv.reshape(-1, 2).T
    else:
        u = x / zc * np.float32(k[0, 0]) + np.float32(k[0, 2])
        v = y / zc * np.float32(k[1, 1]) + np.float32(k[1, 2])
    w, h, pad = colour.width, colour.height, footprint
    # the square's first column and row, on a canvas padded by the footprint (no bounds checks per pixel)
    half = 0.5 * (footprint - 1)
    col = np.round(u - half).astype(np.int64) + pad
    row = np.round(v - half).astype(np.int64) + pad
    keep = (col >= 0) & (col < w + pad) & (row >= 0) & (row < h + pad)
    wide = w + 2 * pad
    first, zc = row[keep] * wide + col[keep], zc[keep]
    out = np.full((h + 2 * pad) * wide, np.inf, np.float32)
    for dv in range(footprint):
        for du in range(footprint):
            np.minimum.at(out, first + (dv * wide + du), zc)
    out = out.reshape(h + 2 * pad, wide)[pad:pad + h, pad:pad + w]
    return np.where(out < np.inf, out, np.float32(0.0))


class DepthRegistration:
    """Registers one depth camera's images to one colour camera (its rays built once per intrinsics and
    image size)."""

    def __init__(self) -> None:
        self._rays: tuple[tuple, np.ndarray] | None = None  # (depth intrinsics and image size, rays)

    def __call__(self, depth: Depth, depth_info: CameraInfo, colour: CameraInfo,
                 t_colour_depth: np.ndarray) -> Depth:
        """`depth` (the depth camera's) as aligned depth: on the colour camera's pixels, in its frame."""
        height, width = depth.depth_m.shape
        key = (height, width, depth_info.width, depth_info.height, *np.ravel(depth_info.k),
               *np.ravel(depth_info.d))
        if self._rays is None or self._rays[0] != key:
            self._rays = (key, depth_rays(depth_info, height, width))
        aligned = register_depth(depth.depth_m, self._rays[1], t_colour_depth, colour,
                                 footprint_px(depth_info, width, colour))
        return replace(depth, frame_id=colour.frame_id, depth_m=aligned)
