"""The composed mapper in graphmap mode: footprint centres end in the map, refinement keeps working through
re-anchoring, modes switch the parts, removed objects are reported."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.records import Detections
from graphmap.semantic.mapper import SemanticMapper
from graphmap.semantic.objects import objects_to_json, removed_to_json

from test_semantic_centre import WALLS, camera_frame, prism, t_base_optical

NS = 1_000_000_000
CHAIR = prism("chair", 3.0, 0.5, 0.0, "circle", 0.5, 0.5, 0.9)


def run_frames(mapper: SemanticMapper, poses: list[np.ndarray], t0: float = 0.0, keyframe: int = 0,
               keyframe_pose: np.ndarray | None = None, objects: list | None = None,
               believed: list[np.ndarray] | None = None, modal: bool = False) -> None:
    """Frames at 15 Hz rendered from the true `poses`; the mapper is told `believed` poses (default true)."""
    kf_pose = np.zeros(3) if keyframe_pose is None else keyframe_pose
    for i, pose in enumerate(poses):
        stamp = round((t0 + i / 15) * NS)
        shown = objects if objects is not None else [CHAIR]
        dets, depth, info = camera_frame(shown, pose, stamp, modal=modal)
        told = pose if believed is None else believed[i]
        mapper.add_frame(dets, depth, info, t_base_optical(), told, keyframe, kf_pose)


def test_graphmap_mode_maps_the_footprint_centre():
    mapper = SemanticMapper(load_config().semantic)
    run_frames(mapper, [np.array([0.0, 0.0, 0.1])] * 12)
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - 3.0, obj.y - 0.5) < 0.05
    assert obj.confirmed_ns == round(9 / 15 * NS)  # the 10th sighting
    paper = SemanticMapper(load_config(overrides=["semantic.mode=paper"]).semantic)
    run_frames(paper, [np.array([0.0, 0.0, 0.1])] * 12)
    (p,) = paper.objects()
    assert np.hypot(p.x - 3.0, p.y - 0.5) > 0.2  # the visible surface, a radius short
    assert p.anchor is None  # paper: frozen anchoring


def test_refined_pose_survives_reanchoring():
    cfg = load_config().semantic
    assert cfg.refine_positions and cfg.anchoring == "anchored"
    mapper = SemanticMapper(cfg)
    kf = np.array([0.5, -0.2, 0.05])
    true = np.array([0.0, 0.0, 0.1])
    # promoted from 10 frames whose believed pose is 0.3 m off, then 40 frames with the right pose
    run_frames(mapper, [true] * 10, keyframe=3, keyframe_pose=kf, believed=[true + [0.0, 0.3, 0.0]] * 10)
    promoted = mapper.objects()[0]
    assert promoted.y > 0.7
    run_frames(mapper, [true] * 40, t0=10 / 15, keyframe=3, keyframe_pose=kf)
    refined = mapper.objects()[0]
    assert abs(refined.y - 0.5) < abs(promoted.y - 0.5) - 0.15  # the running mean moved it
    poses = np.zeros((5, 3))
    poses[3] = kf
    mapper.reanchor(poses)  # the graph did not move: the refined pose must stay
    again = mapper.objects()[0]
    assert (again.x, again.y) == pytest.approx((refined.x, refined.y), abs=1e-9)
    assert again.anchor is not None and again.anchor.keyframe == 3
    moved = poses.copy()
    moved[3] = kf + [1.0, 0.0, 0.0]
    mapper.reanchor(moved)  # a loop closure moved the keyframe by 1 m: the object rides along
    after = mapper.objects()[0]
    assert (after.x, after.y) == pytest.approx((refined.x + 1.0, refined.y), abs=1e-9)


def test_an_object_seen_from_two_keyframes_moves_with_both():
    """Seen as often from keyframe 0 (first visit) as from keyframe 5 (second visit), the chair moves by
    half of a loop closure's correction of keyframe 0 -- not by all of it, as its anchor keyframe alone
    would carry it, nor not at all."""
    mapper = SemanticMapper(load_config().semantic)
    pose = np.array([0.0, 0.0, 0.1])
    kf5 = np.array([0.3, -0.1, 0.0])
    run_frames(mapper, [pose] * 20, keyframe=0, keyframe_pose=np.zeros(3))
    run_frames(mapper, [pose] * 20, t0=20 / 15, keyframe=5, keyframe_pose=kf5)
    (before,) = mapper.objects()
    assert before.anchor is not None and before.anchor.keyframe == 0
    poses = np.zeros((6, 3))
    poses[5] = kf5
    poses[0, 1] = 0.4  # the closure moves keyframe 0 only
    mapper.reanchor(poses)
    (after,) = mapper.objects()
    assert after.x == pytest.approx(before.x, abs=1e-9)
    assert after.y - before.y == pytest.approx(0.2, abs=0.03)
    assert after.anchor is not None and after.anchor.keyframe == 0  # re-expressed: published consistently
    assert after.anchor.map_pose(poses[0])[:2] == pytest.approx([after.x, after.y], abs=1e-9)


def test_mode_switch_and_individual_overrides():
    paper = load_config(overrides=["semantic.mode=paper"]).semantic
    assert not paper.refine_positions and paper.anchoring == "frozen"
    assert not (paper.centre.enabled or paper.lidar.enabled or paper.evidence.enabled
                or paper.revisit.enabled)
    assert paper.confusion_ratio == 0
    mixed = load_config(overrides=["semantic.mode=paper", "semantic.centre.enabled=true"]).semantic
    assert mixed.centre.enabled and not mixed.refine_positions
    gm = load_config(overrides=["semantic.evidence.enabled=false"]).semantic
    assert gm.mode == "graphmap" and gm.refine_positions and not gm.evidence.enabled


def test_a_person_who_left_is_removed_and_reported():
    mapper = SemanticMapper(load_config().semantic)
    person = prism("person", 3.0, 0.0, 0.0, "circle", 0.5, 0.5, 1.75)
    pose = np.array([0.0, 0.0, 0.0])
    run_frames(mapper, [pose] * 12, objects=[person])
    (obj,) = mapper.objects()
    assert obj.dynamic and obj.class_id == "person"
    run_frames(mapper, [pose] * 45, t0=12 / 15, objects=[])  # 3 s of an empty view (the wall behind)
    assert mapper.objects() == []
    (gone,) = mapper.removed()
    assert gone.obj.id == obj.id and gone.reason == "not seen while in view"
    assert 2.0 < (gone.removed_ns - round(11 / 15 * NS)) / NS < 2.5  # the 2 s dynamic horizon
    doc = objects_to_json(mapper.objects(), 0, mapper.removed())
    assert doc["removed"] == removed_to_json(mapper.removed())
    assert doc["removed"][0]["removed_ns"] == gone.removed_ns and doc["removed"][0]["class"] == "person"


def test_a_chair_out_of_view_is_kept():
    mapper = SemanticMapper(load_config(overrides=["semantic.evidence.static_horizon_s=1.0"]).semantic)
    run_frames(mapper, [np.array([0.0, 0.0, 0.0])] * 12)
    run_frames(mapper, [np.array([0.0, 0.0, np.pi])] * 45, t0=1.0)  # turned away
    assert len(mapper.objects()) == 1 and mapper.removed() == []


def test_no_detections_frame_is_harmless():
    mapper = SemanticMapper(load_config().semantic)
    dets, depth, info = camera_frame([], np.zeros(3))
    up = mapper.add_frame(Detections("/det", 0, "camera_color_optical_frame", ()), depth, info,
                          t_base_optical(), np.zeros(3), 0, np.zeros(3))
    assert up.object_ids == () and mapper.objects() == []


def test_a_plant_in_front_of_a_tv_places_both():
    """A potted plant stands in front of a wider TV: at the TV box's centre the depth is the plant's. The
    plant's outline fills its own box, so it is the TV's occluder (smaller box or not) and the TV is looked
    for behind it; the plant itself is not pushed back onto the TV (the TV's first outline does not fill
    the TV's box, so it occludes nothing)."""
    tv = prism("tv", 4.4, 0.0, np.pi / 2, "box", 1.4, 0.25, 1.15, oid=0)
    plant = prism("potted plant", 3.3, 0.0, 0.0, "circle", 0.5, 0.5, 1.25, oid=1)
    mapper = SemanticMapper(load_config().semantic)
    run_frames(mapper, [np.array([0.0, 0.0, 0.0])] * 12, objects=[tv, plant])
    got = {o.class_id: o for o in mapper.objects()}
    assert set(got) == {"tv", "potted plant"}
    assert np.hypot(got["tv"].x - tv.x, got["tv"].y - tv.y) < 0.12
    assert np.hypot(got["potted plant"].x - plant.x, got["potted plant"].y - plant.y) < 0.08


def test_depth_too_near_for_the_box_is_an_occluder():
    """A chair box 12 deg wide: at 2.4 m it is 0.5 m wide (a chair), at 1.3 m (a door jamb in front of it)
    only 0.27 m — not this object's surface. A box cut by the image border is never judged."""
    from graphmap.semantic.centre import Outline
    from graphmap.semantic.mapper import too_near_for_its_box

    half = np.radians(6.0)
    box = Outline(np.zeros((3, 2)), np.zeros(2), half, -half, 0.0)
    assert not too_near_for_its_box(box, 2.4, 0.5)
    assert too_near_for_its_box(box, 1.3, 0.5)
    cut = Outline(np.zeros((3, 2)), np.zeros(2), half, -half, 0.0, truncated_left=True)
    assert not too_near_for_its_box(cut, 1.3, 0.5)


def test_a_bench_half_behind_a_couch_is_placed_from_its_outline_with_modal_boxes():
    """Modal boxes: the bench's box ends at the couch in front of it. Hidden only behind an occluder (no
    LiDAR scan here), its camera outline places it at full weight -- not a partial view -- with the
    prior's length going on behind the couch."""
    bench = prism("bench", 3.5, 0.0, np.pi / 2, "box", 1.5, 0.45, 0.5, oid=0)
    couch = prism("couch", 2.2, -0.5, 0.0, "box", 1.0, 0.8, 0.9, oid=1)
    mapper = SemanticMapper(load_config().semantic)
    run_frames(mapper, [np.array([-0.3, 0.0, 0.0])] * 12, objects=[bench, couch], modal=True)
    got = {o.class_id: o for o in mapper.objects()}
    assert mapper.stats.partial_views == 0 and got["bench"].hits == 12
    assert np.hypot(got["bench"].x - bench.x, got["bench"].y - bench.y) < 0.06


def test_border_cut_couch_counts_as_a_partial_view():
    """A couch seen in full for 5 frames, then cut by the image border (no LiDAR scan: no silhouette):
    the cut views are partial sightings -- they complete the 10-hit gate but barely move the position;
    with `partial_weight` 0 they are skipped and the couch stays a candidate. Only ever seen cut, its far
    end against the background, it is placed from that end."""
    couch = prism("couch", 3.0, 0.0, np.pi / 2, "box", 2.0, 0.9, 0.9)
    poses = [np.array([0.0, 0.0, 0.0])] * 5 + [np.array([0.0, 0.0, -0.55])] * 7
    cfg = load_config().semantic
    mapper = SemanticMapper(cfg)
    seen = []
    update = mapper.memory.update
    mapper.memory.update = lambda obs, **kw: seen.extend(obs) or update(obs, **kw)  # what the memory is given
    run_frames(mapper, poses, objects=[couch])
    (obj,) = mapper.objects()
    assert mapper.stats.partial_views == 7 and obj.hits == 12
    # the cut views pull the position a little, and vote on which way the couch's face runs
    assert [(o.weight, o.direction_weight) for o in seen] == \
        [(1.0, None)] * 5 + [(cfg.centre.partial_weight, cfg.centre.partial_direction_weight)] * 7
    assert np.hypot(obj.x - couch.x, obj.y - couch.y) < 0.08
    skipping = SemanticMapper(load_config(overrides=["semantic.centre.partial_weight=0"]).semantic)
    run_frames(skipping, poses, objects=[couch])
    assert skipping.objects() == [] and skipping.stats.partial_views == 0
    assert skipping.stats.skipped["elongated object cut by the image border, no LiDAR silhouette"] == 7
    alone = SemanticMapper(load_config().semantic)  # only ever seen cut
    run_frames(alone, poses[5:] * 2, objects=[couch])
    (obj,) = alone.objects()
    assert alone.stats.partial_views == 14 and np.hypot(obj.x - couch.x, obj.y - couch.y) < 0.06


def _fixed_view_with_scan(obj, walls: np.ndarray, pose: np.ndarray, frames: int = 12, lidar=None,
                          box=None) -> tuple[SemanticMapper, list]:
    """`frames` frames of one object seen from a fixed pose, with the LiDAR scan of the world (`box`: maps
    each frame's detection to the one given to the mapper); returns the mapper and the detections given."""
    from graphmap.records import Detections, Scan
    from graphmap.sim.sensors import LidarModel, laser_ranges_clean
    from graphmap.sim.world import World

    lidar = LidarModel() if lidar is None else lidar
    ranges = laser_ranges_clean(World("t", walls, (obj,), np.zeros((2, 2))), pose, 0.45, 0.0, lidar)
    mapper, given = SemanticMapper(load_config().semantic), []
    for i in range(frames):
        stamp = round(i / 15 * NS)
        dets, depth, info = camera_frame([obj], pose, stamp, walls=walls)
        if box is not None:
            dets = Detections(dets.topic, dets.stamp_ns, dets.frame_id,
                              tuple(box(d) for d in dets.detections))
        given.append((dets.detections[0], info))
        scan = Scan("/scan", stamp, "laser", lidar.angle_min, lidar.angle_increment, lidar.range_min,
                    lidar.range_max, ranges.astype(np.float32))
        mapper.add_frame(dets, depth, info, t_base_optical(), pose, 0, np.zeros(3), (scan, np.zeros(3)))
    return mapper, given


def test_border_cut_couch_against_a_wall_is_placed_from_its_silhouette_cut_at_the_box_edge():
    """A couch whose far end touches a wall, cut by the right image border: its LiDAR silhouette runs on
    along the wall past the box's uncut (left) edge. Cut there, it places the couch (before, the
    silhouette was longer than the couch and the view a partial one)."""
    couch = prism("couch", 3.0, -1.03, 0.0, "box", 2.0, 0.9, 0.9)
    walls = np.array([[[4.02, -1.5], [4.02, 6.0]]])
    mapper, given = _fixed_view_with_scan(couch, walls, np.array([0.0, 0.0, 0.3]))
    assert all(d.cx + d.w / 2 >= info.width - 2 for d, info in given)  # cut on the right
    assert mapper.stats.lidar_silhouettes == 12 and mapper.stats.partial_views == 0
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - couch.x, obj.y - couch.y) < 0.1


