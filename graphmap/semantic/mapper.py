"""The semantic layer, composed: the paper's steps in order, then anchoring in the pose graph.

Per camera frame: depth fusion and projection into the map, per-class confidence cutoffs and same-frame
near-duplicate suppression (`filters`), association with the long-term list and the short-term buffer
(`memory`). Beyond the paper, a promoted object is anchored to the keyframe the robot was tracking from:
its pose relative to that keyframe is fixed, and after every optimisation of the graph the object is
re-expressed from its anchor, so a loop closure moves it with the map.

`semantic.mode` selects the behaviour (each part can also be switched on its own):

- `paper` (Table I only): box-centre depth (`projection`), pose frozen at promotion, frozen anchoring,
  no LiDAR, no negative evidence.
- `graphmap`: the footprint centre from the visible outline and the class size prior (`centre`), the outline's
  range corrected by the LiDAR (`lidar`; an elongated object cut by the image border or hidden behind an
  occluder at a box edge is placed from its LiDAR silhouette -- cut at the box's uncut edge and at a concave
  corner onto the surface it touches (`lidar.convex_part`), truncated where an occluder hides it, its seen
  sides measured (`centre.size_tolerance`) -- or else, hidden only behind occluders, from its camera outline,
  which may not reach past their ends; cut by the border without a silhouette it is a partial view: a hit that
  moves positions with the small `centre.partial_weight` and places no object alone unless the object's far
  end is seen against the background (`Outline.far_end_seen`: placed from that end); the surface of a
  confirmed object of another class -- camera outline points and LiDAR returns on it (`neighbours`) -- is not
  the object's: a silhouette ends at it, or goes on hidden behind it, and an outline that is all of it is
  looked for behind it; with the class vote (`confusion_ratio`), a sighting nearer a confirmed object of
  another class (its centre, an elongated one's spine) than to the same-class object or candidate it would
  join is that object misclassified and dropped; an elongated object's sightings carry their placements for
  every direction of its length axis, fused over the sightings by `footprint`), confirmed objects refined by a
  robust running mean of their sightings (`memory.refine_positions`; the anchor is updated with the refined
  pose, so a re-anchoring keeps it), and negative evidence removing objects that should have been seen but
  were not (`evidence`; `removed()` lists them).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from graphmap.config import Semantic
from graphmap.geometry import se2_between, se2_compose
from graphmap.records import CameraInfo, Depth, Detection, Detections, Scan
from graphmap.semantic.anchors import KeyframeSightings
from graphmap.semantic.centre import (DIRECTIONS, ROUND_RATIO, FreeRays, Outline, footprint_centre,
                                      rect_hypotheses, scale_outline, surface_above_box, surface_outline,
                                      surface_range)
from graphmap.semantic.classes import ClassVocabulary
from graphmap.semantic.evidence import NegativeEvidence, expected_visible
from graphmap.semantic.filters import filter_by_confidence, suppress_near_duplicates
from graphmap.semantic.footprint import FootprintHypotheses
from graphmap.semantic.lidar import (DepthScale, beam_cluster, beam_points, behind_surface, convex_part,
                                     corner_beams, cut_sides, lidar_scale, seed_surfaces, seen_past_end,
                                     silhouette_ends)
from graphmap.semantic.memory import FrameUpdate, SemanticMemory
from graphmap.semantic.neighbours import Neighbours, on_neighbours
from graphmap.semantic.objects import Anchor, Candidate, ConfirmedObject, ObjectObservation, RemovedObject
from graphmap.semantic.projection import planar_to_matrix, project_detections
from graphmap.trajectory import interpolate_poses

EDGE_PX = 1.5  # a box this close to the left/right image border is truncated: its extent is unknown
POSE_HISTORY = 32  # base poses kept to place the LiDAR scan in time
MAX_POSE_EXTRAPOLATION_NS = 200_000_000
FILLS_BOX = 0.6  # an outline over this fraction of its box's core columns is the detection's own surface
MIN_SIZE_RATIO = 0.6  # box width at the measured depth below this x the prior's smaller side: occluded


def _overlap(a: Detection, b: Detection) -> bool:
    """Boxes intersect."""
    return abs(a.cx - b.cx) * 2 < a.w + b.w and abs(a.cy - b.cy) * 2 < a.h + b.h


def too_near_for_its_box(outline: Outline, range_m: float, min_size_m: float) -> bool:
    """At the measured range the box's angular width would make the object narrower than MIN_SIZE_RATIO of
    its prior's smaller side: the depth is of something in front of it (a door jamb it is seen past). Boxes
    cut by the image border are not judged (their width is not the object's)."""
    if outline.truncated_left or outline.truncated_right:
        return False
    width = 2.0 * range_m * float(np.tan(0.5 * abs(outline.bearing_left - outline.bearing_right)))
    return width < MIN_SIZE_RATIO * min_size_m


def _fills_box(outline: Outline, det: Detection, scale_u: float, core: float) -> bool:
    """The outline spans most of its box's core columns: the surface is that detection's own (a plant in
    front of a TV), not something in front of it, so a smaller box may occlude a larger one with it."""
    if outline.columns is None:
        return False
    return len(np.unique(outline.columns)) >= FILLS_BOX * core * det.w * scale_u


@dataclass
class SemanticStats:
    """Counts through the steps, for the run report."""

    frames: int = 0
    detections: int = 0
    projected: int = 0
    above_cutoff: int = 0
    after_merge: int = 0
    promoted: int = 0
    expired: int = 0
    reanchored: int = 0
    lidar_fused: int = 0
    lidar_silhouettes: int = 0
    partial_views: int = 0  # elongated objects cut by the image border placed without a silhouette
    behind_unknown: int = 0  # outlines looked for behind an undetected occluder (too near for the box)
    behind_neighbour: int = 0  # outlines looked for behind a confirmed object of another class
    background_past_end: int = 0  # LiDAR silhouettes without the surface seen past the object's end
    above_box_cut: int = 0  # LiDAR silhouettes cut where their surface goes on above the box (a wall)
    behind_nearer: int = 0  # silhouette ends cut where they meet a nearer surface they go on behind (a jamb)
    removed: int = 0
    depth_scale: float = 1.0
    skipped: dict[str, int] = field(default_factory=dict)

    def skip(self, reason: str) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1


class SemanticMapper:
    """Detections in, confirmed objects (anchored to keyframes) out."""

    def __init__(self, cfg: Semantic) -> None:
        self.cfg = cfg
        self.vocabulary = ClassVocabulary(cfg.class_aliases, cfg.class_names)
        self.memory = SemanticMemory(cfg)
        self.stats = SemanticStats()
        self.depth_scale = DepthScale()
        ev = cfg.evidence
        self.evidence = NegativeEvidence(ev.dynamic_horizon_s, ev.static_horizon_s, ev.max_frame_gap_s,
                                         ev.moving_m, ev.moving_unseen_s, ev.moving_speed_mps)
        self._removed: list[RemovedObject] = []
        self._poses: deque[tuple[int, np.ndarray]] = deque(maxlen=POSE_HISTORY)
        self._keyframe_poses: dict[int, np.ndarray] = {}
        # anchored and refined: every sighting in the frame of its keyframe (see `anchors`)
        refined = cfg.anchoring == "anchored" and cfg.refine_positions
        self._sightings = KeyframeSightings() if refined else None

    # ------------------------------------------------------------------ per frame

    def add_frame(self, detections: Detections, depth: Depth, info: CameraInfo, t_base_optical: np.ndarray,
                  base_pose: np.ndarray, keyframe: int, keyframe_pose: np.ndarray,
                  scan: tuple[Scan, np.ndarray] | None = None) -> FrameUpdate:
        """One frame's detections with its aligned depth, the camera's static pose in base_link and the base
        pose at the image stamp; `keyframe` is the keyframe the base pose is tracked from; `scan` the LiDAR
        scan nearest in time with the laser's pose in base_link (for range correction), when there is one."""
        cfg = self.cfg
        detections = self.vocabulary.relabel(detections)
        base_pose = np.asarray(base_pose, float)
        t_base_optical = np.asarray(t_base_optical, float)
        self._poses.append((int(detections.stamp_ns), base_pose.copy()))
        self._keyframe_poses[int(keyframe)] = np.asarray(keyframe_pose, float).copy()
        self.stats.frames += 1
        self.stats.detections += len(detections.detections)
        if cfg.centre.enabled:
            observations = filter_by_confidence(
                self._observe(detections, depth, info, t_base_optical, base_pose, scan), cfg)
            self.stats.above_cutoff += len(observations)
        else:
            observations = project_detections(detections, depth, info, t_base_optical, base_pose, cfg.depth)
            self.stats.projected += len(observations)
            observations = filter_by_confidence(observations, cfg)
            self.stats.above_cutoff += len(observations)
        observations = suppress_near_duplicates(observations, cfg.merge_radius_m)
        self.stats.after_merge += len(observations)
        update = self.memory.update(observations, stamp_ns=detections.stamp_ns)
        self.stats.promoted += len(update.promoted)
        self.stats.expired += update.expired
        if cfg.anchoring == "anchored":
            kf_pose = np.asarray(keyframe_pose, float)
            for object_id in update.promoted:
                self._anchor(object_id, int(keyframe), kf_pose)
            if cfg.refine_positions:  # a refined pose must be carried by its anchor, or reanchor undoes it
                promoted = set(update.promoted)
                for object_id in {i for i in update.object_ids if i >= 0} - promoted:
                    if object_id in self.memory.long_term.slot_of:
                        self._update_anchor(object_id, int(keyframe), kf_pose)
                self._keep_sightings(observations, update, int(keyframe), kf_pose)
        if cfg.evidence.enabled:
            self._negative_evidence(update, depth, info, t_base_optical, base_pose, detections.stamp_ns)
        return update

    def _keep_sightings(self, observations: list[ObjectObservation], update: FrameUpdate, keyframe: int,
                        keyframe_pose: np.ndarray) -> None:
        """Each static object's sightings of this frame in the frame of the keyframe tracked from (a newly
        promoted object: its promoted position, weighing its hits)."""
        if self._sightings is None:
            return
        for object_id in update.promoted:
            obj = self.memory.get(object_id)
            if not obj.dynamic:
                self._sightings.add(object_id, keyframe, keyframe_pose, (obj.x, obj.y), float(obj.hits))
        promoted = set(update.promoted)
        huber = self.cfg.refine_huber_m
        for o, object_id in zip(observations, update.object_ids):
            if object_id >= 0 and object_id not in promoted and object_id in self._sightings:
                obj = self.memory.get(object_id)
                r = float(np.hypot(o.x - obj.x, o.y - obj.y))  # the running mean's robust weight
                self._sightings.add(object_id, keyframe, keyframe_pose, (o.x, o.y),
                                    o.weight * (1.0 if r <= huber else huber / r))

    def _anchor(self, object_id: int, keyframe: int, keyframe_pose: np.ndarray) -> None:
        obj = self.memory.get(object_id)
        relative = se2_between(keyframe_pose, np.array([obj.x, obj.y, obj.yaw]))
        self.memory.set_anchor(object_id, Anchor(keyframe, tuple(float(v) for v in relative)))

    def _update_anchor(self, object_id: int, keyframe: int, keyframe_pose: np.ndarray) -> None:
        """Re-express an object's (refined) map pose relative to its anchor keyframe's current pose (or the
        current keyframe when that pose is not known)."""
        obj = self.memory.get(object_id)
        if obj.anchor is not None and obj.anchor.keyframe in self._keyframe_poses:
            self._anchor(object_id, obj.anchor.keyframe, self._keyframe_poses[obj.anchor.keyframe])
        else:
            self._anchor(object_id, keyframe, keyframe_pose)

    def _pose_at(self, stamp_ns: int) -> np.ndarray | None:
        """Base pose at a stamp from the recent frames (interpolated, or extrapolated a little)."""
        if not self._poses:
            return None
        stamps = np.array([s for s, _ in self._poses], dtype=np.int64)
        poses = np.array([p for _, p in self._poses])
        order = np.argsort(stamps, kind="stable")
        stamps, poses = stamps[order], poses[order]
        if not stamps[0] - MAX_POSE_EXTRAPOLATION_NS <= stamp_ns <= stamps[-1] + MAX_POSE_EXTRAPOLATION_NS:
            return None
        if len(stamps) >= 2 and (stamp_ns > stamps[-1] or stamp_ns < stamps[0]):
            i, j = (len(stamps) - 2, len(stamps) - 1) if stamp_ns > stamps[-1] else (0, 1)
            span = float(stamps[j] - stamps[i])
            if span <= 0:
                return poses[j].copy()
            a = (stamp_ns - stamps[i]) / span
            delta = se2_between(poses[i], poses[j]) * a
            return se2_compose(poses[i], delta)
        return interpolate_poses(stamps, poses, np.array([stamp_ns]))[0]

    def _observe(self, detections: Detections, depth: Depth, info: CameraInfo, t_base_optical: np.ndarray,
                 base_pose: np.ndarray, scan: tuple[Scan, np.ndarray] | None) -> list[ObjectObservation]:
        """Graphmap-mode observations: footprint centres from the visible outline, LiDAR-corrected."""
        cfg, lc = self.cfg, self.cfg.lidar
        k = np.asarray(info.k, float)
        dh, dw = depth.depth_m.shape
        scale_uv = (dw / info.width, dh / info.height)
        laser_map = None
        if lc.enabled and scan is not None:
            pose = self._pose_at(int(scan[0].stamp_ns))
            if pose is not None:
                laser_map = se2_compose(pose, np.asarray(scan[1], float))
        c, s = np.cos(base_pose[2]), np.sin(base_pose[2])
        rot = np.array([[c, -s], [s, c]])
        axis = rot @ t_base_optical[:2, 2]
        yaw = float(np.arctan2(axis[1], axis[0]))
        cam_xy = rot @ t_base_optical[:2, 3] + base_pose[:2]
        cam = (float(cam_xy[0]), float(cam_xy[1]), yaw)
        base = (float(base_pose[0]), float(base_pose[1]), float(base_pose[2]))
        reach = cfg.depth.max_m + 2.0  # objects and candidates that may be in view
        names, near_map, near_rect = self.memory.static_near(base[0], base[1], reach)
        near_classes = np.array(names, dtype=object)
        near_yaw = near_rect[:, 0]
        sizes = np.array([(cfg.prior(n).length, cfg.prior(n).width) if np.isnan(r[1]) else (r[1], r[2])
                          for n, r in zip(names, near_rect)]).reshape(-1, 2)
        near_in_map = Neighbours.from_priors(near_map, sizes, near_yaw)  # and in base_link:
        near = Neighbours.from_priors((near_map - base_pose[:2]) @ rot, sizes, near_yaw - base_pose[2])
        cands = [cand for cand in self.memory.candidates
                 if (cand.x - base[0]) ** 2 + (cand.y - base[1]) ** 2 <= reach ** 2]
        out: list[ObjectObservation] = []
        kept = [d for d in detections.detections if d.score >= cfg.cutoff(d.class_id) - 1e-6]  # cut anyway
        first = [self._outline(d, depth, k, scale_uv, t_base_optical, info.width) for d in kept]
        for i, d in enumerate(kept):
            outline = first[i]
            occluders = [first[j] for j, e in enumerate(kept)
                         if j != i and first[j] is not None and e.class_id != d.class_id and _overlap(d, e)
                         and (e.w * e.h > d.w * d.h or _fills_box(first[j], e, scale_uv[0], cfg.centre.box_core))]
            if outline is not None and occluders:
                outline = self._outline(d, depth, k, scale_uv, t_base_optical, info.width, occluders)
            prior = cfg.prior(d.class_id)
            if outline is None:
                self.stats.skip("no depth in the box")
                continue
            neighbours = near.subset(near_classes != d.class_id)
            own = self._own_region(d.class_id, outline, near.subset(near_classes == d.class_id), cands,
                                   base_pose, rot)
            free = ~on_neighbours(outline.points, neighbours, own)
            if free.sum() < 3 and not free.all():
                # the surface at the box is a confirmed neighbour's (in front of part of the object): look
                # behind it, as behind a detected occluder
                behind = self._outline(d, depth, k, scale_uv, t_base_optical, info.width, [outline])
                if behind is not None and surface_range(behind) > surface_range(outline) + 1e-6:
                    outline = behind
                    free = ~on_neighbours(outline.points, neighbours, own)
                    self.stats.behind_neighbour += 1
            if 3 <= free.sum() < len(free):  # points on a confirmed neighbour (a chair at a table's end)
                outline = replace(outline, points=outline.points[free],
                                  columns=None if outline.columns is None else outline.columns[free],
                                  depths=None if outline.depths is None else outline.depths[free])
            r_surface = surface_range(outline)
            min_side = min(prior.length, prior.width)
            if too_near_for_its_box(outline, r_surface, min_side):
                # something undetected in front of the box centre (a door jamb): look behind it, as behind
                # a detected occluder
                behind = self._outline(d, depth, k, scale_uv, t_base_optical, info.width, [outline])
                if behind is not None and surface_range(behind) > r_surface + 1e-6:
                    outline, r_surface = behind, surface_range(behind)
                    self.stats.behind_unknown += 1
            if not cfg.depth.min_m - 1e-6 <= r_surface <= cfg.depth.max_m + 1e-6:
                self.stats.skip("outside the depth gate")
                continue
            if too_near_for_its_box(outline, r_surface, min_side):
                self.stats.skip("depth too near for the box's size (occluded)")
                continue
            self.stats.projected += 1
            global_factor = self.depth_scale.factor if lc.enabled else 1.0
            outline = scale_outline(outline, global_factor)
            beams_agree = np.zeros(0, np.int64)
            if laser_map is not None:
                assert scan is not None
                factor, raw, beams_agree = lidar_scale(
                    outline.points, outline.origin, base_pose, laser_map, scan[0], lc.depth_sigma_per_m2,
                    lc.depth_scale_sigma, lc.lidar_sigma_m, lc.gate_m, lc.gate_sigma, lc.beams,
                    min_fraction=lc.min_agree_fraction)
                if factor is not None:
                    outline = scale_outline(outline, factor)
                    self.depth_scale.add(raw * global_factor)
                    self.stats.lidar_fused += 1
            elongated = prior.length >= ROUND_RATIO * prior.width
            weight, places, direction_weight = 1.0, True, None
            if elongated and (outline.truncated_left or outline.truncated_right):
                # the camera sees part of it: take its silhouette in the LiDAR plane, which the border
                # does not cut; without one, a side hidden behind an occluder is bounded by the
                # occluder's end, one cut by the border only by the border (a partial view)
                above = partial(surface_above_box, depth.depth_m, (d.cx, d.cy, d.w, d.h), k, scale_uv,
                                t_base_optical, scale=global_factor)  # does the surface go on above the box?
                # up to the largest size its sightings may agree on (a 1.4 m TV with the 1.0 m prior is no
                # wall) along the face the camera sees, the prior's round a corner out of its view
                largest = float(np.hypot(prior.length * max(cfg.placement_scales()),
                                         prior.width * max(cfg.placement_width_scales())))
                silhouette = self._lidar_outline(scan, beams_agree, laser_map, base_pose, outline,
                                                 (float(np.hypot(prior.length, prior.width)), largest),
                                                 neighbours, own, above)
                if silhouette is not None:
                    outline = silhouette
                elif outline.border_cut and cfg.centre.partial_weight > 0:
                    # placed from the end it shows; alone it places an object only if that is seen to end
                    weight, places = cfg.centre.partial_weight, outline.far_end_seen
                    direction_weight = max(weight, cfg.centre.partial_direction_weight)
                    self.stats.partial_views += 1
                elif outline.border_cut:
                    self.stats.skip("elongated object cut by the image border, no LiDAR silhouette")
                    continue
            hypotheses = None
            if elongated and cfg.centre.joint_orientation and len(outline.points) >= 3:
                # lengths other than the prior's only count in the joint footprint, which refines objects
                scales, widths = cfg.placement_scales(), cfg.placement_width_scales()
                costs, centres = rect_hypotheses(outline, prior.length, prior.width,
                                                 cfg.centre.size_tolerance, float(base_pose[2]), scales,
                                                 cfg.centre.length_penalty_m, widths)
                hypotheses = FootprintHypotheses(costs, centres @ rot.T + base_pose[:2])
                # the sighting's own centre: its best placement at the prior's size (one view's size is
                # ill-conditioned seen obliquely; the object's sightings agree on one, `footprint`)
                unit = (int(np.argmin(np.abs(np.asarray(widths) - 1.0))) * len(scales)
                        + int(np.argmin(np.abs(np.asarray(scales) - 1.0))))
                at_prior = slice(DIRECTIONS * unit, DIRECTIONS * (unit + 1))
                centre_b = centres[at_prior][int(np.argmin(costs[at_prior]))]
            else:
                centre_b = footprint_centre(outline, prior.length, prior.width, cfg.centre.size_tolerance,
                                            prior.round, prior.box)
            if centre_b is None:
                self.stats.skip("no footprint fit (box truncated by the image border)")
                continue
            centre_m = rot @ centre_b + base_pose[:2]
            out.append(ObjectObservation(
                stamp_ns=detections.stamp_ns, class_id=d.class_id, score=float(d.score),
                x=float(centre_m[0]), y=float(centre_m[1]), yaw=yaw, range_m=float(surface_range(outline)),
                bearing_rad=float(np.arctan2(centre_b[1], centre_b[0])), box=(d.cx, d.cy, d.w, d.h),
                camera_pose=cam, base_pose=base, weight=weight, places_object=places,
                direction_weight=direction_weight, hypotheses=hypotheses))
        self.stats.depth_scale = self.depth_scale.factor
        if cfg.confusion_ratio > 0 and len(names):
            out = self._not_nearer_another_class(out, near_classes, near_in_map)
        return out

    def _not_nearer_another_class(self, observations: list[ObjectObservation], near_classes: np.ndarray,
                                  near: Neighbours) -> list[ObjectObservation]:
        """Class vote for sightings: one that would be associated (a same-class confirmed object or candidate
        within the reuse radius) but lies nearer a confirmed object of another class is that object
        misclassified (a table's box labelled chair), not a sighting of the first. Distances are to the
        objects' centres, to an elongated object's spine where its footprint is agreed (`neighbours`): a
        table's end is as near the table as its middle (near = map frame)."""
        kept = []
        candidates = self.memory.candidates
        for o in observations:
            d = near.spine_distance(np.array([[o.x, o.y]]))[0]
            same = near_classes == o.class_id
            d_same = min(d[same].tolist() + [float(np.hypot(c.x - o.x, c.y - o.y)) for c in candidates
                                             if c.class_id == o.class_id], default=np.inf)
            d_other = min(d[~same].tolist(), default=np.inf)
            if d_other < d_same <= self.cfg.reuse_radius_m:
                self.stats.skip("nearer a confirmed object of another class (misclassified)")
                continue
            kept.append(o)
        return kept

    def _own_region(self, class_id: str, outline: Outline, same: Neighbours, cands: list[Candidate],
                    base_pose: np.ndarray, rot: np.ndarray) -> Neighbours | None:
        """The detection's own object, where known (in base_link; `rot` turns base_link into the map): the
        confirmed same-class object nearest the outline, else an elongated class's nearest candidate with its
        sightings' agreed footprint -- within the reuse radius plus half the prior's diagonal of the
        outline's mean point."""
        if len(outline.points) == 0:
            return None
        prior = self.cfg.prior(class_id)
        reach = self.cfg.reuse_radius_m + 0.5 * float(np.hypot(prior.length, prior.width))
        mid = outline.points.mean(axis=0)
        if len(same):
            dist = np.hypot(*(same.centres - mid).T)
            j = int(np.argmin(dist))
            if dist[j] <= reach:
                return same.subset(np.array([j]))
        if prior.length < ROUND_RATIO * prior.width:
            return None
        mid_map = rot @ mid + base_pose[:2]
        mine = [(float(np.hypot(cand.x - mid_map[0], cand.y - mid_map[1])), k) for k, cand in enumerate(cands)
                if cand.class_id == class_id]
        if not mine or min(mine)[0] > reach:
            return None
        placed = self.memory.candidate_footprint(cands[min(mine)[1]])
        if placed is None:
            return None
        x, y, fp = placed
        rel = np.array([[x - base_pose[0], y - base_pose[1]]]) @ rot
        return Neighbours.from_priors(rel, np.array([[fp.length, fp.width]]),
                                      np.array([fp.yaw - base_pose[2]]))

    def _outline(self, d: Detection, depth: Depth, k: np.ndarray, scale_uv: tuple[float, float],
                 t_base_optical: np.ndarray, width: int,
                 occluders: list[Outline | None] | None = None) -> Outline | None:
        cc, prior = self.cfg.centre, self.cfg.prior(d.class_id)
        return surface_outline(depth.depth_m, (d.cx, d.cy, d.w, d.h), k, scale_uv, t_base_optical, cc.box_core,
                               cc.near_quantile, float(np.hypot(prior.length, prior.width)) + cc.surface_band_m,
                               width, EDGE_PX, occluders=occluders, cut=d.cut)

    def _lidar_outline(self, scan: tuple[Scan, np.ndarray] | None, seeds: np.ndarray,
                       laser_map: np.ndarray | None, base_pose: np.ndarray, outline: Outline,
                       diagonals: tuple[float, float], neighbours: Neighbours | None = None,
                       own: Neighbours | None = None,
                       above: Callable[[np.ndarray], np.ndarray] | None = None) -> Outline | None:
        """The object's LiDAR silhouette (beams connected to those agreeing with the camera outline) as an
        outline in base_link at the image stamp, cut at the box's uncut edge (the detector says the object
        ends there; beyond it lies what the object touches, e.g. a wall). A silhouette end hidden by
        something nearer is truncated there, up to where the occluder's shadow ends. None with fewer than
        5 beams or when it reaches farther from the agreeing beams than the largest size's diagonal (the
        second of `diagonals`), or than the prior's (the first) and turns a corner out of the camera's view
        (it may be what the object touches there). Returns on `neighbours` (confirmed objects of other
        classes, in base_link) are not the object's: it ends at them, or goes on behind a nearer one. Nor
        are agreeing beams on a surface that is seen past the end of a nearer one and goes on past the box's
        uncut edge (the background in the box's slack), nor those whose surface goes on above the box's top
        in the depth image (`above`: a wall the box overlaps); where the silhouette meets such a wall, the
        object ends, or goes on behind it if the wall is in front. The wall's returns are kept as free space
        (`Outline.free`): the object does not hide them."""
        if scan is None or laser_map is None or len(seeds) < 3:
            return None
        cb, sb = np.cos(base_pose[2]), np.sin(base_pose[2])
        to_base = np.array([[cb, -sb], [sb, cb]])
        c, s = np.cos(laser_map[2]), np.sin(laser_map[2])
        blocked = None
        if neighbours is not None and len(neighbours):
            with np.errstate(invalid="ignore"):  # beams without a return (inf) are on no neighbour
                every = beam_points(scan[0], np.arange(len(scan[0].ranges))) @ np.array([[c, -s], [s, c]]).T
                every = np.nan_to_num((every + laser_map[:2] - base_pose[:2]) @ to_base, nan=1e9, posinf=1e9,
                                      neginf=1e9)
            blocked = on_neighbours(every, neighbours, own)
            seeds = seeds[~blocked[seeds]]
            if len(seeds) < 3:
                return None
        tol = max(0.05, 4.0 * self.cfg.lidar.lidar_sigma_m)  # a line's tolerance: a few sigma of the noise
        diagonal, largest = diagonals
        cluster = dict(max_beams=len(scan[0].ranges), max_extent_m=largest + 0.1, blocked=blocked,
                       line_tol_m=tol)
        idx = beam_cluster(scan[0], seeds, **cluster)
        if len(idx) < 5:
            return None
        mid = outline.bearing_centre
        rot_laser = np.array([[c, -s], [s, c]])

        def camera_bearings(pts_map: np.ndarray) -> np.ndarray:
            rel = (pts_map - base_pose[:2]) @ to_base - outline.origin
            return mid + (np.arctan2(rel[:, 1], rel[:, 0]) - mid + np.pi) % (2 * np.pi) - np.pi

        margin = 1.5 * abs(scan[0].angle_increment)
        uncut = None  # the side of the box's uncut edge (0 left, 1 right)
        if outline.truncated_right != outline.truncated_left:
            uncut = 0 if outline.truncated_right else 1

        def beyond_edge(ang: np.ndarray) -> np.ndarray:  # camera bearings beyond the box's uncut edge
            return ang > outline.bearing_left + margin if uncut == 0 else ang < outline.bearing_right - margin

        def past_edge(beams: np.ndarray) -> np.ndarray:
            return beyond_edge(camera_bearings(beam_points(scan[0], beams) @ rot_laser.T + laser_map[:2]))

        if uncut is not None:
            # the box goes on a little past the object's end: what the camera sees there is behind it, a
            # surface (a wall) seen past the object's end that goes on beyond the box edge, not the object
            surfaces = seed_surfaces(scan[0], seeds, **cluster)
            behind = [a for a in surfaces if past_edge(a).any()
                      and any(seen_past_end(scan[0], a, b) for b in surfaces if b is not a)]
            if behind and len(behind) < len(surfaces):
                seeds = seeds[~np.isin(seeds, np.concatenate(behind))]
                idx = beam_cluster(scan[0], seeds, **cluster)
                self.stats.background_past_end += 1
                if len(idx) < 5:
                    return None
        pts_laser = beam_points(scan[0], idx)
        pts_map = pts_laser @ rot_laser.T + laser_map[:2]
        pts_base = (pts_map - base_pose[:2]) @ to_base
        ang = camera_bearings(pts_map)
        keep = np.ones(len(idx), bool)
        if uncut is not None:
            keep = ~beyond_edge(ang)
        # not round a corner onto the wall it touches
        convex, corners = convex_part(scan[0], idx, seeds, tol_m=tol)
        keep &= convex
        if keep.sum() < 5:
            return None
        box_cut = uncut is not None and not keep.all()
        junctions: list[tuple[int, np.ndarray]] = []
        wall = np.zeros(len(idx), bool)  # a surface going on above the box's top: a wall the box overlaps
        if above is not None:
            wall = above(pts_base) & keep
        if wall.any():
            keep, junctions = self._below_box_top(idx, keep, seeds, wall)
            if keep.sum() < 5:
                return None
        seed_mean = beam_points(scan[0], seeds).mean(axis=0)
        reach = float(np.max(np.linalg.norm(pts_laser[keep] - seed_mean, axis=1)))
        if reach > largest or (reach > diagonal and self._turns_out_of_view(scan[0], idx[keep], ang[keep],
                                                                            outline, tol)):
            # connected to something larger than the object (a wall, a neighbour); larger than the prior,
            # it is the object's own only along the face the camera sees: round a corner out of its view it
            # may be what the object touches (a couch seen end-on past the end of a wall in front of it)
            return None
        free = None if not wall.any() else FreeRays(  # the wall is seen through where the object is not
            (laser_map[:2] - base_pose[:2]) @ to_base, pts_base[wall],
            scan[0].ranges[idx[wall]] * abs(scan[0].angle_increment))
        left, right = float(ang[keep].max()), float(ang[keep].min())
        shadows: tuple[list[float], list[float]] = ([], [])  # per side (left, right)
        known = [False, False]
        if box_cut:
            known[uncut] = True  # cut at the box edge: the object ends there

        def side_of(beam: int) -> int:  # 0: the left end of the kept silhouette, 1: the right one
            a = ang[int(np.searchsorted(idx, beam))]
            return 0 if abs(a - left) < abs(a - right) else 1

        # where it was cut at a corner onto another surface, or where a wall going on above the box begins,
        # the object ends, or -- that surface in front of it (a door jamb) -- may go on behind it
        meets = [(beam, *cut_sides(scan[0], idx, keep, beam)) for beam in corners]
        meets += [(i, cut_sides(scan[0], idx, keep, i)[0], wall_beams) for i, wall_beams in junctions]
        in_front = 2.0 * self.cfg.lidar.lidar_sigma_m  # a return this far behind a surface's line is hidden
        for beam, own, other in meets:
            side = side_of(beam)
            known[side] = True
            if behind_surface(scan[0], own, other, in_front):
                shadows[side].append(self._past_nearer(outline, side))
                self.stats.behind_nearer += 1
        for end in silhouette_ends(scan[0], idx, blocked=blocked):
            i = int(np.searchsorted(idx, end.beam))
            if not keep[i]:
                continue  # cut off at the box edge
            side = side_of(end.beam)
            known[side] = known[side] or end.kind != "open"
            if end.kind != "occluded":
                continue
            # the object may go on behind the occluder, up to where its shadow ends (the point there at the
            # end's range, seen from the camera)
            a_map = laser_map[2] + end.shadow_rad
            r_end = float(scan[0].ranges[end.beam])
            at_shadow = laser_map[:2] + r_end * np.array([np.cos(a_map), np.sin(a_map)])
            shadows[side].append(float(camera_bearings(at_shadow[None])[0]))
        self.stats.lidar_silhouettes += 1
        return Outline(pts_base[keep], outline.origin, left, right,
                       float(np.mean(ang[keep])), bool(shadows[0]), bool(shadows[1]),
                       reach_left=max(shadows[0], default=np.inf),
                       reach_right=min(shadows[1], default=-np.inf), ends_seen=known[0] and known[1],
                       occluded_left=bool(shadows[0]), occluded_right=bool(shadows[1]), free=free,
                       noise_m=self.cfg.lidar.lidar_sigma_m)

    @staticmethod
    def _past_nearer(outline: Outline, side: int) -> float:
        """How far (camera bearing) an object may go on behind a nearer surface on `side` (0 left, 1 right)
        of its silhouette: up to the box's edge, without bound where the box is cut there."""
        cut = (outline.truncated_left, outline.truncated_right)[side]
        return (np.inf, -np.inf)[side] if cut else (outline.bearing_left, outline.bearing_right)[side]

    @staticmethod
    def _turns_out_of_view(scan: Scan, idx: np.ndarray, ang: np.ndarray, outline: Outline, tol_m: float
                           ) -> bool:
        """Whether the silhouette `idx` (its camera bearings `ang`) turns a corner (`lidar.corner_beams`,
        within `tol_m`) beyond a side of the box the image border cuts: out of the camera's view."""
        left_cut, right_cut = outline.border_sides
        at = ang[np.searchsorted(idx, corner_beams(scan, idx, tol_m=tol_m))]
        return bool((left_cut and np.any(at > outline.bearing_left))
                    or (right_cut and np.any(at < outline.bearing_right)))

    def _below_box_top(self, idx: np.ndarray, keep: np.ndarray, seeds: np.ndarray, tall: np.ndarray
                       ) -> tuple[np.ndarray, list[tuple[int, np.ndarray]]]:
        """The silhouette `idx` (kept: `keep`) without the beams whose surface goes on above the box's top
        (`tall`, some of `keep`: a wall the box overlaps): the run between such beams that holds the most
        seeds, and the junctions where it meets them (its end beam, the tall run's beams beyond it, nearest
        first)."""
        self.stats.above_box_cut += 1
        label = np.cumsum(tall)
        own = keep & ~tall
        in_seeds = np.isin(idx, seeds) & own
        if not in_seeds.any():
            return np.zeros_like(keep), []
        best = int(np.argmax(np.bincount(label[in_seeds])))
        kept = own & (label == best)
        pos = np.flatnonzero(kept)
        junctions = []
        for p, step in ((pos[0], -1), (pos[-1], 1)):
            q = p + step
            run = []
            while 0 <= q < len(idx) and tall[q]:
                run.append(int(idx[q]))
                q += step
            if run:
                junctions.append((int(idx[p]), np.array(run, np.int64)))
        return kept, junctions

    def _negative_evidence(self, update: FrameUpdate, depth: Depth, info: CameraInfo,
                           t_base_optical: np.ndarray, base_pose: np.ndarray, stamp_ns: int) -> None:
        objects = self.memory.objects()
        if not objects:
            return
        ev, cfg = self.cfg.evidence, self.cfg
        dh, dw = depth.depth_m.shape
        xy = np.array([(o.x, o.y) for o in objects])
        half = np.array([0.5 * cfg.prior(o.class_id).width for o in objects])
        expected = expected_visible(xy, half, planar_to_matrix(base_pose) @ t_base_optical,
                                    np.asarray(info.k, float), info.width, depth.depth_m,
                                    (dw / info.width, dh / info.height), cfg.depth.min_m,
                                    min(cfg.depth.max_m, ev.max_range_m), ev.edge_margin_px,
                                    ev.occlusion_margin_m)
        detected = {i for i in update.object_ids if i >= 0}
        for object_id, reason in self.evidence.update(objects, detected, expected, stamp_ns):
            self._removed.append(RemovedObject(self.memory.remove(object_id, reason), int(stamp_ns), reason))
            if self._sightings is not None:
                self._sightings.drop(object_id)
            self.stats.removed += 1

    # ------------------------------------------------------------------ graph and output

    def reanchor(self, keyframe_poses: np.ndarray) -> None:
        """Re-express every anchored object from its keyframe's current pose (after an optimisation); with
        refined positions, a static object moves with all the keyframes it was seen from (`anchors`) and
        its anchor is re-expressed there."""
        if self.cfg.anchoring != "anchored":
            return
        keyframe_poses = np.asarray(keyframe_poses, float)
        old_poses = self._keyframe_poses
        self._keyframe_poses = {i: p.copy() for i, p in enumerate(keyframe_poses)}
        for obj in self.memory.objects():
            if obj.anchor is None or obj.anchor.keyframe >= len(keyframe_poses):
                continue
            kf_pose = keyframe_poses[obj.anchor.keyframe]
            x, y, yaw = obj.anchor.map_pose(kf_pose)
            shift = (None if self._sightings is None
                     else self._sightings.shift(obj.id, old_poses, keyframe_poses))
            if shift is not None:
                x, y = obj.x + float(shift[0]), obj.y + float(shift[1])
                self.memory.set_anchor(obj.id, Anchor(obj.anchor.keyframe, tuple(
                    float(v) for v in se2_between(kf_pose, np.array([x, y, yaw])))))
            self.memory.move(obj.id, float(x), float(y), float(yaw))
            self.stats.reanchored += 1

    def objects(self) -> list[ConfirmedObject]:
        return self.memory.objects()

    def removed(self) -> list[RemovedObject]:
        """Objects dropped by negative evidence, in order of removal (their last state, stamp, reason)."""
        return list(self._removed)
