"""LiDAR-corrected range of the visible surface (graphmap mode).

The D435's depth error grows with z^2 and carries a scale error (datasheet: <= 2 % at 2 m); a 2D LiDAR
measures range to ~1-2 cm at any distance, but only in its plane (objects must be tall enough to cross
it). Per detection, every point of the visible outline (`centre.surface_outline`) is looked up in the
scan nearest in time: the beam at its bearing from the laser (plus `beams` neighbours; the return
closest to the depth range). A return that agrees with the depth range within the gate
(max(gate_m, gate_sigma x sigma)) is fused by inverse-variance weighting; a disagreeing one (the LiDAR
passes over a low object, or sees something else) is ignored. The outline is then rescaled about the
camera by the median fused / depth range ratio of the agreeing points.

`DepthScale` keeps a robust running estimate of the depth scale (median of the LiDAR / depth ratios of
agreeing points, one per detection): detections without agreeing returns are corrected by it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from itertools import takewhile

import numpy as np

from graphmap.records import Scan

GRAZING_MIN_RAD = np.deg2rad(10.0)  # surfaces seen closer to the beam than this are not followed
GRAZING_SIN = float(np.sin(GRAZING_MIN_RAD))
# a silhouette goes on past an occluder where the surface reappears on the line of its last 0.3-1 m (the
# longest straight stretch; at least 3 returns within the line tolerance)
BRIDGE_BASE_M = (0.3, 0.6, 1.0)
BRIDGE_BEAMS = 3
# an object's returns next to where it meets a nearer surface: how many tell whether they lie behind it
JUNCTION_BEAMS = 5
# beams in a row without a return that a surface goes on across (dropouts: the simulated LiDAR drops 2 % of
# beams, two in a row about once in 2,500 beams -- once in 25 silhouettes of 100 beams -- and a real one more
# on dark or shiny surfaces); more in a row is a gap: nothing returns there
DROPOUTS_BRIDGED = 2


def depth_sigma(z: np.ndarray, sigma_per_m2: float, scale_sigma: float) -> np.ndarray:
    """1-sigma depth error at range z: random (k z^2) and scale (s z) parts in quadrature."""
    z = np.asarray(z, float)
    return np.hypot(sigma_per_m2 * z * z, scale_sigma * z)


def returns_at(points_map: np.ndarray, laser_pose: np.ndarray, scan: Scan,
               beams: int, with_index: bool = False) -> tuple[np.ndarray, ...]:
    """For map points (n, 2): (range from the laser, the scan's range at their bearing (NaN: none), unit
    beam directions (n, 2) in the map). Of the beam at the bearing and `beams` on each side, the valid
    return closest to the point's range is taken."""
    pts = np.asarray(points_map, float).reshape(-1, 2)
    lx, ly, lyaw = (float(v) for v in laser_pose)
    rel = pts - [lx, ly]
    rho = np.hypot(rel[:, 0], rel[:, 1])
    bearing = np.arctan2(rel[:, 1], rel[:, 0]) - lyaw
    ranges = np.asarray(scan.ranges, float)
    n = len(ranges)
    out = np.full(len(pts), np.nan)
    if n == 0 or scan.angle_increment == 0:
        dirs = rel / np.maximum(rho, 1e-9)[:, None]
        return (rho, out, dirs, np.full(len(pts), -1)) if with_index else (rho, out, dirs)
    full = scan.full_circle
    if scan.beam_angles is not None:  # each beam's own angle (a de-skewed scan): the nearest
        centre = _nearest_beam(scan.beam_angles, bearing)
    else:
        rel_angle = bearing - scan.angle_min
        if full:
            rel_angle = rel_angle % (2 * np.pi)
        else:
            rel_angle = (rel_angle + np.pi) % (2 * np.pi) - np.pi
        centre = np.rint(rel_angle / scan.angle_increment).astype(np.int64)
    idx = centre[:, None] + np.arange(-beams, beams + 1)[None, :]
    if full:
        idx %= n
        inside = np.ones(idx.shape, bool)
    else:
        inside = (idx >= 0) & (idx < n)
        idx = np.clip(idx, 0, n - 1)
    r = ranges[idx]
    ok = inside & np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)
    diff = np.where(ok, np.abs(r - rho[:, None]), np.inf)
    best = np.argmin(diff, axis=1)
    got = np.isfinite(diff[np.arange(len(pts)), best])
    out[got] = r[np.arange(len(pts)), best][got]
    dirs = rel / np.maximum(rho, 1e-9)[:, None]
    if with_index:
        return rho, out, dirs, np.where(got, idx[np.arange(len(pts)), best], -1)
    return rho, out, dirs


