"""Spatial hash for same-class nearest-neighbour search within a radius r: (class, cell) keys with cells of
2 r. Every item is filed under the four 2x2 blocks of cells that contain its cell; the disc of radius r
around a query lies in one block (the one whose centre is nearest the query), so a query is one dict
lookup. Vectorised nearest-within for a frame's queries."""

from __future__ import annotations

import math
from itertools import chain
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")
RADIUS_TOL_M = 1e-9
_BITS = 21  # per cell axis: +-2^20 cells (+-1600 km at 1.6 m)
_OFF = 1 << (_BITS - 1)
_CLASS_SHIFT = 2 * _BITS
_BLOCKS_OF_CELL = (0, -1, -(1 << _BITS), -(1 << _BITS) - 1)  # blocks (keyed by their lower-left cell)


def block_key(cls_idx: int, x: float, y: float, cell_m: float) -> int:
    """Key of the 2x2 block of (class, cell)s holding the disc of radius cell_m / 2 around (x, y): the
    block's lower-left cell is floor(p / cell_m - 1/2) on each axis."""
    bx = math.floor(x / cell_m - 0.5) + _OFF
    by = math.floor(y / cell_m - 0.5) + _OFF
    return (cls_idx << _CLASS_SHIFT) + (bx << _BITS) + by


def cell_keys(cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray, cell_m: float) -> np.ndarray:
    """(n,) int64 (class, cell) keys of points, as `ClassGrid.key`."""
    ix = np.floor(np.asarray(x, float) / cell_m).astype(np.int64) + _OFF
    iy = np.floor(np.asarray(y, float) / cell_m).astype(np.int64) + _OFF
    return (np.asarray(cls_idx, np.int64) << _CLASS_SHIFT) + (ix << _BITS) + iy


def nearest_within(qx: np.ndarray, qy: np.ndarray, owner: np.ndarray, slot: np.ndarray, px: np.ndarray,
                   py: np.ndarray, radius_m: float, n_queries: int) -> tuple[np.ndarray, np.ndarray]:
    """Per query the nearest of its (owner, slot) pairs within `radius_m` (points px, py), else -1, and its
    squared distance (inf for none)."""
    out = np.full(n_queries, -1, dtype=np.int64)
    out_d2 = np.full(n_queries, np.inf)
    if len(slot) == 0:
        return out, out_d2
    d2 = (px[slot] - qx[owner]) ** 2 + (py[slot] - qy[owner]) ** 2
    ok = d2 <= (radius_m + RADIUS_TOL_M) ** 2
    if not ok.any():
        return out, out_d2
    owner, slot, d2 = owner[ok], slot[ok], d2[ok]
    order = np.lexsort((d2, owner))
    owner, slot, d2 = owner[order], slot[order], d2[order]
    first = np.ones(len(owner), dtype=bool)
    first[1:] = owner[1:] != owner[:-1]
    out[owner[first]] = slot[first]
    out_d2[owner[first]] = d2[first]
    return out, out_d2


class ClassGrid(Generic[T]):
    """Spatial hash over (class, cell) with cell = twice the search radius: block key -> items of its 2x2
    cells. A query is one lookup; insert, remove and move are O(1) (four lists each)."""

    def __init__(self, radius_m: float) -> None:
        self.cell_m = 2.0 * (radius_m + RADIUS_TOL_M)
        self._blocks: dict[int, list[T]] = {}

    def key(self, cls_idx: int, x: float, y: float) -> int:
        """The (class, cell) key of an item at (x, y)."""
        ix, iy = math.floor(x / self.cell_m) + _OFF, math.floor(y / self.cell_m) + _OFF
        return (cls_idx << _CLASS_SHIFT) + (ix << _BITS) + iy

    def insert(self, key: int, item: T) -> None:
        blocks = self._blocks
        for d in _BLOCKS_OF_CELL:
            blocks.setdefault(key + d, []).append(item)

    def remove(self, key: int, item: T) -> None:
        blocks = self._blocks
        for d in _BLOCKS_OF_CELL:
            block = blocks[key + d]
            block.remove(item)
            if not block:
                del blocks[key + d]

    def near(self, cls_idx: int, x: float, y: float) -> list[T]:
        """Items in the 2x2 cells around one point (do not modify the list)."""
        return self._blocks.get(block_key(cls_idx, x, y, self.cell_m), [])

    def near_many(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, list[T]]:
        """(owner query index, item) pairs of all items in the 2x2 cells around each query."""
        get, empty, cell_m = self._blocks.get, (), self.cell_m
        queries = zip(np.asarray(cls_idx).tolist(), np.asarray(x).tolist(), np.asarray(y).tolist())
        blocks = [get(block_key(c, px, py, cell_m), empty) for c, px, py in queries]
        owner = np.repeat(np.arange(len(blocks), dtype=np.int64), list(map(len, blocks)))
        return owner, list(chain.from_iterable(blocks))
