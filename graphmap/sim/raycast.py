"""Vectorised 2D ray casting against segments and circles (pure numpy, no loop over rays)."""

from __future__ import annotations

import numpy as np

_EPS = 1e-12


def ray_segment_hits(origins: np.ndarray, directions: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Hit distance (R, S) of rays `origin + t * direction` (t >= 0, directions unit) on segments (S, 2, 2).

    `origins` is (R, 2) or (2,); no hit is inf.
    """
    o = np.broadcast_to(np.asarray(origins, float), np.shape(directions))[:, None, :]
    d = np.asarray(directions, float)[:, None, :]
    a = segments[None, :, 0, :]
    e = segments[None, :, 1, :] - a
    ao = a - o
    denom = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (ao[..., 0] * e[..., 1] - ao[..., 1] * e[..., 0]) / denom
        u = (ao[..., 0] * d[..., 1] - ao[..., 1] * d[..., 0]) / denom
    ok = (np.abs(denom) > _EPS) & (t >= 0.0) & (u >= 0.0) & (u <= 1.0)
    return np.where(ok, t, np.inf)


def ray_circle_hits(origins: np.ndarray, directions: np.ndarray, circles: np.ndarray) -> np.ndarray:
    """Hit distance (R, C) on circles (C, 3) given as cx, cy, r; rays starting inside hit the far side."""
    o = np.broadcast_to(np.asarray(origins, float), np.shape(directions))[:, None, :]
    d = np.asarray(directions, float)[:, None, :]
    oc = o - circles[None, :, :2]
    b = np.sum(d * oc, axis=-1)
    c = np.sum(oc * oc, axis=-1) - circles[None, :, 2] ** 2
    disc = b * b - c
    root = np.sqrt(np.maximum(disc, 0.0))
    near, far = -b - root, -b + root
    t = np.where(near >= 0.0, near, far)
    return np.where((disc >= 0.0) & (t >= 0.0), t, np.inf)


def cast(origins: np.ndarray, directions: np.ndarray, segments: np.ndarray,
         circles: np.ndarray | None = None, max_range: float = np.inf) -> tuple[np.ndarray, np.ndarray]:
    """First hit of each ray: (distance (R,), primitive index (R,)); index counts segments then circles.

    Rays without a hit within `max_range` give (inf, -1).
    """
    hits = ray_segment_hits(origins, directions, segments)
    if circles is not None and len(circles):
        hits = np.concatenate([hits, ray_circle_hits(origins, directions, circles)], axis=1)
    if hits.shape[1] == 0:
        n = len(directions)
        return np.full(n, np.inf), np.full(n, -1, dtype=np.int64)
    idx = np.argmin(hits, axis=1)
    dist = hits[np.arange(len(idx)), idx]
    miss = ~(dist <= max_range)
    return np.where(miss, np.inf, dist), np.where(miss, -1, idx)


def unit_directions(angles: np.ndarray) -> np.ndarray:
    """(R, 2) unit vectors of angles [rad]."""
    return np.stack([np.cos(angles), np.sin(angles)], axis=-1)