def _nearest_beam(angles: np.ndarray, bearings: np.ndarray) -> np.ndarray:
    """Index of the beam whose angle is nearest each bearing, around the circle."""
    turn = 2 * np.pi
    on_circle = np.mod(angles, turn)
    order = np.argsort(on_circle, kind="stable")
    ring = on_circle[order]
    b = np.mod(bearings, turn)
    after = np.searchsorted(ring, b) % len(ring)
    before = (after - 1) % len(ring)
    gap_after = np.abs((ring[after] - b + np.pi) % turn - np.pi)
    gap_before = np.abs((ring[before] - b + np.pi) % turn - np.pi)
    return order[np.where(gap_before <= gap_after, before, after)].astype(np.int64)


def fuse_ranges(rho_depth: np.ndarray, rho_lidar: np.ndarray, sigma_depth: np.ndarray, sigma_lidar: float,
                gate_m: float, gate_sigma: float) -> tuple[np.ndarray, np.ndarray]:
    """Inverse-variance fusion where the LiDAR agrees: (fused ranges, agree mask). Disagreeing or missing
    returns leave the depth range."""
    rho_depth = np.asarray(rho_depth, float)
    rho_lidar = np.asarray(rho_lidar, float)
    sd = np.asarray(sigma_depth, float)
    gate = np.maximum(gate_m, gate_sigma * np.hypot(sd, sigma_lidar))
    agree = np.isfinite(rho_lidar) & (np.abs(rho_lidar - rho_depth) <= gate)
    wd, wl = 1.0 / np.maximum(sd, 1e-9) ** 2, 1.0 / sigma_lidar ** 2
    fused = np.where(agree, (wd * rho_depth + wl * np.where(agree, rho_lidar, 0.0)) / (wd + wl), rho_depth)
    return fused, agree


class DepthScale:
    """Running robust estimate of the depth scale (LiDAR range / depth range) from agreeing points."""

    def __init__(self, keep: int = 300, min_samples: int = 20) -> None:
        self.samples: deque[float] = deque(maxlen=keep)
        self.min_samples = min_samples

    def add(self, ratio: float) -> None:
        if np.isfinite(ratio):
            self.samples.append(float(ratio))

    @property
    def factor(self) -> float:
        """Multiply depth ranges by this (1 until enough samples)."""
        if len(self.samples) < self.min_samples:
            return 1.0
        return float(np.median(self.samples))


def lidar_scale(points_base: np.ndarray, origin_base: np.ndarray, base_pose: np.ndarray,
                laser_pose_map: np.ndarray, scan: Scan, depth_sigma_per_m2: float, depth_scale_sigma: float,
                lidar_sigma_m: float, gate_m: float, gate_sigma: float, beams: int,
                min_points: int = 3, min_fraction: float = 0.0
                ) -> tuple[float | None, float | None, np.ndarray]:
    """Range correction of one outline: (factor on camera ranges from fusion, raw LiDAR / depth ratio,
    beam indices of the agreeing points); factors None when fewer than `min_points` agree, and no agreeing
    beams either when fewer than `min_fraction` of the outline's points do (the LiDAR does not see the
    object: its plane passes over a bench, and the wall just behind it agrees near their corner)."""
    c, s = np.cos(base_pose[2]), np.sin(base_pose[2])
    rot = np.array([[c, -s], [s, c]])
    pts_map = np.asarray(points_base, float) @ rot.T + base_pose[:2]
    cam_map = rot @ np.asarray(origin_base, float) + base_pose[:2]
    rho_l_d, rho_l, dirs, beam = returns_at(pts_map, laser_pose_map, scan, beams, with_index=True)
    z_cam = np.linalg.norm(pts_map - cam_map, axis=1)
    fused, agree = fuse_ranges(rho_l_d, rho_l, depth_sigma(z_cam, depth_sigma_per_m2, depth_scale_sigma),
                               lidar_sigma_m, gate_m, gate_sigma)
    n = int(agree.sum())
    if n < min_fraction * len(pts_map):
        return None, None, np.zeros(0, np.int64)
    if n < min_points:
        return None, None, beam[agree]
    laser_xy = np.asarray(laser_pose_map[:2], float)
    p_fused = laser_xy + fused[agree, None] * dirs[agree]
    p_lidar = laser_xy + rho_l[agree, None] * dirs[agree]
    z0 = np.maximum(z_cam[agree], 1e-6)
    factor = float(np.median(np.linalg.norm(p_fused - cam_map, axis=1) / z0))
    raw = float(np.median(np.linalg.norm(p_lidar - cam_map, axis=1) / z0))
    return factor, raw, beam[agree]


