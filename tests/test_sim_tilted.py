"""A camera turned down (or rolled) in the simulator: the per-pixel renderer, the mounting it accepts, and a
whole simulated run with such a camera mapped by `graphmap run`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.errors import GraphmapError
from graphmap.geometry import is_level_camera as is_level
from graphmap.geometry import quat_from_rpy
from graphmap.sim import Simulation, default_world
from graphmap.sim.camera import LABEL_CEILING, LABEL_FLOOR, LABEL_WALL, CameraModel, render
from graphmap.sim.office import office_world
from graphmap.sim.sensors import BASE_HEIGHT_M, mounting_from_config, tilt_camera
from graphmap.sim.tilted import pixel_rays, render_tilted
from graphmap.sim.views import FAR_ROOM as FAR_WALLS
from graphmap.sim.views import base_to_map, render_view
from graphmap.sim.world import World, point_segment_distance

from test_semantic_centre import prism, tilted_mounting

CAM = CameraModel()
def base_to_optical(pitch: float, roll: float = 0.0) -> np.ndarray:
    """The default mounting (0.30 m ahead of base_link, 0.25 m up) turned down by `pitch` and rolled [rad]."""
    return tilted_mounting(np.rad2deg(pitch), roll_deg=np.rad2deg(roll))


def poses_on_route(world: World, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        i, a = rng.integers(len(world.route) - 1), rng.uniform()
        p = world.route[i] * (1 - a) + world.route[i + 1] * a
        out.append(np.array([p[0], p[1], rng.uniform(-np.pi, np.pi)]))
    return out


@pytest.mark.parametrize("world", [default_world(0), office_world(4)], ids=["default", "office"])
def test_a_level_camera_renders_the_same_per_pixel_as_per_column(world: World):
    for pose in poses_on_route(world, 4, seed=1):
        t = base_to_map(pose) @ base_to_optical(0.0)
        heading = np.arctan2(t[1, 2], t[0, 2])
        by_column = render(world, np.array([t[0, 3], t[1, 3], heading]), t[2, 3], 0.0, CAM)
        by_pixel = render_tilted(world, t, 0.0, CAM)
        np.testing.assert_allclose(by_pixel.depth, by_column.depth, rtol=1e-12)
        np.testing.assert_array_equal(by_pixel.labels, by_column.labels)
        seen = {j: n for j, n in by_column.visible_px.items() if n}
        assert {j: n for j, n in by_pixel.visible_px.items() if n} == seen
        assert all(by_pixel.full_px[j] == by_column.full_px[j] for j in seen)
        assert is_level(t)


def test_every_pixel_of_a_tilted_view_lies_on_the_surface_it_is_labelled():
    """A camera turned down 30 deg and rolled 5 deg in a room with a low bench (seen from above), a table
    and a plant: each pixel's back-projected point lies on its labelled surface -- floor, ceiling, a wall,
    an object's side within its height or its top face inside its footprint."""
    walls = np.array([[[-1.0, -3.0], [6.0, -3.0]], [[6.0, -3.0], [6.0, 3.0]], [[6.0, 3.0], [-1.0, 3.0]],
                      [[-1.0, 3.0], [-1.0, -3.0]]])
    objects = (prism("bench", 1.6, 0.0, 0.2, "box", 1.5, 0.45, 0.40, oid=0),
               prism("dining table", 3.5, 1.0, -0.3, "box", 1.4, 0.8, 0.75, oid=1),
               prism("potted plant", 2.2, -1.2, 0.0, "circle", 0.4, 0.4, 0.9, oid=2))
    world = World("room", walls, objects, np.zeros((2, 2)))
    t = base_to_map(np.array([0.0, 0.0, 0.0])) @ base_to_optical(np.deg2rad(30.0), np.deg2rad(5.0))
    r = render_view(world, t, 0.0, CAM)
    assert not is_level(t)
    points = t[:3, 3] + r.depth[..., None] * pixel_rays(t, CAM)
    tol = 1e-6
    lab = r.labels
    assert np.isfinite(r.depth).all()
    np.testing.assert_allclose(points[lab == LABEL_FLOOR][:, 2], 0.0, atol=tol)
    np.testing.assert_allclose(points[lab == LABEL_CEILING][:, 2], world.wall_height, atol=tol)
    on_wall = points[lab == LABEL_WALL]
    assert point_segment_distance(on_wall[:, :2], walls).min(axis=1).max() < tol
    assert (on_wall[:, 2] >= -tol).all() and (on_wall[:, 2] <= world.wall_height + tol).all()
    for j, obj in enumerate(objects):
        pts = points[lab == j]
        assert len(pts) == r.visible_px[j] > 50
        if obj.shape == "box":
            edge = point_segment_distance(pts[:, :2], obj.footprint_segments()).min(axis=1)
        else:
            edge = np.abs(np.hypot(pts[:, 0] - obj.x, pts[:, 1] - obj.y) - obj.radius)
        side = (edge < tol) & (pts[:, 2] <= obj.height + tol)
        top = np.abs(pts[:, 2] - obj.height) < tol
        assert (side | top).all()
        c, s = np.cos(obj.yaw), np.sin(obj.yaw)
        local = (pts[top, :2] - [obj.x, obj.y]) @ np.array([[c, -s], [s, c]])
        inside = (np.abs(local[:, 0]) <= obj.length / 2 + tol) & (np.abs(local[:, 1]) <= obj.width / 2 + tol)
        assert obj.shape != "box" or inside.all()
    bench_top = np.abs(points[lab == 0][:, 2] - objects[0].height) < tol
    assert bench_top.sum() > 200  # the bench seen from above
    # turned down 30 deg from 0.55 m the floor fills the lower image and no ceiling shows
    assert (lab[-1] == LABEL_FLOOR).all() and not (lab == LABEL_CEILING).any()


