"""One orientation for an elongated object over all its sightings (graphmap mode).

A single oblique view of a table often fits the prior rectangle almost as well turned by 90 deg (its
near corner and the two faces beside it are all it shows): on the default world 20-35 % of the sightings of
each dining table took the wrong turn and landed 0.2-0.4 m off, and the running mean of the sightings carried
a third of that. Each sighting therefore keeps its whole placement curve -- the fit cost and the centre for
every direction of the length axis, theta_k = k pi / K in the map (`FootprintHypotheses`, from
`centre.rect_hypotheses`) -- and the object sums the costs over its sightings and keeps, per direction, the
robust running mean of the centres placed at that direction, each weighted by how well the rectangle fits the
view there (`JointFootprint`). Its position is the mean at
the direction of least summed cost: every sighting counts at the orientation all of them agree on best. A
sighting's cost counts as its excess over its own best fit, capped at `VOTE_CAP_M`: a soft vote, so a few
views whose outline is not the object's alone (cost high everywhere but one odd direction) cannot outvote
the rest. With `centre.length_scales` the hypotheses are directions x lengths (multiples of the prior's): a
view's far end bearing says where a table or TV longer than the prior ends, which the prior-length
placement from its near end cannot follow, and a bench shorter than the prior, seen with one end hidden behind
a chair, is placed from the end it shows at the shorter length. Where lengths are free, the vote also counts
how well the sightings agree on the centre at each hypothesis (`spread`: each sighting's capped distance
from the hypothesis' mean of the sightings before it): at the object's own size every view places it at the
same spot, while at a wrong length the views placed from the end each sees land apart (a 1.22 m bench with
the 1.5 m prior: views centred on its face and views placed from its unhidden end 0.14 m apart), and a
view's cost alone does not tell the lengths apart where the box's edges are noisy. With the prior's length
only the views of an object of another length disagree at every direction, which says nothing about the
direction: no spread is counted. With `centre.width_scales` the sizes are lengths x widths: placed from the
long face it shows with the prior's width, a table narrower than the prior sits behind that face by half the
difference (the default world's 1.4 x 0.7 m tables with the 1.5 x 0.85 prior: 0.075 m), while the views
across its corners see the end face, which the narrower rectangle fits and where the views then agree. The
direction is the one agreed at the prior's width; at it, a width other than the prior's must win the vote by
`WIDTH_MARGIN_M` (views of one side alone barely tell it): a couch seen end-on past a wall's end, the wall
taken for its front, fits turned and narrower, which its views from behind rule out at the prior's width. A
view that no rectangle fits within a full vote (`VOTE_CAP_M`) does not tell a width either: its outline is
not the object's (office seed 9's bed, lower than the LiDAR plane, 6 cm from a wall: three views from the
corridor outline the wall, which a narrower rectangle fits 0.10-0.14 m less badly each); it votes on the
direction and length within each width. A view cut by the image border (no LiDAR silhouette) places the
object with a small weight, as it does not see where the object ends, but the face it shows runs one way:
it votes on the direction alone with `centre.partial_direction_weight` (office seed 7's 1.6 m bench, lower
than the LiDAR plane: 33 cut views agreeing on its direction had lost it to one whole view whose outline
was not the bench's alone, 0.13 m off), the less the worse even its best rectangle fits it (by `FIT_M`, as its
centres count: office seed 6's bed, 0.59 m high and nearly square, fits its 67 cut views 0.10-0.15 m badly,
and their directions scatter 5-15 deg off its whole views' one). The agreed hypothesis is the object's
published footprint (`rectangle`: the direction of its length axis, its length and width).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# a sighting's vote against a direction: how much worse than its best the rectangle fits there, at most this
# [m] -- a few confident outlier views (an outline merged with something else) must not outvote the others,
# and a view that rules a direction out must count more than one that prefers another a little (at 0.1 m
# the votes became a head count, and the default world's seed-5 table, whose right views scatter over
# +-20 deg while its wrong ones agree, went 0.36 m off)
VOTE_CAP_M = 0.3
# a sighting's centre at a hypothesis counts in that hypothesis' mean by 1 / (1 + (excess / FIT_M)^2): where
# the rectangle fits the view 0.9 m worse than its best, its centre there says little (corridor_loop seed 2's
# couch: ten first views, occluded, fit the true direction 0.5-0.9 m badly; their centres there, 0.6 m off,
# made that direction's mean, and the 25 good views that then agreed on it moved it little through the
# 0.1 m Huber weights)
FIT_M = 0.1
# a width other than the prior's is taken (at the direction agreed at the prior's width) only where the
# sightings' vote for it beats the prior width's best by more than one sighting's full vote: a width is seen
# only across a corner, and a few views from one side (office seed 9's bed, 11 views: 0.10 m summed; a
# door-side couch: 0.23 m) fit a narrower rectangle a few mm better each, while a table seen across its
# corners votes by metres (the default world's: 2.9 m)
WIDTH_MARGIN_M = VOTE_CAP_M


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
    """Summed (capped) fit-cost excesses, per-hypothesis Huber running means of the centres of an object's
    sightings and (with several sizes) their spreads. Hypothesis h is the rectangle of size s = h //
    directions -- length `lengths[s % len(lengths)]` by width `widths[s // len(lengths)]` [m] (`widths`:
    `(width,)` unless given), as `centre.rect_hypotheses` orders them -- with its length axis at theta = pi
    (h % directions) / directions in the map."""

    def __init__(self, directions: int, huber_m: float, lengths: Sequence[float] = (1.0,),
                 width: float = 1.0, widths: Sequence[float] | None = None) -> None:
        self.huber_m = huber_m
        self.directions = directions
        self.lengths = tuple(float(v) for v in lengths)
        self.widths = (float(width),) if widths is None else tuple(float(v) for v in widths)
        self.sizes = [(length, w) for w in self.widths for length in self.lengths]
        self._prior_width = int(np.argmin(np.abs(np.asarray(self.widths) - float(width))))
        n = directions * len(self.sizes)
        self.cost = np.zeros(n)  # excesses over each sighting's best of all sizes (which width)
        self.block_cost = np.zeros(n)  # ... over its best of the same width (which direction and length)
        self.xy = np.zeros((n, 2))
        self.weight = np.zeros(n)
        # per hypothesis: the sightings' (capped) distances from the mean of those before them (free sizes)
        self.spread = np.zeros(n)

    def add(self, h: FootprintHypotheses, weight: float = 1.0, direction_weight: float | None = None) -> None:
        """Fold in one sighting (its weight: how much of the object it saw). With a `direction_weight`
        above `weight` (a partial view: the face it shows has a direction, its extent none) it votes on
        the direction alone with the difference, less where even its best rectangle fits it badly (as
        its centres count, `FIT_M`): its best fit over sizes per direction, the same for every size."""
        if weight <= 0:
            return
        per_width = h.cost.reshape(len(self.widths), -1)
        excess = (per_width - per_width.min(axis=1, keepdims=True)).ravel()
        self.block_cost += weight * np.minimum(excess, VOTE_CAP_M)
        best = h.cost.min()
        # a view no rectangle fits within a full vote does not tell a width: it votes within each width alone
        self.cost += weight * np.minimum(h.cost - best if best <= VOTE_CAP_M else excess, VOTE_CAP_M)
        extra = 0.0 if direction_weight is None else direction_weight - weight
        extra /= 1.0 + (best / FIT_M) ** 2  # an outline the rectangle fits badly runs no clear way
        if extra > 0:
            per_direction = h.cost.reshape(-1, self.directions).min(axis=0) - best
            vote = np.tile(extra * np.minimum(per_direction, VOTE_CAP_M), len(self.sizes))
            self.block_cost += vote
            self.cost += vote
        d = h.centre - self.xy
        r = np.hypot(d[:, 0], d[:, 1])
        fit = 1.0 / (1.0 + (excess / FIT_M) ** 2)  # a rectangle that fits the view badly places it badly
        counts = weight * fit
        first = self.weight == 0
        if len(self.sizes) > 1:
            self.spread += counts * np.where(first, 0.0, np.minimum(r, VOTE_CAP_M))
        w = counts * np.where(first | (r <= self.huber_m), 1.0, self.huber_m / np.maximum(r, 1e-12))
        self.weight += w
        self.xy += (w / self.weight)[:, None] * d

    def direction(self) -> int:
        """Index of the hypothesis of least summed cost and spread at the prior's width; at its direction,
        another width (and length) only where it does better by more than `WIDTH_MARGIN_M`: the views
        across a corner tell a width, not which way the object lies."""
        block = self.directions * len(self.lengths)  # the hypotheses of one width
        start = self._prior_width * block
        at_prior = start + int(np.argmin((self.block_cost + self.spread)[start:start + block]))
        total = self.cost + self.spread
        same_direction = total[at_prior % self.directions::self.directions]  # every size, that direction
        best = int(np.argmin(same_direction)) * self.directions + at_prior % self.directions
        return best if total[best] < total[at_prior] - WIDTH_MARGIN_M else at_prior

    def position(self) -> tuple[float, float]:
        """The mean centre at the agreed hypothesis."""
        x, y = self.xy[self.direction()]
        return float(x), float(y)

    def rectangle(self) -> tuple[float, float, float]:
        """The agreed footprint: (yaw of its length axis in the map in [-pi/2, pi/2) [rad], length, width
        [m])."""
        h = self.direction()
        theta = np.pi * (h % self.directions) / self.directions
        yaw = (theta + 0.5 * np.pi) % np.pi - 0.5 * np.pi
        length, width = self.sizes[h // self.directions]
        return float(yaw), length, width

    def shift(self, dx: float, dy: float) -> None:
        """Move every hypothesis' mean with the object (re-anchoring after an optimisation; the directions
        stay as they are in the map: a closure's turn of the anchor keyframe is not applied to them)."""
        self.xy += (dx, dy)
