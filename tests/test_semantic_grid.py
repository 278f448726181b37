"""The association's spatial hash: every item within the radius of a query is in its one block."""

import numpy as np
import pytest

from graphmap.semantic.grid import ClassGrid


def filled(radius: float, pts: np.ndarray, cls: np.ndarray, cells: int = 2) -> ClassGrid[int]:
    g: ClassGrid[int] = ClassGrid(radius, cells)
    for i, (p, c) in enumerate(zip(pts, cls)):
        g.insert(g.key(int(c), float(p[0]), float(p[1])), i)
    return g


@pytest.mark.parametrize(("radius", "cells"), [(0.8, 2), (0.25, 2), (0.8, 3), (0.25, 4)])
def test_a_query_block_holds_every_item_within_the_radius(radius: float, cells: int):
    rng = np.random.default_rng(3)
    pts = rng.uniform(-30.0, 30.0, (3000, 2))
    cls = rng.integers(0, 2, 3000)
    g = filled(radius, pts, cls, cells)
    cell = g.cell_m
    # random queries, and queries on cell borders and half-cell lines (where the block changes)
    edges = np.stack(np.meshgrid(np.arange(-5, 5) * cell / 2, np.arange(-5, 5) * cell / 2), -1).reshape(-1, 2)
    q = np.vstack([rng.uniform(-31.0, 31.0, (2000, 2)), edges, edges + 1e-12, edges - 1e-12])
    qc = rng.integers(0, 2, len(q))
    d = np.hypot(*(q[:, None, :] - pts[None, :, :]).transpose(2, 0, 1))
    for i in range(len(q)):
        near = set(g.near(int(qc[i]), float(q[i, 0]), float(q[i, 1])))
        within = set(np.flatnonzero((d[i] <= radius) & (cls == qc[i])).tolist())
        assert within <= near, (q[i], within - near)
        side = 2 * radius * cells / (cells - 1)  # a block's side: its items are within its diagonal
        assert all(cls[j] == qc[i] and d[i, j] <= side * np.sqrt(2) + 1e-9 for j in near)
    slots, d2 = g.nearest(qc, q[:, 0], q[:, 1], pts[:, 0], pts[:, 1], radius)
    dd = np.where(cls[None, :] == qc[:, None], d, np.inf)
    want = np.where(dd.min(axis=1) <= radius, dd.argmin(axis=1), -1)
    assert (slots == want).all() and (want >= 0).sum() > 100
    ok = want >= 0
    assert np.allclose(np.sqrt(d2[ok]), dd.min(axis=1)[ok]) and np.isinf(d2[~ok]).all()


def test_remove_and_reinsert_move_an_item_between_cells():
    g: ClassGrid[str] = ClassGrid(0.8)
    k = g.key(0, 0.1, 0.1)
    g.insert(k, "a")
    assert g.near(0, 0.5, 0.5) == ["a"] and g.near(1, 0.5, 0.5) == []
    g.remove(k, "a")
    assert g.near(0, 0.5, 0.5) == [] and not g._blocks  # empty blocks are dropped
    k2 = g.key(0, 5.0, -3.0)
    g.insert(k2, "a")
    assert g.near(0, 5.7, -3.7) == ["a"] and g.near(0, 0.5, 0.5) == []