def test_tilted_view_of_a_wall_ahead():
    """A wall 1.2 m ahead of a camera 0.55 m up, turned down 20 deg: the image centre's optical depth is
    1.2 / cos 20 deg; the rows down to where the ray meets the wall's foot show the wall, below the floor."""
    world = World("wall", np.array([[[1.5, -9.0], [1.5, 9.0]]]), (), np.zeros((2, 2)))
    t = base_to_map(np.zeros(3), 0.30) @ tilted_mounting(20.0)  # the optical centre 0.55 m up, at x = 0.3
    r = render_tilted(world, t, 0.0, CAM)
    cu, cv = int(CAM.k[0, 2]), int(CAM.k[1, 2])  # half a pixel off the axis
    assert r.depth[cv, cu] == pytest.approx(1.2 / np.cos(np.deg2rad(20.0)), abs=0.005)
    yn = np.tan(np.arctan(0.55 / 1.2) - np.deg2rad(20.0))  # the wall's foot, below the optical axis
    v_foot = CAM.k[1, 2] + CAM.k[1, 1] * yn
    column = r.labels[:, cu]
    assert (column[: int(np.floor(v_foot))] == LABEL_WALL).all()
    assert (column[int(np.ceil(v_foot)):] == LABEL_FLOOR).all()
    assert 0 < v_foot < CAM.height - 1


def test_the_simulator_mounts_a_camera_turned_down_and_refuses_one_looking_at_the_floor():
    config = load_config()
    level = mounting_from_config(config)
    m = mounting_from_config(tilt_camera(config, 0.35))
    down = m.base_to_optical[:3, 2]  # optical axis in base_link
    assert np.arcsin(-down[2]) == pytest.approx(0.35)
    np.testing.assert_allclose(m.base_to_optical[:3, 3], level.base_to_optical[:3, 3])
    with pytest.raises(GraphmapError, match="within 60 deg of horizontal"):
        mounting_from_config(tilt_camera(config, 1.2))


@pytest.fixture(scope="module")
def pitched_sim(tmp_path_factory) -> Path:
    """The shared 20 s sim's seed and world with the camera turned down 20 deg."""
    from graphmap.cli import main

    out = tmp_path_factory.mktemp("pitched") / "sim"
    assert main(["sim", "--out", str(out), "--duration", "20", "--seed", "6", "--camera-pitch", "20"]) == 0
    return out


