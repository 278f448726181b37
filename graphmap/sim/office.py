"""Procedural office floors: a ring corridor around a closed core, rows of rooms on two sides, furniture.

Every seed builds a different floor: outer size, room depths and widths, corridor width, which rooms the
route walks through (in at one door, along the room, out at the other), and the furniture in them (classes,
sizes, places, yaws) drawn from a catalogue of typical pieces with their real spread. One lap is 60-115 m,
so the odometry drifts for minutes before the first loop closure — the case where anchoring objects in the
pose graph matters. Layout units are metres; the world is moved so the robot starts at the origin
heading +x.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from graphmap.sim.trajectory import MotionLimits, smooth_path
from graphmap.sim.world import (
    CLASS_COLOURS, WALKER_SPEED_MPS, World, WorldObject, _placement_ok, _route_segments, _wall_with_doors,
    footprint_samples, object_clearance, point_segment_distance,
)

MAX_LAP_M = 115.0  # route length cap: one lap must close within a few minutes of walking
MIN_LAP_M = 60.0
OBJECT_GAP_M = 0.25  # free space between two pieces of furniture
DOOR_INSET_M = 1.3  # door centre from the room's side wall


@dataclass(frozen=True)
class Piece:
    """A catalogue entry: class, shape, size ranges [m] and whether it stands against a wall."""

    class_id: str
    shape: str
    length: tuple[float, float]
    width: tuple[float, float]
    height: tuple[float, float]
    against_wall: bool


CATALOGUE: tuple[Piece, ...] = (
    Piece("chair", "circle", (0.45, 0.56), (0.45, 0.56), (0.8, 1.0), False),
    Piece("potted plant", "circle", (0.3, 0.55), (0.3, 0.55), (0.6, 1.3), False),
    Piece("tv", "box", (0.9, 1.45), (0.15, 0.3), (1.0, 1.3), True),
    Piece("couch", "box", (1.7, 2.3), (0.8, 1.0), (0.8, 0.95), True),
    Piece("bed", "box", (1.9, 2.1), (1.4, 1.65), (0.55, 0.7), True),
    Piece("refrigerator", "box", (0.6, 0.8), (0.6, 0.75), (1.7, 1.9), True),
    Piece("bench", "box", (1.2, 1.8), (0.38, 0.5), (0.45, 0.55), True),
    Piece("dining table", "box", (1.2, 1.8), (0.7, 0.95), (0.72, 0.78), False),
)
EXTRA_COLOURS = {"couch": (120, 60, 110), "bed": (200, 190, 160), "refrigerator": (215, 215, 220),
                 "bench": (110, 80, 50)}


def office_world(seed: int = 0) -> World:
    """A procedurally generated office floor; see the module docstring."""
    rng = np.random.default_rng([seed, 303])
    for _ in range(50):
        world = _try_floor(rng, seed)
        if world is not None:
            return world
    raise RuntimeError(f"office world seed {seed}: no floor with a {MIN_LAP_M:g}-{MAX_LAP_M:g} m lap")


@dataclass
class _Room:
    name: str
    south: bool  # south row (its corridor wall is its north wall)
    x0: float
    x1: float
    visited: bool


def _try_floor(rng: np.random.Generator, seed: int) -> World | None:
    depth_s, depth_n = rng.uniform(4.5, 6.0, 2)  # room depths of the south and north rows
    corridor = rng.uniform(2.0, 2.6)
    core = rng.uniform(3.0, 6.0)
    width = rng.uniform(24.0, 36.0)
    height = depth_s + depth_n + 2 * corridor + core
    y_cs, y_cn = depth_s, height - depth_n  # corridor's outer edges (south, north)
    rooms = [_Room(f"room_{row}{k}", row == "s", x0, x1, bool(rng.random() < 0.6))
             for row in "sn" for k, (x0, x1) in enumerate(_split(rng, width))]
    rooms[0].visited = False  # its first door lies behind the start: the lap starts heading east
    route_layout = _route(width, corridor, depth_s, depth_n, height, rooms)
    while _length(route_layout) > MAX_LAP_M:  # walk through fewer rooms
        visited = [r for r in rooms if r.visited]
        visited[int(rng.integers(len(visited)))].visited = False
        route_layout = _route(width, corridor, depth_s, depth_n, height, rooms)
    if (not MIN_LAP_M <= _length(route_layout) <= MAX_LAP_M or not any(r.visited for r in rooms)
            or not _monotone(route_layout)):
        return None

    walls: list[np.ndarray] = [np.array([[0.0, 0.0], [width, 0.0]]), np.array([[width, 0.0], [width, height]]),
                               np.array([[width, height], [0.0, height]]), np.array([[0.0, height], [0.0, 0.0]])]
    cx0, cy0, cx1, cy1 = corridor, y_cs + corridor, width - corridor, y_cn - corridor  # the closed core
    walls += [np.array([[cx0, cy0], [cx1, cy0]]), np.array([[cx1, cy0], [cx1, cy1]]),
              np.array([[cx1, cy1], [cx0, cy1]]), np.array([[cx0, cy1], [cx0, cy0]])]
    for south in (True, False):
        y_wall, y_far = (y_cs, 0.0) if south else (y_cn, height)
        row = [r for r in rooms if r.south == south]
        doors = []
        for k, r in enumerate(row):
            doors += list(_doors(r, width, corridor)) if r.visited else [0.5 * (r.x0 + r.x1)]
            if k > 0:
                walls.append(np.array([[r.x0, y_far], [r.x0, y_wall]]))
        walls += _wall_with_doors((0.0, y_wall), (width, y_wall), doors)

    start = route_layout[0]
    walls_a = np.stack(walls) - start
    route = route_layout - start
    route_segs = _path_segments(route)
    boxes = {r.name: (r.x0 - start[0], (0.0 if r.south else y_cn) - start[1], r.x1 - start[0],
                      (y_cs if r.south else height) - start[1]) for r in rooms}
    objects: list[WorldObject] = []
    visited = [r for r in rooms if r.visited]
    walker_room = visited[int(rng.integers(len(visited)))]
    objects.append(_walker(boxes[walker_room.name], walker_room.south, 0))
    for r in visited:
        _furnish(rng, boxes[r.name], walls_a, route_segs, objects, n_pieces=int(rng.integers(3, 6)))
    corners = [(0.0, y_cs, 1, 1), (width, y_cs, -1, 1), (width, y_cn, -1, -1), (0.0, y_cn, 1, -1)]
    _corridor_plants(rng, [(x - start[0], y - start[1], sx, sy) for x, y, sx, sy in corners], walls_a,
                     route_segs, objects)
    boxes["corridor"] = (-start[0], y_cs - start[1], width - start[0], y_cn - start[1])
    return World("office", walls_a, tuple(objects), route, seed=seed, rooms=boxes)


def _path_segments(route: np.ndarray) -> np.ndarray:
    """Segments of the path the robot really walks (corners rounded as the trajectory rounds them),
    every ~10 cm: furniture is kept clear of this, not of the waypoint polyline."""
    path = smooth_path(route, MotionLimits().corner_radius)[::10]
    return _route_segments(np.vstack([path, route[-1:]]))


def _length(route: np.ndarray) -> float:
    return float(np.sum(np.linalg.norm(np.diff(route, axis=0), axis=1)))


def _split(rng: np.random.Generator, width: float) -> list[tuple[float, float]]:
    """Room spans along a row: widths 4.5-8 m (the end rooms reach past the corridor's side legs)."""
    edges = [0.0]
    while width - edges[-1] > 12.0:
        edges.append(edges[-1] + rng.uniform(4.5, 8.0))
    rest = width - edges[-1]
    if rest > 8.0:
        edges.append(edges[-1] + rest / 2)
    edges.append(width)
    return list(zip(edges[:-1], edges[1:]))


def _route(width: float, corridor: float, depth_s: float, depth_n: float, height: float,
           rooms: list[_Room]) -> np.ndarray:
    """The lap (layout frame): east along the south corridor, walking through the visited rooms (in at one
    door, along the room's middle, out at the other), north, west along the north corridor, south; starts
    and ends 1.5 m east of the south-west corridor corner."""
    half = corridor / 2
    y_s, y_n = depth_s + half, height - depth_n - half
    pts = [(corridor + 1.5, y_s)]
    for r in (r for r in rooms if r.south and r.visited):
        a, b = _doors(r, width, corridor)
        pts += [(a, y_s), (a, depth_s / 2), (b, depth_s / 2), (b, y_s)]
    pts += [(width - half, y_s), (width - half, y_n)]
    for r in (r for r in reversed(rooms) if not r.south and r.visited):
        b, a = _doors(r, width, corridor)
        pts += [(a, y_n), (a, height - depth_n / 2), (b, height - depth_n / 2), (b, y_n)]
    pts += [(half, y_n), (half, y_s), pts[0]]
    route = [pts[0]]
    for p in pts[1:]:
        if np.hypot(p[0] - route[-1][0], p[1] - route[-1][1]) > 0.3:
            route.append(p)
    return np.array(route, float)


def _doors(room: _Room, width: float, corridor: float) -> tuple[float, float]:
    """x of a walked-through room's two doors; a door next to a corridor's side leg moves onto the leg's
    centreline, so the route goes straight through it."""
    half = corridor / 2

    def snap(x: float) -> float:
        for leg in (half, width - half):
            if abs(x - leg) < 0.8:
                return leg
        return x

    return snap(room.x0 + DOOR_INSET_M), snap(room.x1 - DOOR_INSET_M)


def _monotone(route: np.ndarray) -> bool:
    """No corridor leg doubles back (a room at a row's end can put its door behind the corner)."""
    d = np.diff(route, axis=0)
    heading = np.arctan2(d[:, 1], d[:, 0])
    turn = np.abs((np.diff(heading) + np.pi) % (2 * np.pi) - np.pi)
    return bool(np.all(turn < 2.0))


def _colour(rng: np.random.Generator, class_id: str) -> tuple[int, int, int]:
    base = np.array(CLASS_COLOURS.get(class_id) or EXTRA_COLOURS[class_id])
    return tuple(int(c) for c in np.clip(base + rng.integers(-20, 21, 3), 0, 255))


def _make(rng: np.random.Generator, piece: Piece, oid: int, x: float, y: float, yaw: float,
          length: float | None = None, width: float | None = None) -> WorldObject:
    length = float(rng.uniform(*piece.length)) if length is None else length
    width = float(rng.uniform(*piece.width)) if width is None else width
    if piece.shape == "circle":
        width = length
    radius = length / 2 if piece.shape == "circle" else float(np.hypot(length, width) / 2)
    return WorldObject(oid, piece.class_id, float(x), float(y), float(yaw), piece.shape, radius, length, width,
                       float(rng.uniform(*piece.height)), _colour(rng, piece.class_id))


def _clear(obj: WorldObject, objects: list[WorldObject], walls: np.ndarray, route_segs: np.ndarray) -> bool:
    """Clear of walls and route by the world's margins, of other furniture and of walkers' lanes."""
    if not _placement_ok(obj, walls, route_segs):
        return False
    pts = footprint_samples(obj, per_edge=6, around=16)
    for o in objects:
        if o.static:  # both ways: a small piece inside a large one is far from its edges
            gap = min(object_clearance(o, pts).min(),
                      object_clearance(obj, footprint_samples(o, per_edge=6, around=16)).min())
        else:
            lane = np.array([o.path[:-1], o.path[1:]]).transpose(1, 0, 2)
            gap = point_segment_distance(pts, lane).min() - o.radius
        if gap < OBJECT_GAP_M:
            return False
    return True


def _furnish(rng: np.random.Generator, box: tuple[float, float, float, float], walls: np.ndarray,
             route_segs: np.ndarray, objects: list[WorldObject], n_pieces: int, tries: int = 40) -> None:
    """Draw `n_pieces` catalogue pieces for the room `box` and place each where it is clear (up to `tries`
    random places; a piece that fits nowhere is left out). A dining table comes with a chair at each end."""
    weights = np.array([3, 3, 2, 1.5, 1, 1, 1, 2], float)
    for _ in range(n_pieces):
        piece = CATALOGUE[int(rng.choice(len(CATALOGUE), p=weights / weights.sum()))]
        for _ in range(tries):
            group = _draw_group(rng, piece, box, len(objects))
            if group and all(_clear(o, objects, walls, route_segs) for o in group):  # spaced by construction
                objects.extend(group)
                break


def _draw_group(rng: np.random.Generator, piece: Piece, box: tuple[float, float, float, float],
                first_id: int) -> list[WorldObject]:
    """One random placement of `piece` in the room (against a wall when it stands at one)."""
    x0, y0, x1, y1 = box
    length, width = float(rng.uniform(*piece.length)), float(rng.uniform(*piece.width))
    if piece.shape == "circle":
        width = length
    if piece.against_wall:  # back to one of the room's walls, parallel to it
        side = int(rng.integers(4))
        gap = 0.06 + width / 2
        yaw = (0.0, np.pi / 2, 0.0, np.pi / 2)[side] + rng.uniform(-0.05, 0.05)
        along = rng.uniform(0.0, 1.0)
        end = 0.06 + length / 2  # the whole piece along the wall, clear of the room's corners
        if (x1 - x0 if side in (0, 2) else y1 - y0) <= 2 * end:
            return []
        ax, ay = x0 + end + along * (x1 - x0 - 2 * end), y0 + end + along * (y1 - y0 - 2 * end)
        x, y = ((ax, y0 + gap), (x1 - gap, ay), (ax, y1 - gap), (x0 + gap, ay))[side]
    else:  # free-standing: the whole group inside the room
        chair_d = float(rng.uniform(*CATALOGUE[0].length))
        yaw = rng.uniform(-np.pi, np.pi) if piece.shape == "circle" else \
            float(rng.choice([0.0, np.pi / 2])) + rng.uniform(-0.15, 0.15)
        along = length / 2 + (0.12 + chair_d if piece.class_id == "dining table" else 0.0)
        ex = abs(np.cos(yaw)) * along + abs(np.sin(yaw)) * width / 2 + 0.06
        ey = abs(np.sin(yaw)) * along + abs(np.cos(yaw)) * width / 2 + 0.06
        if x1 - x0 <= 2 * ex or y1 - y0 <= 2 * ey:
            return []
        x, y = rng.uniform(x0 + ex, x1 - ex), rng.uniform(y0 + ey, y1 - ey)
    group = [_make(rng, piece, first_id, x, y, yaw, length, width)]
    if piece.class_id == "dining table":
        d = chair_d
        off = length / 2 + 0.12 + d / 2
        chair = CATALOGUE[0]
        group += [_make(rng, chair, first_id + k + 1, x + sign * off * np.cos(yaw), y + sign * off * np.sin(yaw),
                        rng.uniform(-np.pi, np.pi), d, d) for k, sign in enumerate((-1.0, 1.0))]
    return group


def _corridor_plants(rng: np.random.Generator, corners: list[tuple[float, float, int, int]], walls: np.ndarray,
                     route_segs: np.ndarray, objects: list[WorldObject]) -> None:
    """One to three potted plants in the corridor's outer corners; `corners` are (x, y, inward x sign,
    inward y sign)."""
    plant = CATALOGUE[1]
    for k in rng.permutation(len(corners))[: int(rng.integers(1, 4))]:
        x, y, sx, sy = corners[int(k)]
        d = float(rng.uniform(0.3, 0.4))
        gap = 0.05 + d / 2
        obj = _make(rng, plant, len(objects), x + sx * gap, y + sy * gap, 0.0, d, d)
        if _clear(obj, objects, walls, route_segs):
            objects.append(obj)


def _walker(box: tuple[float, float, float, float], south: bool, oid: int) -> WorldObject:
    """A person walking along the room's outer wall (ping-pong)."""
    x0, y0, x1, y1 = box
    y = y0 + 0.45 if south else y1 - 0.45
    path = ((x0 + 0.6, y), (x1 - 0.6, y))
    return WorldObject(oid, "person", *path[0], 0.0, "circle", 0.25, 0.5, 0.5, 1.75, CLASS_COLOURS["person"],
                       static=False, path=path, speed_mps=WALKER_SPEED_MPS)


def _step_inside(door: tuple[float, float], centre: np.ndarray, depth: float = 1.0) -> tuple[float, float]:
    """A waypoint `depth` into the room straight through the door (doors are in axis-aligned walls), so the
    route crosses the doorway square to the wall instead of cutting past a jamb."""
    d = centre - np.asarray(door, float)
    axis = 0 if abs(d[0]) > abs(d[1]) else 1
    step = np.zeros(2)
    step[axis] = np.sign(d[axis]) * depth
    return (float(door[0] + step[0]), float(door[1] + step[1]))


def corridor_loop_world(seed: int = 0) -> World:
    """A rectangle of long, plain corridors with a furnished room at each corner; the route walks the
    corridors and cuts through each corner room (in at the door from one corridor, out at the door to the
    next). With a short-range LiDAR the corridors' middles constrain nothing along them, so odometry drift
    builds up until the lap closes — the case where anchoring objects in the graph matters."""
    rng = np.random.default_rng([seed, 404])
    width, height = rng.uniform(30.0, 40.0), rng.uniform(15.0, 20.0)
    c = rng.uniform(2.0, 2.6)  # corridor width
    a, b = rng.uniform(5.5, 7.0), rng.uniform(4.5, 6.0)  # corner room size (x, y)
    walls: list[np.ndarray] = [np.array([[0.0, 0.0], [width, 0.0]]), np.array([[width, 0.0], [width, height]]),
                               np.array([[width, height], [0.0, height]]), np.array([[0.0, height], [0.0, 0.0]])]
    # corridor inner walls (the closed block in the middle)
    walls += [np.array([[a, c], [width - a, c]]), np.array([[width - c, b], [width - c, height - b]]),
              np.array([[width - a, height - c], [a, height - c]]), np.array([[c, height - b], [c, b]])]
    rooms: dict[str, tuple[float, float, float, float]] = {}
    route: list[tuple[float, float]] = [(a + 1.5, c / 2)]
    # corners counter-clockwise from south-east: (room box, door to the incoming corridor, door out)
    corners = [
        ("room_se", (width - a, 0.0, width, b), (width - a, c / 2), (width - c / 2, b)),
        ("room_ne", (width - a, height - b, width, height), (width - c / 2, height - b), (width - a, height - c / 2)),
        ("room_nw", (0.0, height - b, a, height), (a, height - c / 2), (c / 2, height - b)),
        ("room_sw", (0.0, 0.0, a, b), (c / 2, b), (a, c / 2)),
    ]
    for name, (x0, y0, x1, y1), door_in, door_out in corners:
        rooms[name] = (x0, y0, x1, y1)
        vertical = x0 if x0 > 0 else x1  # the room's wall facing the horizontal corridor's block side
        horizontal = y0 if y0 > 0 else y1
        walls += _wall_with_doors((vertical, y0), (vertical, y1), [c / 2 if y0 == 0 else height - c / 2])
        walls += _wall_with_doors((x0, horizontal), (x1, horizontal), [c / 2 if x0 == 0 else width - c / 2])
        centre = np.array([0.5 * (x0 + x1), 0.5 * (y0 + y1)])
        inside_in, inside_out = _step_inside(door_in, centre), _step_inside(door_out, centre)
        route += [door_in, inside_in, tuple(centre), inside_out, door_out]
    route.append(route[0])
    start = np.array(route[0])
    walls_a = np.stack(walls) - start
    route_a = np.array(route) - start
    route_segs = _path_segments(route_a)
    boxes = {k: (x0 - start[0], y0 - start[1], x1 - start[0], y1 - start[1]) for k, (x0, y0, x1, y1) in rooms.items()}
    objects: list[WorldObject] = []
    walker_room = list(boxes)[int(rng.integers(4))]
    objects.append(_walker(boxes[walker_room], walker_room in ("room_se", "room_sw"), 0))
    for name in boxes:
        _furnish(rng, boxes[name], walls_a, route_segs, objects, n_pieces=int(rng.integers(3, 6)))
    # a few pieces against the corridors' outer walls
    spans = [((a, 0.0), (width - a, 0.0), (0.0, 1.0)), ((width, b), (width, height - b), (-1.0, 0.0)),
             ((width - a, height), (a, height), (0.0, -1.0)), ((0.0, height - b), (0.0, b), (1.0, 0.0))]
    for _ in range(int(rng.integers(2, 5))):
        p0, p1, inward = spans[int(rng.integers(4))]
        piece = CATALOGUE[1] if rng.random() < 0.6 else CATALOGUE[6]  # potted plant or bench
        for _ in range(20):
            t = rng.uniform(0.1, 0.9)
            length = float(rng.uniform(*piece.length))
            width_p = length if piece.shape == "circle" else float(rng.uniform(*piece.width))
            gap = 0.05 + width_p / 2
            x = p0[0] + t * (p1[0] - p0[0]) + inward[0] * gap - start[0]
            y = p0[1] + t * (p1[1] - p0[1]) + inward[1] * gap - start[1]
            yaw = 0.0 if inward[0] == 0 else np.pi / 2
            obj = _make(rng, piece, len(objects), x, y, yaw, length, width_p)
            if _clear(obj, objects, walls_a, route_segs):
                objects.append(obj)
                break
    boxes["corridor"] = (-start[0], -start[1], width - start[0], height - start[1])
    return World("corridor_loop", walls_a, tuple(objects), route_a, seed=seed, rooms=boxes)


__all__ = ["CATALOGUE", "corridor_loop_world", "office_world"]