def test_the_wall_seen_past_a_border_cut_tvs_end_is_not_its_silhouette():
    """A TV 5 cm in front of a wall that goes on past its end, cut by the left image border; its box
    reaches a few pixels past the TV's right end (a detector's box is off by a few % of the object's
    size), so the camera outline and the LiDAR beams agreeing with it hold the wall seen past the end. The
    wall's returns are another surface, seen past the TV's end and going on beyond the box edge: not the
    TV's silhouette (before, the TV's face and the wall behind it made an L the TV was placed along,
    turned, reaching through the wall)."""
    from graphmap.records import Detection
    from graphmap.sim.sensors import LidarModel

    tv = prism("tv", 2.5, 3.0, 0.0, "box", 1.0, 0.18, 1.0)
    mapper, given = _fixed_view_with_scan(
        tv, np.array([[[0.0, 3.14], [6.0, 3.14]]]), np.array([0.0, 0.0, np.deg2rad(50.0 - 34.5)]),
        lidar=LidarModel(n_beams=1440, sigma_m=0.0, dropout=0.0),  # the left border at 50 deg: 44-50 deg
        box=lambda d: Detection(d.class_id, d.score, d.cx + 3.0, d.cy, d.w + 6.0, d.h))  # 6 px past its end
    assert all(d.cx - d.w / 2 <= 1.0 for d, _ in given)  # cut on the left
    assert mapper.stats.lidar_silhouettes == 12 and mapper.stats.background_past_end == 12
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - tv.x, obj.y - tv.y) < 0.05
    assert obj.footprint is not None and abs(obj.footprint.yaw) < np.deg2rad(5)  # along the wall


