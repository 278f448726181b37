"""Scan matching and loop closure: synthetic worlds (own ray caster) and real Intel scans."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.factors.loop_closure import build_submap, constrained_closure, global_match, verify_loop
from graphmap.factors.scan_matching import (
    MATCH_MIN_STD,
    KeyframeCloud,
    LikelihoodGrid,
    LocalMap,
    MatchParams,
    _make_search,
    branch_and_bound,
    build_local_map,
    keep_prediction_along_degenerate,
    match_scan,
    matching_points,
    scan_factor_covariance,
    scan_points,
    transform_points,
    voxel_downsample,
    voxel_sample,
)
from graphmap.geometry import se2_between, se2_compose, wrap_angle
from graphmap.records import Scan
from graphmap.slam import match_params

# ----------------------------------------------------------------------------- synthetic worlds


def box(x0: float, y0: float, x1: float, y1: float) -> list[tuple[float, float, float, float]]:
    return [(x0, y0, x1, y0), (x1, y0, x1, y1), (x1, y1, x0, y1), (x0, y1, x0, y0)]


def room(dx: float = 0.0, dy: float = 0.0) -> list[tuple[float, float, float, float]]:
    """An 8 x 6 m room with an asymmetric set of obstacles, shifted by (dx, dy)."""
    segs = (
        box(0, 0, 8, 6)
        + box(1.0, 1.0, 1.6, 1.4)
        + box(5.5, 3.8, 6.5, 4.2)
        + [(3.0, 6.0, 3.0, 4.5), (8.0, 2.0, 6.8, 2.0)]
    )
    return [(a + dx, b + dy, c + dx, d + dy) for a, b, c, d in segs]


CORRIDOR = [(-30.0, -1.0, 30.0, -1.0), (-30.0, 1.0, 30.0, 1.0)]


def raycast(
    segs: list,
    pose: np.ndarray,
    n: int = 360,
    fov: float = 2 * np.pi,
    max_range: float = 20.0,
    noise: float = 0.0,
    seed: int = 0,
) -> Scan:
    """A Scan of the segments from `pose` (nearest hit per beam; inf = no return)."""
    ang = -fov / 2 + fov / n * np.arange(n)
    d = np.stack([np.cos(ang + pose[2]), np.sin(ang + pose[2])], -1)[:, None]  # (n, 1, 2)
    s = np.array(segs, float)
    a, e = s[None, :, :2], s[None, :, 2:] - s[None, :, :2]
    o = a - pose[None, None, :2]
    den = d[..., 0] * e[..., 1] - d[..., 1] * e[..., 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (o[..., 0] * e[..., 1] - o[..., 1] * e[..., 0]) / den
        u = (o[..., 0] * d[..., 1] - o[..., 1] * d[..., 0]) / den
    t = np.where((np.abs(den) > 1e-12) & (u >= 0) & (u <= 1) & (t > 0), t, np.inf).min(1)
    t = t + np.random.default_rng(seed).normal(0, noise, n) * np.isfinite(t)
    t[t > max_range] = np.inf
    return Scan("/scan", 0, "laser", -fov / 2, fov / n, 0.05, max_range, t.astype(np.float32))


def dense_map(segs: list, spacing: float = 0.02) -> np.ndarray:
    out = []
    for x0, y0, x1, y1 in segs:
        k = max(2, int(np.hypot(x1 - x0, y1 - y0) / spacing))
        t = np.linspace(0, 1, k)[:, None]
        out.append(np.array([x0, y0]) * (1 - t) + np.array([x1, y1]) * t)
    return np.concatenate(out)


def pose_error(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    d = se2_between(a, b)
    return float(np.hypot(d[0], d[1])), float(np.degrees(abs(wrap_angle(d[2]))))


# ----------------------------------------------------------------------------- unit


def test_scan_points_drops_invalid_and_handles_360():
    r = np.array([1.0, np.nan, np.inf, 0.01, 90.0, 2.0], np.float32)
    s = Scan("/scan", 0, "laser", -np.pi, 2 * np.pi / 6, 0.05, 80.0, r)
    p = scan_points(s)
    assert p.shape == (2, 2)
    np.testing.assert_allclose(np.hypot(*p.T), [1.0, 2.0], rtol=1e-6)
    np.testing.assert_allclose(p[0], [-1.0, 0.0], atol=1e-6)  # first beam at -pi
    assert len(scan_points(s, max_range=1.5)) == 1
    q = transform_points(p, np.array([1.0, 2.0, np.pi / 2]))
    np.testing.assert_allclose(q[0], [1.0, 1.0], atol=1e-9)


def test_likelihood_grid_and_pyramid_bound():
    pts = dense_map(room())
    g = LikelihoodGrid.from_points(pts, 0.05, 0.05)
    assert g.values.min() >= 0 and g.values.max() <= 1
    assert g.lookup(pts, bilinear=True).mean() > 0.75  # sigma = one cell: bilinear blur between cells
    assert g.lookup(np.array([[4.0, 3.0]]))[0] < 1e-3  # room centre: far from walls
    pyr = g.pyramid(3)
    base, top = pyr.levels[0], pyr.levels[3]
    rng = np.random.default_rng(1)
    for iy, ix in rng.integers(0, np.array(base.shape) - 8, size=(50, 2)):
        assert top[iy, ix] == pytest.approx(base[iy : iy + 8, ix : ix + 8].max())


def test_branch_and_bound_equals_exhaustive():
    scan_pose = np.array([3.0, 2.5, 0.3])
    pts = scan_points(raycast(room(), scan_pose, n=180))
    g = LikelihoodGrid.from_points(dense_map(room()), 0.05, 0.05)
    search = _make_search(
        pts, g.pyramid(3), scan_pose + [0.12, -0.08, 0.05], 0.3, np.radians(6.0), np.radians(1.0)
    )
    score, _, _ = branch_and_bound(search, 0.0)
    r, ox, oy = (
        a.ravel()
        for a in np.meshgrid(
            np.arange(len(search.angles)),
            np.arange(-search.wx, search.wx + 1),
            np.arange(-search.wy, search.wy + 1),
            indexing="ij",
        )
    )
    brute = search.evaluate(0, r, ox, oy)
    assert score == pytest.approx(float(brute.max()), abs=1e-6)


# ----------------------------------------------------------------------------- synthetic matching


@pytest.mark.parametrize("perturb", [(0.25, -0.2, 8.0), (-0.3, 0.1, -10.0), (0.05, 0.28, 3.0)])
def test_synthetic_room_recovers_perturbation(perturb):
    truth = np.array([2.5, 3.2, 0.7])
    pts = scan_points(raycast(room(), truth, n=360, noise=0.005))
    local = LocalMap.from_points(dense_map(room()))
    initial = se2_compose(truth, np.array([perturb[0], perturb[1], np.radians(perturb[2])]))
    res = match_scan(pts, local, initial)
    assert res.valid, res.reason
    dt, dr = pose_error(truth, res.pose)
    assert dt < 0.01 and dr < 0.3
    assert res.score > 0.8 and not res.degenerate


def test_sequential_and_loop_matches_share_one_noise_floor():
    """The same scan in the same map, matched sequentially and as a loop closure: both covariances carry the
    one floor (so the graph weighs a closure against the chain by geometry); each matcher takes it as given,
    and the config's value is what the SLAM hands them."""
    w = room()
    truth = np.array([2.0, 3.0, 0.4])
    pts = scan_points(raycast(w, truth, n=360))
    local = LocalMap.from_points(dense_map(w))
    guess = truth + [0.1, -0.05, 0.03]
    floor = np.square(MATCH_MIN_STD)
    sequential = match_scan(pts, local, guess)
    loop = global_match(pts, local, guess, 1.0, np.radians(10.0), 0.5)
    assert sequential.valid and loop is not None
    for cov in (sequential.covariance, loop.covariance):
        assert np.all(np.diag(cov) >= floor - 1e-12)
    assert np.sqrt(sequential.covariance[2, 2]) < 1.2 * MATCH_MIN_STD[2]  # a clean room: the floor sets the yaw
    wide = (0.05, 0.05, 0.02)
    loose = global_match(pts, local, guess, 1.0, np.radians(10.0), 0.5, min_std=wide)
    looser = match_scan(pts, local, guess, MatchParams(min_std=wide))
    for cov in (loose.covariance, looser.covariance):
        assert np.all(np.diag(cov) >= np.square(wide) - 1e-12)
    params = match_params(load_config(overrides=["slam.scan_matching.min_std_m=0.04",
                                                 "slam.scan_matching.min_std_rad=0.01"]).slam)
    assert params.min_std == (0.04, 0.04, 0.01)