def _valid_returns(scan: Scan) -> tuple[np.ndarray, np.ndarray]:
    """The ranges (float) and which of them are returns within [range_min, range_max]."""
    r = np.asarray(scan.ranges, float)
    return r, np.isfinite(r) & (r >= scan.range_min) & (r <= scan.range_max)


def continues(xy: np.ndarray, r: np.ndarray, prev: int | None, i: int, q: int, tol: float) -> bool | None:
    """Whether beam q's return lies on the surface of beam i's: within `tol` of i's range, or -- a surface
    seen at a grazing angle, where neighbouring beams' ranges differ by more than any gate -- within `tol`
    of where the line through the returns of beams `prev` and i (both on the surface) meets beam q. None
    (cannot tell) when that line runs within `GRAZING_MIN_RAD` of beam q and q's return is farther: the
    surface may go on, too close to the beam for its range there to be predicted."""
    if abs(r[q] - r[i]) <= tol:
        return True
    if prev is None:
        return False
    along = line_range(xy[prev], xy[i] - xy[prev], xy[q] / r[q])
    if along is None:
        return None if r[q] > r[i] else False
    return bool(along > 0 and abs(r[q] - along) <= tol)


def line_range(point: np.ndarray, direction: np.ndarray, beam: np.ndarray) -> float | None:
    """Range along the unit `beam` direction (from the laser) to the line through `point` along
    `direction`; None where the line runs within `GRAZING_MIN_RAD` of the beam (the range there is not
    predicted)."""
    across = beam[0] * direction[1] - beam[1] * direction[0]  # |d| sin(angle between the beam and the line)
    if abs(across) < GRAZING_SIN * np.hypot(direction[0], direction[1]):
        return None
    return float((point[0] * direction[1] - point[1] * direction[0]) / across)


def behind_surface(scan: Scan, own: np.ndarray, surface: np.ndarray, tol_m: float) -> bool:
    """Whether an object's returns next to where it meets another surface (`own`: its beams, the one at the
    junction first; the median of the first `JUNCTION_BEAMS`) lie behind that surface by more than `tol_m`
    along their beams: behind the line fitted to its returns (`surface`: its beams, the one next to the
    object first) within `BRIDGE_BASE_M[0]` of the first -- at a 0.25 deg LiDAR's spacing two neighbouring
    returns give a line's direction only to their noise, and the junction's own beam may be either's --
    or, with a single return or a line seen at a grazing angle, behind its range. That surface hides what
    goes on past them."""
    pts = beam_points(scan, np.asarray(surface, np.int64))
    pts = pts[np.isfinite(pts).all(axis=1)]
    own = np.asarray(own, np.int64)[:JUNCTION_BEAMS]
    mine = beam_points(scan, own)
    fine = np.isfinite(mine).all(axis=1)
    own, mine = own[fine], mine[fine]
    if len(pts) == 0 or len(own) == 0:
        return False
    pts = pts[np.hypot(*(pts - pts[0]).T) <= BRIDGE_BASE_M[0]]
    mean = pts.mean(axis=0)
    direction = _line_direction(pts) if len(pts) >= 2 else None
    r = np.hypot(mine[:, 0], mine[:, 1])
    behind = []
    for rho, xy in zip(r, mine):
        along = None if direction is None else line_range(mean, direction, xy / rho)
        behind.append(rho - (along if along is not None and along > 0 else float(np.hypot(*pts[0]))))
    return bool(np.median(behind) > tol_m)