def test_a_wall_in_front_of_a_couch_seen_past_its_end_is_cut_from_the_silhouette():
    """A couch behind a wall whose end is 10 cm past the couch's: seen end-on past the wall's end, cut by
    the right image border, the LiDAR sees the wall's face and the couch's end as one corner, the corner
    of a longer object. The wall goes on above the couch's box in the depth image, the couch's end does not:
    the silhouette is the end face, the couch going on hidden behind the wall (before, the silhouette
    reached past the prior's size and every view was a partial one, which places nothing)."""
    couch = prism("couch", 1.1, 1.51, 0.0, "box", 2.0, 0.9, 0.9)
    walls = np.array([[[0.0, 1.0], [6.0, 1.0]]])
    mapper, given = _fixed_view_with_scan(couch, walls, np.array([-2.0, -0.5, np.deg2rad(30.0 + 34.5)]))
    assert all(d.cx + d.w / 2 >= info.width - 2 for d, info in given)  # cut on the right
    assert mapper.stats.above_box_cut == 12 and mapper.stats.partial_views == 0
    assert mapper.stats.behind_nearer == 12  # the couch's end face lies behind the wall's line
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - couch.x, obj.y - couch.y) < 0.15


def test_a_tv_longer_than_its_prior_is_placed_from_its_whole_silhouette():
    """A 1.4 m TV (the prior: 1.0 m) seen from past its right end, cut by the left image border: its LiDAR
    silhouette reaches farther from the beams the camera sees than the prior's diagonal, along the face the
    camera sees. It is the TV's own (before, it was taken for a wall: partial views placed it from its right
    end at the prior's length, 0.24 m off)."""
    tv = prism("tv", 2.5, 1.5, 0.0, "box", 1.4, 0.2, 0.7)
    wall = np.array([[[0.0, 2.3], [6.0, 2.3]]])
    mapper, given = _fixed_view_with_scan(tv, wall, np.array([3.5, 0.0, np.pi / 2]))
    assert all(d.cx - d.w / 2 <= 1.0 for d, _ in given)  # cut on the left
    assert mapper.stats.lidar_silhouettes == 12 and mapper.stats.partial_views == 0
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - tv.x, obj.y - tv.y) < 0.05
    assert obj.footprint is not None and abs(obj.footprint.yaw) < np.deg2rad(5) and obj.footprint.length > 1.1


