"""Loop-closure measurements: submaps, global branch-and-bound matching, geometric verification.

`global_match` searches a large window exactly (branch-and-bound on a max-pooled pyramid, Hess et al.
2016), so a wrong initial guess inside the window cannot fool it; it also searches for the best
*distinct* peak so `verify_loop` can reject ambiguous matches (identical rooms, repetitive corridors) --
except where every distinct peak lies on one line through the best, without a turn (a corridor's axis,
rooms in a row): those fits share the offset across the line and the yaw, which the closure keeps
(`constrained_closure`), leaving the position along it to the graph. The caller gates candidates by
pose-graph uncertainty; these functions supply the geometric evidence.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graphmap.factors.scan_matching import (
    MATCH_MIN_STD,
    Exclusion,
    KeyframeCloud,
    LocalMap,
    MatchResult,
    _depth_for_window,
    _make_search,
    branch_and_bound,
    build_local_map,
    default_angular_step,
    degenerate_directions,
    icp_refine,
    response_covariance,
    search_pyramid,
    transform_points,
)
from graphmap.geometry import wrap_angle


def build_submap(
    points_base_list: Sequence[np.ndarray] | Sequence[KeyframeCloud],
    poses: np.ndarray,
    resolution: float = 0.05,
    sigma: float | None = None,
    voxel: float | None = None,
    normal_radius: float = 0.25,
) -> LocalMap:
    """A LocalMap of keyframe scans (points in base_link, one (3,) pose of base_link in the map each).

    Cost is one voxel filter, one normal estimate, one distance transform and one KD-tree (~ms for
    a few thousand points); pyramids and coarser grids are built lazily and cached on the object.
    Given KeyframeClouds (built once per keyframe) instead of point arrays, the normals come with the
    clouds and the build is `build_local_map` (about half the time; `normal_radius` is then unused).
    """
    poses = np.atleast_2d(np.asarray(poses, float))
    if len(points_base_list) != len(poses):
        raise ValueError(f"{len(points_base_list)} scans but {len(poses)} poses")
    if len(points_base_list) and all(isinstance(c, KeyframeCloud) for c in points_base_list):
        return build_local_map(list(points_base_list), poses, resolution, sigma, voxel)
    world = np.concatenate([transform_points(p, q) for p, q in zip(points_base_list, poses)])
    return LocalMap.from_points(
        world, resolution, resolution if sigma is None else sigma, voxel, normal_radius
    )


def global_match(
    points_base: np.ndarray,
    submap: LocalMap,
    center: np.ndarray,
    linear_window_m: float = 5.0,
    angular_window_rad: float = np.radians(30.0),
    min_score: float = 0.6,
    search_resolution: float = 0.1,
    angular_step_rad: float | None = None,
    refine: bool = True,
    distinct_radius_m: float = 1.0,
    distinct_radius_rad: float = np.radians(15.0),
    second_peak_floor: float = 0.7,
    effective_points: float = 20.0,
    line_yaw_tol_rad: float = np.radians(2.0),
    line_band_m: float = 0.3,
    min_std: tuple[float, float, float] = MATCH_MIN_STD,
) -> MatchResult | None:
    """Best pose of the scan in the submap within +-linear/angular window of `center`, or None if no
    pose scores above `min_score` on the search grid.

    Search: exact B&B on a `search_resolution` likelihood grid (sigma = resolution) over rotations x
    cell offsets; then point-to-line ICP on the submap points. `second_best_score` is the best score
    of a pose farther than distinct_radius_m / distinct_radius_rad from the best (searched only above
    second_peak_floor x best; 0 when none). Where that pose differs from the best by a translation
    alone (yaw within `line_yaw_tol_rad`), stats["line_direction"] is its unit direction and
    stats["off_line_score"] the best score of a distinct pose farther than `line_band_m` from the line
    through the best along it (a corridor's axis, two identical rooms' offset: what the poses on the line
    share, the offset across it and the yaw, is measured even where the scan cannot tell them apart).
    Score of the result: mean likelihood on the search grid at the refined pose.
    """
    center = np.asarray(center, float)
    n = len(points_base)
    if n == 0:
        return None
    grid = submap.grid_at(search_resolution)
    step = (
        default_angular_step(points_base, search_resolution) if angular_step_rad is None else angular_step_rad
    )
    depth = _depth_for_window(int(np.ceil(linear_window_m / search_resolution)))
    # (voxel-filtering the scan first halves the time but biases the score to far points: more misses)
    pyr = search_pyramid(grid, int(np.ceil(linear_window_m / grid.resolution - 1e-9)), depth)
    search = _make_search(points_base, pyr, center, linear_window_m, angular_window_rad, step)
    found = branch_and_bound(search, min_score)
    if found is None:
        return None
    coarse_score, node, evaluated = found
    coarse = search.pose(*node)
    second = branch_and_bound(
        search, second_peak_floor * coarse_score, exclude=(coarse, distinct_radius_m, distinct_radius_rad)
    )
    second_score, second_pose = (0.0, None) if second is None else (second[0], search.pose(*second[1]))
    line: dict = {}
    if second_pose is not None and abs(wrap_angle(second_pose[2] - coarse[2])) <= line_yaw_tol_rad:
        offset = second_pose[:2] - coarse[:2]
        along = offset / np.hypot(*offset)
        off_line = branch_and_bound(search, second_peak_floor * coarse_score,
                                    exclude=[Exclusion(coarse, distinct_radius_m, distinct_radius_rad),
                                             Exclusion(coarse, line_band_m, distinct_radius_rad, along)])
        line = {"line_direction": along, "off_line_score": 0.0 if off_line is None else off_line[0]}
    pose, icp_cov, inl, rmse = coarse, np.zeros((3, 3)), float("nan"), float("nan")
    if refine and len(submap.points) >= 3:
        icp = icp_refine(points_base, submap, coarse, max_correspondence_dist=max(0.3, 2 * search_resolution))
        if np.hypot(*(icp.pose[:2] - coarse[:2])) < 3 * search_resolution:
            pose, icp_cov, inl, rmse = icp.pose, icp.covariance, icp.inlier_fraction, icp.rmse
    olson = response_covariance(
        points_base,
        grid,
        pose,
        3 * search_resolution,
        search_resolution,
        np.radians(4.0),
        np.radians(2.0),
        effective_points,
        min_std,
    )
    score = grid.score(points_base, pose)
    return MatchResult(
        pose,
        score,
        icp_cov + olson,
        True,
        "ok",
        n,
        inl,
        rmse,
        False,
        second_score,
        second_pose,
        stats={
            "coarse_pose": coarse,
            "coarse_score": coarse_score,
            "evaluated": evaluated,
            "n_rotations": len(search.angles),
            "second_evaluated": 0 if second is None else second[2],
            **line,
        },
    )


def verify_loop(
    points_base: np.ndarray,
    submap: LocalMap,
    pose: np.ndarray,
    match: MatchResult | None = None,
    inlier_dist: float = 0.1,
    min_inlier_fraction: float = 0.7,
    min_score: float = 0.65,
    max_rmse: float = 0.035,
    max_ambiguity: float = 0.9,
    ambiguity_window_m: float = 4.0,
    ambiguity_window_rad: float = np.radians(30.0),
    search_resolution: float = 0.1,
) -> tuple[bool, str, dict]:
    """Geometric check of a loop hypothesis: the scan at `pose` in the submap.

    Rejects when the inlier fraction (scan points within `inlier_dist` of a map point) is low, the
    likelihood score (search grid) is low, the point-to-line RMS of the inliers is high, or the match
    is ambiguous: a distinct pose (see `global_match`) scores >= max_ambiguity x the best -- unless
    every such pose lies on one line through the best, offset without a turn (no pose off it scores as
    much): then the match is accepted with stats["free_direction"], that line's unit direction, along
    which it measures nothing (`constrained_closure`). The ambiguity comes from `match` if given, else
    from a B&B search over the ambiguity window.
    stats: inlier_fraction, score, rmse, ambiguity (second-best / best), second_best_pose,
    free_direction (None unless ambiguous along a line).

    Defaults from Intel (79 true revisits vs 130 scans > 6 m away, 11-scan submaps, +-3 m / +-30 deg):
    true: median score 0.85, inliers 0.88, rmse 0.017 m; false: median 0.43 / 0.44 / 0.033 m, 95th
    percentile 0.65 / 0.68 / 0.051 m. With global_match(min_score=0.6) these defaults accept 53 of
    the 79 true revisits (all within 0.1 m) and 1 of the 130 false pairs: the caller's pose-graph
    gate remains necessary.
    """
    pose = np.asarray(pose, float)
    n = len(points_base)
    if n == 0:
        return False, "no points", {}
    pw = transform_points(points_base, pose)
    inl = np.isfinite(submap.all_tree.query(pw, k=1, distance_upper_bound=inlier_dist)[0])
    dist, j = submap.tree.query(pw, k=1, distance_upper_bound=inlier_dist)
    lined = np.isfinite(dist)
    res = ((pw[lined] - submap.points[j[lined]]) * submap.normals[j[lined]]).sum(1)
    rmse = float(np.sqrt(np.mean(res**2))) if lined.any() else float("inf")
    grid = submap.grid_at(search_resolution)
    score = grid.score(points_base, pose)
    if match is not None and match.stats.get("coarse_score") is not None:
        best, second, second_pose = (
            max(match.stats["coarse_score"], score),
            match.second_best_score,
            match.second_best_pose,
        )
        line_stats = match.stats
    else:
        m = global_match(
            points_base,
            submap,
            pose,
            ambiguity_window_m,
            ambiguity_window_rad,
            0.0,
            search_resolution,
            refine=False,
        )
        best, second, second_pose = (
            (score, 0.0, None)
            if m is None
            else (m.stats["coarse_score"], m.second_best_score, m.second_best_pose)
        )
        line_stats = {} if m is None else m.stats
    ambiguity = float(second / best) if best > 0 else 1.0
    along = line_stats.get("line_direction")
    on_line = along is not None and best > 0 and line_stats["off_line_score"] / best < max_ambiguity
    stats = {
        "inlier_fraction": float(inl.mean()),
        "score": score,
        "rmse": rmse,
        "ambiguity": ambiguity,
        "second_best_pose": second_pose,
        "n_points": n,
        "free_direction": along if on_line and ambiguity >= max_ambiguity else None,
    }
    if stats["inlier_fraction"] < min_inlier_fraction:
        return False, f"inlier fraction {stats['inlier_fraction']:.2f} < {min_inlier_fraction:.2f}", stats
    if score < min_score:
        return False, f"score {score:.2f} < {min_score:.2f}", stats
    if rmse > max_rmse:
        return False, f"rmse {rmse:.3f} m > {max_rmse:.3f} m", stats
    if ambiguity >= max_ambiguity and not on_line:
        return False, f"ambiguous: a distinct pose scores {ambiguity:.2f} of the best", stats
    return True, "ok", stats


# a match's flat direction this close to its ambiguity line is that line (`constrained_closure`)
LINE_MERGE_RAD = np.radians(30.0)


def constrained_closure(measurement: np.ndarray, prior: np.ndarray, cov: np.ndarray, max_std_m: float,
                        free_std_m: float = 10.0, along: np.ndarray | None = None
                        ) -> tuple[np.ndarray, np.ndarray]:
    """A loop closure that keeps only what the scan constrains: along each translational direction where
    the match's std exceeds `max_std_m` (a corridor's axis), and along the unit vector `along` if given
    (the line of a match ambiguous along it, `verify_loop`), the measurement takes the graph's current
    relative pose `prior` and its std becomes `free_std_m` (no information), so a closure slid along a
    corridor cannot drag the map; elsewhere it is unchanged. Returns (measurement, covariance)."""
    free = degenerate_directions(cov, max_std_m)
    if along is not None:
        a = np.asarray(along, float) / np.hypot(*along)
        # a flat direction of the match's response within LINE_MERGE_RAD of the line is the line, measured
        # finer than the two peaks' offset on the search grid; otherwise the line is freed as well
        if not (np.abs(a @ free) >= np.cos(LINE_MERGE_RAD)).any():
            basis, sv, _ = np.linalg.svd(np.column_stack([free, a]), full_matrices=False)
            free = basis[:, sv > 1e-6]  # the span of both, orthonormal
    out = np.asarray(measurement, float).copy()
    cov = np.asarray(cov, float).copy()
    if free.shape[1]:
        p = free @ free.T  # projector onto the free directions
        # as keep_prediction_along_degenerate (same evaluation order: same rounding)
        out[:2] += free @ (free.T @ (np.asarray(prior, float)[:2] - out[:2]))
        keep = np.eye(2) - p
        cov[:2, :2] = keep @ cov[:2, :2] @ keep + free_std_m**2 * p
        cov[:2, 2] = keep @ cov[:2, 2]
        cov[2, :2] = cov[:2, 2]
    return out, cov


__all__ = ["build_submap", "constrained_closure", "global_match", "verify_loop"]
