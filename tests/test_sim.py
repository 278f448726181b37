"""The simulator: sensor models against independent references, determinism, rates, artefacts, bag output."""

from __future__ import annotations

import math
from collections import Counter

import numpy as np
import pytest

from graphmap.errors import GraphmapError
from graphmap.sim import Simulation, default_world, simulate, twin_rooms_world
from graphmap.sim.office import corridor_loop_world, office_world
from graphmap.sim.camera import render
from graphmap.sim.views import render_view
from graphmap.sim.raycast import cast
from graphmap.sim.sensors import sensor_pose
from graphmap.sim.trajectory import build_trajectory
from graphmap.sim.world import footprint_samples, object_clearance, point_segment_distance, segments_cross

NS = 1_000_000_000


@pytest.fixture(scope="module")
def sim(config) -> Simulation:
    return Simulation(default_world(0), config, 20.0, seed=0)


@pytest.fixture(scope="module")
def frames(sim):
    return [sim.camera_frame(i) for i in range(len(sim.camera_stamps))]


@pytest.fixture(scope="module")
def run(tmp_path_factory, config):
    return simulate(tmp_path_factory.mktemp("sim") / "out", seed=3, duration_s=6.0, config=config)


# ------------------------------------------------------------------ references


def _ray_segment(ox, oy, dx, dy, ax, ay, bx, by) -> float:
    ex, ey = bx - ax, by - ay
    den = dx * ey - dy * ex
    if abs(den) < 1e-12:
        return math.inf
    t = ((ax - ox) * ey - (ay - oy) * ex) / den
    u = ((ax - ox) * dy - (ay - oy) * dx) / den
    return t if t >= 0 and 0 <= u <= 1 else math.inf


def _ray_circle(ox, oy, dx, dy, cx, cy, r) -> float:
    fx, fy = ox - cx, oy - cy
    b = dx * fx + dy * fy
    disc = b * b - (fx * fx + fy * fy - r * r)
    if disc < 0:
        return math.inf
    for t in (-b - math.sqrt(disc), -b + math.sqrt(disc)):
        if t >= 0:
            return t
    return math.inf