def test_corridor_covariance_larger_along_than_across():
    truth = np.array([0.0, 0.2, 0.0])
    pts = scan_points(raycast(CORRIDOR, truth, n=360, max_range=8.0))
    local = LocalMap.from_points(dense_map(CORRIDOR))
    res = match_scan(pts, local, truth + [0.1, 0.05, 0.03])
    cov = res.covariance
    assert cov[0, 0] > 10 * cov[1, 1]  # x is along the corridor
    assert res.degenerate
    assert abs(res.pose[1] - truth[1]) < 0.01 and abs(res.pose[2]) < np.radians(
        0.3
    )  # across and yaw still exact
    # rotated corridor: the covariance rotates with it
    rot = np.array([0.0, 0.0, np.pi / 4])
    segs = [tuple(transform_points(np.array([[a, b], [c, d]]), rot).ravel()) for a, b, c, d in CORRIDOR]
    res2 = match_scan(pts, LocalMap.from_points(dense_map(segs)), se2_compose(rot, truth))
    w, v = np.linalg.eigh(res2.covariance[:2, :2])
    assert w[1] > 10 * w[0] and abs(abs(v[:, 1] @ [np.sqrt(0.5), np.sqrt(0.5)]) - 1) < 0.05


def test_corridor_match_keeps_the_prediction_along_it_at_the_maps_range_edge():
    """Walking into the unmapped part of a corridor: the scan reaches past the end of the local map, which
    pulls a plain matcher back towards the mapped part. Along the corridor the match must keep the
    predicted position (solution remapping); across it and in yaw the match still corrects."""
    truth = np.array([0.0, 0.2, 0.0])
    mapped = [(-30.0, -1.0, 2.0, -1.0), (-30.0, 1.0, 2.0, 1.0)]  # the local map ends 2 m ahead
    pts = scan_points(raycast(CORRIDOR, truth, n=1081, fov=np.radians(270), max_range=10.0, noise=0.01))
    predicted = truth + [0.15, 0.04, 0.02]  # odometry's guess, 0.15 m ahead along the corridor
    res = match_scan(pts, LocalMap.from_points(dense_map(mapped)), predicted)
    assert res.degenerate
    assert abs(res.pose[0] - predicted[0]) < 1e-9
    assert abs(res.pose[1] - truth[1]) < 0.01 and abs(res.pose[2]) < np.radians(0.3)


