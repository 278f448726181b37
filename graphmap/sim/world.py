"""A 2D indoor world: wall segments, a loop route through rooms and doorways, and COCO-class objects.

The world frame is the map frame: it is placed so the robot starts at the origin heading +x, which is
where odometry starts too (map and odom coincide at t0). Walls are vertical, floor-to-ceiling.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

WALL_HEIGHT_M = 2.6
DOOR_WIDTH_M = 1.2

CLASS_COLOURS: dict[str, tuple[int, int, int]] = {
    "chair": (190, 70, 40),
    "dining table": (140, 95, 55),
    "potted plant": (45, 150, 60),
    "tv": (35, 35, 40),
    "person": (60, 90, 200),
}


@dataclass(frozen=True)
class WorldObject:
    """An object on the floor: a vertical circle (radius) or box (length x width along its yaw) prism.

    A non-static object walks along `path` (ping-pong at `speed_mps`); `x, y` is its start position.
    """

    id: int
    class_id: str
    x: float
    y: float
    yaw: float
    shape: str  # "circle" | "box"
    radius: float  # circle radius; box: half diagonal (bounding radius)
    length: float  # box extent along yaw (circle: 2r)
    width: float  # box extent across yaw (circle: 2r)
    height: float
    colour: tuple[int, int, int]
    static: bool = True
    path: tuple[tuple[float, float], ...] = ()
    speed_mps: float = 0.0

    def position(self, t_s: float) -> tuple[float, float]:
        """Position at time `t_s` since the start (walkers ping-pong along their path)."""
        if self.static or len(self.path) < 2:
            return self.x, self.y
        pts = np.asarray(self.path, float)
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        cum = np.concatenate([[0.0], np.cumsum(seg)])
        total = cum[-1]
        s = (self.speed_mps * t_s) % (2 * total)
        s = 2 * total - s if s > total else s
        return float(np.interp(s, cum, pts[:, 0])), float(np.interp(s, cum, pts[:, 1]))

    def heading(self, t_s: float) -> float:
        """Walking direction (static objects: their yaw)."""
        if self.static or len(self.path) < 2:
            return self.yaw
        a, b = np.array(self.position(t_s)), np.array(self.position(t_s + 0.05))
        d = b - a
        return float(np.arctan2(d[1], d[0])) if np.hypot(*d) > 1e-9 else self.yaw

    def footprint_segments(self, t_s: float = 0.0) -> np.ndarray:
        """Box outline as (4, 2, 2) segments (empty for circles)."""
        if self.shape != "box":
            return np.zeros((0, 2, 2))
        x, y = self.position(t_s)
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        hl, hw = self.length / 2, self.width / 2
        local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
        corners = local @ np.array([[c, s], [-s, c]]) + [x, y]
        return np.stack([corners, np.roll(corners, -1, axis=0)], axis=1)


@dataclass(frozen=True)
class World:
    """Walls (N, 2, 2) [m], objects, the loop route (closed polyline of waypoints) and the start pose."""

    name: str
    walls: np.ndarray
    objects: tuple[WorldObject, ...]
    route: np.ndarray  # (K, 2) waypoints of one loop, first == last
    wall_height: float = WALL_HEIGHT_M
    seed: int = 0
    rooms: dict[str, tuple[float, float, float, float]] = field(default_factory=dict)  # x0, y0, x1, y1

    def primitives(self, t_s: float,
                   min_height: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Object footprints at `t_s` taller than `min_height`: (segments (S,2,2), segment owner (S,),
        circles (C,3) as cx, cy, r, circle owner (C,)); owners index `objects`."""
        segs, seg_owner, circles, circle_owner = [], [], [], []
        for i, obj in enumerate(self.objects):
            if obj.height <= min_height:
                continue
            if obj.shape == "box":
                segs.append(obj.footprint_segments(t_s))
                seg_owner += [i] * 4
            else:
                circles.append((*obj.position(t_s), obj.radius))
                circle_owner.append(i)
        return (
            np.concatenate(segs) if segs else np.zeros((0, 2, 2)),
            np.array(seg_owner, dtype=np.int64),
            np.array(circles, dtype=float).reshape(-1, 3),
            np.array(circle_owner, dtype=np.int64),
        )


