"""The surfaces of confirmed neighbours in an outline (graphmap mode).

A detection's outline (or LiDAR silhouette) often takes in the surface of a confirmed object of another
class next to it: a chair at a table's end, a refrigerator standing in front of part of a TV, its side face
within the TV's depth band. Such points are not the detection's object. A point is surely a neighbour's
within its core, the disc of half its prior's smaller side (+ `NEIGHBOUR_MARGIN_M`) around its centre:
inside its footprint whatever its orientation. A neighbour's face reaches farther, up to its corners, so
the run of consecutive points (steps of at most `NEIGHBOUR_GAP_M`) that enters a core is the neighbour's
as far as it stays in the neighbour's outer region: its agreed footprint rectangle (`footprint`), else the
disc of half its prior's diagonal (+ margin). A surface of the detection's own object that merely passes
near a neighbour's corner never enters the core and stays; one that touches the neighbour (a table's end
at a chair) stays where it lies in the own object's outer region, when the detection's object is known
(confirmed, or an elongated candidate whose sightings agree on a footprint).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

NEIGHBOUR_MARGIN_M = 0.05  # core and outer regions grow by this (estimate and depth noise)
NEIGHBOUR_GAP_M = 0.2  # consecutive outline points this close are one surface (a face seen obliquely)


@dataclass(frozen=True, slots=True)
class Neighbours:
    """Confirmed objects near the robot, all in one frame (base_link for outlines, the map for the class
    vote): centres (m, 2), core radii (m,), and outer regions: the rectangle of half extents `half` (m, 2)
    (along, across its length axis at `yaw` (m,)) where `yaw` is finite, else the disc of radius `outer_r`
    (m,). Sizes are the class priors', at an agreed footprint's length."""

    centres: np.ndarray
    core_r: np.ndarray
    yaw: np.ndarray
    half: np.ndarray
    outer_r: np.ndarray

    @classmethod
    def empty(cls) -> Neighbours:
        return cls(np.zeros((0, 2)), np.zeros(0), np.zeros(0), np.zeros((0, 2)), np.zeros(0))

    @classmethod
    def from_priors(cls, centres: np.ndarray, sizes: np.ndarray, yaw: np.ndarray) -> Neighbours:
        """From prior sizes (m, 2) (length >= width) and footprint yaws (NaN: none agreed on) [rad], all
        in one frame."""
        sizes = np.asarray(sizes, float).reshape(-1, 2)
        return cls(np.asarray(centres, float).reshape(-1, 2), 0.5 * sizes.min(axis=1) + NEIGHBOUR_MARGIN_M,
                   np.asarray(yaw, float).reshape(-1), 0.5 * sizes + NEIGHBOUR_MARGIN_M,
                   0.5 * np.hypot(sizes[:, 0], sizes[:, 1]) + NEIGHBOUR_MARGIN_M)

    def __len__(self) -> int:
        return len(self.core_r)

    def subset(self, mask: np.ndarray) -> Neighbours:
        return Neighbours(self.centres[mask], self.core_r[mask], self.yaw[mask], self.half[mask],
                          self.outer_r[mask])

    def in_core(self, points: np.ndarray) -> np.ndarray:
        """(n, m): point i is within neighbour j's core disc."""
        d2 = ((points[:, None, :] - self.centres[None, :, :]) ** 2).sum(axis=2)
        return d2 <= self.core_r[None, :] ** 2

    def _along_across(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(n, m) coordinates of point i along and across neighbour j's footprint length axis (the map's x
        axis where no footprint is agreed)."""
        d = points[:, None, :] - self.centres[None, :, :]
        yaw = np.nan_to_num(self.yaw)
        c, s = np.cos(yaw), np.sin(yaw)
        return d[..., 0] * c + d[..., 1] * s, -d[..., 0] * s + d[..., 1] * c

    def spine_distance(self, points: np.ndarray) -> np.ndarray:
        """(n, m): distance from point i to neighbour j's spine -- the segment of its footprint's length axis
        as far as the core disc stays inside (its centre where no footprint is agreed)."""
        along, across = self._along_across(points)
        reach = np.where(np.isfinite(self.yaw), np.maximum(self.half[:, 0] - self.half[:, 1], 0.0), 0.0)
        return np.hypot(np.maximum(np.abs(along) - reach, 0.0), across)

    def in_outer(self, points: np.ndarray) -> np.ndarray:
        """(n, m): point i is within neighbour j's outer region."""
        along, across = self._along_across(points)
        rect = (np.abs(along) <= self.half[:, 0]) & (np.abs(across) <= self.half[:, 1])
        disc = along ** 2 + across ** 2 <= self.outer_r ** 2
        return np.where(np.isfinite(self.yaw)[None, :], rect, disc)


def on_neighbours(points: np.ndarray, neighbours: Neighbours, own: Neighbours | None = None,
                  gap_m: float = NEIGHBOUR_GAP_M) -> np.ndarray:
    """Mask of the points (n, 2), in outline order (by bearing), that are a neighbour's surface: within its
    core, or in a run of consecutive points (steps <= `gap_m`) within its outer region that enters its
    core -- except where that run crosses into `own`'s outer region (the detection's own object, where it is
    known: a table's end beside a chair is the table's)."""
    n = len(points)
    if len(neighbours) == 0 or n == 0:
        return np.zeros(n, bool)
    core = neighbours.in_core(points)
    hit = np.flatnonzero(core.any(axis=0))
    if len(hit) == 0:
        return np.zeros(n, bool)
    outer = neighbours.subset(hit).in_outer(points) | core[:, hit]
    near = np.hypot(*np.diff(points, axis=0).T) <= gap_m
    linked = outer[:-1] & outer[1:] & near[:, None]  # (n-1, k): i and i+1 on one run in j's region
    run = np.vstack([np.zeros((1, len(hit)), np.int64), np.cumsum(~linked, axis=0)])  # run label per point
    on = np.zeros(n, bool)
    for j in range(len(hit)):
        runs = np.unique(run[core[:, hit[j]], j])
        on |= outer[:, j] & np.isin(run[:, j], runs)
    if own is not None and len(own):
        on &= core.any(axis=1) | ~own.in_outer(points).any(axis=1)
    return on
