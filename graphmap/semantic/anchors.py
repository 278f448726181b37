"""Objects anchored to every keyframe they were seen from (graphmap mode, refined positions).

A confirmed object is tied to its anchor keyframe by a fixed relative pose (`objects.Anchor`); a loop
closure that moves that keyframe moves the object with it. An object seen over a long traverse, or on
several visits, was seen from many keyframes, though, and each sighting is only as good as the pose of
the keyframe it was made from. Here every sighting is kept in the frame of the keyframe the robot was
tracked from (summed per keyframe: one entry per object and keyframe, each sighting with its robust
weight), and an optimisation moves the object by the weighted mean of how far it moved its sightings:
the part seen before a loop closure is corrected with the keyframes it was seen from, the part seen
after it is already in the corrected map. An unmoved graph leaves the object where it is.
"""

from __future__ import annotations

import numpy as np

from graphmap.geometry import se2_between, se2_compose


def _place(poses: np.ndarray, local: np.ndarray) -> np.ndarray:
    """Map points of keyframe-frame points `local` (n, 2) at keyframe `poses` (n, 3)."""
    return se2_compose(poses, np.column_stack([local, np.zeros(len(local))]))[:, :2]


class KeyframeSightings:
    """Per object and keyframe: the weighted sum of its sightings' positions in that keyframe's frame."""

    def __init__(self) -> None:
        self._sums: dict[int, dict[int, np.ndarray]] = {}  # object -> keyframe -> [w x, w y, w]

    def add(self, object_id: int, keyframe: int, keyframe_pose: np.ndarray, xy: tuple[float, float],
            weight: float) -> None:
        """One sighting at map `xy` (weight `weight`), made tracking from `keyframe` at `keyframe_pose`."""
        if weight <= 0:
            return
        local = se2_between(keyframe_pose, np.array([xy[0], xy[1], 0.0]))[:2]
        per_kf = self._sums.setdefault(int(object_id), {})
        acc = per_kf.setdefault(int(keyframe), np.zeros(3))
        acc += weight * np.array([local[0], local[1], 1.0])

    def drop(self, object_id: int) -> None:
        self._sums.pop(int(object_id), None)

    def __contains__(self, object_id: int) -> bool:
        return int(object_id) in self._sums

    def shift(self, object_id: int, old_poses: dict[int, np.ndarray],
              new_poses: np.ndarray) -> np.ndarray | None:
        """How far the keyframes' move from `old_poses` (keyframe -> pose the sightings were last placed
        with) to `new_poses` (n, 3) moves the object: the weighted mean move of its sightings; None without
        a sighting from a keyframe known in both."""
        per_kf = self._sums.get(int(object_id))
        if not per_kf:
            return None
        kfs = [k for k in per_kf if k in old_poses and 0 <= k < len(new_poses)]
        if not kfs:
            return None
        acc = np.array([per_kf[k] for k in kfs])
        local = acc[:, :2] / acc[:, 2:3]
        old = np.array([old_poses[k] for k in kfs])
        moved = _place(np.asarray(new_poses, float)[kfs], local) - _place(old, local)
        return (acc[:, 2:3] * moved).sum(axis=0) / acc[:, 2].sum()