def test_a_silhouette_larger_than_the_prior_round_a_corner_out_of_view_is_not_the_objects():
    """A couch seen end-on past the end of a wall 4 cm in front of it, cut by the right image border: the
    wall lies out of the camera's view, and the LiDAR sees the couch's end and the wall as one corner of an
    object 2.6 m long, farther from the beams the camera sees than the prior's diagonal. It may be the
    couch's, or the wall's: it is no silhouette (the views are partial ones). A 1.4 m TV's silhouette, as
    long past the prior's size but on along the face the camera sees, is (above)."""
    couch = prism("couch", 1.37, -1.635, np.pi / 2, "box", 2.0, 0.9, 0.9)
    mapper, given = _fixed_view_with_scan(couch, np.array([[[0.86, -0.59], [0.86, -3.2]]]), np.zeros(3))
    assert all(d.cx + d.w / 2 >= info.width - 2 for d, info in given)  # cut on the right
    assert mapper.stats.lidar_silhouettes == 0 and mapper.stats.partial_views == 12
    shorter = np.array([[[0.86, -0.59], [0.86, -2.0]]])  # a wall within the prior's diagonal: the couch's
    mapper, _ = _fixed_view_with_scan(couch, shorter, np.zeros(3))
    assert mapper.stats.lidar_silhouettes == 12