def _wall_with_doors(a: tuple[float, float], b: tuple[float, float], doors: list[float]) -> list[np.ndarray]:
    """Axis-aligned wall a->b split by doorways centred at the given coordinates along it."""
    a_, b_ = np.array(a, float), np.array(b, float)
    axis = 0 if a_[1] == b_[1] else 1
    lo, hi = sorted((a_[axis], b_[axis]))
    cuts = [lo]
    for c in sorted(doors):
        cuts += [c - DOOR_WIDTH_M / 2, c + DOOR_WIDTH_M / 2]
    cuts.append(hi)
    out = []
    for s, e in zip(cuts[::2], cuts[1::2]):
        p, q = a_.copy(), a_.copy()
        p[axis], q[axis] = s, e
        out.append(np.stack([p, q]))
    return out


# Layout (metres) of the default world before shifting the start pose to the origin:
# four rooms (x 0-10 / 10-20, y 0-5 / 7-12) around a corridor (y 5-7); doorways link each room to the
# corridor (x = 3 and x = 17) and the two rooms of a row to each other (x = 10).
_LAYOUT_START = (5.0, 2.5)
_LAYOUT_ROUTE = [
    (5.0, 2.5), (11.0, 2.5), (15.0, 2.5), (17.0, 3.6), (17.0, 8.4), (15.0, 10.0), (9.0, 10.0),
    (5.0, 10.0), (3.0, 8.4), (3.0, 3.6), (5.0, 2.5),
]
_LAYOUT_ROOMS = {
    "room_sw": (0.0, 0.0, 10.0, 5.0), "room_se": (10.0, 0.0, 20.0, 5.0),
    "room_ne": (10.0, 7.0, 20.0, 12.0), "room_nw": (0.0, 7.0, 10.0, 12.0), "corridor": (0.0, 5.0, 20.0, 7.0),
}
# (class, x, y, yaw, shape, length, width, height); circle: length = diameter
_LAYOUT_OBJECTS: list[tuple[str, float, float, float, str, float, float, float]] = [
    # south-west room
    ("dining table", 6.5, 0.9, 0.0, "box", 1.4, 0.8, 0.75),
    ("chair", 5.35, 0.9, 0.0, "circle", 0.5, 0.5, 0.9),
    ("chair", 7.65, 0.9, 0.0, "circle", 0.5, 0.5, 0.9),
    ("potted plant", 0.8, 0.8, 0.0, "circle", 0.45, 0.45, 1.0),
    ("potted plant", 9.2, 4.3, 0.0, "circle", 0.4, 0.4, 0.85),
    ("tv", 0.3, 2.5, np.pi / 2, "box", 1.0, 0.2, 1.2),
    # south-east room
    ("dining table", 13.0, 4.2, 0.0, "box", 1.2, 0.7, 0.75),
    ("chair", 11.9, 4.2, 0.0, "circle", 0.5, 0.5, 0.9),
    ("chair", 14.1, 4.2, 0.0, "circle", 0.5, 0.5, 0.9),
    ("person", 18.8, 1.0, 0.0, "circle", 0.5, 0.5, 1.7),
    ("potted plant", 19.3, 4.3, 0.0, "circle", 0.45, 0.45, 1.0),
    ("tv", 15.0, 0.3, 0.0, "box", 1.0, 0.2, 1.2),
    # north-east room
    ("dining table", 13.0, 11.35, 0.0, "box", 1.4, 0.7, 0.75),
    ("chair", 11.85, 11.35, 0.0, "circle", 0.5, 0.5, 0.9),
    ("chair", 14.15, 11.35, 0.0, "circle", 0.5, 0.5, 0.9),
    ("potted plant", 19.3, 7.7, 0.0, "circle", 0.45, 0.45, 1.0),
    ("tv", 16.5, 11.7, 0.0, "box", 1.0, 0.2, 1.2),
    ("person", 19.0, 11.0, 0.0, "circle", 0.5, 0.5, 1.75),
    # north-west room
    ("dining table", 7.0, 8.0, 0.0, "box", 1.4, 0.8, 0.75),
    ("chair", 5.85, 8.0, 0.0, "circle", 0.5, 0.5, 0.9),
    ("chair", 8.15, 8.0, 0.0, "circle", 0.5, 0.5, 0.9),
    ("potted plant", 0.7, 11.3, 0.0, "circle", 0.45, 0.45, 1.0),
    ("tv", 0.3, 10.0, np.pi / 2, "box", 1.0, 0.2, 1.2),
    # corridor
    ("potted plant", 10.0, 6.5, 0.0, "circle", 0.4, 0.4, 0.9),
]
_WALKER_PATH = [(4.0, 11.3), (8.5, 11.3)]  # person walking along the north-west room's north wall
WALKER_SPEED_MPS = 1.0
POSITION_JITTER_M = 0.15
MIN_ROUTE_CLEARANCE_M = 0.6  # footprint edge to route centreline
MIN_WALL_CLEARANCE_M = 0.05


