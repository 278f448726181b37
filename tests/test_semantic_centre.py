"""Object centre from the visible surface: synthetic prisms rendered by the simulator's camera (noise-free
depth unless asked), boxes from their projected outline."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.geometry import quat_from_rpy, se3
from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.semantic.centre import (DIRECTIONS, STRETCH_WEIGHT, FreeRays, Outline, circle_fit,
                                      footprint_centre, hidden_chord, nanquantile_columns, rect_centre,
                                      rect_hypotheses, round_centre, side_end, surface_above_box,
                                      surface_outline)
from graphmap.semantic.projection import project_detections
from graphmap.sim.camera import CameraModel
from graphmap.sim.sensors import LidarModel, laser_ranges_clean
from graphmap.sim.views import FAR_ROOM, camera_view
from graphmap.sim.world import World, WorldObject

CAM = CameraModel()
BASE_Z = 0.30
WALLS = FAR_ROOM


def t_base_optical() -> np.ndarray:
    ext = {e.child: e for e in load_config().extrinsics}
    link, opt = ext["camera_link"], ext["camera_color_optical_frame"]
    return se3(np.array(link.xyz), quat_from_rpy(*link.rpy)) @ se3(np.array(opt.xyz), quat_from_rpy(*opt.rpy))


def tilted_mounting(pitch_deg: float, yaw: float = 0.0, roll_deg: float = 0.0) -> np.ndarray:
    """base_link -> optical of a camera 0.30 m ahead, 0.25 m up, turned down `pitch_deg` (rolled, turned)."""
    optical = se3(np.zeros(3), quat_from_rpy(-np.pi / 2, 0.0, -np.pi / 2))  # camera_link -> optical (REP-103)
    rpy = (np.deg2rad(roll_deg), np.deg2rad(pitch_deg), yaw)
    return se3(np.array([0.3, 0.0, 0.25]), quat_from_rpy(*rpy)) @ optical


def prism(cls: str, x: float, y: float, yaw: float, shape: str, length: float, width: float,
          height: float, oid: int = 0) -> WorldObject:
    radius = length / 2 if shape == "circle" else float(np.hypot(length, width) / 2)
    return WorldObject(oid, cls, x, y, yaw, shape, radius, length, width, height, (120, 120, 120))


def camera_frame(objects: list[WorldObject], base_pose: np.ndarray, stamp_ns: int = 0, score: float = 0.9,
                 rng: np.random.Generator | None = None, walls: np.ndarray = WALLS, modal: bool = False
                 ) -> tuple[Detections, Depth, CameraInfo]:
    """Detections (exact projected boxes, clipped to the image; `modal`: boxes of the visible pixels, as a
    COCO-trained detector draws them) and the depth of a level camera."""
    view = camera_view(objects, base_pose, t_base_optical(), CAM, rng, walls, modal, BASE_Z)
    dets = [Detection(objects[i].class_id, score, *box) for i, box in view.boxes.items()]
    info = CameraInfo("/ci", stamp_ns, "camera_color_optical_frame", CAM.width, CAM.height, CAM.k,
                      np.zeros(5))
    return (Detections("/det", stamp_ns, "camera_color_optical_frame", tuple(dets)),
            Depth("/d", stamp_ns, "camera_color_optical_frame", view.depth), info)


def outline_of(objects: list[WorldObject], base_pose: np.ndarray, length: float, width: float,
               rng: np.random.Generator | None = None, walls: np.ndarray = WALLS,
               modal: bool = False) -> Outline:
    """The surface outline of the first object's detection."""
    dets, depth, info = camera_frame(objects, base_pose, rng=rng, walls=walls, modal=modal)
    d = next(d for d in dets.detections if d.class_id == objects[0].class_id)
    outline = surface_outline(depth.depth_m, (d.cx, d.cy, d.w, d.h), CAM.k, (1.0, 1.0), t_base_optical(), 0.8,
                              0.2, float(np.hypot(length, width)) + 0.15, CAM.width)
    assert outline is not None
    return outline


def centre_in_map(objects: list[WorldObject], base_pose: np.ndarray, length: float, width: float,
                  rng: np.random.Generator | None = None, walls: np.ndarray = WALLS, modal: bool = False,
                  outline: Outline | None = None) -> np.ndarray:
    if outline is None:
        outline = outline_of(objects, base_pose, length, width, rng, walls, modal)
    centre = footprint_centre(outline, length, width)
    assert centre is not None
    c, s = np.cos(base_pose[2]), np.sin(base_pose[2])
    return np.array([[c, -s], [s, c]]) @ centre + np.asarray(base_pose[:2], float)


def looking_at(target: tuple[float, float], distance: float, bearing: float) -> np.ndarray:
    """Base pose `distance` from the target at `bearing` (map), facing it."""
    x = target[0] + distance * np.cos(bearing)
    y = target[1] + distance * np.sin(bearing)
    return np.array([x, y, bearing + np.pi])


def test_table_centre_from_two_viewpoints_is_the_footprint_centre():
    # a 1.4 x 0.8 table (prior: 1.5 x 0.85); the box-centre depth lands on the face seen, 0.4-0.7 m short
    table = prism("dining table", 2.0, 1.0, 0.1, "box", 1.4, 0.8, 0.75)
    views = [looking_at((2.0, 1.0), 3.0, -np.pi / 2 + 0.1), looking_at((2.0, 1.0), 3.2, np.pi + 0.1)]
    truth = np.array([2.0, 1.0])
    estimates = [centre_in_map([table], v, 1.5, 0.85) for v in views]
    for e in estimates:
        assert np.linalg.norm(e - truth) < 0.12  # prior size error: (1.5 - 1.4) / 2, (0.85 - 0.8) / 2
    assert np.linalg.norm(np.mean(estimates, axis=0) - truth) < 0.1
    cfg = load_config(overrides=["semantic.mode=paper"]).semantic
    for v in views:  # the paper's box-centre depth: the visible face
        dets, depth, info = camera_frame([table], v)
        (o,) = project_detections(dets, depth, info, t_base_optical(), v, cfg.depth)
        assert np.hypot(o.x - truth[0], o.y - truth[1]) > 0.3