def corridor_with_doors() -> list[tuple[float, float, float, float]]:
    """A 2.1 m corridor, 3 m of wall then a 0.9 m door (jambs 0.15 m deep) on both sides, 47 m long."""
    segs = []
    for y, depth in ((-1.0, -0.15), (1.1, 0.15)):
        for k in range(12):
            x = -5.0 + 3.9 * k
            segs += [(x, y, x + 3.0, y), (x + 3.0, y, x + 3.0, y + depth), (x + 3.9, y + depth, x + 3.9, y)]
    return segs


def test_voxel_sample_keeps_one_point_of_each_cell_drawn_evenly():
    pts = np.array([[0.01, 0.01], [0.03, 0.04], [0.12, 0.0], [0.02, 0.02], [0.04, 0.03]])
    first_cell = [tuple(p) for p in pts[[0, 1, 3, 4]]]
    out = voxel_sample(pts, 0.05, seed=3)
    assert len(out) == 2 and [0.12, 0.0] in out.tolist()
    np.testing.assert_array_equal(voxel_sample(pts, 0.05, seed=3), out)  # same seed, same sample
    drawn = [next(tuple(p) for p in voxel_sample(pts, 0.05, seed=k) if tuple(p) != (0.12, 0.0))
             for k in range(2000)]
    shares = [drawn.count(p) / len(drawn) for p in first_cell]
    assert max(abs(f - 0.25) for f in shares) < 0.04, shares  # no point of the cell is preferred
    assert len(voxel_sample(np.zeros((0, 2)), 0.05)) == 0


