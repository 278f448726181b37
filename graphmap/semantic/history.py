"""A refined object's kept sightings and where most of them agree (graphmap mode's periodic refit).

A confirmed object's running mean cannot leave the cluster it was promoted from: views of a neighbour's
corner that reached the promotion gate first keep pulling it, however many right sightings follow. The
object keeps its sightings (`SightingHistory`: the latest `HISTORY_KEPT` are read) and is placed now and
then (`refit_due`) where most of them agree (`robust_location`).
"""

from __future__ import annotations

from array import array
from collections.abc import Iterable
from itertools import chain

import numpy as np

HISTORY_KEPT = 256  # an object's latest sightings kept for its refit
REFIT_EVERY = 8  # refitted every this many hits up to 4 x as many, then twice per doubling


def refit_due(hits: int) -> bool:
    """Whether an object is refitted at this many hits: every `REFIT_EVERY` up to 4 x `REFIT_EVERY`, then
    at the multiples of the largest power of two not above half of them (48, 64, 96, 128, 192, ...): a
    wrong first cluster is left early, and the refits' cost per sighting falls as 2 / hits."""
    return hits >= REFIT_EVERY and hits % _refit_step(hits) == 0


def next_refit(hits: int) -> int:
    """The fewest hits above `hits` at which a refit is due."""
    step = _refit_step(hits)
    return (hits // step + 1) * step  # a power of two on the way is a multiple of every smaller step


def _refit_step(hits: int) -> int:
    return max(REFIT_EVERY, 1 << max(hits.bit_length() - 2, 0))


def robust_location(xs: np.ndarray, ys: np.ndarray, weights: np.ndarray, scale_m: float,
                    iterations: int = 10, tol_m: float = 1e-3) -> tuple[float, float]:
    """Where most of the sightings agree: from the weighted coordinate-wise median, Tukey-biweight
    iterations (sightings farther than `scale_m` count nothing; until a step moves less than `tol_m`), so
    a minority cluster -- views of a neighbour's corner taken for the object -- neither places it nor
    pulls it."""
    xs, ys, w = (np.asarray(v, float) for v in (xs, ys, weights))
    x, y = weighted_median(xs, w), weighted_median(ys, w)
    inv = 1.0 / scale_m ** 2
    for _ in range(iterations):
        dx, dy = xs - x, ys - y
        k = dx * dx
        k += dy * dy
        k *= -inv
        k += 1.0
        np.maximum(k, 0.0, out=k)
        k *= k
        k *= w
        total = float(k.sum())
        if total <= 0:
            break
        sx, sy = float(k @ dx) / total, float(k @ dy) / total
        x, y = x + sx, y + sy
        if sx * sx + sy * sy < tol_m * tol_m:
            break
    return x, y


def weighted_median(values: np.ndarray, weights: np.ndarray) -> float:
    """The value at which the cumulative weight of the sorted values reaches half."""
    order = values.argsort(kind="stable")
    cum = np.add.accumulate(weights[order])  # (not np.argsort, np.cumsum: their wrappers cost as much)
    return float(values[order[cum.searchsorted(0.5 * cum[-1])]])


class SightingHistory:
    """An object's latest sightings (x, y, weight) in the map frame, moved with the object when it is
    re-anchored (`shift`): at least the latest `HISTORY_KEPT` (the oldest are dropped in blocks)."""

    __slots__ = ("_xyw", "_seen", "_next", "_dx", "_dy")

    def __init__(self, sightings: Iterable[tuple[float, float, float]]) -> None:
        self._xyw = array("d", chain.from_iterable(sightings))  # x, y, weight of each, oldest first
        self._seen = len(self._xyw) // 3  # sightings added, all told
        self._next = next_refit(self._seen)
        self._trim()
        self._dx = self._dy = 0.0  # the object's moves since they began

    def __len__(self) -> int:
        """How many sightings `location` reads."""
        return min(len(self._xyw) // 3, HISTORY_KEPT)

    def add(self, x: float, y: float, weight: float) -> bool:
        """Keep one more sighting; whether a refit is due (`refit_due` of the sightings added)."""
        self._xyw.extend((x - self._dx, y - self._dy, weight))
        if len(self._xyw) >= 6 * HISTORY_KEPT:
            self._trim()
        self._seen += 1
        if self._seen < self._next:
            return False
        self._next = next_refit(self._seen)
        return True

    def _trim(self) -> None:
        del self._xyw[:max(0, len(self._xyw) - 3 * HISTORY_KEPT)]

    def shift(self, dx: float, dy: float) -> None:
        """The object moved by (dx, dy): so did the places it was seen at."""
        self._dx += dx
        self._dy += dy

    def location(self, scale_m: float) -> tuple[float, float]:
        """Where most of the latest `HISTORY_KEPT` sightings agree (`robust_location`)."""
        rows = np.frombuffer(self._xyw, float).reshape(-1, 3)[-HISTORY_KEPT:]
        x, y = robust_location(rows[:, 0], rows[:, 1], rows[:, 2], scale_m)
        return x + self._dx, y + self._dy