def _to_frame(yaw: float, v: np.ndarray) -> np.ndarray:
    """A map-frame vector in a frame rotated by yaw."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1]])


def reference_range(world, t_s, ox, oy, angle, max_range) -> float:
    """One beam against every wall and object outline, scalar code."""
    dx, dy = math.cos(angle), math.sin(angle)
    best = math.inf
    for (ax, ay), (bx, by) in world.walls:
        best = min(best, _ray_segment(ox, oy, dx, dy, ax, ay, bx, by))
    for obj in world.objects:
        if obj.shape == "box":
            for (ax, ay), (bx, by) in obj.footprint_segments(t_s):
                best = min(best, _ray_segment(ox, oy, dx, dy, ax, ay, bx, by))
        else:
            cx, cy = obj.position(t_s)
            best = min(best, _ray_circle(ox, oy, dx, dy, cx, cy, obj.radius))
    return best if best <= max_range else math.inf


# ---------------------------------------------------------------------- tests


def test_laser_ranges_match_reference_raycast(sim, config):
    laser = next(e for e in config.extrinsics if e.child == config.frames.laser)
    dropouts, beams = 0, 0
    for i in (0, 37, 81, 150, 199):
        scan = sim.scan(i)
        assert scan.frame_id == config.frames.laser and scan.topic == config.topics.scan
        x, y, yaw = sim.true_pose(scan.stamp_ns)
        ox = x + math.cos(yaw) * laser.xyz[0] - math.sin(yaw) * laser.xyz[1]
        oy = y + math.sin(yaw) * laser.xyz[0] + math.cos(yaw) * laser.xyz[1]
        t_s = (scan.stamp_ns - sim.params.t0_ns) / NS
        ref = np.array([reference_range(sim.world, t_s, ox, oy, yaw + a, scan.range_max)
                        for a in scan.angles])
        got = scan.ranges.astype(float)
        drop = np.isnan(got)
        dropouts += int(drop.sum())
        beams += len(got)
        ok = ~drop & np.isfinite(ref)
        assert np.all(np.abs(got[ok] - ref[ok]) < 5 * sim.params.lidar.sigma_m + 1e-3)
        assert np.all(np.isinf(got[~drop & ~np.isfinite(ref)]))
    assert 0.005 < dropouts / beams < 0.06


def test_vectorised_cast_matches_scalar_reference():
    rng = np.random.default_rng(5)
    segs = rng.uniform(-5, 5, (30, 2, 2))
    circles = np.column_stack([rng.uniform(-5, 5, (10, 2)), rng.uniform(0.1, 0.8, 10)])
    angles = rng.uniform(-np.pi, np.pi, 200)
    dist, idx = cast(np.zeros(2), np.column_stack([np.cos(angles), np.sin(angles)]), segs, circles, 6.0)
    for a, d in zip(angles, dist):
        ref = min([_ray_segment(0, 0, math.cos(a), math.sin(a), *s.ravel()) for s in segs]
                  + [_ray_circle(0, 0, math.cos(a), math.sin(a), *c) for c in circles])
        assert (d == ref == math.inf) or (ref <= 6.0 and abs(d - ref) < 1e-9) or (ref > 6.0 and d == math.inf)
    assert np.all((idx == -1) == np.isinf(dist))


def test_world_is_deterministic_and_seeded():
    a, b, c = default_world(0), default_world(0), default_world(1)
    assert a.objects == b.objects and np.array_equal(a.walls, b.walls)
    assert a.objects != c.objects
    classes = Counter(o.class_id for o in a.objects)
    assert {"chair", "dining table", "potted plant", "tv", "person"} <= set(classes)
    assert sum(not o.static for o in a.objects) == 1
    span = a.walls.reshape(-1, 2).max(axis=0) - a.walls.reshape(-1, 2).min(axis=0)
    assert np.allclose(span, (20.0, 12.0))


@pytest.mark.parametrize("make_world,seed", [(default_world, 0), (twin_rooms_world, 0), (office_world, 0),
                                             (office_world, 1), (office_world, 2), (corridor_loop_world, 0),
                                             (corridor_loop_world, 1)])
def test_trajectory_is_collision_free_and_within_limits(make_world, seed):
    world = make_world(seed)
    traj = build_trajectory(world.route, 120.0)
    xy = traj.poses[:, :2]
    assert point_segment_distance(xy[::5], world.walls).min() >= 0.5
    for obj in world.objects:
        if obj.static:  # footprint edge to the path
            assert object_clearance(obj, xy[::20]).min() >= 0.5
        else:
            t = traj.t_s[::20]
            centres = np.array([obj.position(s) for s in t])
            assert np.min(np.linalg.norm(xy[::20] - centres, axis=1) - obj.radius) >= 0.5
    # no step crosses a wall (ray cast each step against the walls)
    step = np.diff(xy, axis=0)
    length = np.linalg.norm(step, axis=1)
    moving = length > 1e-9
    dist, _ = cast(xy[:-1][moving], step[moving] / length[moving, None], world.walls)
    assert np.all(dist > length[moving])
    v, w = traj.speeds()
    assert v.max() <= 0.8 and np.abs(w).max() < 0.8
    assert np.allclose(traj.poses[0], 0.0)


@pytest.mark.parametrize("make_world", [office_world, corridor_loop_world])
def test_procedural_worlds_differ_per_seed_and_hold_their_contract(make_world):
    worlds = [make_world(seed) for seed in range(6)]
    again = make_world(3)
    assert again.objects == worlds[3].objects and np.array_equal(again.walls, worlds[3].walls)
    spans = {tuple(np.round(np.ptp(w.walls.reshape(-1, 2), axis=0), 2)) for w in worlds}
    assert len(spans) == len(worlds)  # a different floor per seed
    classes: set[str] = set()
    for w in worlds:
        lap = float(np.sum(np.linalg.norm(np.diff(w.route, axis=0), axis=1)))
        assert 55.0 <= lap <= 120.0 and np.allclose(w.route[0], w.route[-1])
        assert sum(not o.static for o in w.objects) == 1 and len(w.objects) >= 8
        lo, hi = w.walls.reshape(-1, 2).min(axis=0), w.walls.reshape(-1, 2).max(axis=0)
        static = [o for o in w.objects if o.static]
        for i, o in enumerate(static):
            assert np.all(np.array([o.x, o.y]) > lo) and np.all(np.array([o.x, o.y]) < hi)
            if o.shape == "box":  # no piece straddles a wall (a couch half inside one was generated before)
                assert not segments_cross(o.footprint_segments(), w.walls).any(), (w.seed, o)
            else:
                assert point_segment_distance(np.array([[o.x, o.y]]), w.walls).min() >= o.radius, (w.seed, o)
        assert _overlapping(static) == [], w.seed
        classes |= {o.class_id for o in static}
    assert {"chair", "potted plant", "tv", "couch", "dining table"} <= classes


def _overlapping(static: list) -> list[tuple[int, int]]:
    """Ids of static pieces whose footprints overlap: an outline point of one inside or on the other."""
    return [(a.id, b.id) for i, a in enumerate(static) for b in static[i + 1:]
            if min(object_clearance(b, footprint_samples(a)).min(), object_clearance(a, footprint_samples(b)).min())
            <= 0.0]


def test_no_piece_of_furniture_stands_inside_another():
    """Office seed 9 drew a 0.48 m plant 0.18 m from the centre of a 1.97 x 1.43 m bed: its outline was
    farther than the furniture gap from the bed's edges, so the clearance (unsigned for boxes then) let it
    stand inside the bed (seed 3 placed a bed around a plant: the check ran one way only). Clearance is
    negative inside a box now and is checked both ways; the plant is placed elsewhere."""
    static = [o for o in office_world(9).objects if o.static]
    assert _overlapping(static) == []
    bed = next(o for o in static if o.shape == "box" and o.length > 1.0)
    assert object_clearance(bed, np.array([[bed.x, bed.y]]))[0] == pytest.approx(-min(bed.length, bed.width) / 2)


def test_trajectory_loops_then_backtracks():
    world = default_world(0)
    traj = build_trajectory(world.route, 120.0)
    near_start = np.linalg.norm(traj.poses[:, :2], axis=1) < 0.1
    t_back = traj.t_s[near_start & (traj.t_s > 20)]
    assert len(t_back) and t_back[0] < 80  # one full loop back at the start
    later = traj.poses[traj.t_s > t_back[0] + 10]
    assert np.ptp(later[:, 0]) > 3 or np.ptp(later[:, 1]) > 3  # and it keeps moving (back-tracking)
    assert traj.path_length() > 60


def test_odometry_drift_is_one_to_three_percent_of_distance(config):
    for seed in range(4):
        s = Simulation(default_world(seed), config, 60.0, seed=seed)
        true_len = np.linalg.norm(np.diff(s.true_odom_poses[:, :2], axis=0), axis=1).sum()
        odom_len = np.linalg.norm(np.diff(s.odom_poses[:, :2], axis=0), axis=1).sum()
        assert 0.01 <= abs(odom_len / true_len - 1) <= 0.03
        # windowed drift: translation error of 10 s odometry increments over their length
        step = int(10 * s.params.odometry.rate_hz)
        errs = []
        for a in range(0, len(s.odom_stamps) - step, step):
            true_d = s.true_odom_poses[a + step, :2] - s.true_odom_poses[a, :2]
            odom_d = s.odom_poses[a + step, :2] - s.odom_poses[a, :2]
            # both in their window-start frames
            e = _to_frame(s.odom_poses[a, 2], odom_d) - _to_frame(s.true_odom_poses[a, 2], true_d)
            if np.linalg.norm(true_d) > 3:
                errs.append(np.linalg.norm(e) / np.linalg.norm(true_d))
        assert 0.005 < np.median(errs) < 0.04
        odom, tf = s.odometry(10)
        assert odom.covariance is not None and np.all(np.diag(odom.covariance) > 0)
        tf0 = tf.transforms[0]
        assert tf0.parent == config.frames.odom and tf0.child == config.frames.base_link
        assert np.allclose(s.odom_poses[0], s.true_odom_poses[0])


def test_stream_rates_phases_and_jitter(sim):
    for stamps, rate in ((sim.camera_stamps, 15.0), (sim.scan_stamps, 10.0), (sim.odom_stamps, 50.0)):
        period = np.diff(stamps) / NS
        assert np.median(period) == pytest.approx(1 / rate, abs=1e-3)
        assert np.all(np.abs(period - 1 / rate) <= 0.0041)
        assert np.any(np.abs(period - 1 / rate) > 1e-4)  # jittered
    firsts = {int(sim.camera_stamps[0]), int(sim.scan_stamps[0]), int(sim.odom_stamps[0])}
    assert len(firsts) == 3


def test_camera_frame_is_aligned_and_follows_config(sim, frames, config):
    f = frames[10]
    assert f.info.stamp_ns == f.image.stamp_ns == f.depth.stamp_ns == f.detections.stamp_ns
    assert {f.info.frame_id, f.image.frame_id, f.depth.frame_id} == {config.frames.camera_optical}
    assert f.image.rgb.shape == (240, 320, 3) and f.image.rgb.dtype == np.uint8
    assert f.depth.depth_m.shape == (240, 320) and f.depth.depth_m.dtype == np.float32
    hfov = 2 * math.degrees(math.atan(f.info.width / 2 / f.info.k[0, 0]))
    assert hfov == pytest.approx(69.0, abs=0.5)
    d = f.depth.depth_m
    assert np.array_equal(np.round(d * 1000) / 1000, d)  # mm-rounded
    assert d.max() <= 10.0 and ((d == 0) | (d >= 0.3)).all()


def test_detections_include_every_artefact(frames):
    kinds = Counter(t.kind for f in frames for t in f.truth.detections)
    missed = sum(len(f.truth.missed) for f in frames)
    assert kinds["true"] > 100
    assert kinds["false_positive"] > 0 and kinds["duplicate"] > 0 and kinds["confused"] > 0
    assert missed > 0
    for f in frames:
        assert len(f.truth.detections) == len(f.detections.detections)


def test_true_boxes_contain_the_projected_centre(sim, frames):
    checked = 0
    for f in frames:
        for det, truth in zip(f.detections.detections, f.truth.detections):
            if truth.kind not in ("true", "confused"):
                continue
            frac, z, u, v = f.truth.visible[truth.object_id]
            if not (0 <= u <= f.info.width - 1 and 0 <= v <= f.info.height - 1):
                continue  # outside the range boxes are clipped to
            assert abs(u - det.cx) <= det.w / 2 + 1 and abs(v - det.cy) <= det.h / 2 + 1
            assert det.class_id == sim.world.objects[truth.object_id].class_id or truth.kind == "confused"
            checked += 1
    assert checked > 100


def test_depth_at_object_centre_matches_true_distance(sim, frames):
    bias, k = sim.params.camera.depth_scale_bias, sim.params.camera.depth_sigma_per_m2
    ratios = []
    for f in frames[::3]:
        cam_pose = sensor_pose(sim.true_pose(f.info.stamp_ns), sim.mounting.camera_in_base)
        for truth in f.truth.detections:
            obj = sim.world.objects[truth.object_id] if truth.object_id >= 0 else None
            if truth.kind != "true" or obj.shape != "circle" or f.truth.visible[obj.id][0] < 0.99:
                continue
            _, _, u, v = f.truth.visible[obj.id]
            ui, vi = int(round(u)), int(round(v))
            if not (2 <= ui < f.info.width - 2 and 2 <= vi < f.info.height - 2):
                continue
            # independent expectation: the ray through column u hits the cylinder's front
            ray_angle = cam_pose[2] - math.atan((ui - f.info.k[0, 2]) / f.info.k[0, 0])
            cx, cy = obj.position((f.info.stamp_ns - sim.params.t0_ns) / NS)
            t_hit = _ray_circle(cam_pose[0], cam_pose[1], math.cos(ray_angle), math.sin(ray_angle),
                                cx, cy, obj.radius)
            z_true = t_hit * math.cos(ray_angle - cam_pose[2])
            patch = f.depth.depth_m[vi - 2:vi + 3, ui - 2:ui + 3]
            z_meas = np.median(patch[patch > 0])
            assert abs(z_meas - z_true * (1 + bias)) < 3 * k * z_true**2 + 0.02
            ratios.append(z_meas / z_true - 1)
    assert len(ratios) > 10
    assert np.median(ratios) == pytest.approx(bias, abs=0.01)  # the systematic bias reads long


def test_render_labels_match_detection_visibility(sim):
    stamp = int(sim.camera_stamps[50])
    r = render_view(sim.world, sim.map_to_optical(stamp), (stamp - sim.params.t0_ns) / NS, sim.params.camera)
    for j, n in r.visible_px.items():
        assert n == int((r.labels == j).sum()) and n <= r.full_px[j]


def test_simulate_writes_outputs_and_bag_reads_back(run, config):
    from graphmap.io.source import open_source

    assert run.bag_path.suffix == ".mcap" and run.bag_path.stat().st_size == run.bag_bytes
    assert run.ground_truth_tum.is_file() and run.ground_truth_json.is_file()
    assert sorted(p.name for p in run.out_dir.iterdir()) == [
        "detections_truth.json", "ground_truth.json", "ground_truth.tum", "sample.mcap"]
    assert not list(run.out_dir.parent.glob(".*tmp*"))
    src = open_source(run.bag_path, config.topics)
    summary = {s.topic: s.count for s in src.summary()}
    assert summary == run.message_counts
    counts = Counter(r.topic for r in src.records())
    assert counts[config.topics.scan] == run.message_counts[config.topics.scan]
    assert counts[config.topics.tf_static] == 3  # one TFMessage with three transforms
    assert run.message_counts[config.topics.color_image] == pytest.approx(6.0 * 15, abs=1)
    import json

    gt = json.loads(run.ground_truth_json.read_text())
    assert gt["seed"] == 3 and len(gt["objects"]) == len(default_world(3).objects)
    walker = [o for o in gt["objects"] if not o["static"]]
    assert len(walker) == 1 and walker[0]["path"] and walker[0]["t_end_ns"] > walker[0]["t_start_ns"]
    # observability: in view (visible enough, inside the depth gate) in >= 10 frames
    for o in gt["objects"]:
        assert o["observable"] == (o["frames_in_view"] >= 10)
    assert any(o["observable"] for o in gt["objects"]) and not all(o["observable"] for o in gt["objects"])


def test_bag_depth_round_trips(run, config):
    from graphmap.io.source import open_source
    from graphmap.records import Depth

    sim = Simulation(default_world(3), config, 6.0, seed=3)
    first = sim.camera_frame(0).depth
    src = open_source(run.bag_path, config.topics)
    depth = next(r for r in src.records() if isinstance(r, Depth))
    assert depth.stamp_ns == first.stamp_ns
    assert np.allclose(depth.depth_m, first.depth_m, atol=1e-6)


def test_simulate_is_deterministic(run, tmp_path, config):
    again = simulate(tmp_path / "again", seed=3, duration_s=6.0, config=config)
    for name in ("ground_truth.tum", "ground_truth.json", "detections_truth.json"):
        assert (run.out_dir / name).read_bytes() == (again.out_dir / name).read_bytes()
    assert run.bag_path.read_bytes() == again.bag_path.read_bytes()
    assert again.message_counts == run.message_counts


def test_same_seed_same_records(config):
    a = Simulation(default_world(1), config, 2.0, seed=1)
    b = Simulation(default_world(1), config, 2.0, seed=1)
    for ma, mb in zip(a.messages(), b.messages(), strict=True):
        assert type(ma) is type(mb) and ma.stamp_ns == mb.stamp_ns and ma.topic == mb.topic
        for name in ("ranges", "rgb", "depth_m"):
            if hasattr(ma, name):
                assert np.array_equal(getattr(ma, name), getattr(mb, name), equal_nan=name == "ranges")
        if hasattr(ma, "detections"):
            assert ma.detections == mb.detections


def test_out_dir_must_be_empty(tmp_path, config):
    out = tmp_path / "busy"
    out.mkdir()
    (out / "keep.txt").write_text("x")
    with pytest.raises(GraphmapError, match="not empty"):
        simulate(out, duration_s=1.0, config=config)
    empty = tmp_path / "empty"
    empty.mkdir()
    res = simulate(empty, duration_s=1.0, config=config)
    assert res.bag_path.is_file()
    with pytest.raises(GraphmapError, match="unknown simulated world"):
        simulate(tmp_path / "x", duration_s=1.0, config=config, world="moon")


@pytest.mark.parametrize("boxes", ["amodal", "modal"])
def test_modal_boxes_cover_only_the_visible_pixels(boxes: str):
    """A table with a chair in front of its right half: the amodal box is the whole projected table, the
    modal one (a COCO-trained detector's) the bounding box of its visible pixels -- narrower."""
    from graphmap.sim.detector import DetectorModel, detect
    from graphmap.sim.world import World
    from test_semantic_centre import BASE_Z, CAM, WALLS, prism, t_base_optical

    table = prism("dining table", 3.0, 0.0, np.pi / 2, "box", 1.5, 0.85, 0.75, oid=0)
    chair = prism("chair", 2.0, -0.4, 0.0, "circle", 0.5, 0.5, 0.9, oid=1)
    world = World("t", WALLS, (table, chair), np.zeros((2, 2)))
    t_bo = t_base_optical()
    base = np.eye(4)
    base[2, 3] = BASE_Z
    r = render(world, np.array([t_bo[0, 3], t_bo[1, 3], 0.0]), BASE_Z + t_bo[2, 3], 0.0, CAM)
    exact = DetectorModel(p_detect_max=1.0, p_detect_min=1.0, box_sigma_rel=0.0, confusion_rate=0.0,
                          duplicate_rate=0.0, false_positives_per_frame=0.0, boxes=boxes)
    dets, _ = detect(world, r, base @ t_bo, 0.0, CAM, exact, np.random.default_rng(0))
    box = next(d for d in dets if d.class_id == "dining table")
    rows, cols = np.nonzero(r.labels == 0)
    visible_w = cols.max() + 1.0 - cols.min()
    if boxes == "modal":
        assert box.w == pytest.approx(visible_w)
        assert box.cx == pytest.approx((cols.min() + cols.max() + 1.0) / 2)
    else:
        assert box.w > visible_w + 20  # the hidden part of the table is in the box


def test_detector_model_rejects_an_unknown_box_kind():
    from graphmap.sim.detector import DetectorModel

    with pytest.raises(ValueError, match="boxes"):
        DetectorModel(boxes="Modal")
