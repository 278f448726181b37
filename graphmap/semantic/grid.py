"""Spatial hash for same-class nearest-neighbour search within a radius r: (class, cell) keys with cells of
2 r. Every item is filed under the four 2x2 blocks of cells that contain its cell; the disc of radius r
around a query lies in one block (the one whose centre is nearest the query), so a query is one dict
lookup."""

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

    def nearest(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray,
                radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Per query the nearest item within `radius_m`, else -1, and its squared distance (inf for none);
        items are indices into the points px, py. One dict lookup per query and a plain loop over its block
        (cheaper than array calls at a frame's 20 queries, even at ten items a block)."""
        get, empty, cm, floor = self._blocks.get, (), self.cell_m, math.floor
        xs, ys = np.asarray(x, float).tolist(), np.asarray(y, float).tolist()
        classes = np.asarray(cls_idx).tolist()
        blocks = [get((c << _CLASS_SHIFT) + ((floor(qx / cm - 0.5) + _OFF) << _BITS)  # `block_key`, inlined
                      + floor(qy / cm - 0.5) + _OFF, empty) for c, qx, qy in zip(classes, xs, ys)]
        items = list(chain.from_iterable(blocks))
        at = np.array(items, dtype=np.int64)
        item_x, item_y = px[at].tolist(), py[at].tolist()
        r2, inf = (radius_m + RADIUS_TOL_M) ** 2, math.inf
        best_items, best_d2 = [], []
        k = 0
        for block, qx, qy in zip(blocks, xs, ys):
            best, best_d = -1, r2
            for j in range(k, k + len(block)):
                dx, dy = item_x[j] - qx, item_y[j] - qy
                d2 = dx * dx + dy * dy  # (products: faster than `** 2`, which goes through pow)
                if d2 <= best_d:
                    best, best_d = items[j], d2
            k += len(block)
            best_items.append(best)
            best_d2.append(best_d if best >= 0 else inf)
        return np.array(best_items, dtype=np.int64), np.array(best_d2)
