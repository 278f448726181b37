"""A camera in any orientation (turned down, rolled): per-pixel ray casting renders depth and labels.

The level renderer (`camera.render`) casts one 2D ray per image column, since a level camera's columns are
vertical planes. A tilted camera's columns are not, so here every pixel's ray is cast in the horizontal
plane and followed in height: walls are floor-to-ceiling, objects vertical prisms resting on the floor; a
ray meets an object's side where its height at the footprint's entry lies within the object's, or its top
face where the ray comes down through the object's height inside the footprint (seen from above).
"""

from __future__ import annotations

import numpy as np

from graphmap.sim.camera import LABEL_CEILING, LABEL_FLOOR, LABEL_WALL, CameraModel, Render
from graphmap.sim.raycast import ray_segment_hits
from graphmap.sim.world import World

CHUNK_RAYS = 8192  # rays per batch: bounds the (rays x primitives) arrays to a few MB
_MIN_HORIZONTAL = 1e-9


def pixel_rays(t_map_optical: np.ndarray, cam: CameraModel) -> np.ndarray:
    """(H, W, 3) map-frame ray per pixel, scaled to unit optical depth (the point at depth z is o + z d)."""
    k = cam.k
    xn = (np.arange(cam.width) - k[0, 2]) / k[0, 0]
    yn = (np.arange(cam.height) - k[1, 2]) / k[1, 1]
    optical = np.stack(np.broadcast_arrays(xn[None, :], yn[:, None], 1.0), axis=-1)
    return optical @ t_map_optical[:3, :3].T