@pytest.mark.parametrize("points, biased", [(matching_points, False), ("first point per cell", True)])
def test_fine_beams_do_not_turn_the_match_along_a_corridor(points, biased):
    """Walking a corridor with a 0.25 deg LiDAR (2 cm range noise), each scan matched from its true pose
    against a local map of the three keyframes 0.5-1.5 m behind (at their true poses): the mean yaw error
    must be ~0. Keeping the first point of each 5 cm cell (the beams' order picks which) turned the
    matches by +0.02 deg on average here, +0.03 deg on the simulator's corridors (0.8 deg of SLAM heading
    in 60 s)."""
    segs, laser = corridor_with_doors(), np.array([0.2, 0.0, 0.0])

    def pts(pose: np.ndarray, seed: int) -> np.ndarray:
        scan = raycast(segs, se2_compose(pose, laser), n=1081, fov=np.radians(270), max_range=10.0,
                       noise=0.02, seed=seed)
        if points == "first point per cell":
            return voxel_downsample(transform_points(scan_points(scan, max_range=20.0), laser), 0.05)
        return matching_points(scan, laser, 20.0, 0.05)

    yaw_errors = []
    for i in range(80):
        truth = np.array([5.0 + 0.37 * i, 0.05, 0.0])
        behind = np.array([truth - [0.5 * (3 - k), 0.0, 0.0] for k in range(3)])
        clouds = [KeyframeCloud.from_points(pts(p, 4 * i + k)) for k, p in enumerate(behind)]
        local_map = build_local_map(clouds, behind)
        yaw_errors.append(match_scan(pts(truth, 4 * i + 3), local_map, truth).pose[2])
    mean_deg = float(np.degrees(np.mean(yaw_errors)))
    assert (mean_deg > 0.01) if biased else (abs(mean_deg) < 0.006), mean_deg


def test_scan_factor_says_nothing_along_a_corridor_the_prediction_filled_in():
    """A corridor match keeps the odometry's x; its scan factor must then carry no x (it would repeat the
    raw odometry and hold its scale error against the calibrated one in the final batch); across the
    corridor and in yaw it keeps the match's covariance. A room match's factor is the match's."""
    params = MatchParams()
    truth = np.array([0.0, 0.2, 0.0])
    corridor = match_scan(scan_points(raycast(CORRIDOR, truth, n=1081, fov=np.radians(270), max_range=10.0,
                                              noise=0.01)), LocalMap.from_points(dense_map(CORRIDOR)),
                          truth + [0.05, 0.02, 0.01], params)
    assert corridor.degenerate
    cov = scan_factor_covariance(corridor, params)
    assert cov[0, 0] > 50.0 and abs(cov[0, 1]) < 1e-6 + abs(corridor.covariance[0, 1])
    np.testing.assert_allclose(cov[1:, 1:], corridor.covariance[1:, 1:])
    room_match = match_scan(scan_points(raycast(room(), np.array([3.0, 2.5, 0.1]))),
                            LocalMap.from_points(dense_map(room())), np.array([3.05, 2.45, 0.12]), params)
    assert not room_match.degenerate
    np.testing.assert_array_equal(scan_factor_covariance(room_match, params), room_match.covariance)


def test_keep_prediction_along_degenerate_directions_only():
    cov = np.diag([0.5**2, 0.02**2, 1e-4])  # free along x
    out = keep_prediction_along_degenerate(np.array([1.0, 2.0, 0.1]), np.array([3.0, 5.0, 0.4]), cov, 0.1)
    np.testing.assert_allclose(out, [3.0, 2.0, 0.1])
    c, s = np.cos(np.pi / 4), np.sin(np.pi / 4)
    r = np.array([[c, -s], [s, c]])
    cov45 = np.eye(3) * 1e-4
    cov45[:2, :2] = r @ np.diag([0.5**2, 0.02**2]) @ r.T  # free along the diagonal
    out = keep_prediction_along_degenerate(np.zeros(3), np.array([1.0, 1.0, 0.0]), cov45, 0.1)
    np.testing.assert_allclose(out, [1.0, 1.0, 0.0], atol=1e-12)
    out = keep_prediction_along_degenerate(np.zeros(3), np.array([1.0, -1.0, 0.0]), cov45, 0.1)
    np.testing.assert_allclose(out, [0.0, 0.0, 0.0], atol=1e-12)  # across: the match is kept
    well = np.diag([0.02**2, 0.02**2, 1e-4])
    np.testing.assert_allclose(keep_prediction_along_degenerate(np.zeros(3), np.ones(3), well, 0.1), np.zeros(3))