def test_oblique_table_picks_the_orientation_that_fits():
    table = prism("dining table", 0.0, 0.0, 0.6, "box", 1.5, 0.85, 0.75)
    for bearing in (-2.0, -0.9, 0.4, 2.5):
        e = centre_in_map([table], looking_at((0.0, 0.0), 3.0, bearing), 1.5, 0.85)
        assert np.linalg.norm(e) < 0.1


@pytest.mark.parametrize("bearing", [0.0, 1.3, -2.4])
def test_round_objects_are_pushed_back_by_their_radius(bearing: float):
    chair = prism("chair", 1.0, -1.0, 0.0, "circle", 0.5, 0.5, 0.9)
    e = centre_in_map([chair], looking_at((1.0, -1.0), 2.5, bearing), 0.55, 0.5, rng=np.random.default_rng(3))
    assert np.linalg.norm(e - [1.0, -1.0]) < 0.05


@pytest.mark.parametrize("diameter", [0.3, 0.52])
def test_a_round_object_of_another_size_than_its_prior_is_pushed_back_by_its_own_radius(diameter: float):
    """Plants of 0.3 and 0.52 m (prior 0.4 m, circular): the box's angular extent gives the radius, within
    the size tolerance of the prior; not circular the push is the prior's 0.2 m, off by the radius
    difference."""
    plant = prism("potted plant", 3.0, 0.5, 0.0, "circle", diameter, diameter, 1.0)
    pose = looking_at((3.0, 0.5), 2.5, 2.0)
    outline = outline_of([plant], pose, 0.4, 0.4, np.random.default_rng(5))
    c, s = np.cos(pose[2]), np.sin(pose[2])
    to_map = lambda centre: np.array([[c, -s], [s, c]]) @ centre + pose[:2]
    measured = to_map(footprint_centre(outline, 0.4, 0.4, size_tolerance=0.3, circular=True))
    assert np.linalg.norm(measured - [3.0, 0.5]) < 0.015
    prior_only = to_map(footprint_centre(outline, 0.4, 0.4, size_tolerance=0.3))
    assert np.linalg.norm(prior_only - [3.0, 0.5]) == pytest.approx(abs(0.5 * diameter - 0.2), abs=0.015)


def test_background_beside_the_object_is_not_part_of_its_surface():
    # a plant in front of a wall 1 m behind it: the wall inside the box must not pull the centre back
    plant = prism("potted plant", 3.0, 0.0, 0.0, "circle", 0.4, 0.4, 1.0)
    walls = np.concatenate([WALLS, np.array([[[4.0, -3.0], [4.0, 3.0]]])])
    e = centre_in_map([plant], np.array([0.0, 0.0, 0.0]), 0.4, 0.4, walls=walls)
    assert np.linalg.norm(e - [3.0, 0.0]) < 0.05


def test_circle_fit_recovers_a_partly_seen_arc():
    centre, r = np.array([3.0, 0.5]), 0.25
    facing = np.arctan2(-centre[1], -centre[0])  # the arc point nearest to a camera at the origin
    ang = facing + np.linspace(-0.3, 1.2, 25)  # one side cut by the image border
    pts = centre + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    c = circle_fit(pts, np.zeros(2), r)
    assert c is not None and np.linalg.norm(c - centre) < 1e-3
    assert circle_fit(pts[:2], np.zeros(2), r) is None


@pytest.mark.parametrize("circular", [False, True])
def test_a_round_front_is_taken_at_its_apex(circular: bool):
    """A 0.5 m cylinder (a chair, a pot) 2.5 m away seen at 0.25 deg: the front beside the box-centre ray
    lies behind its apex by the sagitta there (up to 3 cm at a quarter of the width); the median of it, taken
    for the apex, placed the centre 0.8 cm too far. Now within 2 mm, with the prior's size or, circular, the
    radius the box's tangents give."""
    ang = np.radians(np.arange(-5.5, 5.51, 0.25))
    off = 2.5 * np.sin(ang)
    r = 2.5 * np.cos(ang) - np.sqrt(0.25**2 - off**2)
    pts = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
    half = float(np.arcsin(0.25 / 2.5))
    outline = Outline(pts, np.zeros(2), half, -half, 0.0)
    centre = round_centre(outline, 0.55, 0.5, 0.3, circular)
    assert np.hypot(*(centre - (2.5, 0.0))) < 0.002


def test_round_centre_is_bounded_by_the_prior():
    # a wide box (the detector's box is twice the object) cannot push the centre beyond half the length
    pts = np.array([[2.0, y] for y in np.linspace(-0.1, 0.1, 11)])
    outline = Outline(pts, np.zeros(2), 0.4, -0.4, 0.0)
    c = round_centre(outline, 0.5, 0.4)
    assert c is not None and 2.2 - 1e-9 <= c[0] <= 2.25 + 1e-9


def test_face_on_table_is_pushed_back_by_its_hidden_side():
    pts = np.array([[2.0, y] for y in np.linspace(-0.7, 0.7, 29)])  # a 1.4 m face, seen whole, face-on
    whole = Outline(pts, np.zeros(2), float(np.arctan2(0.7, 2.0)), float(np.arctan2(-0.7, 2.0)), 0.0)
    c = rect_centre(whole, 1.5, 0.85)
    assert c[0] == pytest.approx(2.425, abs=0.03) and abs(c[1]) < 0.03
    end = Outline(pts[10:19], np.zeros(2), float(np.arctan2(0.2, 2.0)), float(np.arctan2(-0.2, 2.0)), 0.0)
    c = rect_centre(end, 1.5, 0.4)  # a 0.4 m end face: the long side runs away from the camera
    assert c[0] == pytest.approx(2.75, abs=0.03)


