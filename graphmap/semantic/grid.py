"""Spatial hash for same-class nearest-neighbour search within a radius r: (class, cell) keys, blocks of
k x k cells with cells of 2 r / (k - 1). Every item is filed under the k^2 blocks that contain its cell; the
disc of radius r around a query lies in one block (the one whose lower-left cell is floor(p / cell - (k - 1)
/ 2) on each axis), so a query is one dict lookup. A larger k files each item under more blocks (insert,
remove and move cost k^2 list operations) and gives a query fewer items to compare: a block is (2 r k / (k -
1))^2, 16 r^2 at k = 2, 9 r^2 at k = 3."""

from __future__ import annotations

import math
from itertools import chain
from typing import Generic, TypeVar

import numpy as np

T = TypeVar("T")
RADIUS_TOL_M = 1e-9
_BITS = 21  # per cell axis: +-2^20 cells (+-800 km at 0.8 m)
_OFF = 1 << (_BITS - 1)
_CLASS_SHIFT = 2 * _BITS


class ClassGrid(Generic[T]):
    """Spatial hash over (class, cell): block key -> items of its k x k cells (`cells` = k). A query is one
    lookup; insert, remove and move are O(1) (k^2 lists each)."""

    def __init__(self, radius_m: float, cells: int = 2) -> None:
        if cells < 2:
            raise ValueError(f"a block needs at least 2 cells a side, got {cells}")
        self.cell_m = 2.0 * (radius_m + RADIUS_TOL_M) / (cells - 1)
        self._lower = 0.5 * (cells - 1)  # a query's block: lower-left cell floor(p / cell_m - _lower)
        # the blocks (keyed by their lower-left cell) that hold a cell: those up to k - 1 cells below and left
        self._blocks_of_cell = tuple(-(i << _BITS) - j for i in range(cells) for j in range(cells))
        self._blocks: dict[int, list[T]] = {}

    def key(self, cls_idx: int, x: float, y: float) -> int:
        """The (class, cell) key of an item at (x, y)."""
        ix, iy = math.floor(x / self.cell_m) + _OFF, math.floor(y / self.cell_m) + _OFF
        return (cls_idx << _CLASS_SHIFT) + (ix << _BITS) + iy

    def block_key(self, cls_idx: int, x: float, y: float) -> int:
        """Key of the block holding the disc of the search radius around (x, y)."""
        bx = math.floor(x / self.cell_m - self._lower) + _OFF
        by = math.floor(y / self.cell_m - self._lower) + _OFF
        return (cls_idx << _CLASS_SHIFT) + (bx << _BITS) + by

    def insert(self, key: int, item: T) -> None:
        blocks = self._blocks
        for d in self._blocks_of_cell:
            blocks.setdefault(key + d, []).append(item)

    def remove(self, key: int, item: T) -> None:
        blocks = self._blocks
        for d in self._blocks_of_cell:
            block = blocks[key + d]
            block.remove(item)
            if not block:
                del blocks[key + d]

    def near(self, cls_idx: int, x: float, y: float) -> list[T]:
        """Items in the block of cells around one point (do not modify the list)."""
        return self._blocks.get(self.block_key(cls_idx, x, y), [])

    def nearest(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray, px: np.ndarray, py: np.ndarray,
                radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """Per query the nearest item within `radius_m`, else -1, and its squared distance (inf for none);
        items are indices into the points px, py. One dict lookup per query and a plain loop over its block
        (cheaper than array calls at a frame's 20 queries, even at ten items a block)."""
        get, empty, key = self._blocks.get, (), self.block_key
        xs, ys = np.asarray(x, float).tolist(), np.asarray(y, float).tolist()
        classes = np.asarray(cls_idx).tolist()
        blocks = [get(key(c, qx, qy), empty) for c, qx, qy in zip(classes, xs, ys)]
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