def test_few_points_is_invalid():
    pts = scan_points(raycast(room(), np.array([3.0, 3.0, 0.0]), n=20))
    res = match_scan(pts, LocalMap.from_points(dense_map(room())), np.array([3.0, 3.0, 0.0]))
    assert not res.valid and "few points" in res.reason


def test_identical_rooms_in_a_row_measure_across_the_row_and_the_yaw_alone():
    """Two identical rooms 10 m apart along x, the guess between them: the scan fits either, so the match
    is ambiguous along x -- but both fits share y and the yaw, which the closure keeps (x: the guess)."""
    rooms = room() + room(dx=10.0)
    truth = np.array([2.0, 3.0, 0.4])
    pts = scan_points(raycast(rooms, truth, n=360))
    both = LocalMap.from_points(dense_map(rooms))
    center = np.array([6.0, 3.0, 0.4])  # between the rooms: the guess cannot decide
    m = global_match(pts, both, center, 6.0, np.radians(20.0), 0.5)
    assert m is not None and m.second_best_score > 0.95 * m.stats["coarse_score"]
    ok, reason, stats = verify_loop(pts, both, m.pose, m)
    assert ok, reason
    along = stats["free_direction"]
    assert along is not None and abs(along[0]) > 0.99  # the rooms' offset
    measurement, cov = constrained_closure(m.pose, center, m.covariance, 0.08, along=along)
    assert abs(measurement[0] - center[0]) < 1e-9 and np.sqrt(cov[0, 0]) >= 9.9
    assert abs(measurement[1] - truth[1]) < 0.01 and abs(wrap_angle(measurement[2] - truth[2])) < np.radians(0.5)
    assert np.sqrt(cov[1, 1]) < 0.05
    one = LocalMap.from_points(dense_map(room()))
    m1 = global_match(pts, one, center, 6.0, np.radians(20.0), 0.5)
    ok1, reason1, stats1 = verify_loop(pts, one, m1.pose, m1)
    assert ok1, reason1
    assert stats1["free_direction"] is None and pose_error(truth, m1.pose)[0] < 0.01


def test_identical_rooms_off_one_line_are_rejected_as_ambiguous():
    """Three identical rooms in an L (10 m along x, 8 m along y): the fits disagree on x and on y, so
    nothing but the yaw is shared and the closure is rejected."""
    rooms = room() + room(dx=10.0) + room(dy=8.0)
    truth = np.array([2.0, 3.0, 0.4])
    pts = scan_points(raycast(rooms, truth, n=360))
    center = np.array([7.0, 7.0, 0.4])
    three = LocalMap.from_points(dense_map(rooms))
    m = global_match(pts, three, center, 6.0, np.radians(20.0), 0.5)
    assert m is not None and m.stats["off_line_score"] > 0.95 * m.stats["coarse_score"]
    ok, reason, stats = verify_loop(pts, three, m.pose, m)
    assert not ok and "ambiguous" in reason and stats["free_direction"] is None


def test_a_plain_corridor_match_measures_across_it():
    """In a straight corridor every pose along it fits: the closure measures the offset across it and
    the yaw, and leaves the axis to the graph."""
    truth = np.array([0.3, 0.2, 0.05])
    pts = scan_points(raycast(CORRIDOR, truth, n=360, max_range=10.0))
    sub = LocalMap.from_points(dense_map(CORRIDOR))
    center = np.array([1.5, 0.0, 0.0])
    m = global_match(pts, sub, center, 3.0, np.radians(20.0), 0.5)
    assert m is not None
    ok, reason, stats = verify_loop(pts, sub, m.pose, m)
    assert ok, reason
    measurement, cov = constrained_closure(m.pose, center, m.covariance, 0.08, along=stats["free_direction"])
    assert abs(measurement[1] - truth[1]) < 0.01 and abs(wrap_angle(measurement[2] - truth[2])) < np.radians(0.5)
    assert abs(measurement[0] - center[0]) < 1e-9 and np.sqrt(cov[0, 0]) >= 9.9


