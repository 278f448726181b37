"""One orientation for an elongated object over all its sightings (graphmap mode).

A single oblique view of a table often fits the prior rectangle almost as well turned by 90 deg (its
near corner and the two faces beside it are all it shows): on the default world 20-35 % of the sightings of
each dining table took the wrong turn and landed 0.2-0.4 m off, and the running mean of the sightings carried
a third of that. Each sighting therefore keeps its whole placement curve -- the fit cost and the centre for
every direction of the length axis, theta_k = k pi / K in the map (`FootprintHypotheses`, from
`centre.rect_hypotheses`) -- and the object sums the costs over its sightings and keeps, per direction, the
robust running mean of the centres placed at that direction (`JointFootprint`). Its position is the mean at
the direction of least summed cost: every sighting counts at the orientation all of them agree on best. A
sighting's cost counts as its excess over its own best fit, capped at `VOTE_CAP_M`: a soft vote, so a few
views whose outline is not the object's alone (cost high everywhere but one odd direction) cannot outvote
the rest.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# a sighting's vote against a direction: how much worse than its best the rectangle fits there, at most this
# [m] -- a few confident outlier views (an outline merged with something else) must not outvote the others,
# and a view that rules a direction out must count more than one that prefers another a little (at 0.1 m
# the votes became a head count, and the default world's seed-5 table, whose right views scatter over
# +-20 deg while its wrong ones agree, went 0.36 m off)
VOTE_CAP_M = 0.3


@dataclass(frozen=True, slots=True, eq=False)
class FootprintHypotheses:
    """One sighting's placements of the prior rectangle: fit cost [m] and map-frame centre per direction
    of the length axis, theta_k = k pi / K (k = 0 .. K-1)."""

    cost: np.ndarray  # (K,)
    centre: np.ndarray  # (K, 2)

    def best(self) -> np.ndarray:
        """The centre of the sighting's own cheapest direction."""
        return self.centre[int(np.argmin(self.cost))]


class JointFootprint:
    """Summed (capped) fit-cost excesses and per-direction Huber running means of the centres of an
    object's sightings."""

    def __init__(self, directions: int, huber_m: float) -> None:
        self.huber_m = huber_m
        self.cost = np.zeros(directions)
        self.xy = np.zeros((directions, 2))
        self.weight = np.zeros(directions)

    def add(self, h: FootprintHypotheses, weight: float = 1.0) -> None:
        """Fold in one sighting (its weight: how much of the object it saw)."""
        if weight <= 0:
            return
        self.cost += weight * np.minimum(h.cost - h.cost.min(), VOTE_CAP_M)
        d = h.centre - self.xy
        r = np.hypot(d[:, 0], d[:, 1])
        w = weight * np.where((self.weight == 0) | (r <= self.huber_m), 1.0,
                              self.huber_m / np.maximum(r, 1e-12))
        self.weight += w
        self.xy += (w / self.weight)[:, None] * d

    def direction(self) -> int:
        """Index of the direction of least summed cost."""
        return int(np.argmin(self.cost))

    def position(self) -> tuple[float, float]:
        """The mean centre at the agreed direction."""
        x, y = self.xy[self.direction()]
        return float(x), float(y)

    def shift(self, dx: float, dy: float) -> None:
        """Move every direction's mean with the object (re-anchoring after an optimisation)."""
        self.xy += (dx, dy)