def _default_walls() -> list[np.ndarray]:
    walls = [np.array([[0.0, 0.0], [20.0, 0.0]]), np.array([[20.0, 0.0], [20.0, 12.0]]),
             np.array([[20.0, 12.0], [0.0, 12.0]]), np.array([[0.0, 12.0], [0.0, 0.0]])]
    walls += _wall_with_doors((0.0, 5.0), (20.0, 5.0), [3.0, 17.0])
    walls += _wall_with_doors((0.0, 7.0), (20.0, 7.0), [3.0, 17.0])
    walls += _wall_with_doors((10.0, 0.0), (10.0, 5.0), [2.5])
    walls += _wall_with_doors((10.0, 7.0), (10.0, 12.0), [10.0])
    walls.append(np.array([[6.0, 5.0], [6.0, 4.2]]))  # short partition stubs: features for scan matching
    walls.append(np.array([[15.5, 7.0], [15.5, 7.6]]))
    return walls


def point_segment_distance(points: np.ndarray, segments: np.ndarray) -> np.ndarray:
    """Distances (P, S) from points (P, 2) to segments (S, 2, 2)."""
    p = np.asarray(points, float)[:, None, :]
    a, b = segments[None, :, 0, :], segments[None, :, 1, :]
    ab = b - a
    u = np.clip(np.sum((p - a) * ab, -1) / np.maximum(np.sum(ab * ab, -1), 1e-12), 0.0, 1.0)
    return np.linalg.norm(p - (a + u[..., None] * ab), axis=-1)


def segments_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) bool: segment a_i properly crosses segment b_j (segments (N, 2, 2); touching ends do not)."""
    a, b = np.asarray(a, float)[:, None], np.asarray(b, float)[None, :]

    def side(p: np.ndarray, q: np.ndarray, r: np.ndarray) -> np.ndarray:
        return np.sign((q[..., 0] - p[..., 0]) * (r[..., 1] - p[..., 1])
                       - (q[..., 1] - p[..., 1]) * (r[..., 0] - p[..., 0]))

    a0, a1, b0, b1 = a[..., 0, :], a[..., 1, :], b[..., 0, :], b[..., 1, :]
    return (side(a0, a1, b0) * side(a0, a1, b1) < 0) & (side(b0, b1, a0) * side(b0, b1, a1) < 0)


def object_clearance(obj: WorldObject, points: np.ndarray, t_s: float = 0.0) -> np.ndarray:
    """Distance from points (P, 2) to the object's footprint edge, negative inside the footprint."""
    if obj.shape == "box":
        edge = point_segment_distance(points, obj.footprint_segments(t_s)).min(axis=1)
        c, s = np.cos(obj.yaw), np.sin(obj.yaw)
        d = np.asarray(points, float) - obj.position(t_s)
        inside = (np.abs(d @ [c, s]) < obj.length / 2) & (np.abs(d @ [-s, c]) < obj.width / 2)
        return np.where(inside, -edge, edge)
    return np.linalg.norm(np.asarray(points, float) - obj.position(t_s), axis=1) - obj.radius


def _route_segments(route: np.ndarray) -> np.ndarray:
    return np.stack([route[:-1], route[1:]], axis=1)


def default_world(seed: int = 0) -> World:
    """The 20 x 12 m four-room world with a corridor; object positions, yaws and colours vary with `seed`."""
    rng = np.random.default_rng([seed, 101])
    shift = np.array(_LAYOUT_START)
    walls = np.stack(_default_walls()) - shift
    route = np.array(_LAYOUT_ROUTE) - shift
    route_segs = _route_segments(route)
    objects: list[WorldObject] = []
    for i, (cls, x, y, yaw, shape, length, width, height) in enumerate(_LAYOUT_OBJECTS):
        jitter = rng.uniform(-POSITION_JITTER_M, POSITION_JITTER_M, 2)
        yaw_j = yaw + (rng.uniform(-np.pi, np.pi) if shape == "circle" else rng.uniform(-0.15, 0.15))
        tint = rng.integers(-20, 21, 3)
        colour = tuple(int(c) for c in np.clip(np.array(CLASS_COLOURS[cls]) + tint, 0, 255))
        radius = length / 2 if shape == "circle" else float(np.hypot(length, width) / 2)
        candidates = [(x + jitter[0], y + jitter[1], yaw_j), (x, y, yaw)]  # fall back to the nominal slot
        for cx, cy, cyaw in candidates:
            obj = WorldObject(i, cls, float(cx - shift[0]), float(cy - shift[1]), float(cyaw), shape,
                              float(radius), float(length), float(width), float(height), colour)
            if _placement_ok(obj, walls, route_segs):
                break
        objects.append(obj)
    walker_path = tuple((float(px - shift[0]), float(py - shift[1])) for px, py in _WALKER_PATH)
    objects.append(WorldObject(len(objects), "person", *walker_path[0], 0.0, "circle", 0.25, 0.5, 0.5, 1.75,
                               CLASS_COLOURS["person"], static=False, path=walker_path,
                               speed_mps=WALKER_SPEED_MPS))
    rooms = {k: (a - shift[0], b - shift[1], c - shift[0], d - shift[1])
             for k, (a, b, c, d) in _LAYOUT_ROOMS.items()}
    return World("default", walls, tuple(objects), route, seed=seed, rooms=rooms)