# ----------------------------------------------------------------------------- Intel


@pytest.fixture(scope="module")
def intel(intel_raw, config):
    from graphmap.io.source import open_source
    from graphmap.records import Odometry

    scans, odom = [], []
    for rec in open_source(intel_raw, config.topics).records():
        if isinstance(rec, Scan):
            scans.append(rec)
        elif isinstance(rec, Odometry):
            odom.append((rec.x, rec.y, rec.yaw))
    assert len(scans) == len(odom) == 910
    return [scan_points(s) for s in scans], np.array(odom)


@pytest.mark.parametrize("k", [50, 400, 800])
def test_intel_self_match_recovers_known_perturbation(intel, k):
    pts = intel[0][k]
    local = LocalMap.from_points(pts)
    for dx, dy, dyaw in [(0.3, 0.0, 0.0), (-0.2, 0.2, 10.0), (0.1, -0.25, -8.0)]:
        res = match_scan(pts, local, np.array([dx, dy, np.radians(dyaw)]))
        dt, dr = pose_error(np.zeros(3), res.pose)
        assert res.valid and dt < 0.01 and dr < 0.3, (k, dx, dy, dyaw, res.pose, res.reason)


def chained_local_map(pts, odom, k, n_prev=3):
    """Poses of k-n_prev..k by matching along the chain from odometry; the local map of them."""
    poses = [odom[k - n_prev]]
    for i in range(k - n_prev + 1, k + 1):
        local = LocalMap.from_points(
            np.concatenate([transform_points(pts[j], p) for j, p in zip(range(k - n_prev, i), poses)])
        )
        poses.append(
            match_scan(pts[i], local, se2_compose(poses[-1], se2_between(odom[i - 1], odom[i]))).pose
        )
    world = np.concatenate([transform_points(pts[j], p) for j, p in zip(range(k - n_prev, k + 1), poses)])
    return LocalMap.from_points(world), np.array(poses)


@pytest.mark.parametrize("k", [100, 300, 600])
def test_intel_sequential_match_improves_residual_over_odometry(intel, k):
    pts, odom = intel
    local, poses = chained_local_map(pts, odom, k)
    guess = se2_compose(poses[-1], se2_between(odom[k], odom[k + 1]))
    res = match_scan(pts[k + 1], local, guess)
    assert res.valid, res.reason

    def residual(pose):  # median point-to-map distance and fraction of points within 5 cm
        d, _ = local.all_tree.query(transform_points(pts[k + 1], pose), distance_upper_bound=1.0)
        return float(np.median(np.minimum(d, 1.0))), float(np.mean(d < 0.05))

    (med_m, inl_m), (med_o, inl_o) = residual(res.pose), residual(guess)
    assert med_m < 0.5 * med_o and inl_m > inl_o + 0.1, (med_m, med_o, inl_m, inl_o)
    assert res.inlier_fraction > 0.6 and res.rmse < 0.03
    assert np.all(np.linalg.eigvalsh(res.covariance) > 0)


@pytest.mark.parametrize("k", [200, 700])
def test_intel_global_match_finds_large_offset_despite_wrong_guess(intel, k):
    pts = intel[0][k]
    sub = build_submap([pts], np.zeros((1, 3)))
    wrong = np.array([2.5, -2.0, np.radians(35.0)])
    m = global_match(pts, sub, wrong, 4.0, np.radians(45.0), 0.5)
    assert m is not None
    dt, dr = pose_error(np.zeros(3), m.pose)
    assert dt < 0.02 and dr < 0.5
    ok, reason, _ = verify_loop(pts, sub, m.pose, m)
    assert ok, reason