def test_a_pitched_simulation_carries_the_pitch_in_its_tf_and_depth(pitched_sim: Path):
    from graphmap.io.source import open_source
    from graphmap.records import Transform

    src = open_source(pitched_sim / "sample.mcap", load_config().topics)
    link = next(r for r in src.records()
                if isinstance(r, Transform) and r.static and r.child == "camera_link")
    np.testing.assert_allclose(link.rotation, quat_from_rpy(0.0, np.deg2rad(20.0), 0.0), atol=1e-9)
    sim = Simulation(default_world(6), tilt_camera(load_config(), np.deg2rad(20.0)), 20.0, 6)
    frame = sim.camera_frame(40)
    depth = frame.depth.depth_m
    rays = pixel_rays(sim.map_to_optical(frame.info.stamp_ns), sim.params.camera)
    floor_rows = depth[-10:]  # the lower image sees the floor: its points at z = 0 within the depth noise
    z = sim.map_to_optical(frame.info.stamp_ns)[2, 3] + floor_rows * rays[-10:, :, 2]
    assert np.median(np.abs(z[floor_rows > 0])) < 0.02


def _static_eval(run: Path, sim: Path) -> dict:
    from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth

    return evaluate_objects(load_estimates(run), load_ground_truth(sim / "ground_truth.json"))["static"]


def test_a_camera_turned_down_maps_the_objects_a_level_one_does(pitched_sim: Path, sim_dir: Path,
                                                                 sim_run: Path, tmp_path: Path):
    """The shared sim's run again with the camera turned down 20 deg (the bag's TF says so; the run sees it
    as the level camera): every object the level camera's run found is found, none falsely, within 1 cm of
    the level run's RMSE and no duplicates."""
    from graphmap.cli import main

    out = tmp_path / "run"
    assert main(["run", str(pitched_sim / "sample.mcap"), "--out", str(out), "--no-progress"]) == 0
    level, pitched = _static_eval(sim_run, sim_dir), _static_eval(out, pitched_sim)
    camera = json.loads((out / "report.json").read_text())["semantic"]["camera"]
    assert camera["tilt_deg"] == pytest.approx(20.0, abs=1e-6) and camera["levelled_frames"] > 100
    found = {m["true_id"] for m in pitched["matches"]}
    assert {m["true_id"] for m in level["matches"]} <= found
    overall = pitched["overall"]
    assert overall["fp"] == 0 and overall["duplicates"] == 0 and overall["f1"] >= 0.95
    assert overall["rmse_m"] <= 0.10
    assert overall["rmse_m"] <= level["overall"]["rmse_m"] + 0.01  # seen as the level camera: 0.033 vs 0.034


def test_a_box_cut_by_the_image_border_is_that_of_the_part_inside():
    """A plant close ahead of a camera turned down 30 deg leaves the image at the top; its box (amodal, no
    occluder) is the bounding box of its pixels within 1 px -- the clipped box of the whole projection is
    wider where the part above the image spreads out."""
    from graphmap.sim.detector import object_outline, project, visible_box
    from graphmap.sim.views import camera_view

    plant = prism("potted plant", 1.4, 0.0, 0.0, "circle", 0.45, 0.45, 1.2)
    t_bo = base_to_optical(np.deg2rad(30.0))
    view = camera_view([plant], np.zeros(3), t_bo, CAM, base_height_m=BASE_HEIGHT_M)
    world = World("one", FAR_WALLS, (plant,), np.zeros((2, 2)))
    t = base_to_map(np.zeros(3)) @ t_bo
    r = render_view(world, t, 0.0, CAM)
    cx, cy, w, h = view.boxes[0]
    x0, y0, x1, y1 = visible_box(r.labels, 0)
    assert y0 == 0  # cut by the top border
    # pixel-edge box of the labelled pixels vs the continuous box of the outline: within a pixel
    assert abs((cx - w / 2) - x0) <= 1.0 and abs((cx + w / 2) - (x1 - 1)) <= 1.0
    assert abs((cy + h / 2) - (y1 - 1)) <= 1.0
    uv, _ = project(object_outline(plant, 0.0), t, CAM.k)
    assert np.ptp(np.clip(uv[:, 0], 0, CAM.width - 1)) > 1.5 * w  # 175 px vs 109
