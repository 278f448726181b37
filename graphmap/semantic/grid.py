"""Spatial hash for same-class nearest-neighbour search: (class, cell) keys with cells twice the search
radius, so a query disc lies in 2x2 cells; vectorised keys and nearest-within for a frame's queries."""

from __future__ import annotations

import math
from itertools import chain
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")
RADIUS_TOL_M = 1e-9
_BITS = 21  # per cell axis: +-2^20 cells (+-1600 km at 1.6 m)
_OFF = 1 << (_BITS - 1)
_AXIS = np.array([1 << _BITS, 1], dtype=np.int64)
_QUADRANT = np.array([[0, 1, 0, 1], [0, 0, 1, 1]], dtype=np.int64)  # own, x-, y- and xy-neighbour


def cell_keys(cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray, cell_m: float) -> np.ndarray:
    """(n, 4) int64 keys of the (class, cell)s a disc of radius cell_m / 2 around each point can touch:
    its own cell and the neighbours towards the half of the cell the point lies in."""
    f = np.stack([x, y], axis=1) / cell_m
    i = np.floor(f)
    step = np.where(f - i >= 0.5, 1, -1) * _AXIS  # (n, 2): +-(1 << _BITS), +-1
    base = (np.asarray(cls_idx, np.int64) << (2 * _BITS)) + (i.astype(np.int64) + _OFF) @ _AXIS
    return base[:, None] + step @ _QUADRANT


def nearest_within(qx: np.ndarray, qy: np.ndarray, owner: np.ndarray, slot: np.ndarray, px: np.ndarray,
                   py: np.ndarray, radius_m: float, n_queries: int) -> np.ndarray:
    """Per query the nearest of its (owner, slot) pairs within `radius_m` (points px, py), else -1."""
    out = np.full(n_queries, -1, dtype=np.int64)
    if len(slot) == 0:
        return out
    d2 = (px[slot] - qx[owner]) ** 2 + (py[slot] - qy[owner]) ** 2
    ok = d2 <= (radius_m + RADIUS_TOL_M) ** 2
    if not ok.any():
        return out
    owner, slot, d2 = owner[ok], slot[ok], d2[ok]
    order = np.lexsort((d2, owner))
    owner, slot = owner[order], slot[order]
    first = np.ones(len(owner), dtype=bool)
    first[1:] = owner[1:] != owner[:-1]
    out[owner[first]] = slot[first]
    return out


class ClassGrid(Generic[T]):
    """Spatial hash over (class, cell) with cell = twice the search radius: cell key -> items. A query
    disc lies in 2x2 cells; insert, remove and move are O(1)."""

    def __init__(self, radius_m: float) -> None:
        self.cell_m = 2.0 * (radius_m + RADIUS_TOL_M)
        self._cells: dict[int, list[T]] = {}

    def key(self, cls_idx: int, x: float, y: float) -> int:
        ix, iy = math.floor(x / self.cell_m) + _OFF, math.floor(y / self.cell_m) + _OFF
        return (cls_idx << (2 * _BITS)) + (ix << _BITS) + iy

    def insert(self, key: int, item: T) -> None:
        self._cells.setdefault(key, []).append(item)

    def remove(self, key: int, item: T) -> None:
        cell = self._cells[key]
        cell.remove(item)
        if not cell:
            del self._cells[key]

    def near(self, cls_idx: int, x: float, y: float) -> list[T]:
        """Items in the 2x2 cells around one point."""
        fx, fy = x / self.cell_m, y / self.cell_m
        ix, iy = math.floor(fx), math.floor(fy)
        sx = (1 if fx - ix >= 0.5 else -1) << _BITS
        sy = 1 if fy - iy >= 0.5 else -1
        base = (cls_idx << (2 * _BITS)) + ((ix + _OFF) << _BITS) + iy + _OFF
        get = self._cells.get
        out: list[T] = []
        for k in (base, base + sx, base + sy, base + sx + sy):
            cell = get(k)
            if cell:
                out.extend(cell)
        return out

    def near_many(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, list[T]]:
        """(owner query index, item) pairs of all items in the 2x2 cells around each query."""
        get, empty = self._cells.get, ()
        cells = [get(k, empty) for k in cell_keys(cls_idx, x, y, self.cell_m).ravel().tolist()]
        owner = np.repeat(np.arange(len(cells), dtype=np.int64) >> 2, list(map(len, cells)))
        return owner, list(chain.from_iterable(cells))
