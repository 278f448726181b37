"""A level pinhole RGB-D camera (D435-like): per-column ray casting renders depth, labels and colour.

Walls are floor-to-ceiling; objects are vertical prisms (boxes, cylinders) taller than the camera, so
per image column the visible surface is the nearest of wall, floor, ceiling and the objects whose
vertical extent covers the pixel ray at their hit distance. Depth is along the optical axis.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.sim.raycast import ray_circle_hits, ray_segment_hits, unit_directions
from graphmap.sim.world import World

LABEL_WALL, LABEL_FLOOR, LABEL_CEILING = -1, -2, -3


@dataclass(frozen=True)
class CameraModel:
    """Resolution, field of view, rate and depth error model (D435: sigma ~ 0.001-0.002 z^2)."""

    width: int = 320
    height: int = 240
    hfov_deg: float = 69.0
    rate_hz: float = 15.0
    depth_min_m: float = 0.3
    depth_max_m: float = 10.0
    depth_sigma_per_m2: float = 0.0015
    depth_scale_bias: float = 0.015  # systematic +1.5 %: depth reads long vs the LiDAR
    depth_holes: float = 0.005  # fraction of pixels without a return
    depth_noise_block_px: int = 4  # noise is spatially correlated over blocks (stereo matching window)

    @property
    def fx(self) -> float:
        return (self.width / 2) / np.tan(np.deg2rad(self.hfov_deg) / 2)

    @property
    def k(self) -> np.ndarray:
        """3x3 intrinsics (square pixels, principal point at the image centre)."""
        return np.array([[self.fx, 0.0, (self.width - 1) / 2], [0.0, self.fx, (self.height - 1) / 2],
                         [0.0, 0.0, 1.0]])


@dataclass(frozen=True)
class Render:
    """Noise-free render: optical depth [m] (H, W) (inf: nothing), surface labels (object index or
    LABEL_*), the wall index per column (W,) or per pixel (H, W), and per object its unoccluded and
    visible pixel counts."""

    depth: np.ndarray
    labels: np.ndarray
    wall_index: np.ndarray
    full_px: dict[int, int]
    visible_px: dict[int, int]
    floor_checker: np.ndarray  # (H, W) bool: floor pixel on a dark tile of the 0.5 m checkerboard


def render(world: World, cam_pose: np.ndarray, cam_z: float, t_s: float, cam: CameraModel) -> Render:
    """Render from a level camera at planar pose `cam_pose` (x, y, optical-axis heading), height `cam_z`."""
    k = cam.k
    xn = (np.arange(cam.width) - k[0, 2]) / k[0, 0]  # right
    yn = (np.arange(cam.height) - k[1, 2]) / k[1, 1]  # down
    dirs = unit_directions(cam_pose[2] - np.arctan(xn))
    to_optical = 1.0 / np.sqrt(1.0 + xn**2)  # horizontal ray length -> optical depth
    origin = cam_pose[:2]

    wall_t = ray_segment_hits(origin, dirs, world.walls)
    wall_index = np.argmin(wall_t, axis=1)
    wall_z = wall_t[np.arange(cam.width), wall_index] * to_optical
    with np.errstate(divide="ignore"):
        floor_z = np.where(yn > 0, cam_z / yn, np.inf)
        ceil_z = np.where(yn < 0, (world.wall_height - cam_z) / -yn, np.inf)
    depth = np.minimum(wall_z[None, :], np.minimum(floor_z, ceil_z)[:, None])
    labels = np.where(floor_z[:, None] <= depth, LABEL_FLOOR,
                      np.where(ceil_z[:, None] <= depth, LABEL_CEILING, LABEL_WALL)).astype(np.int16)
    labels = np.broadcast_to(labels, depth.shape).copy()

    segs, seg_owner, circles, circle_owner = world.primitives(t_s)
    hits = np.concatenate([ray_segment_hits(origin, dirs, segs), ray_circle_hits(origin, dirs, circles)],
                          axis=1)
    owners = np.concatenate([seg_owner, circle_owner])
    full_px: dict[int, int] = {}
    for j in np.unique(owners[np.isfinite(hits).any(axis=0)]):
        t_obj = hits[:, owners == j].min(axis=1)
        cols = np.flatnonzero(np.isfinite(t_obj))
        z = t_obj[cols] * to_optical[cols]
        h = cam_z - yn[:, None] * z[None, :]
        cover = (h >= 0.0) & (h <= world.objects[j].height)
        full_px[int(j)] = int(cover.sum())
        sub = depth[:, cols]
        win = cover & (z[None, :] < sub)
        depth[:, cols] = np.where(win, z[None, :], sub)
        labels[:, cols] = np.where(win, j, labels[:, cols])
    counts = np.bincount(labels[labels >= 0].ravel(), minlength=len(world.objects))
    visible_px = {j: int(counts[j]) for j in full_px}

    below = yn > 0  # only rows below the horizon can see the floor
    zf = np.where(labels[below] == LABEL_FLOOR, depth[below], np.nan)
    fx_, fy_ = np.cos(cam_pose[2]), np.sin(cam_pose[2])
    xr = zf * xn[None, :]
    wx = origin[0] + zf * fx_ + xr * fy_
    wy = origin[1] + zf * fy_ - xr * fx_
    floor_checker = np.zeros(depth.shape, dtype=bool)
    floor_checker[below] = (np.floor(wx * 2.0) + np.floor(wy * 2.0)) % 2 == 1
    return Render(depth, labels, wall_index, full_px, visible_px, floor_checker)


def measured_depth(r: Render, cam: CameraModel, rng: np.random.Generator) -> np.ndarray:
    """Depth [m] as the sensor reports it: scale bias, block-correlated noise sigma k z^2, holes, 0 outside
    [depth_min, depth_max]; rounded to mm (the bag stores 16UC1), float32."""
    z = r.depth.astype(np.float32)
    b = cam.depth_noise_block_px
    coarse = rng.standard_normal((-(-z.shape[0] // b), -(-z.shape[1] // b)), dtype=np.float32)
    noise = np.repeat(np.repeat(coarse, b, axis=0), b, axis=1)[: z.shape[0], : z.shape[1]]
    with np.errstate(invalid="ignore"):
        sigma = np.float32(cam.depth_sigma_per_m2) * z * z
        noisy = z * np.float32(1.0 + cam.depth_scale_bias) + noise * sigma
    valid = (noisy >= cam.depth_min_m) & (noisy <= cam.depth_max_m)  # NaN/inf compare False
    valid &= rng.random(z.shape, dtype=np.float32) >= cam.depth_holes
    return (np.round(np.where(valid, noisy, 0.0) * 1000.0) / 1000.0).astype(np.float32)


SHADE_LEVELS = 64
_WALL_TINTS = np.array([[1.0, 1.0, 1.0], [0.94, 0.97, 1.0], [1.0, 0.96, 0.92], [0.95, 1.0, 0.95]])


def _shaded_palette(world: World) -> np.ndarray:
    """(labels, SHADE_LEVELS, 3) uint8: objects, floor, ceiling, then four wall tints, at every brightness."""
    base = [o.colour for o in world.objects] + [(150, 125, 100), (228, 228, 222)]
    base += [tuple(np.array((200, 196, 186)) * t) for t in _WALL_TINTS]
    levels = np.linspace(0.0, 1.0, SHADE_LEVELS)
    return np.clip(np.array(base, float)[:, None, :] * levels[None, :, None], 0, 255).astype(np.uint8)


def colour_image(world: World, r: Render) -> np.ndarray:
    """Flat-shaded RGB uint8: walls grey (tinted per wall), checkered floor, ceiling, objects in their
    colours, darker with distance."""
    n = len(world.objects)
    idx = np.where(r.labels >= 0, r.labels, 0).astype(np.intp)
    idx[r.labels == LABEL_FLOOR] = n
    idx[r.labels == LABEL_CEILING] = n + 1
    wall = r.labels == LABEL_WALL
    idx[wall] = (n + 2 + np.broadcast_to(r.wall_index, wall.shape) % 4)[wall]
    shade = np.clip(1.05 - 0.06 * np.minimum(r.depth, 12.0), 0.35, 1.0) * np.where(r.floor_checker, 0.88, 1.0)
    level = np.round(shade * (SHADE_LEVELS - 1)).astype(np.intp)
    return _shaded_palette(world)[idx, level]