def _centres_behind(front: WorldObject, chair: WorldObject, pose: np.ndarray,
                    front_prior: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Map centres of a chair behind `front` seen from `pose`: without and with `front`'s outline as an
    occluder (the chair's prior 0.55 x 0.5 m)."""
    dets, depth, info = camera_frame([front, chair], pose)
    by_class = {d.class_id: d for d in dets.detections}
    d, f = by_class[chair.class_id], by_class[front.class_id]
    args = (CAM.k, (1.0, 1.0), t_base_optical(), 0.8, 0.2, float(np.hypot(0.55, 0.5)) + 0.15, CAM.width)
    front_outline = surface_outline(depth.depth_m, (f.cx, f.cy, f.w, f.h), *args[:-2],
                                    float(np.hypot(*front_prior)) + 0.15, CAM.width)
    naive = surface_outline(depth.depth_m, (d.cx, d.cy, d.w, d.h), *args)
    fixed = surface_outline(depth.depth_m, (d.cx, d.cy, d.w, d.h), *args, occluders=[front_outline])
    assert naive is not None and fixed is not None
    c, s = np.cos(pose[2]), np.sin(pose[2])
    rot = np.array([[c, -s], [s, c]])  # base_link -> map
    naive_c, fixed_c = (rot @ footprint_centre(o, 0.55, 0.5) + pose[:2] for o in (naive, fixed))
    return naive_c, fixed_c


def test_chair_behind_a_table_is_not_placed_on_the_table():
    # seen from the west, the table (lower, larger box) hides the chair's lower part
    table = prism("dining table", 2.0, 0.0, 0.0, "box", 1.4, 0.8, 0.75, oid=0)
    chair = prism("chair", 3.2, 0.05, 0.0, "circle", 0.5, 0.5, 0.9, oid=1)
    naive, fixed = _centres_behind(table, chair, np.array([-2.5, 0.0, 0.0]), (1.5, 0.85))
    assert np.linalg.norm(fixed - [3.2, 0.05]) < 0.06
    assert np.linalg.norm(naive - [3.2, 0.05]) > 0.3  # the table's face, a radius behind


def test_chair_behind_an_obliquely_seen_refrigerator_is_not_placed_on_its_side():
    # office seed 6: the refrigerator's side recedes smoothly from its front face (no depth jump), so beyond
    # the occluder's depth tolerance the chair's box still holds the refrigerator's side, not the chair
    fridge = prism("refrigerator", -0.87, -4.47, 1.55, "box", 0.76, 0.71, 1.84, oid=0)
    chair = prism("chair", -0.73, -5.38, 2.96, "circle", 0.47, 0.47, 0.98, oid=1)
    naive, fixed = _centres_behind(fridge, chair, np.array([0.0, 0.0, -np.pi / 2]), (0.75, 0.7))
    assert np.linalg.norm(naive - [-0.73, -5.38]) > 0.4  # on the refrigerator
    assert np.linalg.norm(fixed - [-0.73, -5.38]) < 0.1


def test_a_solid_box_is_placed_as_a_rectangle_though_near_square():
    """A refrigerator (0.75 x 0.7) 6 cm from a wall, seen head-on and 34 deg off its face normal, whole and
    cut by the image border on either side: placed as a rectangle (`box`) it is within 0.05 m in every
    view; pushed back along the box-centre ray as a round object, its flat front slides sideways with the
    view (up to 0.12 m off)."""
    walls = np.concatenate([WALLS, np.array([[[-10, 2.0], [10, 2.0]]])])
    fridge = prism("refrigerator", 0.0, 2.0 - 0.06 - 0.35, 0.0, "box", 0.75, 0.7, 1.8)
    errors = {False: [], True: []}
    for bearing in (-np.pi / 2, -np.pi / 2 + 0.6, -np.pi / 2 - 0.6):
        for turn in (0.0, 0.5, -0.5):
            pose = looking_at((fridge.x, fridge.y), 3.0, bearing)
            pose[2] += turn
            outline = outline_of([fridge], pose, 0.75, 0.7, np.random.default_rng(1), walls=walls)
            assert outline.border_cut == (turn != 0.0)
            c, s = np.cos(pose[2]), np.sin(pose[2])
            for box in (False, True):
                centre = np.array([[c, -s], [s, c]]) @ footprint_centre(outline, 0.75, 0.7, 0.3, box=box)
                errors[box].append(np.hypot(*(centre + pose[:2] - [fridge.x, fridge.y])))
    assert max(errors[True]) < 0.05
    assert np.mean(errors[True]) < 0.5 * np.mean(errors[False])
    assert max(errors[False]) > 0.1


def test_oblique_view_of_a_long_object_anchors_at_its_near_end():
    """A couch against a wall seen from 40 deg off its axis: the near end (the end face is visible) is a real
    end, the far one is trimmed by the box core, so the middle of the visible span is not the centre (it was
    0.2 m off); placing the prior's length from the near end is."""
    walls = np.concatenate([WALLS, np.array([[[-10, 2.0], [10, 2.0]]])])
    couch = prism("couch", 0.0, 2.0 - 0.06 - 0.45, 0.0, "box", 2.0, 0.9, 0.9)
    for bearing in (-np.pi / 2 + 0.7, -np.pi / 2 - 0.7):
        c = centre_in_map([couch], looking_at((couch.x, couch.y), 2.8, bearing), 2.0, 0.9, walls=walls)
        assert np.hypot(c[0] - couch.x, c[1] - couch.y) < 0.03


def _l_outline(x0: float, reach_left: float) -> Outline:
    """An L-shaped LiDAR silhouette seen from the origin: a table's near face (y = 0.85, x0..3.6) and the
    lower part of its near end face (x = x0), whose upper part a chair hides (truncated on the left)."""
    near = np.stack([np.arange(x0, 3.601, 0.05), np.full(len(np.arange(x0, 3.601, 0.05)), 0.85)], axis=1)
    end = np.stack([np.full(8, x0), np.arange(0.85, 1.25, 0.05)], axis=1)
    pts = np.vstack([near, end])
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    return Outline(pts, np.zeros(2), float(ang.max()), float(ang.min()), float(ang.mean()), True, False,
                   reach_left=reach_left, ends_seen=True, occluded_left=True)


def test_a_silhouette_seen_end_to_end_measures_the_side():
    """A 1.2 m table (prior 1.5 m): with the size tolerance the rectangle takes the seen length and is
    centred on it; with the prior's length it overshoots the far end by 0.15 m."""
    measured = rect_centre(_l_outline(2.4, 0.62), 1.5, 0.85, size_tolerance=0.3)
    assert measured[0] == pytest.approx(3.0, abs=0.03)
    assert rect_centre(_l_outline(2.4, 0.62), 1.5, 0.85)[0] == pytest.approx(3.15, abs=0.03)


def test_a_rectangle_that_fits_only_stretched_pays_for_the_stretch():
    """A bed's 2 m face seen straight on, both ends seen: it is the 2.05 m prior's length, or its 1.5 m width
    stretched to 1.95 m by the size tolerance (30 %). The stretched rectangle pays STRETCH_WEIGHT times the
    length penalty per unit |log ratio| of the stretch (corridor_loop seed 2's bed was confirmed turned by 90
    deg, 0.24 m off); the one that fits as the prior is does not."""
    ys = np.arange(-1.0, 1.001, 0.05)
    pts = np.stack([np.full(len(ys), 2.0), ys], axis=1)
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    face = Outline(pts, np.zeros(2), float(ang.max()), float(ang.min()), float(ang.mean()), False, False,
                   ends_seen=True)
    free, _ = rect_hypotheses(face, 2.05, 1.5, size_tolerance=0.3)
    paid, _ = rect_hypotheses(face, 2.05, 1.5, size_tolerance=0.3, length_penalty_m=0.05)
    along, across = DIRECTIONS // 2, 0  # length axis along the face (y), or across it (x)
    assert paid[along] == pytest.approx(free[along], abs=1e-3)
    assert paid[across] - free[across] == pytest.approx(STRETCH_WEIGHT * 0.05 * np.log(1.3), abs=1e-3)


def test_a_side_measured_longer_than_the_prior_is_as_long_as_measured():
    """A 1.4 m TV's front seen straight on, both ends seen (the prior: 1.0 m). A length between the prior
    and the measured side paid as much for its distance from the prior as it saved on the stretch, so every
    length from 1.0 to 1.4 m tied and the published one was whichever small effects preferred (1.15 m here,
    1.05 m in the mapper's test with lengths 0.05 apart). The stretch costs more than the prior's
    preference: the measured length wins."""
    ys = np.arange(-0.7, 0.701, 0.02)
    pts = np.stack([np.full(len(ys), 2.0), ys], axis=1)
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    face = Outline(pts, np.zeros(2), float(ang.max()) + 0.005, float(ang.min()) - 0.005, 0.0,
                   ends_seen=True)
    scales = np.round(np.arange(0.8, 1.501, 0.05), 2)
    costs, _ = rect_hypotheses(face, 1.0, 0.2, size_tolerance=0.3, length_scales=scales,
                               length_penalty_m=0.1)
    along = DIRECTIONS // 2  # the length axis along the face (y)
    at_direction = costs[along::DIRECTIONS]
    assert scales[int(np.argmin(at_direction))] == pytest.approx(1.4)
    assert np.sort(at_direction)[1] - at_direction.min() > 0.002  # not a tie (0.1 x log(1.4 / 1.35) apart)


@pytest.mark.parametrize("sigma", [0.015, 0.02])
def test_a_noisy_face_seen_head_on_is_placed_at_its_returns_not_at_the_nearest(sigma: float):
    """A couch's 1.9 m front seen straight on from 3 m at 1 deg beams: the nearest of its ~35 returns lies
    about two sigmas before the face, and a rectangle placed there sat 3 cm short of the couch's centre
    (office and corridor couches, beds and TVs were placed 2.5-3.5 cm towards the camera). Told the range
    noise (1.5 cm here; as the configured 2 cm too), it is placed within 3 mm of the centre on average."""
    rng = np.random.default_rng(0)
    ang = np.radians(np.arange(-17.0, 17.01, 1.0))
    errors = {0.0: [], sigma: []}
    for _ in range(100):
        r = 3.0 / np.cos(ang) + rng.normal(0.0, 0.015, len(ang))
        pts = np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)
        for noise in errors:
            face = Outline(pts, np.zeros(2), float(ang.max()) + 0.005, float(ang.min()) - 0.005, 0.0,
                           ends_seen=True, noise_m=noise)
            errors[noise].append(rect_centre(face, 2.0, 0.9, size_tolerance=0.3) - (3.45, 0.0))
    nearest, inside = np.mean(errors[0.0], axis=0), np.mean(errors[sigma], axis=0)
    assert nearest[0] < -0.02
    assert abs(inside[0]) < 0.003 and abs(inside[1]) < 0.003
    assert np.std(np.array(errors[sigma])[:, 0]) < np.std(np.array(errors[0.0])[:, 0])


def _lidar_returns(objects: list[WorldObject], sigma: float, rng: np.random.Generator) -> np.ndarray:
    """The simulator's 0.5 deg LiDAR at the origin: its returns on `objects` (no walls), range noise
    `sigma`."""
    lidar = LidarModel(n_beams=720)
    world = World("t", np.zeros((0, 2, 2)), tuple(objects), np.zeros((2, 2)))
    ranges = laser_ranges_clean(world, np.zeros(3), 0.45, 0.0, lidar)
    seen = np.isfinite(ranges)
    r = ranges[seen] + rng.normal(0.0, sigma, int(seen.sum()))
    ang = lidar.angles()[seen]
    return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


@pytest.mark.parametrize("centre", [(3.5, 1.8), (3.0, 2.5)])
def test_a_noisy_face_seen_obliquely_is_placed_at_its_returns(centre: tuple[float, float]):
    """A 2 m couch seen from beyond its end, across its corner (the camera outside both faces' spans): each
    face is a spread of noisy returns, and a rectangle placed at the nearest of them sat 2.3 cm short of the
    centre along the view (the floors' couches 2.5 cm, beds 2.4, TVs 2.1). The face is the median of its
    returns here too: within 6 mm of the centre on average."""
    rng = np.random.default_rng(1)
    errors: dict[float, list[np.ndarray]] = {0.0: [], 0.02: []}
    for _ in range(60):
        pts = _lidar_returns([prism("couch", *centre, 0.0, "box", 2.0, 0.9, 0.9)], 0.015, rng)
        ang = np.arctan2(pts[:, 1], pts[:, 0])
        for noise in errors:
            outline = Outline(pts, np.zeros(2), float(ang.max()) + 0.004, float(ang.min()) - 0.004,
                              float(ang.mean()), ends_seen=True, noise_m=noise)
            _, centres = rect_hypotheses(outline, 2.0, 0.9, size_tolerance=0.3, length_penalty_m=0.1)
            errors[noise].append(centres[0] - centre)  # the true direction (length axis along x)
    view = np.asarray(centre) / np.hypot(*centre)
    nearest, inside = np.mean(errors[0.0], axis=0) @ view, np.mean(errors[0.02], axis=0) @ view
    assert nearest < -0.015
    assert abs(inside) < 0.006
    assert np.all(np.abs(np.mean(errors[0.02], axis=0)) < 0.008)


@pytest.mark.parametrize("view", ["occluded", "border", "camera"])
def test_each_length_is_placed_as_if_it_were_the_only_one(view: str):
    """The sizes share each direction's geometry (the outline in the rectangle's axes, its spans, where it
    runs into a cut side): every length's (and width's) block of hypotheses is what placing that size alone
    gives, for an occluded L silhouette, the same cut by the image border and a camera outline of an oblique
    bench."""
    if view == "camera":
        bench = prism("bench", 0.0, 0.0, 0.4, "box", 1.5, 0.45, 0.45)
        outline = outline_of([bench], looking_at((0.0, 0.0), 3.0, 1.1), 1.5, 0.45, np.random.default_rng(3))
    else:
        outline = replace(_l_outline(2.4, 0.62), occluded_left=view == "occluded")
    scales = [0.8, 1.0, 1.3]
    costs, centres = rect_hypotheses(outline, 1.5, 0.45, 0.3, 0.2, scales, 0.1)
    for i, scale in enumerate(scales):
        alone_costs, alone_centres = rect_hypotheses(outline, 1.5, 0.45, 0.3, 0.2, [scale], 0.1)
        block = slice(i * DIRECTIONS, (i + 1) * DIRECTIONS)
        np.testing.assert_array_equal(costs[block], alone_costs)
        np.testing.assert_array_equal(centres[block], alone_centres)
    widths = [0.85, 1.0, 1.15]  # sizes s = width index x lengths + length index
    costs, centres = rect_hypotheses(outline, 1.5, 0.45, 0.3, 0.2, scales, 0.1, widths)
    assert len(costs) == len(scales) * len(widths) * DIRECTIONS
    for j, w in enumerate(widths):
        for i, scale in enumerate(scales):
            alone_costs, alone_centres = rect_hypotheses(outline, 1.5, 0.45 * w, 0.3, 0.2, [scale], 0.1)
            block = slice((j * len(scales) + i) * DIRECTIONS, (j * len(scales) + i + 1) * DIRECTIONS)
            # the same placement; the width multiple pays the penalty as a length multiple does
            np.testing.assert_allclose(costs[block], alone_costs + 0.1 * abs(np.log(w)), rtol=0, atol=1e-12)
            np.testing.assert_array_equal(centres[block], alone_centres)


def test_a_side_seen_within_the_tolerance_is_measured():
    """A 1.08 m face (72 % of the 1.5 m prior, within its 30 %) is measured too: the table is centred on it,
    not placed with the prior's length from its near end (3.27)."""
    centre = rect_centre(_l_outline(2.52, 0.62), 1.5, 0.85, size_tolerance=0.3)
    assert centre[0] == pytest.approx(3.06, abs=0.02)


def test_an_occluded_end_may_not_reach_past_the_occluders_shadow():
    """A 1.1 m face seen with a chair hiding the end face: turned 90 deg, a 1.5 m-deep rectangle fits the
    points as well, but would reach past the chair's shadow (and be seen there): `reach_left` rules it
    out and the table is placed lengthwise, its near face 0.85 m from the camera's line."""
    bounded = rect_centre(_l_outline(2.5, 0.6), 1.5, 0.85, size_tolerance=0.3)
    unbounded = rect_centre(_l_outline(2.5, np.inf), 1.5, 0.85, size_tolerance=0.3)
    assert bounded[1] == pytest.approx(0.85 + 0.425, abs=0.02)
    assert unbounded[1] == pytest.approx(0.85 + 0.75, abs=0.02)


def test_a_modal_box_edge_at_an_occluder_is_not_the_objects_end():
    """A bench, its right half hidden by a nearer, taller couch; the modal box ends at the couch. Beyond that
    edge the depth jumps nearer: the side is occluded up to where the couch ends, and the bench is placed
    with the prior's length behind it. Taken for the bench's end, the edge squeezed the 1.5 m rectangle
    into 0.8 m of box: it turned and landed 0.6 m off."""
    bench = prism("bench", 3.5, 0.0, np.pi / 2, "box", 1.5, 0.45, 0.5, oid=0)
    couch = prism("couch", 2.2, -0.5, 0.0, "box", 1.0, 0.8, 0.9, oid=1)
    pose = np.array([-0.3, 0.0, 0.0])
    outline = outline_of([bench, couch], pose, 1.5, 0.45, modal=True)
    assert outline.occluded_right and not outline.truncated_left
    assert -0.6 < outline.reach_right < outline.bearing_right - 0.3  # the couch's far end, in the image
    assert not outline.border_cut
    c = centre_in_map([bench, couch], pose, 1.5, 0.45, outline=outline)
    assert np.hypot(c[0] - bench.x, c[1] - bench.y) < 0.06
    as_end = replace(outline, truncated_right=False, occluded_right=False, reach_right=-np.inf)
    c = centre_in_map([bench, couch], pose, 1.5, 0.45, outline=as_end)
    assert np.hypot(c[0] - bench.x, c[1] - bench.y) > 0.2


def _depth_row(segments: list[tuple[int, int, float]], width: int = 200) -> np.ndarray:
    """A 20-row depth image made of column segments [c0, c1) at given depths (0: no depth)."""
    depth = np.zeros((20, width), np.float32)
    for c0, c1, z in segments:
        depth[:, c0:c1] = z
    return depth


BG, RUN = (0, 200, 5.0), (60, 120, 3.0)  # background at 5 m, the object's surface at 3 m


@pytest.mark.parametrize("case, segments, end, expected", [
    ("background beyond the margin", [BG, RUN], 109, ("end", None)),
    ("background within the margin (a depth edge)", [BG, (60, 111, 3.0)], 109, ("edge", None)),
    ("occluder straddling the edge", [BG, RUN, (110, 150, 2.0)], 109, ("occluded", 150)),
    ("occluder to the image border", [BG, RUN, (110, 200, 2.0)], 109, ("occluded", None)),
    ("occluder ending inside the margin", [BG, RUN, (110, 115, 2.0)], 109, ("hidden", None)),
    ("box over the occluder (amodal)", [BG, RUN, (100, 150, 2.0)], 99, ("hidden", None)),
    ("surface on to the border", [BG, (60, 200, 3.0)], 109, ("border", None)),
    ("surface on past the margin", [BG, (60, 160, 3.0)], 109, ("end", None)),
])
def test_side_end_kinds(case: str, segments: list, end: int, expected: tuple):
    """A surface run at 3 m ends at column `end`, the box edge is at 112 (margin 4 columns, or the image
    border within it); walking right decides how the object ends there."""
    edge = 112.0 if case != "surface on to the border" else 197.0
    assert side_end(_depth_row(segments), (0, 20), 0.2, end, 3.0, 1, edge, 4.0, 0.25) == expected, case


@pytest.mark.parametrize("q", [0.0, 0.2, 0.5, 0.73, 1.0])
def test_nanquantile_columns_is_numpys_nanquantile(q: float):
    rng = np.random.default_rng(3)
    block = rng.uniform(0.3, 6.0, (37, 50))
    block[rng.random(block.shape) < 0.3] = np.nan
    block[:-1, 7] = np.nan  # a column with a single value
    assert np.array_equal(nanquantile_columns(block, q), np.nanquantile(block, q, axis=0))


def test_an_object_behind_an_occluder_is_seen_on_both_its_sides():
    """A TV half hidden by a plant in front of its middle: behind the plant the TV shows left and right of
    it; both parts are one surface (its plane continued across the plant), not only the one nearer the box
    centre."""
    tv = prism("tv", 4.4, 0.0, np.pi / 2, "box", 1.4, 0.25, 1.15, oid=0)
    plant = prism("potted plant", 3.3, 0.0, 0.0, "circle", 0.5, 0.5, 1.25, oid=1)
    pose = np.array([0.0, 0.0, 0.0])
    dets, depth, info = camera_frame([tv, plant], pose)
    by_class = {d.class_id: d for d in dets.detections}
    args = (CAM.k, (1.0, 1.0), t_base_optical(), 0.8, 0.2)
    p, t = by_class["potted plant"], by_class["tv"]
    front = surface_outline(depth.depth_m, (p.cx, p.cy, p.w, p.h), *args, 0.72, CAM.width)
    behind = surface_outline(depth.depth_m, (t.cx, t.cy, t.w, t.h), *args, 1.17, CAM.width, occluders=[front])
    assert behind is not None
    y = behind.points[:, 1]
    assert (y > 0.3).sum() >= 5 and (y < -0.3).sum() >= 5  # both sides of the plant's shadow
    assert np.all(np.abs(behind.points[:, 0] - 4.275) < 0.02)  # on the TV's face


def test_an_end_hidden_inside_an_amodal_box_is_not_where_the_object_ends():
    """A 1.37 m TV against a wall seen 23 deg off its axis, a plant in front of its near end (office seed
    13): the amodal box covers the whole TV, its surface run stops at the plant's shadow 0.4 m short of that
    end. That side is `hidden`: the box edge is the TV's end, the run's is not, so along the TV the
    rectangle may be placed from either end of the run. With the 1.0 m prior, at the TV's direction the
    longer rectangle from the far end (1.3 x the prior) then fits best, 0.11-0.14 m off (the far end seen
    trimmed by the box core: sightings from elsewhere and the LiDAR place it better); placed from the
    shadow's edge as from a near end, the prior's length fitted best and was 0.20 m off."""
    walls = np.concatenate([WALLS, np.array([[[4.668, -10.0], [4.668, 10.0]]])])
    tv = prism("tv", 4.46, 1.87, np.pi / 2, "box", 1.37, 0.3, 1.24, oid=0)
    plant = prism("potted plant", 3.06, 0.84, 0.0, "circle", 0.43, 0.43, 1.2, oid=1)
    scales = [0.8, 0.9, 1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
    for rng in (None, np.random.default_rng(1), np.random.default_rng(2)):
        outline = outline_of([tv, plant], np.zeros(3), 1.37, 0.3, rng=rng, walls=walls)
        assert outline.hidden_right and not outline.truncated_right and not outline.hidden_left
        assert outline.points[:, 1].min() > tv.y - 0.5 * tv.length + 0.3  # the run stops at the shadow
        errors = {}
        for hidden in (True, False):
            seen = outline if hidden else replace(outline, hidden_right=False)
            costs, centres = rect_hypotheses(seen, 1.0, 0.2, 0.0, 0.0, scales, 0.1)
            k = DIRECTIONS // 2  # the length axis along y, the TV's
            along = costs.reshape(len(scales), DIRECTIONS)[:, k]
            best = int(np.argmin(along))
            assert scales[best] in ((1.2, 1.3, 1.4) if hidden else (0.9, 1.0, 1.1))
            errors[hidden] = np.hypot(*(centres.reshape(len(scales), DIRECTIONS, 2)[best, k] - [tv.x, tv.y]))
        assert errors[True] < 0.15 and errors[True] < 0.75 * errors[False]


def test_a_cut_object_seen_from_beside_is_placed_from_its_far_end():
    """A 2 m couch's front face (y = 1, x 1..3, the couch behind it), seen from the origin along x: the image
    border cuts it at x = 1.6, so the near end of the seen span is the border's, not the couch's -- it is
    placed from its far end (x = 3), which the box edge shows. Taking the cut as its end would put it 0.6 m
    too far. Cut by a nearer occluder instead, it may end at the occluder or go on behind it: both ends are
    tried, and the far one fits (office seed 6: a table's LiDAR silhouette cut by a chair at its near end
    was placed from there, 0.3 m off and turned by 95 deg); where the occluder's shadow ends just past the
    cut, the rectangle may not go on behind it and is placed from the cut."""
    x = np.arange(1.6, 3.001, 0.05)
    pts = np.stack([x, np.ones_like(x)], axis=1)
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    cut = Outline(pts, np.zeros(2), float(ang.max()), float(ang.min()), float(ang.mean()), True, False,
                  edge_right=True)
    assert cut.border_cut and cut.far_end_seen
    assert rect_centre(cut, 2.0, 0.9) == pytest.approx([2.0, 1.45], abs=0.03)
    occluded = replace(cut, occluded_left=True)
    assert not occluded.far_end_seen  # alone it starts no candidate
    assert rect_centre(occluded, 2.0, 0.9) == pytest.approx([2.0, 1.45], abs=0.03)
    shadow_ends = replace(occluded, reach_left=float(np.arctan2(1.0, 1.45)))
    assert rect_centre(shadow_ends, 2.0, 0.9)[0] > 2.4


def test_a_border_cut_arc_is_fitted_without_the_corner_beside_it():
    # a chair leaving the image on the right, a table's corner nearer beside it in the same box: the arc and
    # the corner together fit no circle behind them; the piece at the box centre does
    centre, r = np.array([1.9, -1.05]), 0.26
    facing = np.arctan2(-centre[1], -centre[0])
    ang = facing + np.linspace(-0.9, 0.2, 25)
    arc = centre + r * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    side = np.radians(np.linspace(-37.0, -34.0, 17))  # right of the arc (towards the border), 0.8 m nearer
    corner = 1.4 * np.stack([np.cos(side), np.sin(side)], axis=1)
    pts = np.vstack([arc, corner])
    bearings = np.arctan2(pts[:, 1], pts[:, 0])
    assert circle_fit(pts, np.zeros(2), r) is None
    cut = Outline(pts, np.zeros(2), float(bearings.max()) + 0.02, float(bearings.min()),
                  float(np.arctan2(arc[12, 1], arc[12, 0])), truncated_right=True)
    c = round_centre(cut, 0.55, 0.5)
    assert c is not None and np.linalg.norm(c - centre) < 0.05


def test_a_wall_goes_on_above_the_box_the_object_does_not():
    """A TV 0.2 m in front of a wall: above its box's top edge the depth image shows the wall, 0.29 m behind
    its face: the face does not go on above the box, the wall beside it does. A box reaching the image's top
    tells nothing."""
    tv = prism("tv", 3.8, 0.0, np.pi / 2, "box", 1.0, 0.18, 1.0)
    walls = np.array([[[4.0, -3.0], [4.0, 3.0]]])
    dets, depth, info = camera_frame([tv], np.zeros(3), walls=walls)
    (d,) = dets.detections
    box = (d.cx, d.cy, d.w, d.h)
    points = np.array([[3.71, 0.0], [3.71, 0.3], [4.0, 0.7], [4.0, -0.9]])  # face, face, wall, wall
    above = surface_above_box(depth.depth_m, box, CAM.k, (1.0, 1.0), t_base_optical(), points)
    assert above.tolist() == [False, False, True, True]
    tall = (d.cx, 0.5 * (d.cy + d.h / 2), d.w, d.cy + d.h / 2)  # its top at the image's top row
    assert not surface_above_box(depth.depth_m, tall, CAM.k, (1.0, 1.0), t_base_optical(), points).any()


def test_hidden_chord_is_half_the_ray_inside_the_rectangle_shrunk_by_its_margin():
    """A 2 x 1 m rectangle at (1, 2) along y: a ray along its axis hides 2 m of it (1 m counted), one ending
    at its centre 1 m, one stopping short of it nothing; one 0.45 m off its axis hides 2 m of it, or
    nothing where a ray must pass 0.1 m inside."""
    axes = np.array([[[0.0, 1.0], [-1.0, 0.0]]])  # rows: its length axis (y), its width axis (-x)
    centre_local = (axes[0] @ np.array([1.0, 2.0]))[None]
    ext = np.array([[2.0, 1.0]])

    def chords(origin: list[float], points: list[list[float]], margin: float) -> np.ndarray:
        free = FreeRays(np.array(origin), np.array(points), np.full(len(points), margin))
        return hidden_chord(free, centre_local, axes, ext)[0]

    assert chords([1.0, -1.0], [[1.0, 5.0], [1.0, 2.0], [1.0, 0.5]], 0.0) == pytest.approx([1.0, 0.5, 0.0])
    assert chords([1.0, -1.0], [[1.0, 5.0], [1.0, 2.0]], 0.1) == pytest.approx([0.9, 0.45])
    assert chords([1.45, -1.0], [[1.45, 5.0]], 0.0) == pytest.approx([1.0])
    assert chords([1.45, -1.0], [[1.45, 5.0]], 0.1) == pytest.approx([0.0])


def _pitched(t_level: np.ndarray, pitch: float) -> np.ndarray:
    """The camera of `t_level` (optical frame in base_link) turned down by `pitch` about base_link's y."""
    c, s = np.cos(pitch), np.sin(pitch)
    out = t_level.copy()
    out[:3, :3] = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]) @ t_level[:3, :3]
    return out


