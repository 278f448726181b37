"""Least-squares alignment of two point sets (Umeyama 1991), in 2D or 3D."""

from __future__ import annotations

import numpy as np

from graphmap.errors import GraphmapError


def umeyama(src: np.ndarray, dst: np.ndarray, with_scale: bool = False) -> tuple[np.ndarray, np.ndarray, float]:
    """R, t, s minimising Σ ||dst_i - (s R src_i + t)||² for (N, d) point sets."""
    src, dst = np.asarray(src, float), np.asarray(dst, float)
    n, d = src.shape
    if n < 2:
        raise GraphmapError(f"alignment needs at least 2 associated poses, got {n}")
    mu_src, mu_dst = src.mean(axis=0), dst.mean(axis=0)
    a, b = src - mu_src, dst - mu_dst
    var_src = np.sum(a * a) / n
    cov = b.T @ a / n
    u, sig, vt = np.linalg.svd(cov)
    flip = np.eye(d)
    if np.linalg.det(u) * np.linalg.det(vt) < 0:
        flip[-1, -1] = -1.0
    rot = u @ flip @ vt
    scale = float(np.trace(np.diag(sig) @ flip) / var_src) if with_scale else 1.0
    trans = mu_dst - scale * rot @ mu_src
    return rot, trans, scale


def alignment_transform(est: np.ndarray, ref: np.ndarray, mode: str, with_scale: bool) -> tuple[np.ndarray, float]:
    """4x4 transform (and scale) taking the estimate's positions onto the reference's.

    mode: "se3" (full 3D), "se2" (x, y and yaw only: the plane), "none" (identity).
    """
    transform = np.eye(4)
    if mode == "none":
        return transform, 1.0
    if mode == "se3":
        rot, trans, scale = umeyama(est[:, :3, 3], ref[:, :3, 3], with_scale)
        transform[:3, :3], transform[:3, 3] = rot, trans
    elif mode == "se2":
        rot, trans, scale = umeyama(est[:, :2, 3], ref[:, :2, 3], with_scale)
        transform[:2, :2], transform[:2, 3] = rot, trans
    else:
        raise GraphmapError(f"unknown alignment {mode!r}: use se2, se3 or none")
    return transform, scale


def apply_alignment(poses: np.ndarray, transform: np.ndarray, scale: float) -> np.ndarray:
    """Poses (N, 4, 4) moved by the alignment: positions scaled first, then transformed."""
    out = poses.copy()
    out[:, :3, 3] *= scale
    return transform @ out