def cut_sides(scan: Scan, idx: np.ndarray, keep: np.ndarray, cut: int) -> tuple[np.ndarray, np.ndarray]:
    """Either side of the kept beam `cut` of the silhouette `idx` (sorted; `keep`: the kept mask over it),
    nearest first: (the kept beams from `cut` on, the cut-off ones past it: the surface it was cut from).
    Both empty where no neighbour of `cut` was cut off."""
    n, full = len(idx), scan.full_circle
    p = int(np.searchsorted(idx, cut))

    def walk(step: int, kept: bool) -> list[int]:
        out, q = [], p + step
        while (0 <= q < n or full) and len(out) < n:
            q %= n
            if bool(keep[q]) != kept:
                break
            out.append(int(idx[q]))
            q += step
        return out

    for step in (-1, 1):
        off = walk(step, False)
        if off:
            return np.array([int(idx[p])] + walk(-step, True), np.int64), np.array(off, np.int64)
    return np.zeros(0, np.int64), np.zeros(0, np.int64)


def _neighbour(i: int, step: int, n: int, full: bool) -> int | None:
    """The beam `step` from beam `i` (wrapping on a full circle); None past the scan's edge."""
    j = i + step
    if full:
        return j % n
    return j if 0 <= j < n else None


def _member_before(i: int, step: int, member: np.ndarray, n: int, full: bool) -> int | None:
    """The beam before `i` in walking direction `step` if it is on the silhouette (`member`), else None: the
    second point of the line `continues` extends."""
    back = _neighbour(i, -step, n, full)
    return back if back is not None and member[back] else None


def beam_cluster(scan: Scan, seeds: np.ndarray, jump_m: float = 0.15, max_beams: int = 180,
                 max_extent_m: float = np.inf, blocked: np.ndarray | None = None,
                 line_tol_m: float | None = None) -> np.ndarray:
    """Indices of the beams connected to the `seeds` (neighbouring valid returns on one surface: ranges
    within `jump_m` + 1 % of the range, or on the line of the last two returns -- a surface seen at a
    grazing angle, see `continues`): the object's silhouette in the laser plane, also where it leaves the
    camera's view. It grows at most `max_beams` each way and stops before a return farther
    than `max_extent_m` from the seeds' mean point (a size, whatever the LiDAR's resolution) and before a
    `blocked` beam (mask: returns from another object). With `line_tol_m`, it goes on past a nearer occluder
    (or a blocked one) where the surface reappears beyond its shadow on the silhouette's line (`_bridge`).
    Empty without seeds."""
    seeds = np.unique(np.asarray(seeds, np.int64))
    seeds = seeds[seeds >= 0]
    r, valid = _valid_returns(scan)
    other = np.zeros(len(r), bool) if blocked is None else np.asarray(blocked, bool)
    n = len(r)
    seeds = seeds[seeds < n]
    seeds = seeds[~other[seeds]]
    if len(seeds) == 0 or n == 0:
        return np.zeros(0, np.int64)
    full = scan.full_circle
    member = np.zeros(n, bool)
    member[seeds] = valid[seeds]
    xy = beam_points(scan, np.arange(n))
    centre = xy[seeds[valid[seeds]]].mean(axis=0) if valid[seeds].any() else np.zeros(2)
    for step in (1, -1):
        for s0 in seeds.tolist():
            i, count = s0, 0
            prev = _member_before(i, step, member, n, full)
            while count < max_beams:
                # the next beam; dropouts are bridged
                j = _past_dropout(_neighbour(i, step, n, full), valid, step, n, full)
                if j is None or not valid[j]:
                    break
                tol = jump_m + 0.01 * r[i]
                if other[j] or not continues(xy, r, prev, i, j, tol):
                    # another object, a range jump or a surface too close to the beam to follow; past a
                    # nearer one the surface may reappear
                    run = [] if line_tol_m is None or r[j] > r[i] + tol else _bridge(
                        xy, r, valid, other, member, i, j, step, tol, line_tol_m, max_beams, full)
                    run = list(takewhile(lambda b: np.hypot(*(xy[b] - centre)) <= max_extent_m, run))
                    if len(run) < BRIDGE_BEAMS:
                        break
                    member[run] = True  # the surface goes on behind the occluder
                    prev, i, count = run[-2], run[-1], count + len(run)
                    continue
                if member[j] or np.hypot(*(xy[j] - centre)) > max_extent_m:
                    break
                member[j] = True
                prev, i, count = i, j, count + 1
    return np.flatnonzero(member)