def footprint_samples(obj: WorldObject, per_edge: int = 8, around: int = 24) -> np.ndarray:
    """(P, 2) points on a static object's footprint outline: `per_edge` along each box edge (corners
    included), `around` on a circle."""
    if obj.shape == "box":
        outline = obj.footprint_segments()
        s = np.linspace(0, 1, per_edge)[None, :, None]
        return (outline[:, 0, None, :] * (1 - s) + outline[:, 1, None, :] * s).reshape(-1, 2)
    ang = np.linspace(0, 2 * np.pi, around, endpoint=False)
    return np.stack([obj.x + obj.radius * np.cos(ang), obj.y + obj.radius * np.sin(ang)], axis=1)


def _placement_ok(obj: WorldObject, walls: np.ndarray, route_segs: np.ndarray) -> bool:
    """Footprint clear of walls and of the route by the margins (and crossing no wall: the outline samples
    alone let a long box straddle a wall between two of them)."""
    if obj.shape == "box" and segments_cross(obj.footprint_segments(), walls).any():
        return False
    samples = footprint_samples(obj)
    wall_d = point_segment_distance(samples, walls).min()
    if obj.shape == "circle":
        centre_d = float(point_segment_distance(np.array([[obj.x, obj.y]]), walls).min())
        wall_d = min(wall_d, centre_d - obj.radius)
    route_d = point_segment_distance(samples, route_segs).min()
    return bool(wall_d >= MIN_WALL_CLEARANCE_M and route_d >= MIN_ROUTE_CLEARANCE_M)


def twin_rooms_world(seed: int = 0) -> World:
    """Two identical 6.5 x 5 m rooms side by side, each with a doorway to a shared corridor; the route
    visits both (perceptual aliasing for loop-closure tests)."""
    walls: list[np.ndarray] = [np.array([[0.0, 0.0], [13.0, 0.0]]), np.array([[13.0, 0.0], [13.0, 8.0]]),
                               np.array([[13.0, 8.0], [0.0, 8.0]]), np.array([[0.0, 8.0], [0.0, 0.0]])]
    walls += _wall_with_doors((0.0, 5.0), (13.0, 5.0), [3.0, 10.0])
    walls += [np.array([[6.5, 0.0], [6.5, 5.0]])]
    layout_objects = []
    for ox in (0.0, 7.0):  # same furniture, same place in each room
        layout_objects += [("dining table", ox + 3.0, 1.0, 0.0, "box", 1.4, 0.8, 0.75),
                           ("chair", ox + 1.85, 1.0, 0.0, "circle", 0.5, 0.5, 0.9),
                           ("potted plant", ox + 5.4, 4.3, 0.0, "circle", 0.45, 0.45, 1.0)]
    start = np.array([3.0, 3.0])
    route = np.array([(3.0, 3.0), (3.0, 6.5), (10.0, 6.5), (10.0, 3.0), (10.0, 6.5), (3.0, 6.5), (3.0, 3.0)])
    objects = tuple(
        WorldObject(i, c, x - start[0], y - start[1], yaw, s,
                    l / 2 if s == "circle" else float(np.hypot(l, w) / 2), l, w, h, CLASS_COLOURS[c])
        for i, (c, x, y, yaw, s, l, w, h) in enumerate(layout_objects)
    )
    # start heading +y in the layout: rotate so the start heading is +x
    rot = np.array([[0.0, 1.0], [-1.0, 0.0]])  # (x, y) -> (y, -x)
    walls_m = (np.stack(walls) - start) @ rot.T
    route_m = (route - start) @ rot.T
    objects = tuple(
        WorldObject(o.id, o.class_id, *(np.array([o.x, o.y]) @ rot.T).tolist(), o.yaw - np.pi / 2, o.shape,
                    o.radius, o.length, o.width, o.height, o.colour)
        for o in objects
    )
    return World("twin_rooms", walls_m, objects, route_m, seed=seed)

