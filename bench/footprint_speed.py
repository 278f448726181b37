"""Cost of placing an elongated object's footprint rectangle against one sighting's outline.

    .venv/bin/python bench/footprint_speed.py [--views 24] [--passes 7]

Renders a bench, a dining table and a couch (their class priors) with the simulator's camera from a ring of
viewpoints (2-5 m, every bearing, facing the object, depth noise as the simulated D435's), takes each
detection's surface outline as the mapper does, and times `centre.rect_hypotheses` with the configured
placement (`centre.length_scales` x `centre.width_scales` x `DIRECTIONS` hypotheses, size tolerance, length
penalty). Prints the
median ms per sighting over the passes.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from graphmap.config import Centre, load_config
from graphmap.semantic.centre import DIRECTIONS, Outline, rect_hypotheses, surface_outline
from graphmap.sim.camera import CameraModel
from graphmap.sim.sensors import mounting_from_config
from graphmap.sim.views import camera_view
from graphmap.sim.world import WorldObject

def outline_from(obj: WorldObject, base_pose: np.ndarray, cam: CameraModel, t_bo: np.ndarray, cc: Centre,
                 rng: np.random.Generator) -> Outline | None:
    """The outline of `obj` seen by a level camera on a robot at `base_pose` (None: not in view)."""
    view = camera_view([obj], base_pose, t_bo, cam, rng)
    if 0 not in view.boxes:
        return None
    return surface_outline(view.depth, view.boxes[0], cam.k, (1.0, 1.0), t_bo, cc.box_core, cc.near_quantile,
                           float(np.hypot(obj.length, obj.width)) + cc.surface_band_m, cam.width)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--views", type=int, default=24, help="viewpoints per object")
    ap.add_argument("--passes", type=int, default=7)
    args = ap.parse_args()
    cfg = load_config().semantic
    scales, widths = cfg.placement_scales(), cfg.placement_width_scales()
    cam, t_bo = CameraModel(), mounting_from_config(load_config()).base_to_optical
    rng = np.random.default_rng(0)
    sightings = []
    for i, cls in enumerate(("bench", "dining table", "couch")):
        prior = cfg.prior(cls)
        obj = WorldObject(i, cls, 0.0, 0.0, 0.3, "box", float(np.hypot(prior.length, prior.width) / 2),
                          prior.length, prior.width, 0.8, (120, 120, 120))
        for k in range(args.views):
            bearing, dist = 2 * np.pi * k / args.views, rng.uniform(2.0, 5.0)
            pose = np.array([dist * np.cos(bearing), dist * np.sin(bearing), bearing + np.pi])
            outline = outline_from(obj, pose, cam, t_bo, cfg.centre, rng)
            if outline is not None and len(outline.points) >= 3:
                sightings.append((outline, prior.length, prior.width, float(pose[2])))
    place = lambda o, length, width, yaw: rect_hypotheses(o, length, width, cfg.centre.size_tolerance, yaw,
                                                          scales, cfg.centre.length_penalty_m, widths)
    for s in sightings:
        place(*s)  # warm-up
    per_pass = []
    for _ in range(args.passes):
        t0 = time.perf_counter()
        for s in sightings:
            place(*s)
        per_pass.append((time.perf_counter() - t0) / len(sightings))
    points = np.median([len(s[0].points) for s in sightings])
    print(f"{len(sightings)} sightings (median {points:.0f} outline points), {len(scales)} lengths x "
          f"{len(widths)} widths x {DIRECTIONS} directions: rect_hypotheses median "
          f"{1e3 * np.median(per_pass):.2f} ms per sighting ({args.passes} passes)")


if __name__ == "__main__":
    main()