def _scan_at(world_objects: list, pose: np.ndarray, stamp: int):
    from graphmap.records import Scan
    from graphmap.sim.sensors import LidarModel, laser_ranges_clean
    from graphmap.sim.world import World

    lidar = LidarModel()
    world = World("t", WALLS, tuple(world_objects), np.zeros((2, 2)))
    ranges = laser_ranges_clean(world, pose, 0.45, 0.0, lidar)
    return Scan("/scan", stamp, "laser", lidar.angle_min, lidar.angle_increment, lidar.range_min,
                lidar.range_max, ranges.astype(np.float32))


def _table_beside_a_chair(chair_first: bool) -> tuple[SemanticMapper, object]:
    """A table with a chair pushed against its end; the robot sees the table cut by the image border, the
    chair out of view (only the LiDAR sees it) -- after confirming the chair from afar, or not."""
    table = prism("dining table", 3.0, 0.0, 0.0, "box", 1.4, 0.8, 0.75, oid=0)
    chair = prism("chair", 2.05, 0.0, 0.0, "circle", 0.5, 0.5, 0.9, oid=1)
    mapper = SemanticMapper(load_config().semantic)
    frames = [(np.array([1.5, -1.5, 1.66]), i) for i in range(12)] if chair_first else []
    frames += [(np.array([2.0, 1.6, -0.35]), 12 + i) for i in range(12)]
    for pose, i in frames:
        stamp = round(i / 15 * NS)
        dets, depth, info = camera_frame([table, chair], pose, stamp)
        mapper.add_frame(dets, depth, info, t_base_optical(), pose, 0, np.zeros(3),
                         (_scan_at([table, chair], pose, stamp), np.zeros(3)))
    return mapper, table