def seed_surfaces(scan: Scan, seeds: np.ndarray, **cluster: object) -> list[np.ndarray]:
    """The separate surfaces the `seeds` lie on: per group of seeds, the `beam_cluster` (same `cluster`
    arguments) grown from one of them, which holds the others of its group. One, unless the seeds fall
    on returns that no surface connects (an object's face and the wall seen past its end)."""
    left = np.unique(np.asarray(seeds, np.int64))
    surfaces: list[np.ndarray] = []
    while len(left):
        idx = beam_cluster(scan, left[:1], **cluster)  # type: ignore[arg-type]
        if len(idx) == 0:
            left = left[1:]
            continue
        surfaces.append(idx)
        left = left[~np.isin(left, idx) & (left != left[0])]
    return surfaces


def seen_past_end(scan: Scan, surface: np.ndarray, other: np.ndarray, jump_m: float = 0.15) -> bool:
    """Whether `surface` (beam indices) is seen past an end of the nearer surface `other`: next to one of
    its ends (past dropouts, `DROPOUTS_BRIDGED`) lies a return of `other` nearer than its own by more than
    the jump gate (`jump_m` + 1 % of the range)."""
    r, valid = _valid_returns(scan)
    n, full = len(r), scan.full_circle
    member = np.zeros(n, bool)
    member[surface] = True
    theirs = np.zeros(n, bool)
    theirs[other] = True
    for i in np.flatnonzero(member).tolist():
        for step in (1, -1):
            q = _past_dropout(_neighbour(i, step, n, full), valid, step, n, full)
            if (q is not None and not member[q] and theirs[q] and valid[q]
                    and r[q] < r[i] - jump_m - 0.01 * r[i]):
                return True
    return False


@dataclass(frozen=True)
class SilhouetteEnd:
    """One end of a `beam_cluster` silhouette: its beam and what lies past it -- "background" (a farther
    return or none: the object's real end), "occluded" (a nearer return: the object may go on behind it,
    up to `shadow_rad`, the laser-frame angle where the occluder's shadow ends) or "open" (the cluster
    stopped on a continuous surface, at `max_beams` or `max_extent_m`, or on one running too close to the
    beam to follow: the end is not known)."""

    beam: int
    kind: str
    shadow_rad: float = float("nan")


def silhouette_ends(scan: Scan, idx: np.ndarray, jump_m: float = 0.15, max_beams: int = 90,
                    blocked: np.ndarray | None = None) -> list[SilhouetteEnd]:
    """The ends of the silhouette `idx` (a `beam_cluster` with the same `jump_m` and `blocked`), classified
    by the next return outwards (past dropouts, `DROPOUTS_BRIDGED`; an occluder's shadow, too, goes on
    past dropouts on the occluder); see `SilhouetteEnd`. A `blocked` return (another
    object) next to an end and not farther than it (beyond the jump gate) is an occluder: the object may go
    on behind it (a table's end under a chair)."""
    r, valid = _valid_returns(scan)
    other = np.zeros(len(r), bool) if blocked is None else np.asarray(blocked, bool)
    n, full = len(r), scan.full_circle
    member = np.zeros(n, bool)
    member[np.asarray(idx, np.int64)] = True
    xy = beam_points(scan, np.arange(n))
    ends: list[SilhouetteEnd] = []
    for i in np.flatnonzero(member).tolist():
        for step in (1, -1):
            q = _neighbour(i, step, n, full)
            if q is None:
                ends.append(SilhouetteEnd(i, "open"))  # the scan's edge
                continue
            if member[q]:
                continue
            if not valid[q]:  # dropouts are bridged
                q2 = _past_dropout(q, valid, step, n, full)
                if q2 is not None and member[q2]:
                    continue
                if q2 is None or not valid[q2]:
                    ends.append(SilhouetteEnd(i, "background"))  # nothing returns past it
                    continue
                q = q2
            tol = jump_m + 0.01 * r[i]
            prev = _member_before(i, step, member, n, full)
            if not other[q] and continues(xy, r, prev, i, q, tol) is not False:
                ends.append(SilhouetteEnd(i, "open"))  # the surface goes on, or may (grazing)
            elif r[q] > r[i] + tol:
                ends.append(SilhouetteEnd(i, "background"))
            else:  # nearer, or another object's return next to it: it may go on behind
                last = _shadow_end(r, valid, other, i, q, step, tol, max_beams, full)
                past = _past_dropout(_neighbour(last, step, n, full), valid, step, n, full)
                if past is not None and member[past]:
                    continue  # the silhouette goes on past the occluder (`beam_cluster`): no end here
                shadow = _angle_between(scan, last, step, full)
                ends.append(SilhouetteEnd(i, "occluded", shadow))
    return ends