def _pitched_view(pitch_deg: float, face_x: float, top_z: float, wall_x: float
                  ) -> tuple[np.ndarray, tuple[float, float, float, float], np.ndarray]:
    """Depth image, exact box and camera (optical frame in base_link) of a camera turned down by `pitch_deg`
    facing a box whose face is at x = `face_x` (base_link), y in [-0.5, 0.5], from the floor to `top_z`,
    before a wall at x = `wall_x`."""
    t_bo = _pitched(t_base_optical(), np.radians(pitch_deg))
    floor_z, k = -BASE_Z, CAM.k
    uu, vv = np.meshgrid(np.arange(CAM.width, dtype=float), np.arange(CAM.height, dtype=float))
    rays = np.stack([(uu - k[0, 2]) / k[0, 0], (vv - k[1, 2]) / k[1, 1], np.ones_like(uu)], -1)
    rays = rays @ t_bo[:3, :3].T  # base_link directions of the pixels' rays
    o = t_bo[:3, 3]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_face = (face_x - o[0]) / rays[..., 0]
        hit = o + t_face[..., None] * rays
        on_face = (t_face > 0) & (np.abs(hit[..., 1]) <= 0.5) & (hit[..., 2] >= floor_z)
        on_face &= hit[..., 2] <= top_z
        t_floor = np.where(rays[..., 2] < 0, (floor_z - o[2]) / rays[..., 2], np.inf)
        t_wall = np.where(rays[..., 0] > 0, (wall_x - o[0]) / rays[..., 0], np.inf)
    depth = np.minimum(np.where(on_face, t_face, np.inf), np.minimum(t_floor, t_wall)).astype(np.float32)
    rows, cols = np.nonzero(on_face)
    box = ((cols.min() + cols.max()) / 2, (rows.min() + rows.max()) / 2, cols.max() - cols.min() + 1.0,
           rows.max() - rows.min() + 1.0)
    return depth, box, t_bo


