"""The semantic layer, composed: the paper's steps in order, then anchoring in the pose graph.

Per camera frame: depth fusion and projection into the map (`projection`), per-class confidence cutoffs and
same-frame near-duplicate suppression (`filters`), association with the long-term list and the short-term
buffer (`memory`). Beyond the paper, a promoted object is anchored to the keyframe the robot was tracking
from: its pose relative to that keyframe is fixed, and after every optimisation of the graph the object is
re-expressed from its anchor, so a loop closure moves it with the map. `anchoring: frozen` keeps the paper's
behaviour (the map-frame pose never changes) for comparison.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graphmap.config import Semantic
from graphmap.geometry import se2_between, se2_compose
from graphmap.records import CameraInfo, Depth, Detections, Scan
from graphmap.semantic.filters import filter_by_confidence, suppress_near_duplicates
from graphmap.semantic.memory import FrameUpdate, SemanticMemory
from graphmap.semantic.objects import Anchor, ConfirmedObject
from graphmap.semantic.projection import project_detections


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
    skipped: dict[str, int] = field(default_factory=dict)

    def skip(self, reason: str) -> None:
        self.skipped[reason] = self.skipped.get(reason, 0) + 1


class SemanticMapper:
    """Detections in, confirmed objects (anchored to keyframes) out."""

    def __init__(self, cfg: Semantic) -> None:
        self.cfg = cfg
        self.memory = SemanticMemory(cfg)
        self.stats = SemanticStats()

    def add_frame(self, detections: Detections, depth: Depth, info: CameraInfo, t_base_optical: np.ndarray,
                  base_pose: np.ndarray, keyframe: int, keyframe_pose: np.ndarray,
                  scan: tuple[Scan, np.ndarray] | None = None) -> FrameUpdate:
        """One frame's detections with its aligned depth, the camera's static pose in base_link and the base
        pose at the image stamp; `keyframe` is the keyframe the base pose is tracked from; `scan` the LiDAR
        scan nearest in time with the laser's pose in base_link (for range correction), when there is one."""
        self.stats.frames += 1
        self.stats.detections += len(detections.detections)
        observations = project_detections(detections, depth, info, t_base_optical, base_pose, self.cfg.depth)
        self.stats.projected += len(observations)
        observations = filter_by_confidence(observations, self.cfg)
        self.stats.above_cutoff += len(observations)
        observations = suppress_near_duplicates(observations, self.cfg.merge_radius_m)
        self.stats.after_merge += len(observations)
        update = self.memory.update(observations, stamp_ns=detections.stamp_ns)
        self.stats.promoted += len(update.promoted)
        self.stats.expired += update.expired
        if self.cfg.anchoring == "anchored":
            for object_id in update.promoted:
                obj = self.memory.get(object_id)
                relative = se2_between(np.asarray(keyframe_pose, float), np.array([obj.x, obj.y, obj.yaw]))
                self.memory.set_anchor(object_id, Anchor(keyframe, tuple(float(v) for v in relative)))
        return update

    def reanchor(self, keyframe_poses: np.ndarray) -> None:
        """Re-express every anchored object from its keyframe's current pose (after an optimisation)."""
        if self.cfg.anchoring != "anchored":
            return
        for obj in self.memory.objects():
            if obj.anchor is None or obj.anchor.keyframe >= len(keyframe_poses):
                continue
            x, y, yaw = se2_compose(keyframe_poses[obj.anchor.keyframe], np.asarray(obj.anchor.relative, float))
            self.memory.move(obj.id, float(x), float(y), float(yaw))
            self.stats.reanchored += 1

    def objects(self) -> list[ConfirmedObject]:
        return self.memory.objects()