def circle_spans(origin: np.ndarray, directions: np.ndarray, circles: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Entry and exit distances (R, C) of unit 2D rays through circles (C, 3) as cx, cy, r; inf where the
    ray misses or starts inside."""
    oc = origin[None, :] - circles[:, :2]  # (C, 2)
    b = directions @ oc.T  # (R, C)
    c = (np.sum(oc * oc, axis=-1) - circles[:, 2] ** 2)[None, :]
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    ok = (disc > 0.0) & (near >= 0.0)
    return np.where(ok, near, np.inf), np.where(ok, far, np.inf)


def _bearings(origin: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Bearings [rad] of points (..., 2) seen from `origin`."""
    d = points - origin
    return np.arctan2(d[..., 1], d[..., 0])


def _in_wedge(centre: np.ndarray, half: np.ndarray, wedge_centre: float, wedge_half: float) -> np.ndarray:
    """Whether angular intervals (centre +- half) overlap the wedge (wrapped angles)."""
    gap = np.abs(np.angle(np.exp(1j * (centre - wedge_centre))))
    return gap <= half + wedge_half + 1e-9


def _wedge(directions: np.ndarray) -> tuple[float, float]:
    """Centre and half-width [rad] of the bearings of unit 2D rays (assumed to span less than pi)."""
    mean = np.arctan2(directions[:, 1].sum(), directions[:, 0].sum())
    rel = np.angle(np.exp(1j * (np.arctan2(directions[:, 1], directions[:, 0]) - mean)))
    lo, hi = float(rel.min()), float(rel.max())
    return float(mean + (lo + hi) / 2), (hi - lo) / 2


def _segments_in_wedge(origin: np.ndarray, segments: np.ndarray, wedge: tuple[float, float]) -> np.ndarray:
    """Mask of segments (S, 2, 2) some part of which lies in the wedge of bearings seen from `origin`."""
    a = _bearings(origin, segments[:, 0, :])
    b = _bearings(origin, segments[:, 1, :])
    sweep = np.angle(np.exp(1j * (b - a)))  # a segment not through the origin subtends less than pi
    return _in_wedge(a + sweep / 2, np.abs(sweep) / 2, *wedge)


def _object_spans(origin: np.ndarray, directions: np.ndarray, world: World, t_s: float,
                  wedge: tuple[float, float], reach: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Objects (owners) whose footprint meets the wedge nearer than `reach` (the farthest any ray gets
    before a wall or the floor), with the entry and exit horizontal distances (R, J) of the rays through
    it (inf: missed)."""
    segs, seg_owner, circles, circle_owner = world.primitives(t_s)
    boxes = seg_owner[::4]  # four edges per box, consecutive
    box_in = _segments_in_wedge(origin, segs, wedge).reshape(-1, 4).any(axis=1) if len(boxes) else boxes > 0
    for i in np.flatnonzero(box_in):
        obj = world.objects[boxes[i]]
        box_in[i] = np.hypot(*(np.asarray(obj.position(t_s)) - origin)) - obj.radius <= reach
    dist = np.hypot(*(circles[:, :2] - origin).T)
    half = np.where(dist > circles[:, 2], np.arcsin(np.minimum(circles[:, 2] / np.maximum(dist, 1e-12), 1.0)),
                    np.pi)
    circle_in = _in_wedge(_bearings(origin, circles[:, :2]), half, *wedge)
    circle_in &= dist - circles[:, 2] <= reach
    owners = np.concatenate([boxes[box_in], circle_owner[circle_in]])
    r = len(directions)
    t_in, t_out = np.full((r, len(owners)), np.inf), np.full((r, len(owners)), np.inf)
    nb = int(box_in.sum())
    if nb:
        hits = ray_segment_hits(origin, directions, segs.reshape(-1, 4, 2, 2)[box_in].reshape(-1, 2, 2))
        hits = hits.reshape(r, nb, 4)
        finite = np.isfinite(hits)
        two = finite.sum(axis=2) >= 2  # entered and left: the ray starts outside the box
        t_in[:, :nb] = np.where(two, hits.min(axis=2), np.inf)
        t_out[:, :nb] = np.where(two, np.where(finite, hits, -np.inf).max(axis=2), np.inf)
    if circle_in.any():
        t_in[:, nb:], t_out[:, nb:] = circle_spans(origin, directions, circles[circle_in])
    return owners, t_in, t_out


def render_tilted(world: World, t_map_optical: np.ndarray, t_s: float, cam: CameraModel) -> Render:
    """Render from a camera at the 4x4 optical-frame pose `t_map_optical` (any orientation)."""
    rays = pixel_rays(t_map_optical, cam).reshape(-1, 3)
    origin, oz = t_map_optical[:2, 3].astype(float), float(t_map_optical[2, 3])
    horizontal = np.maximum(np.hypot(rays[:, 0], rays[:, 1]), _MIN_HORIZONTAL)  # per unit optical depth
    dirs = rays[:, :2] / horizontal[:, None]
    dz = rays[:, 2]
    n = len(rays)
    depth = np.full(n, np.inf)
    labels = np.full(n, LABEL_WALL, dtype=np.int16)
    wall_index = np.zeros(n, dtype=np.int64)
    n_obj = len(world.objects)
    full = np.zeros(n_obj, dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        floor_z = np.where(dz < 0, -oz / dz, np.inf)
        ceil_z = np.where(dz > 0, (world.wall_height - oz) / dz, np.inf)
    for lo in range(0, n, CHUNK_RAYS):
        sl = slice(lo, min(lo + CHUNK_RAYS, n))
        wedge = _wedge(dirs[sl])
        walls = np.flatnonzero(_segments_in_wedge(origin, world.walls, wedge))
        wall_t = ray_segment_hits(origin, dirs[sl], world.walls[walls])
        if len(walls):
            wi = walls[np.argmin(wall_t, axis=1)]
            wall_z = wall_t.min(axis=1) / horizontal[sl]
        else:
            wi, wall_z = np.zeros(len(dz[sl]), dtype=np.int64), np.full(len(dz[sl]), np.inf)
        d = np.minimum(wall_z, np.minimum(floor_z[sl], ceil_z[sl]))
        lab = np.where(floor_z[sl] <= d, LABEL_FLOOR, np.where(ceil_z[sl] <= d, LABEL_CEILING, LABEL_WALL))
        reach = float(np.max(d * horizontal[sl]))  # the farthest any ray gets before a wall or the floor
        owners, t_in, t_out = _object_spans(origin, dirs[sl], world, t_s, wedge, reach)
        for col, j in enumerate(owners):
            z_in = t_in[:, col] / horizontal[sl]  # optical depth at the footprint's entry
            h_in = oz + z_in * dz[sl]
            height = world.objects[j].height
            side = np.isfinite(z_in) & (h_in >= 0.0) & (h_in <= height)
            with np.errstate(divide="ignore", invalid="ignore"):
                z_top = (height - oz) / dz[sl]  # where the ray is at the object's height
            top = (np.isfinite(z_in) & (h_in > height) & (dz[sl] < 0) & (z_top >= z_in)
                   & (z_top * horizontal[sl] <= t_out[:, col]))
            z_hit = np.where(side, z_in, np.where(top, z_top, np.inf))
            full[j] += int((side | top).sum())
            win = z_hit < d
            d = np.where(win, z_hit, d)
            lab = np.where(win, j, lab)
        depth[sl], labels[sl], wall_index[sl] = d, lab, wi
    shape = (cam.height, cam.width)
    depth, labels = depth.reshape(shape), labels.reshape(shape)
    counts = np.bincount(labels[labels >= 0].ravel(), minlength=n_obj)
    visible_px = {int(j): int(counts[j]) for j in np.flatnonzero(full)}
    full_px = {int(j): int(full[j]) for j in np.flatnonzero(full)}
    floor = (labels == LABEL_FLOOR).ravel()
    xy = origin[None, :] + np.where(floor, depth.ravel(), 0.0)[:, None] * rays[:, :2]
    checker = floor & ((np.floor(xy[:, 0] * 2.0) + np.floor(xy[:, 1] * 2.0)) % 2 == 1)
    return Render(depth, labels, wall_index.reshape(shape), full_px, visible_px, checker.reshape(shape))