def _past_dropout(q: int | None, valid: np.ndarray, step: int, n: int, full: bool) -> int | None:
    """Beam q, or where q returns nothing the first beam past it that does, across at most
    `DROPOUTS_BRIDGED` dropouts in a row (else the beam after them, itself without a return; None past the
    scan's edge)."""
    for _ in range(DROPOUTS_BRIDGED):
        if q is None or valid[q]:
            break
        q = _neighbour(q, step, n, full)
    return q


def _occludes(r: np.ndarray, valid: np.ndarray, other: np.ndarray, i: int, b: int, tol: float) -> bool:
    """Whether beam b's return hides what lies behind it from surface beam i's view: nearer than i's by more
    than `tol`, or another object's (`other`) and not farther."""
    return bool(valid[b]) and (r[b] <= r[i] + tol if other[b] else r[b] < r[i] - tol)


def _shadow_end(r: np.ndarray, valid: np.ndarray, other: np.ndarray, i: int, q: int, step: int, tol: float,
                max_beams: int, full: bool) -> int:
    """The last beam of the shadow of the occluder at beam q next to surface beam i, walking `step`
    (`_occludes`), past dropouts."""
    n = len(r)
    last, count = q, 0
    while count < max_beams:
        q2 = _past_dropout(_neighbour(last, step, n, full), valid, step, n, full)
        if q2 is None or not _occludes(r, valid, other, i, q2, tol):
            break
        last, count = q2, count + 1
    return last


def _bridge(xy: np.ndarray, r: np.ndarray, valid: np.ndarray, other: np.ndarray, member: np.ndarray, i: int,
            q: int, step: int, tol: float, line_tol: float, max_beams: int, full: bool) -> list[int]:
    """Past the shadow of the occluder at beam q next to silhouette end i, walking `step`: the beams where
    the surface reappears on the line of the silhouette's last straight stretch (up to `BRIDGE_BASE_M`
    long, its points within `line_tol` of the line), each within `line_tol` of it -- at least
    `BRIDGE_BEAMS` of them (a couch's face on both sides of the chair in front of it) -- or []."""
    n = len(r)
    near, j = [i], _member_before(i, step, member, n, full)
    while j is not None and np.hypot(*(xy[j] - xy[i])) <= BRIDGE_BASE_M[-1]:
        near.append(j)
        j = _member_before(j, step, member, n, full)
    line = None
    for base in BRIDGE_BASE_M:  # the longest straight stretch before the end
        pts = xy[near][np.hypot(*(xy[near] - xy[i]).T) <= base]
        if len(pts) < BRIDGE_BEAMS or np.hypot(*(pts[-1] - pts[0])) < 0.5 * base:
            break  # too short a stretch to extend its line
        mean = pts.mean(axis=0)
        direction = np.linalg.svd(pts - mean)[2][0]  # its least-squares line
        if np.abs((pts - mean) @ [-direction[1], direction[0]]).max() > line_tol:
            break  # not straight (a corner)
        line = mean, direction
    if line is None:
        return []
    mean, direction = line

    def on_line(b: int) -> bool:
        if not valid[b] or other[b] or member[b]:
            return False
        along = line_range(mean, direction, xy[b] / r[b])
        return along is not None and along > 0 and abs(r[b] - along) <= line_tol

    b: int | None = q
    for _ in range(max_beams):  # across the shadow; a face seen obliquely may reappear nearer than beam i,
        if b is None or on_line(b) or not _occludes(r, valid, other, i, b, tol):  # which only the line tells
            break
        b = _past_dropout(_neighbour(b, step, n, full), valid, step, n, full)
    run: list[int] = []
    while b is not None and len(run) < max_beams and on_line(b):
        run.append(b)
        b = _past_dropout(_neighbour(b, step, n, full), valid, step, n, full)
    return run if len(run) >= BRIDGE_BEAMS else []


def _angle_between(scan: Scan, i: int, step: int, full: bool) -> float:
    """The bearing half a step from beam i in walking direction `step`: halfway to its neighbour."""
    if scan.beam_angles is None:
        return scan.angle_min + scan.angle_increment * (i + 0.5 * step)
    j = _neighbour(i, step, len(scan.ranges), full)
    a = float(scan.beam_angles[i])
    if j is None:  # past the scan's edge
        return a + 0.5 * step * scan.angle_increment
    return a + 0.5 * float((scan.beam_angles[j] - a + np.pi) % (2 * np.pi) - np.pi)


