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