def test_a_confirmed_neighbour_is_not_part_of_a_silhouette():
    """The table's LiDAR silhouette runs on into the chair against its end (no range jump between them).
    With the chair already confirmed, its returns are not the table's: the silhouette ends there, hidden
    behind it, and the table is placed at its centre. Without, the silhouette turns a concave corner where
    the chair's round back meets the table's end (`lidar.convex_part`): cut there, the table is placed as
    well (before that cut, the chair made it ~0.3 m too long)."""
    mapper, table = _table_beside_a_chair(chair_first=True)
    got = {o.class_id: o for o in mapper.objects()}
    assert {"chair", "dining table"} <= set(got)
    assert mapper.stats.lidar_silhouettes >= 12
    assert np.hypot(got["dining table"].x - table.x, got["dining table"].y - table.y) < 0.06
    alone, _ = _table_beside_a_chair(chair_first=False)
    (t,) = alone.objects()
    assert np.hypot(t.x - table.x, t.y - table.y) < 0.06


def _tv_behind_a_refrigerator(fridge_first: bool) -> tuple[SemanticMapper, object]:
    """A refrigerator stands in front of a TV's left half; seen from the right, its side face lies within
    the TV box's depth band. The robot confirms the refrigerator alone (or not), then sees the TV past it in
    frames where the refrigerator is not detected."""
    tv = prism("tv", 3.0, 0.0, np.pi / 2, "box", 1.0, 0.2, 1.1, oid=0)
    fridge = prism("refrigerator", 2.45, 0.35, 0.0, "box", 0.67, 0.65, 1.86, oid=1)
    mapper = SemanticMapper(load_config().semantic)
    frames = [(np.array([0.8, 1.6, -0.45]), i, "refrigerator") for i in range(12)] if fridge_first else []
    frames += [(np.array([0.6, -1.6, 0.55]), 12 + i, "tv") for i in range(14)]
    for pose, i, shown in frames:
        dets, depth, info = camera_frame([tv, fridge], pose, round(i / 15 * NS))
        assert shown == "refrigerator" or {d.class_id for d in dets.detections} == {"tv", "refrigerator"}
        dets = Detections(dets.topic, dets.stamp_ns, dets.frame_id,
                          tuple(d for d in dets.detections if d.class_id == shown))
        mapper.add_frame(dets, depth, info, t_base_optical(), pose, 0, np.zeros(3))
    return mapper, tv