def beam_points(scan: Scan, idx: np.ndarray) -> np.ndarray:
    """(n, 2) points of beams `idx` in the laser frame (NaN or inf where a beam has no return)."""
    ang = scan.angles[np.asarray(idx)]
    r = np.asarray(scan.ranges, float)[idx]
    with np.errstate(invalid="ignore"):
        return np.stack([r * np.cos(ang), r * np.sin(ang)], axis=1)


def _simplify(points: np.ndarray, tol_m: float) -> list[int]:
    """Vertex indices of the Douglas-Peucker simplification of a polyline (n, 2) within `tol_m`."""
    keep = [0, len(points) - 1]
    stack = [(0, len(points) - 1)]
    while stack:
        a, b = stack.pop()
        if b - a < 2:
            continue
        d = points[b] - points[a]
        rel = points[a + 1:b] - points[a]
        length = float(np.hypot(*d))
        off = (np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / length if length > 1e-9
               else np.hypot(rel[:, 0], rel[:, 1]))
        k = int(np.argmax(off))
        if off[k] > tol_m:
            keep.append(a + 1 + k)
            stack += [(a, a + 1 + k), (a + 1 + k, b)]
    return sorted(keep)


def _polyline_turns(scan: Scan, idx: np.ndarray, tol_m: float, min_side_m: float, min_side_beams: int
                    ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, int, int, float]]]:
    """The silhouette `idx` (sorted beam indices) in the order of the beams (`order` over `idx`, starting
    after the largest gap where the scan wraps), its points, and the turns of its polyline simplified within
    `tol_m` between sides of at least `min_side_m` and `min_side_beams`: (the positions in that order of the
    vertex before, the turning one and the one after, the turn angle; > 0 counter-clockwise, away from the
    laser)."""
    n = len(scan.ranges)
    order = np.arange(len(idx))
    if scan.full_circle and len(idx) > 1:  # start after the largest gap (the cluster may wrap past 0)
        gaps = np.diff(np.append(idx, idx[0] + n))
        order = np.roll(order, -(int(np.argmax(gaps)) + 1))
    pts = beam_points(scan, idx[order])
    if len(pts) < 3:
        return order, pts, []
    verts = _simplify(pts, tol_m)
    turns = []
    for a, v, b in zip(verts, verts[1:], verts[2:]):
        d1, d2 = pts[v] - pts[a], pts[b] - pts[v]
        if min(v - a, b - v) < min_side_beams or min(np.hypot(*d1), np.hypot(*d2)) < min_side_m:
            continue
        turns.append((a, v, b, float(np.arctan2(d1[0] * d2[1] - d1[1] * d2[0], d1 @ d2))))
    return order, pts, turns


def corner_beams(scan: Scan, idx: np.ndarray, tol_m: float = 0.05, min_turn_rad: float = np.deg2rad(25.0),
                 min_side_m: float = 0.2, min_side_beams: int = 3) -> np.ndarray:
    """Beams where the silhouette `idx` (sorted beam indices) turns a corner either way: between sides of
    its polyline simplified within `tol_m` (at least `min_side_m` and `min_side_beams` long) whose lines
    fitted to their returns turn by more than `min_turn_rad` (fitted lines, not the vertices' chords: a
    noisy return picked as a vertex turns a chord, not the surface's line)."""
    idx = np.asarray(idx, np.int64)
    order, pts, turns = _polyline_turns(scan, idx, tol_m, min_side_m, min_side_beams)
    out = []
    for a, v, b, _ in turns:
        d1, d2 = _line_direction(pts[a:v + 1]), _line_direction(pts[v:b + 1])
        if abs(np.arctan2(d1[0] * d2[1] - d1[1] * d2[0], d1 @ d2)) > min_turn_rad:
            out.append(int(idx[order[v]]))
    return np.array(out, np.int64)


def _line_direction(points: np.ndarray) -> np.ndarray:
    """Unit direction of the least-squares line through `points` (n, 2), from the first towards the last."""
    centred = points - points.mean(axis=0)
    d = np.linalg.svd(centred, full_matrices=False)[2][0]
    return d if d @ (points[-1] - points[0]) >= 0 else -d


