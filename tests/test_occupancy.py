"""Occupancy raster: walls where the world has walls, free space inside, exact map_server round trip."""

from pathlib import Path

import numpy as np

from graphmap.io.map_files import PGM_FREE, PGM_OCCUPIED, PGM_UNKNOWN, read_map_server, write_map_png, write_map_server
from graphmap.occupancy import FREE, OCCUPIED, UNKNOWN, OccupancyParams, render_occupancy, scan_rays
from graphmap.sim.raycast import cast

ROOM = np.array([[[0, 0], [6, 0]], [[6, 0], [6, 4]], [[6, 4], [0, 4]], [[0, 4], [0, 0]]], dtype=float)


def _scans(poses: np.ndarray, n_beams: int = 360):
    angles = np.linspace(-np.pi, np.pi, n_beams, endpoint=False)
    out = []
    for pose in poses:
        dirs = np.c_[np.cos(angles + pose[2]), np.sin(angles + pose[2])]
        dist, _ = cast(np.repeat(pose[None, :2], n_beams, axis=0), dirs, ROOM, max_range=20.0)
        dist[::17] = np.nan  # dropouts: no return
        out.append(scan_rays(dist, angles, pose, 0.1, 20.0, missing_ray_m=2.0))
    return out


def test_walls_are_sharp_and_the_room_is_free():
    params = OccupancyParams(resolution=0.05)
    poses = np.array([[1.0, 1.0, 0.0], [3.0, 2.0, 1.0], [5.0, 3.0, -2.0], [2.0, 3.0, 0.5]])
    grid = render_occupancy(_scans(poses), params)
    tri = grid.trinary(params)
    rows, cols = np.nonzero(tri == OCCUPIED)
    centres = np.c_[grid.origin[0] + (cols + 0.5) * params.resolution, grid.origin[1] + (rows + 0.5) * params.resolution]
    to_wall = np.minimum.reduce([np.abs(centres[:, 0]), np.abs(centres[:, 0] - 6), np.abs(centres[:, 1]),
                                 np.abs(centres[:, 1] - 4)])
    assert len(centres) > 0.9 * 2 * (6 + 4) / params.resolution  # the whole perimeter is seen
    assert np.all(to_wall < 1.5 * params.resolution)  # one cell thick, on the wall: no doubled or fuzzy walls
    inside = (centres[:, 0] > 0.2) & (centres[:, 0] < 5.8) & (centres[:, 1] > 0.2) & (centres[:, 1] < 3.8)
    assert not inside.any()
    cell = grid.world_to_cell(np.array([[3.0, 1.0], [0.5, 3.5], [-0.5, 2.0]]))
    assert tri[cell[0, 0], cell[0, 1]] == FREE and tri[cell[1, 0], cell[1, 1]] == FREE
    assert tri[cell[2, 0], cell[2, 1]] == UNKNOWN  # behind a wall: never observed


def test_map_server_round_trip(tmp_path: Path):
    params = OccupancyParams(resolution=0.05)
    grid = render_occupancy(_scans(np.array([[2.0, 2.0, 0.3]])), params)
    tri = grid.trinary(params)
    pgm, yml = write_map_server(tmp_path / "map", tri, params.resolution, grid.origin)
    raw = pgm.read_bytes()
    assert raw.startswith(b"P5\n")
    assert set(np.unique(np.frombuffer(raw[-tri.size:], np.uint8))) <= {PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN}
    back, resolution, origin = read_map_server(yml)
    np.testing.assert_array_equal(back, tri)
    assert resolution == params.resolution and origin[:2] == grid.origin
    text = yml.read_text()
    for key in ("image: map.pgm", "mode: trinary", "negate: 0", "occupied_thresh: 0.65", "free_thresh: 0.196"):
        assert key in text
    png = write_map_png(tmp_path / "map.png", tri, params.resolution, grid.origin, np.array([[2.0, 2.0], [3, 3]]))
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def _reference_counts(scans, origin, shape, res):
    """Plain-Python renderer: per scan the set of DDA cells of every beam (one sample per cell along the major
    axis, end point included), minus the scan's hit cells; hit and free counts add up over scans."""
    from graphmap.occupancy import _world_endpoints

    rows, cols = shape
    free, hit = np.zeros(shape, int), np.zeros(shape, int)
    for scan in scans:
        u0, v0 = (scan.sensor_pose[0] - origin[0]) / res, (scan.sensor_pose[1] - origin[1]) / res
        traversed, hits = set(), set()
        for (ex, ey), is_hit in zip(_world_endpoints(scan), scan.hits):
            du, dv = (ex - origin[0]) / res - u0, (ey - origin[1]) / res - v0
            n = max(float(np.ceil(max(abs(du), abs(dv)))), 1.0)
            cells = [(int(np.floor(k * (dv / n) + v0)), int(np.floor(k * (du / n) + u0))) for k in range(int(n) + 1)]
            inside = [0 <= r < rows and 0 <= c < cols for r, c in cells]
            traversed.update(cell for cell, ok in zip(cells, inside) if ok)
            if is_hit and inside[-1]:  # the end point's cell
                hits.add(cells[-1])
        for r, c in traversed - hits:
            free[r, c] += 1
        for r, c in hits:
            hit[r, c] += 1
    return free, hit