@pytest.mark.parametrize("pitch_deg", [0.0, 10.0, 20.0])
def test_a_pitched_camera_places_a_face_where_it_is(pitch_deg: float):
    """A camera turned down (a quadruped's, looking at the floor ahead): the face of a box 3 m ahead, seen
    over the upper rows of its box, is placed at 3 m, not where the box centre's row would put it."""
    depth, box, t_bo = _pitched_view(pitch_deg, 3.0, 0.5, 7.0)
    outline = surface_outline(depth, box, CAM.k, (1.0, 1.0), t_bo, 0.8, 0.2, 1.0, CAM.width)
    assert outline is not None and len(outline.points) >= 10
    np.testing.assert_allclose(np.median(outline.points[:, 0]), 3.0, atol=0.01)


@pytest.mark.parametrize("pitch_deg", [0.0, 10.0, 15.0])  # (at 20 deg the box reaches the image's top)
def test_a_pitched_camera_sees_the_wall_go_on_above_a_box(pitch_deg: float):
    """The wall 0.3 m behind a box 1.0 m tall goes on above the box's top edge, the box's face does not, for
    a camera turned down as for a level one (its rows above the box see the wall at other optical depths
    than the wall's returns at the camera's height)."""
    depth, box, t_bo = _pitched_view(pitch_deg, 3.0, 0.7, 3.3)
    points = np.array([[3.0, 0.0], [3.0, 0.3], [3.3, 0.8], [3.3, -0.9]])  # face, face, wall, wall
    above = surface_above_box(depth, box, CAM.k, (1.0, 1.0), t_bo, points)
    assert above.tolist() == [False, False, True, True]


@pytest.mark.parametrize("bearing", [0.3, 0.45])
def test_box_sides_give_the_object_s_bearings_when_the_camera_is_turned_down(bearing: float):
    """Turned down 25 deg, a camera sees a plant's vertical sides lean (they meet below the image): the box
    side is the object's at the box's top or bottom row only. Its bearings there are the tangents' within
    6 mrad (1.5 cm at 2.5 m; the bottom circle's bulge below the tangents); at the box's middle rows they
    were 12-27 mrad wide."""
    t_bo = tilted_mounting(25.0)
    d = 2.5
    x, y = 0.3 + d * np.cos(bearing), d * np.sin(bearing)
    plant = prism("potted plant", x, y, 0.0, "circle", 0.4, 0.4, 1.0)
    view = camera_view([plant], np.zeros(3), t_bo, CAM, None, base_height_m=BASE_Z)
    o = surface_outline(view.depth, view.boxes[0], CAM.k, (1.0, 1.0), t_bo, 0.8, 0.2, 0.72, CAM.width)
    half = np.arcsin(0.2 / d)
    assert o.bearing_left == pytest.approx(bearing + half, abs=0.006)
    assert o.bearing_right == pytest.approx(bearing - half, abs=0.006)