def test_intel_loop_verification_rejects_wrong_candidate_accepts_right(intel):
    pts, odom = intel
    local, poses = chained_local_map(pts, odom, 300)
    right = match_scan(pts[301], local, se2_compose(poses[-1], se2_between(odom[300], odom[301])))
    ok, reason, stats = verify_loop(pts[301], local, right.pose, None)
    assert ok, (reason, stats)
    # a scan from another part of the building, placed at the candidate's best pose
    for other in (30, 600):
        m = global_match(pts[other], local, right.pose, 3.0, np.radians(30.0), 0.3)
        pose = right.pose if m is None else m.pose
        ok, reason, _ = verify_loop(pts[other], local, pose, m)
        assert not ok, (other, reason)


def test_local_covariance_rotates_into_body_frame():
    from graphmap.factors.scan_matching import relative_measurement

    cov_map = np.diag([0.04, 0.0001, 0.0001])  # uncertain along map x
    delta, cov_local = relative_measurement(np.zeros(3), np.array([1.0, 2.0, np.pi / 2]), cov_map)
    np.testing.assert_allclose(delta, [1.0, 2.0, np.pi / 2])
    assert cov_local[1, 1] == pytest.approx(0.04) and cov_local[0, 0] == pytest.approx(
        0.0001
    )  # body y = map x


# ----------------------------------------------------------------------------- fast paths


def test_padded_pyramid_gathers_equal_clipped_gathers():
    """A margin-padded pyramid (clip-free gathers, points far outside clamped) scores every candidate in reach
    exactly as the clipped lookup on the plain pyramid, also for points far outside the grid."""
    from graphmap.factors.scan_matching import _search_reach, search_margin

    g = LikelihoodGrid.from_points(dense_map(room()), 0.05, 0.05)
    rng = np.random.default_rng(3)
    pts = np.concatenate([scan_points(raycast(room(), np.array([3.0, 2.5, 0.3]), n=180)),
                          rng.uniform(-15, 25, (40, 2))])  # far outside the map on every side
    for depth, window in ((2, 0.3), (3, 0.5)):
        w = int(np.ceil(window / 0.05 - 1e-9))
        plain = _make_search(pts, g.pyramid(depth), np.array([3.1, 2.4, 0.35]), window, np.radians(8.0),
                             np.radians(1.0), (0.3, 0.35))
        fast = _make_search(pts, g.pyramid(depth, search_margin(w, depth)), np.array([3.1, 2.4, 0.35]),
                            window, np.radians(8.0), np.radians(1.0), (0.3, 0.35))
        assert plain.flat_base is None and fast.flat_base is not None
        reach = _search_reach(w, depth)
        r = rng.integers(0, len(plain.angles), 3000).astype(np.int32)
        ox, oy = (rng.integers(-reach, reach + 1, 3000).astype(np.int32) for _ in range(2))
        for level in range(depth + 1):
            np.testing.assert_array_equal(fast.evaluate(level, r, ox, oy), plain.evaluate(level, r, ox, oy))
        (s_fast, node_fast, _), (s_plain, node_plain, _) = (branch_and_bound(x, 0.0) for x in (fast, plain))
        assert s_fast == s_plain
        np.testing.assert_array_equal(node_fast, node_plain)