def test_a_confirmed_neighbours_whole_face_is_not_part_of_an_outline():
    """The refrigerator's side face reaches past the disc of half its smaller side around its centre (its
    corners): all of it is taken out of the TV's outline, and the TV is placed at its centre; without the
    refrigerator confirmed, its face pulls the TV ~0.2 m off."""
    mapper, tv = _tv_behind_a_refrigerator(fridge_first=True)
    got = {o.class_id: o for o in mapper.objects()}
    assert set(got) == {"tv", "refrigerator"}
    assert np.hypot(got["tv"].x - tv.x, got["tv"].y - tv.y) < 0.05
    alone, _ = _tv_behind_a_refrigerator(fridge_first=False)
    (t,) = alone.objects()
    assert np.hypot(t.x - tv.x, t.y - tv.y) > 0.15


def test_a_chair_seen_past_an_undetected_post_is_looked_for_behind_it():
    """A thin post (no detection: part of the building) in front of the chair's box centre: the nearest
    surface there is 1.4 m away, too near for a box that wide, so not the chair's. The outline is looked for
    behind it, as behind a detected occluder, and the chair is placed (before, every frame was skipped)."""
    chair = prism("chair", 3.0, 0.3, 0.0, "circle", 0.5, 0.5, 0.9)
    yaw = float(np.arctan2(0.3, 3.0))
    c = 1.4 * np.array([np.cos(yaw), np.sin(yaw)])
    h = 0.05
    corners = c + np.array([[-h, -h], [h, -h], [h, h], [-h, h]])
    post = np.array([[corners[i], corners[(i + 1) % 4]] for i in range(4)])
    walls = np.concatenate([WALLS, post])
    mapper = SemanticMapper(load_config().semantic)
    pose = np.array([0.0, 0.0, yaw])
    for i in range(12):
        dets, depth, info = camera_frame([chair], pose, round(i / 15 * NS), walls=walls)
        mapper.add_frame(dets, depth, info, t_base_optical(), pose, 0, np.zeros(3))
    assert mapper.stats.behind_unknown == 12
    assert "depth too near for the box's size (occluded)" not in mapper.stats.skipped
    (obj,) = mapper.objects()
    assert np.hypot(obj.x - chair.x, obj.y - chair.y) < 0.06


def test_a_sighting_nearer_another_class_object_is_that_object_misclassified():
    """A table and a chair beside it are confirmed. A box on the table labelled "chair" (a confusion) lands
    within the chair's reuse radius but nearer the table: it is the table misclassified and does not drag the
    chair. The chair's own sightings, next to the table, still count."""
    from graphmap.semantic.objects import ConfirmedObject

    mapper = SemanticMapper(load_config().semantic)
    for oid, cls, x, y in ((1, "dining table", 3.0, 0.0), (2, "chair", 2.8, 0.65)):
        mapper.memory.insert(ConfirmedObject(id=oid, class_id=cls, x=x, y=y, yaw=0.0, confidence=0.8, hits=20,
                                             first_seen_ns=0, last_seen_ns=0))
    table_as_chair = prism("chair", 3.0, 0.0, 0.0, "box", 1.4, 0.8, 0.75, oid=0)  # the table, labelled chair
    run_frames(mapper, [np.array([0.0, 0.0, 0.0])] * 5, objects=[table_as_chair])
    chair = mapper.memory.get(2)
    assert (chair.x, chair.y, chair.hits) == (2.8, 0.65, 20)
    assert mapper.stats.skipped["nearer a confirmed object of another class (misclassified)"] == 5
    real = prism("chair", 2.8, 0.65, 0.0, "circle", 0.5, 0.5, 0.9, oid=0)
    run_frames(mapper, [np.array([0.0, 0.0, 0.0])] * 5, t0=1.0, objects=[real])
    assert mapper.memory.get(2).hits == 25
