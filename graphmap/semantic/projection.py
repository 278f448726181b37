"""Depth fusion: 2D boxes + aligned depth -> object observations on the 2D map (paper, Sec. II.C).

Per frame, vectorised over its detections: `robust_depth` (median of a small centre patch, zeros ignored)
-> `depth_gate` -> `back_project` (pinhole K of CameraInfo) -> `camera_to_map` (static optical->base_link
4x4, then the planar base pose at the image stamp: `graphmap.trajectory.interpolate_poses`)
-> `flatten` (z = 0, roll = pitch = 0, yaw = optical-axis heading).

The camera is a pinhole here: a distorted one's boxes and depth were rectified before (`rectify`).
"""

from __future__ import annotations

import numpy as np

from graphmap.config import DepthGate
from graphmap.records import CameraInfo, Depth, Detections
from graphmap.semantic.objects import ObjectObservation

GATE_TOL_M = 1e-6  # float32 depth quantisation must not move a value across a gate edge


def robust_depth(depth_m: np.ndarray, u: np.ndarray, v: np.ndarray, patch_px: int) -> np.ndarray:
    """Median depth of the `patch_px`-square patch around each pixel (u, v) (rounded to the nearest pixel).

    Zeros, non-finite values and pixels outside the image are ignored; NaN where none is left.
    """
    h, w = depth_m.shape
    off = np.arange(patch_px) - patch_px // 2
    cols = np.rint(np.asarray(u, float)).astype(np.int64)[:, None] + off  # (n, p)
    rows = np.rint(np.asarray(v, float)).astype(np.int64)[:, None] + off
    inside = ((rows >= 0) & (rows < h))[:, :, None] & ((cols >= 0) & (cols < w))[:, None, :]
    vals = depth_m[np.clip(rows, 0, h - 1)[:, :, None], np.clip(cols, 0, w - 1)[:, None, :]].astype(float)
    vals = np.where(inside & np.isfinite(vals) & (vals > 0), vals, np.nan).reshape(len(cols), -1)
    vals.sort(axis=1)  # NaN last
    k = np.count_nonzero(~np.isnan(vals), axis=1)
    lo, hi = np.maximum((k - 1) // 2, 0), np.maximum(k // 2, 0)
    idx = np.arange(len(vals))
    med = 0.5 * (vals[idx, lo] + vals[idx, hi])
    return np.where(k > 0, med, np.nan)


def depth_gate(z: np.ndarray, min_m: float, max_m: float) -> np.ndarray:
    """Mask of depths inside [min_m, max_m] (edges included); NaN fails."""
    return (z >= min_m - GATE_TOL_M) & (z <= max_m + GATE_TOL_M)


def back_project(u: np.ndarray, v: np.ndarray, z: np.ndarray, k: np.ndarray) -> np.ndarray:
    """(n, 3) points in the camera optical frame (x right, y down, z forward) from pixels and z-depth."""
    yn = (v - k[1, 2]) / k[1, 1]
    xn = (u - k[0, 2] - k[0, 1] * yn) / k[0, 0]
    return np.stack([xn * z, yn * z, z], axis=1)


def planar_to_matrix(pose: np.ndarray) -> np.ndarray:
    """4x4 transform of a planar pose (x, y, yaw) at z = 0."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:2, 3] = pose[:2]
    return t


def camera_to_map(points_opt: np.ndarray, t_base_optical: np.ndarray, base_pose: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Optical-frame points -> (points in base_link (n, 3), points in map (n, 3), 4x4 optical pose in map)."""
    t_map_optical = planar_to_matrix(base_pose) @ t_base_optical
    p_base = points_opt @ t_base_optical[:3, :3].T + t_base_optical[:3, 3]
    p_map = points_opt @ t_map_optical[:3, :3].T + t_map_optical[:3, 3]
    return p_base, p_map, t_map_optical


def flatten(points_map: np.ndarray, t_map_optical: np.ndarray) -> tuple[np.ndarray, float]:
    """Drop z and keep only yaw: (n, 2) map xy and the heading of the optical axis (z) in the map."""
    axis = t_map_optical[:3, 2]
    return points_map[:, :2].copy(), float(np.arctan2(axis[1], axis[0]))


def project_detections(detections: Detections, depth: Depth, info: CameraInfo, t_base_optical: np.ndarray,
                       base_pose: np.ndarray, gate: DepthGate) -> list[ObjectObservation]:
    """All detections of one frame that pass the depth gate, as map-frame observations.

    `t_base_optical`: 4x4 pose of the camera optical frame in base_link (static TF); `base_pose`: planar
    pose (x, y, yaw) of base_link in the map at the image stamp. Box coordinates are colour-image pixels
    (the frame of `info`); the depth image may have another resolution and is sampled at scaled pixels.
    """
    dets = detections.detections
    if not dets:
        return []
    box = np.array([(d.cx, d.cy, d.w, d.h) for d in dets], dtype=float)
    u, v = box[:, 0], box[:, 1]
    dh, dw = depth.depth_m.shape
    su, sv = dw / info.width, dh / info.height
    z = robust_depth(depth.depth_m, (u + 0.5) * su - 0.5, (v + 0.5) * sv - 0.5, gate.patch_px)
    keep = np.flatnonzero(depth_gate(z, gate.min_m, gate.max_m))
    if len(keep) == 0:
        return []
    base_pose = np.asarray(base_pose, float)
    p_opt = back_project(u[keep], v[keep], z[keep], np.asarray(info.k, float))
    p_base, p_map, t_map_optical = camera_to_map(p_opt, np.asarray(t_base_optical, float), base_pose)
    xy, yaw = flatten(p_map, t_map_optical)
    bearing = np.arctan2(p_base[:, 1], p_base[:, 0])
    cam = (float(t_map_optical[0, 3]), float(t_map_optical[1, 3]), yaw)
    base = (float(base_pose[0]), float(base_pose[1]), float(base_pose[2]))
    return [
        ObjectObservation(
            stamp_ns=detections.stamp_ns, class_id=dets[i].class_id, score=float(dets[i].score),
            x=float(xy[j, 0]), y=float(xy[j, 1]), yaw=yaw, range_m=float(z[i]), bearing_rad=float(bearing[j]),
            box=(float(box[i, 0]), float(box[i, 1]), float(box[i, 2]), float(box[i, 3])),
            camera_pose=cam, base_pose=base)
        for j, i in enumerate(keep.tolist())
    ]