def test_local_map_from_keyframe_clouds():
    """build_local_map(KeyframeCloud...) = the merged points of LocalMap.from_points (same voxel filter and
    likelihood grid), with per-keyframe normals, and the sequential matcher recovers a perturbation on it."""
    from graphmap.factors.scan_matching import KeyframeCloud, build_local_map

    poses = np.array([[2.0, 3.0, 0.2], [2.6, 3.1, 0.5], [3.3, 2.8, 0.9]])
    scans = [scan_points(raycast(room(), p, n=360, noise=0.003, seed=i)) for i, p in enumerate(poses)]
    clouds = [KeyframeCloud.from_points(s, 0.05, voxel=0.0) for s in scans]
    fast = build_local_map(clouds, poses, 0.05)
    ref = build_submap(scans, poses, 0.05)
    np.testing.assert_allclose(fast.all_points, ref.all_points, atol=1e-12)
    np.testing.assert_allclose(fast.grid.values, ref.grid.values, atol=1e-6)
    assert np.allclose(np.hypot(*fast.normals.T), 1.0) and len(fast.points) > 0.9 * len(ref.points)
    # normals of the line-like points agree with the merged estimate (up to sign)
    d, j = ref.tree.query(fast.points, k=1, distance_upper_bound=1e-9)
    both = np.isfinite(d)
    assert np.median(np.abs((fast.normals[both] * ref.normals[j[both]]).sum(1))) > 0.99
    truth = np.array([2.8, 3.0, 0.6])
    initial = se2_compose(truth, np.array([0.2, -0.15, np.radians(7.0)]))
    res = match_scan(scan_points(raycast(room(), truth, n=360, noise=0.005, seed=9)), fast, initial)
    assert res.valid and pose_error(truth, res.pose)[0] < 0.01 and pose_error(truth, res.pose)[1] < 0.3
    # the default cloud filter (resolution / 2 in the keyframe's frame) and the submap path
    assert len(KeyframeCloud.from_points(scans[0], 0.05).points) <= len(scans[0])
    sub = build_submap(clouds, poses, 0.05)
    np.testing.assert_array_equal(sub.all_points, fast.all_points)


def test_constrained_closure_frees_the_ambiguity_line_once():
    """A closure ambiguous along a line: a well-constrained match takes the graph's relative pose along the
    line only; a corridor match whose flat axis is that line (the line's direction 5 deg off it, as two
    peaks on the search grid give it) frees the axis alone, across it the match is kept; a line across the
    corridor's axis leaves nothing but the yaw."""
    z, prior = np.array([1.25, 0.1, 0.02]), np.array([1.0, 0.3, 0.05])
    room = np.diag([0.03**2, 0.02**2, 1e-4])
    diag = np.array([1.0, 1.0]) / np.sqrt(2.0)
    m, cov = constrained_closure(z, prior, room, 0.08, along=diag)
    np.testing.assert_allclose(m[:2], z[:2] + diag * (diag @ (prior[:2] - z[:2])))  # moved along the line only
    assert np.sqrt(diag @ cov[:2, :2] @ diag) >= 9.9
    across = np.array([-diag[1], diag[0]])
    assert np.sqrt(across @ cov[:2, :2] @ across) < 0.05
    corridor = np.diag([0.3**2, 0.02**2, 1e-4])
    off = np.array([np.cos(np.radians(5.0)), np.sin(np.radians(5.0))])
    m2, cov2 = constrained_closure(z, prior, corridor, 0.08, along=off)
    np.testing.assert_allclose(m2, [1.0, 0.1, 0.02])
    assert np.sqrt(cov2[1, 1]) < 0.05
    m3, cov3 = constrained_closure(z, prior, corridor, 0.08, along=np.array([0.0, 1.0]))
    np.testing.assert_allclose(m3, [1.0, 0.3, 0.02])
    assert np.sqrt(cov3[0, 0]) >= 9.9 and np.sqrt(cov3[1, 1]) >= 9.9


def test_constrained_closure_keeps_the_graph_along_a_corridor_only():
    """A closure whose match leaves its x free (a corridor) takes the graph's relative x and no information
    along it; y, yaw and their covariance are untouched. A well-constrained closure is unchanged."""
    corridor = np.diag([0.3**2, 0.02**2, 1e-4])
    corridor[1, 2] = corridor[2, 1] = 1e-5
    m, cov = constrained_closure(np.array([1.25, 0.1, 0.02]), np.array([1.0, 0.3, 0.05]), corridor, 0.08)
    np.testing.assert_allclose(m, [1.0, 0.1, 0.02])
    assert np.sqrt(cov[0, 0]) >= 10.0 and cov[0, 1] == 0.0 and cov[0, 2] == 0.0
    np.testing.assert_allclose(cov[1:, 1:], corridor[1:, 1:])
    room = np.diag([0.03**2, 0.02**2, 1e-4])
    m2, cov2 = constrained_closure(np.array([1.25, 0.1, 0.02]), np.array([1.0, 0.3, 0.05]), room, 0.08)
    np.testing.assert_allclose(m2, [1.25, 0.1, 0.02])
    np.testing.assert_allclose(cov2, room)