def test_fast_renderer_equals_reference_on_random_scans():
    """render_occupancy (vectorised, fancy-index dedup) == the plain-Python reference, cell for cell."""
    from graphmap.occupancy import _world_endpoints, beam_cells

    rng = np.random.default_rng(7)
    params = OccupancyParams(resolution=0.05, margin_m=0.5)
    scans = []
    for _ in range(12):
        n = int(rng.integers(20, 200))
        angles = np.sort(rng.uniform(-np.pi, np.pi, n))
        ranges = rng.uniform(0.0, 6.0, n)
        ranges[rng.random(n) < 0.1] = np.nan  # no-returns: clear missing_ray_m
        ranges[rng.random(n) < 0.05] = 50.0  # beyond range_max: no-return as well
        pose = np.r_[rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi)]
        scans.append(scan_rays(ranges, angles, pose, 0.05, 8.0, missing_ray_m=1.5))
    grid = render_occupancy(scans, params)
    free, hit = _reference_counts(scans, grid.origin, grid.shape, params.resolution)
    assert hit.sum() > 500 and free.sum() > 20000
    np.testing.assert_array_equal(grid.log_odds, hit * params.log_odds_hit + free * params.log_odds_miss)
    # a raster that cuts the scans off (samples outside are dropped; the slow path of beam_cells)
    origin, shape = (-1.0, -2.0), (60, 90)
    free, hit = _reference_counts(scans, origin, shape, params.resolution)
    f2, h2 = np.zeros(shape[0] * shape[1], int), np.zeros(shape[0] * shape[1], int)
    for s in scans:
        traversed, hits = beam_cells(s.sensor_pose[:2], _world_endpoints(s), s.hits, origin, shape, params.resolution)
        assert np.isin(hits, traversed).all()
        f2[traversed] += 1
        f2[hits] -= 1
        h2[hits] += 1
    assert hit.sum() > 50
    np.testing.assert_array_equal(f2.reshape(shape), free)
    np.testing.assert_array_equal(h2.reshape(shape), hit)


def test_map_png_outlines_object_footprints(tmp_path):
    """A footprint (x, y, yaw, length, width) is drawn as its rectangle: the corner of a 2 x 1 m table turned
    by 90 deg is coloured, the same corner unturned stays free space."""
    import cv2

    tri = np.zeros((100, 100), np.int8)  # 5 x 5 m of free space at 0.05 m, origin (0, 0)
    png = write_map_png(tmp_path / "map.png", tri, 0.05, (0.0, 0.0), scale=1,
                        footprints=[(2.5, 2.5, np.pi / 2, 2.0, 1.0)])
    img = cv2.imread(str(png))

    def px(x: float, y: float) -> np.ndarray:
        return img[int(round(100 - y / 0.05)), int(round(x / 0.05))]

    assert tuple(px(2.0, 3.5)) != tuple(px(1.0, 1.0))  # corner (-0.5, +1.0) of the turned rectangle
    assert tuple(px(1.5, 3.0)) == tuple(px(1.0, 1.0))  # corner (-1.0, +0.5) of the unturned one: free
