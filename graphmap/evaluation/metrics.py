"""Trajectory error metrics, as plain functions on pose arrays.

Definitions follow the field's references: ATE and RPE as in the TUM RGB-D benchmark (Sturm et al. 2012)
and `evo`; drift per segment length as in KITTI odometry (Geiger et al. 2012); the relation metric as the
Freiburg `metricEvaluator` (Kümmerle et al. 2009).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.errors import GraphmapError
from graphmap.evaluation.align import alignment_transform, apply_alignment
from graphmap.evaluation.poses import PoseSeries, relative, rotation_angle


def error_stats(errors: np.ndarray) -> dict[str, float | int]:
    """mean, median, RMSE, std (population, as evo), sample std (n-1), min, max and count."""
    e = np.asarray(errors, float)
    if e.size == 0:
        return {"count": 0}
    return {
        "mean": float(e.mean()),
        "median": float(np.median(e)),
        "rmse": float(np.sqrt(np.mean(e * e))),
        "std": float(e.std()),
        "std_sample": float(e.std(ddof=1)) if e.size > 1 else 0.0,
        "min": float(e.min()),
        "max": float(e.max()),
        "count": int(e.size),
    }


def nearest(sorted_stamps: np.ndarray, query: np.ndarray, max_diff_ns: int) -> np.ndarray:
    """Index of the nearest stamp in `sorted_stamps` for each query stamp, -1 when none is within max_diff_ns.

    Ties go to the earlier stamp.
    """
    stamps, query = np.asarray(sorted_stamps, np.int64), np.asarray(query, np.int64)
    if len(stamps) == 0:
        return np.full(len(query), -1)
    hi = np.clip(np.searchsorted(stamps, query), 0, len(stamps) - 1)
    lo = np.maximum(hi - 1, 0)
    d_lo, d_hi = np.abs(query - stamps[lo]), np.abs(stamps[hi] - query)
    best = np.where(d_hi < d_lo, hi, lo)
    return np.where(np.minimum(d_lo, d_hi) <= max_diff_ns, best, -1)


def associate(stamps_a: np.ndarray, stamps_b: np.ndarray, max_diff_ns: int) -> tuple[np.ndarray, np.ndarray]:
    """Match each stamp of the shorter series to the nearest stamp of the other within max_diff_ns (as evo).

    Both inputs must be sorted. Returns (indices into a, indices into b).
    """
    swap = len(stamps_b) < len(stamps_a)
    short, long_ = (stamps_b, stamps_a) if swap else (stamps_a, stamps_b)
    match = nearest(long_, short, max_diff_ns)
    i_short = np.nonzero(match >= 0)[0]
    i_long = match[i_short]
    return (i_long, i_short) if swap else (i_short, i_long)


@dataclass
class Associated:
    """Two trajectories reduced to their associated poses, estimate aligned onto the reference."""

    ref: PoseSeries
    est: PoseSeries
    alignment: np.ndarray
    scale: float


def associate_and_align(
    est: PoseSeries, ref: PoseSeries, max_diff_ns: int, align: str = "se3", with_scale: bool = False
) -> Associated:
    """Associate by timestamp (by index for KITTI files) and align the estimate onto the reference."""
    if est.indexed != ref.indexed:
        raise GraphmapError(
            f"{est.name} and {ref.name}: one has timestamps and the other (KITTI) has none; cannot associate"
        )
    if est.indexed:
        if len(est) != len(ref):
            raise GraphmapError(f"{est.name} ({len(est)} poses) and {ref.name} ({len(ref)}): KITTI files must match")
        ie = ir = np.arange(len(est))
    else:
        ie, ir = associate(est.stamps_ns, ref.stamps_ns, max_diff_ns)
    if len(ie) < 2:
        raise GraphmapError(
            f"{est.name} and {ref.name}: {len(ie)} poses associated within {max_diff_ns / 1e6:g} ms "
            "(no timestamp overlap?); need at least 2"
        )
    e, r = est.subset(ie), ref.subset(ir)
    transform, scale = alignment_transform(e.poses, r.poses, align, with_scale)
    aligned = PoseSeries(e.name, e.stamps_ns, apply_alignment(e.poses, transform, scale), e.indexed)
    return Associated(r, aligned, transform, scale)


def ate(pair: Associated) -> dict[str, np.ndarray]:
    """Absolute trajectory error per associated pose: translation [m] and rotation [rad]."""
    err = relative(pair.ref.poses, pair.est.poses)
    return {
        "trans": np.linalg.norm(pair.est.positions - pair.ref.positions, axis=1),
        "rot": rotation_angle(err),
    }


def pairs_by_frames(n: int, delta: int) -> np.ndarray:
    """Consecutive index pairs (i, i + delta) stepping by delta."""
    if delta < 1:
        raise GraphmapError(f"RPE delta must be >= 1 frame, got {delta}")
    ids = np.arange(0, n, delta)
    return np.stack([ids[:-1], ids[1:]], axis=1)


def pairs_by_distance(steps: np.ndarray, delta: float) -> np.ndarray:
    """Consecutive index pairs each spanning at least `delta` metres of path.

    `steps[k]` is the distance from pose k to pose k + 1; the path is accumulated step by step from
    each chosen pose, exactly as evo's consecutive mode does, so both pick identical pairs.
    """
    if delta <= 0:
        raise GraphmapError(f"RPE delta must be > 0 m, got {delta}")
    ids, travelled = [0], 0.0
    for i, step in enumerate(steps.tolist(), start=1):
        travelled += step
        if travelled >= delta:
            ids.append(i)
            travelled = 0.0
    ids_arr = np.array(ids)
    return np.stack([ids_arr[:-1], ids_arr[1:]], axis=1)


def rpe(pair: Associated, delta: float, unit: str) -> dict[str, np.ndarray]:
    """Relative pose error over pose pairs `delta` apart (frames "f" or metres "m" of reference path).

    E = inv(inv(Q_i) Q_j) · inv(P_i) P_j; translational |t(E)| [m], rotational angle(E) [rad].
    """
    if unit == "f":
        if float(delta) != int(delta):
            raise GraphmapError(f"RPE delta in frames must be an integer, got {delta}")
        pairs = pairs_by_frames(len(pair.ref), int(delta))
    elif unit == "m":
        steps = np.linalg.norm(np.diff(pair.ref.positions, axis=0), axis=1)
        pairs = pairs_by_distance(steps, float(delta))
    else:
        raise GraphmapError(f"unknown RPE delta unit {unit!r}: use m or f")
    if len(pairs) == 0:
        raise GraphmapError(f"RPE delta {delta} {unit} is longer than the trajectory: no pose pair")
    i, j = pairs[:, 0], pairs[:, 1]
    q_rel = relative(pair.ref.poses[i], pair.ref.poses[j])
    p_rel = relative(pair.est.poses[i], pair.est.poses[j])
    err = relative(q_rel, p_rel)
    return {"trans": np.linalg.norm(err[:, :3, 3], axis=1), "rot": rotation_angle(err), "pairs": pairs}


def segment_drift(pair: Associated, lengths: list[float], step: int = 1) -> dict[float, dict[str, np.ndarray]]:
    """KITTI-style drift: for every start pose (every `step`) and segment length L, the first pose at least L
    further along the reference path; translational error / L [%] and rotational error / L [deg/m].
    """
    dist = pair.ref.path_distances()
    out: dict[float, dict[str, np.ndarray]] = {}
    for length in lengths:
        starts = np.arange(0, len(dist), step)
        ends = np.searchsorted(dist, dist[starts] + length, side="left")
        ok = ends < len(dist)
        i, j = starts[ok], ends[ok]
        if len(i) == 0:
            continue
        q_rel = relative(pair.ref.poses[i], pair.ref.poses[j])
        p_rel = relative(pair.est.poses[i], pair.est.poses[j])
        err = relative(q_rel, p_rel)
        out[float(length)] = {
            "trans_pct": 100.0 * np.linalg.norm(err[:, :3, 3], axis=1) / length,
            "rot_deg_per_m": np.degrees(rotation_angle(err)) / length,
        }
    return out
