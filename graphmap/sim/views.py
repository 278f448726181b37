"""One camera view of a few objects, as tests and benches need it: the simulator's render, the D435's
depth noise (optional), and each visible object's box (its projected outline, or its visible pixels)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.geometry import is_level_camera
from graphmap.sim.camera import CameraModel, Render, render
from graphmap.sim.detector import image_box, object_outline, project, visible_box
from graphmap.sim.sensors import BASE_HEIGHT_M
from graphmap.sim.tilted import render_tilted
from graphmap.sim.world import World, WorldObject

CentreBox = tuple[float, float, float, float]  # centre u, centre v, width, height [px]
FAR_CORNERS = np.array([[-30.0, -30.0], [30.0, -30.0], [30.0, 30.0], [-30.0, 30.0]])
FAR_ROOM = np.stack([FAR_CORNERS, np.roll(FAR_CORNERS, -1, axis=0)], axis=1)  # walls far around the objects
DEPTH_NOISE = 0.0015  # sigma = DEPTH_NOISE z^2 [m], the simulated D435's


@dataclass(frozen=True)
class View:
    """Optical depth [m] (H, W; 0: nothing in range) and per visible object (index in the list) its box."""

    depth: np.ndarray
    boxes: dict[int, CentreBox]


def base_to_map(base_pose: np.ndarray, base_height_m: float = BASE_HEIGHT_M) -> np.ndarray:
    """4x4 pose of base_link in the map for a planar pose (x, y, yaw) at `base_height_m`."""
    c, s = np.cos(base_pose[2]), np.sin(base_pose[2])
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    t[:3, 3] = (base_pose[0], base_pose[1], base_height_m)
    return t


def render_view(world: World, t_map_optical: np.ndarray, t_s: float, cam: CameraModel) -> Render:
    """Render from the 4x4 optical-frame pose: per image column for a level camera, else per pixel."""
    if is_level_camera(t_map_optical):
        heading = np.arctan2(t_map_optical[1, 2], t_map_optical[0, 2])
        cam_pose = np.array([t_map_optical[0, 3], t_map_optical[1, 3], heading])
        return render(world, cam_pose, float(t_map_optical[2, 3]), t_s, cam)
    return render_tilted(world, t_map_optical, t_s, cam)


def camera_view(objects: list[WorldObject], base_pose: np.ndarray, t_base_optical: np.ndarray,
                cam: CameraModel, rng: np.random.Generator | None = None, walls: np.ndarray = FAR_ROOM,
                modal: bool = False, base_height_m: float = BASE_HEIGHT_M) -> View:
    """What a camera mounted at `t_base_optical` (level or tilted) on a robot at `base_pose` sees of
    `objects`: depth (with noise when `rng` is given) and the boxes of the objects with visible pixels and in
    front of the camera -- the part of the projected object inside the image, or (`modal`) its visible
    pixels, as a COCO-trained detector draws them."""
    world = World("view", walls, tuple(objects), np.zeros((2, 2)))
    tb = base_to_map(np.asarray(base_pose, float), base_height_m)
    optical = tb @ t_base_optical
    r = render_view(world, optical, 0.0, cam)
    depth = np.where(np.isfinite(r.depth), r.depth, 0.0)
    if rng is not None:
        depth = depth + rng.normal(0.0, 1.0, depth.shape) * DEPTH_NOISE * depth ** 2
    boxes: dict[int, CentreBox] = {}
    for i, obj in enumerate(objects):
        if r.visible_px.get(i, 0) == 0:  # keyed by the index in world.objects
            continue
        uv, z = project(object_outline(obj, 0.0), optical, cam.k)
        if np.any(z <= 0.05):
            continue
        inside = visible_box(r.labels, i) if modal else image_box(uv, cam.width, cam.height)
        if inside is None:
            continue
        x0, y0, x1, y1 = inside
        boxes[i] = ((x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0)
    return View(depth.astype(np.float32), boxes)