def convex_part(scan: Scan, idx: np.ndarray, seeds: np.ndarray, tol_m: float = 0.05,
                min_turn_rad: float = np.deg2rad(25.0), min_side_m: float = 0.1,
                min_side_beams: int = 3) -> tuple[np.ndarray, list[int]]:
    """The part of the silhouette `idx` (sorted beam indices) that can be one convex object: seen from the
    laser, a convex outline in the order of the beams only ever turns towards the laser (clockwise); where
    the polyline (simplified within `tol_m`: a few sigma of the range noise) turns away by more than
    `min_turn_rad` between sides of at least `min_side_m` and `min_side_beams` (not a stray return), it has
    gone on onto another surface (the wall a couch stands against, round its back corner). Returns the mask
    over `idx` of the stretch between such corners that holds the most `seeds` (without the returns at a cut
    that are the other surface's, `_past_crossing`), and the beams where it was cut."""
    idx = np.asarray(idx, np.int64)
    order, pts, turns = _polyline_turns(scan, idx, tol_m, min_side_m, min_side_beams)
    mask = np.ones(len(idx), bool)
    corners = [v for _, v, _, turn in turns if turn > min_turn_rad]
    if not corners:
        return mask, []
    bounds = [0, *corners, len(pts) - 1]
    is_seed = np.isin(idx[order], np.asarray(seeds, np.int64))
    best = max(range(len(bounds) - 1), key=lambda k: (int(is_seed[bounds[k]:bounds[k + 1] + 1].sum()), -k))
    lo, hi = bounds[best], bounds[best + 1]
    if lo > 0:
        lo = _past_crossing(pts, lo, hi, 1)
    if hi < len(pts) - 1:
        hi = _past_crossing(pts, hi, lo, -1)
    mask[order[:lo]] = False
    mask[order[hi + 1:]] = False
    cuts = [int(idx[order[j]]) for j in (lo, hi) if 0 < j < len(pts) - 1]  # at a corner, not a cluster end
    return mask, cuts


def _past_crossing(pts: np.ndarray, cut: int, other_end: int, step: int) -> int:
    """The kept stretch's bound at a corner cut `cut` (positions in beam order over `pts`; the stretch runs
    from there towards `other_end`, walking `step`), moved inwards past the returns that are the surface's it
    turned onto: beyond the crossing of the two surfaces' lines along the stretch, or nearer that surface's
    line than the stretch's own. The polyline's vertex may be one of them (a wall 6 cm behind a bed's head
    end, seen past its corner: two wall returns kept made the bed 0.1 m wider); near the crossing no line
    tells a return's surface. Lines fitted to each side's returns within `BRIDGE_BASE_M[0]` of the vertex (the
    vertex itself in neither); unchanged where a side has fewer than `BRIDGE_BEAMS` returns or the lines turn
    by less than `GRAZING_MIN_RAD`."""
    near = np.hypot(*(pts - pts[cut]).T) <= BRIDGE_BASE_M[0]
    pos = np.arange(len(pts))
    own = near & ((pos - cut) * step > 0) & ((pos - other_end) * step <= 0)
    off = near & ((pos - cut) * step < 0)
    if own.sum() < BRIDGE_BEAMS or off.sum() < BRIDGE_BEAMS:
        return cut
    m1, d1 = pts[own].mean(axis=0), _line_direction(pts[own])
    m2, d2 = pts[off].mean(axis=0), _line_direction(pts[off])
    den = d1[0] * d2[1] - d1[1] * d2[0]
    if abs(den) < GRAZING_SIN:
        return cut
    delta = m2 - m1
    crossing = m1 + d1 * ((delta[0] * d2[1] - delta[1] * d2[0]) / den)
    if (pts[cut] - m1) @ d1 < 0:
        d1 = -d1  # towards the cut
    n1, n2 = np.array([-d1[1], d1[0]]), np.array([-d2[1], d2[0]])

    def theirs(p: np.ndarray) -> bool:  # past the crossing, or nearer the other surface's line than its own
        return bool((p - crossing) @ d1 > 0 or abs((p - m2) @ n2) < abs((p - m1) @ n1))

    j = cut
    while (j - other_end) * step < 0 and theirs(pts[j]):
        j += step
    return j if abs(j - other_end) >= BRIDGE_BEAMS else cut
