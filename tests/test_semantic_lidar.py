"""LiDAR range correction: beam lookup at a bearing, the fusion gate, the outline's scale correction,
the running depth scale and the silhouette cluster."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.records import Scan
from graphmap.semantic.lidar import (DepthScale, beam_cluster, beam_points, behind_surface, convex_part,
                                     corner_beams, cut_sides, depth_sigma, fuse_ranges, lidar_scale,
                                     returns_at, seed_surfaces, seen_past_end, silhouette_ends)

N = 360


def scan(ranges: np.ndarray, stamp_ns: int = 0) -> Scan:
    return Scan("/scan", stamp_ns, "laser", -np.pi, 2 * np.pi / N, 0.1, 20.0, np.asarray(ranges, np.float32))


def beam(angle: float) -> int:
    return int(round((angle + np.pi) / (2 * np.pi / N))) % N


def test_returns_at_looks_up_the_beam_at_the_bearing():
    r = np.full(N, 8.0)
    r[beam(0.5)] = 3.0
    laser = np.array([1.0, 2.0, 0.25])  # laser pose in the map
    p = laser[:2] + 3.0 * np.array([np.cos(0.75), np.sin(0.75)])  # bearing 0.5 in the laser frame
    rho, got, _ = returns_at(p[None, :], laser, scan(r), beams=0)
    assert rho[0] == pytest.approx(3.0) and got[0] == pytest.approx(3.0)
    r2 = r.copy()
    r2[beam(0.5)] = np.nan  # a dropout: a neighbour beam within the window is taken
    _, got, _ = returns_at(p[None, :], laser, scan(r2), beams=1)
    assert got[0] == pytest.approx(8.0)


def test_fusion_gate_fuses_an_agreeing_return_and_ignores_a_disagreeing_one():
    depth = np.array([3.05, 3.05, 3.05])
    lidar = np.array([3.00, 3.50, np.nan])  # agrees, the wall behind a low object, no return
    sd = depth_sigma(depth, 0.002, 0.01)
    fused, agree = fuse_ranges(depth, lidar, sd, 0.02, gate_m=0.3, gate_sigma=3.0)
    assert agree.tolist() == [True, False, False]
    wd, wl = 1 / sd[0] ** 2, 1 / 0.02 ** 2
    assert fused[0] == pytest.approx((wd * 3.05 + wl * 3.0) / (wd + wl))
    assert 3.0 < fused[0] < 3.025  # the LiDAR (2 cm) outweighs the depth (~4 cm at 3 m)
    assert fused[1:].tolist() == depth[1:].tolist()


def test_gate_grows_with_the_depth_noise():
    far = np.array([9.0])
    sd = depth_sigma(far, 0.002, 0.01)  # ~0.18 m at 9 m
    _, agree = fuse_ranges(far, far - 0.4, sd, 0.02, gate_m=0.3, gate_sigma=3.0)
    assert agree[0]


def test_lidar_scale_removes_a_depth_scale_bias():
    # an object face 3 m ahead (laser at the base origin, camera 0.3 m ahead of it); depth reads 1.5 % long
    ys = np.linspace(-0.2, 0.2, 9)
    cam = np.array([0.3, 0.0])
    true_pts = np.stack([np.full_like(ys, 3.3), ys], axis=1)
    biased = cam + 1.015 * (true_pts - cam)
    r = np.full(N, 10.0)
    for p in true_pts:
        r[beam(float(np.arctan2(p[1], p[0])))] = float(np.hypot(*p))
    factor, raw, agreeing = lidar_scale(biased, cam, np.zeros(3), np.zeros(3), scan(r), 0.002, 0.01, 0.005,
                                        0.3, 3.0, 1)
    assert len(agreeing) >= 5
    assert raw == pytest.approx(1 / 1.015, abs=0.003)
    assert factor == pytest.approx(1 / 1.015, abs=0.004)
    # a low object the LiDAR passes over: only the wall 10 m away -> no correction
    factor, raw, agreeing = lidar_scale(biased, cam, np.zeros(3), np.zeros(3), scan(np.full(N, 10.0)), 0.002,
                                        0.01, 0.005, 0.3, 3.0, 1)
    assert factor is None and raw is None and len(agreeing) == 0


def test_depth_scale_is_a_running_median():
    s = DepthScale(keep=50, min_samples=5)
    for v in (0.985, 0.986, 0.984):
        s.add(v)
    assert s.factor == 1.0  # not enough evidence yet
    for v in (0.985, 0.985, 2.0):
        s.add(v)
    assert s.factor == pytest.approx(0.985, abs=1e-3)


def test_beam_cluster_follows_the_object_and_stops_at_range_jumps():
    r = np.full(N, 9.0)
    obj = [beam(a) for a in np.deg2rad(np.arange(-6, 7))]  # an object 13 beams wide at ~3 m
    r[obj] = 3.0 + 0.01 * np.arange(len(obj))
    r[obj[4]] = np.nan  # one dropout is bridged
    idx = beam_cluster(scan(r), np.array(obj[6:8]))
    assert set(idx.tolist()) == set(obj) - {obj[4]}
    pts = beam_points(scan(r), idx)
    assert np.all(np.abs(np.hypot(pts[:, 0], pts[:, 1]) - 3.06) < 0.07)
    r[obj[3]] = np.nan  # and two in a row (once in ~25 silhouettes of 100 beams at 2 % dropouts)
    idx = beam_cluster(scan(r), np.array(obj[6:8]))
    assert set(idx.tolist()) == set(obj) - {obj[3], obj[4]}
    ends = {e.beam: e.kind for e in silhouette_ends(scan(r), idx)}
    assert ends == {obj[0]: "background", obj[-1]: "background"}  # the gap is no end
    r[obj[2]] = np.nan  # three: a gap the silhouette ends at, nothing returning past it
    idx = beam_cluster(scan(r), np.array(obj[6:8]))
    assert set(idx.tolist()) == set(obj[5:])
    ends = {e.beam: e.kind for e in silhouette_ends(scan(r), idx)}
    assert ends == {obj[5]: "background", obj[-1]: "background"}


def test_silhouette_ends_tell_background_occluder_and_open_ends_apart():
    r = np.full(N, 9.0)
    obj = [beam(a) for a in np.deg2rad(np.arange(-6, 7))]
    r[obj] = 3.0
    chair = [beam(a) for a in np.deg2rad(np.arange(7, 11))]  # nearer, just past the object's left end
    r[chair] = 2.0
    idx = beam_cluster(scan(r), np.array(obj[6:8]))
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx)}
    assert set(ends) == {obj[0], obj[-1]}
    assert ends[obj[0]].kind == "background"
    assert ends[obj[-1]].kind == "occluded"
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(10.5), abs=1e-6)  # past the chair's last beam
    wall = np.full(N, 3.0)  # a continuous surface: the cluster stops at max_beams, its ends are unknown
    idx = beam_cluster(scan(wall), np.array([beam(0.0)]), max_beams=5)
    assert {e.kind for e in silhouette_ends(scan(wall), idx)} == {"open"}


def test_seeds_on_an_object_and_the_wall_past_its_end_are_two_surfaces():
    """Seeds on an object's face (3 m) and on the wall 0.3 m behind it, seen past its right end: two
    surfaces; the wall is seen past the object's end, not the object past the wall's."""
    r = np.full(N, 9.0)
    obj = [beam(a) for a in np.deg2rad(np.arange(-2, 9))]
    wall = [beam(a) for a in np.deg2rad(np.arange(-20, -2))]
    r[obj], r[wall] = 3.0, 3.3
    surfaces = seed_surfaces(scan(r), np.array(obj[:4] + wall[-3:]))
    assert sorted(map(set, (s.tolist() for s in surfaces)), key=len) == [set(obj), set(wall)]
    face, behind = sorted(surfaces, key=len)
    assert seen_past_end(scan(r), behind, face) and not seen_past_end(scan(r), face, behind)
    assert len(seed_surfaces(scan(r), np.array(obj[:4]))) == 1
    r[wall] = 3.1  # within the jump gate: one surface (a face and what it touches are not told apart here)
    assert len(seed_surfaces(scan(r), np.array(obj[:4] + wall[-3:]))) == 1


def test_an_occluders_shadow_goes_on_past_dropouts_on_it():
    """A bed in front of the object's left part spans 30 beams; a beam of it, or two in a row, return
    nothing (dropouts, 2 % of beams on the simulated LiDAR). The shadow goes on to the bed's last beam: the
    object may go on behind all of it. Three dropouts in a row, or a farther return after one, end the
    shadow there."""
    r = np.full(N, 9.0)
    obj = [beam(a) for a in np.deg2rad(np.arange(-6, 7))]
    r[obj] = 3.0
    bed = [beam(a) for a in np.deg2rad(np.arange(7, 37))]
    r[bed] = 2.0
    r[bed[10]] = np.inf
    idx = beam_cluster(scan(r), np.array(obj[6:8]))
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx)}
    assert ends[obj[-1]].kind == "occluded"
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(36.5), abs=1e-6)
    r[bed[11]] = np.inf
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx)}
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(36.5), abs=1e-6)
    r[bed[12]] = np.inf
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx)}
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(16.5), abs=1e-6)  # before the gap
    r[bed[11:13]] = 2.0, 2.0
    r[bed[11]] = 9.0
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx)}
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(16.5), abs=1e-6)


def test_blocked_returns_of_another_object_end_the_silhouette():
    """A chair against the object's left end at nearly its range (no jump: the cluster would run on into
    it), known to be another object (`blocked`): the cluster stops before it; a blocked return at about
    the same range or nearer is an occluder (the object may go on behind it, up to its shadow's end), one
    well beyond the jump gate is the background."""
    r = np.full(N, 9.0)
    obj = [beam(a) for a in np.deg2rad(np.arange(-6, 7))]
    r[obj] = 3.0
    chair = [beam(a) for a in np.deg2rad(np.arange(7, 11))]
    r[chair] = 3.08  # within the 0.15 m gate: one surface by range alone
    assert set(chair) <= set(beam_cluster(scan(r), np.array(obj[6:8])).tolist())
    blocked = np.zeros(N, bool)
    blocked[chair] = True
    idx = beam_cluster(scan(r), np.array(obj[6:8] + chair[:1]), blocked=blocked)  # a seed on it is dropped
    assert set(idx.tolist()) == set(obj)
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx, blocked=blocked)}
    assert ends[obj[0]].kind == "background"
    assert ends[obj[-1]].kind == "occluded"
    assert ends[obj[-1]].shadow_rad == pytest.approx(np.deg2rad(10.5), abs=1e-6)  # where the chair ends
    r[chair] = 3.5  # well behind the end: the object ends there
    ends = {e.beam: e for e in silhouette_ends(scan(r), idx, blocked=blocked)}
    assert ends[obj[-1]].kind == "background"
    assert [e.kind for e in silhouette_ends(scan(r), beam_cluster(scan(r), np.array(chair), blocked=blocked),
                                            blocked=blocked)] == []  # all seeds blocked: no silhouette


@pytest.mark.parametrize("n_beams", [360, 1440])
def test_beam_cluster_grows_to_a_size_not_a_beam_count(n_beams: int):
    """Along a continuous wall the silhouette stops 1 m from its seed with a 1 deg or a 0.25 deg LiDAR."""
    ranges = np.full(n_beams, 3.0, np.float32)
    wall = Scan("/scan", 0, "laser", -np.pi, 2 * np.pi / n_beams, 0.1, 20.0, ranges)
    seed = n_beams // 2  # straight ahead
    idx = beam_cluster(wall, np.array([seed]), max_beams=n_beams, max_extent_m=1.0)
    pts = beam_points(wall, idx)
    gap = np.hypot(*(pts - beam_points(wall, np.array([seed]))[0]).T)
    assert gap.max() <= 1.0 and gap.max() > 1.0 - 3.0 * 2 * np.pi / n_beams
    assert {e.kind for e in silhouette_ends(wall, idx)} == {"open"}


def wall_along(y: float, x_end: float, behind: float = 9.0) -> np.ndarray:
    """Ranges of a straight wall y = `y` from the laser's side out to x = `x_end` (nothing else but a
    background `behind` m away), with 1.5 cm noise."""
    ang = -np.pi + 2 * np.pi / N * np.arange(N)
    with np.errstate(divide="ignore"):
        r = np.where((ang > 0) & (ang < np.pi), y / np.sin(ang), np.inf)
    on = (r * np.cos(ang) <= x_end) & np.isfinite(r)
    return np.where(on, r + np.random.default_rng(0).normal(0.0, 0.015, N), behind)


def test_a_wall_seen_at_a_grazing_angle_is_one_surface_to_its_end():
    """A wall 1 m to the side, ending 4 m ahead (14 deg from the beams there): neighbouring beams' ranges
    differ by up to 0.5 m, more than the jump gate, yet they lie on one line. The silhouette follows it to
    its last beam, whose end is the background past it; it stopped 3.1 m ahead before (a false end)."""
    r = wall_along(1.0, 4.0)
    idx = beam_cluster(scan(r), np.array([beam(np.pi / 2)]), max_beams=N)
    x = beam_points(scan(r), idx)[:, 0]
    assert x.max() == pytest.approx(4.0, abs=0.25)
    assert np.diff(r[idx]).max() > 0.3  # beyond the jump gate, one surface all the same
    ends = {e.beam: e.kind for e in silhouette_ends(scan(r), idx)}
    assert ends[int(idx[np.argmax(x)])] == "background"


def test_a_wall_too_close_to_the_beam_to_follow_has_an_unknown_end():
    """The same wall going on to 20 m: past 10 deg from the beams its range is not predicted; the
    silhouette stops there and its end is open, not an object's end."""
    r = wall_along(1.0, 20.0)
    idx = beam_cluster(scan(r), np.array([beam(np.pi / 2)]), max_beams=N)
    x = beam_points(scan(r), idx)[:, 0]
    assert 4.5 < x.max() < 7.0  # 1 m / tan(10 deg) = 5.7 m
    ends = {e.beam: e.kind for e in silhouette_ends(scan(r), idx)}
    assert ends[int(idx[np.argmax(x)])] == "open"


def test_a_nearer_object_past_a_grazing_wall_is_not_on_it():
    """A box 0.3 m off the wall's line, past its end: off the line by more than the gate, it ends the
    silhouette there (an occluder's nearer return, not more wall)."""
    r = wall_along(1.0, 4.0)
    past = [beam(a) for a in np.deg2rad(np.arange(10, 14))]
    r[past] = 0.7 / np.sin(np.deg2rad(np.arange(10, 14)))
    idx = beam_cluster(scan(r), np.array([beam(np.pi / 2)]), max_beams=N)
    assert not set(past) & set(idx.tolist())
    x = beam_points(scan(r), idx)[:, 0]
    assert x.max() == pytest.approx(4.0, abs=0.25)


Segment = tuple[tuple[float, float], tuple[float, float]]


def cast(segments: list[Segment], noise_m: float = 0.015, n: int = N, seed: int = 1) -> np.ndarray:
    """Ranges of `n` beams round the circle from the laser at the origin to the nearest of `segments` (9 m
    background), with noise."""
    ang = -np.pi + 2 * np.pi / n * np.arange(n)
    u = np.stack([np.cos(ang), np.sin(ang)], axis=1)
    r = np.full(n, 9.0)
    for (ax, ay), (bx, by) in segments:
        d = np.array([bx - ax, by - ay])
        den = u[:, 0] * d[1] - u[:, 1] * d[0]
        with np.errstate(divide="ignore", invalid="ignore"):
            s_ = (ax * d[1] - ay * d[0]) / den  # range along the beam
            t = (ax * u[:, 1] - ay * u[:, 0]) / den  # position along the segment
        hit = np.isfinite(s_) & (s_ > 0) & (t >= 0) & (t <= 1)
        r = np.where(hit & (s_ < r), s_, r)
    return r + np.random.default_rng(seed).normal(0.0, noise_m, n)


def test_a_silhouette_is_cut_where_it_turns_a_corner_onto_a_wall():
    """A couch (1.9 x 0.9 m) with its back against a wall, seen from beside its front: the silhouette runs
    along the front, round the (convex) front corner along the end face, then round the (concave) back
    corner onto the wall, all without a range jump. It is cut at the back corner; the front corner stays."""
    front, back = 1.0, 1.9  # couch from x = 1.0 to 1.9 m, y = 0.5 to 2.4 m; wall x = 1.9 m
    couch = [((front, 0.5), (front, 2.4)), ((front, 0.5), (back, 0.5))]
    wall = [((back, -3.0), (back, 0.5))]
    r = cast(couch + wall)
    seeds = np.array([beam(np.arctan2(y, front)) for y in (1.0, 1.2, 1.4)])
    idx = beam_cluster(scan(r), seeds, max_beams=N, max_extent_m=2.5)
    pts = beam_points(scan(r), idx)
    assert (pts[:, 1] < 0.3).sum() >= 5  # it did run on along the wall
    mask, cuts = convex_part(scan(r), idx, seeds)
    kept = pts[mask]
    assert kept[:, 1].min() > 0.5 - 0.1 and kept[:, 0].max() < back + 0.05  # couch only, end face included
    assert ((kept[:, 0] > 1.5) & (kept[:, 1] < 0.6)).any()
    assert len(cuts) == 1 and np.hypot(*(beam_points(scan(r), np.array(cuts))[0] - (back, 0.5))) < 0.15
    no_wall = cast(couch)
    idx = beam_cluster(scan(no_wall), seeds, max_beams=N, max_extent_m=2.5)
    mask, cuts = convex_part(scan(no_wall), idx, seeds)
    assert mask.all() and cuts == []  # a box's own corner is convex: nothing is cut


FINE = 1440  # beams of a 0.25 deg scan


def _fine_scan(segments: list[Segment], seed: int, noise_m: float = 0.02) -> Scan:
    """A 0.25 deg scan (UST-10LX class: 2 cm noise) from the origin of the nearest of `segments`."""
    r = cast(segments, noise_m, FINE, seed)
    return Scan("/scan", 0, "laser", -np.pi, 2 * np.pi / FINE, 0.1, 20.0, r.astype(np.float32))


def _fine_beam(angle: float) -> int:
    """The beam of a `_fine_scan` at `angle`."""
    return int(round((angle + np.pi) / (2 * np.pi / FINE))) % FINE


def test_a_corner_cut_keeps_no_returns_of_the_wall_past_it():
    """A bed's head end 6 cm before a wall, seen past its corner by a 0.25 deg LiDAR with 2 cm noise: the
    silhouette runs up the bed's side and on along the wall; cut at that corner, the returns past the
    crossing of the two lines, or nearer the wall's line than the side's, are the wall's (the polyline's
    vertex was often one: the bed 8 cm wider in the median of 40 draws, a wall return kept in all). Near the
    crossing the two lines cannot tell a return's surface; a side meeting the wall without a gap (the couch
    above) keeps its length to within the noise."""
    def kept(segments: list[Segment], seed: int) -> np.ndarray:
        sc = _fine_scan(segments, seed)
        seeds = np.array([_fine_beam(np.arctan2(y, 1.0)) for y in (1.0, 1.2, 1.4)])
        idx = beam_cluster(sc, seeds, max_beams=FINE, max_extent_m=3.5)
        mask, _ = convex_part(sc, idx, seeds, tol_m=0.08)
        return beam_points(sc, idx)[mask]

    bed = [((1.0, 0.5), (3.0, 0.5)), ((1.0, 0.5), (1.0, 2.06)), ((-1.0, 2.12), (3.0, 2.12))]
    ends = np.array([kept(bed, seed)[:, 1].max() for seed in range(40)])
    assert np.median(ends) < 2.08 and (ends > 2.09).sum() <= 20
    couch = [((1.0, 0.5), (1.0, 2.4)), ((1.0, 0.5), (1.9, 0.5)), ((1.9, -3.0), (1.9, 0.5))]
    faces = [k[k[:, 1] < 0.6, 0] for k in (kept(couch, seed) for seed in range(40))]
    ends = np.array([f.max() for f in faces if len(f)])  # (a stray cut drops the end face in a few draws)
    assert len(ends) >= 30 and abs(np.median(ends) - 1.9) < 0.03


def test_corner_beams_are_where_the_silhouette_turns_either_way():
    """The couch against a wall above: its front corner (convex) and its back corner onto the wall (concave)
    are both corners; a straight wall has none."""
    front, back = 1.0, 1.9
    r = cast([((front, 0.5), (front, 2.4)), ((front, 0.5), (back, 0.5)), ((back, -3.0), (back, 0.5))])
    seeds = np.array([beam(np.arctan2(y, front)) for y in (1.0, 1.2, 1.4)])
    idx = beam_cluster(scan(r), seeds, max_beams=N, max_extent_m=2.5)
    at = beam_points(scan(r), corner_beams(scan(r), idx))
    assert len(at) == 2
    assert np.hypot(*(at - (front, 0.5)).T).min() < 0.15 and np.hypot(*(at - (back, 0.5)).T).min() < 0.15
    straight = cast([((2.0, -2.0), (2.0, 2.0))])
    idx = beam_cluster(scan(straight), np.array([beam(0.0)]), max_beams=N, max_extent_m=2.5)
    assert len(idx) > 20 and len(corner_beams(scan(straight), idx)) == 0


def test_a_return_behind_a_walls_line_is_hidden_by_it():
    """A wall along y = 2 m ending at x = 1 m; past its end, returns of a surface 6 cm behind the wall's line
    and of one 5 cm in front of it, within a range gate of the wall's end either way: only the first is
    behind the wall (what goes on past it is hidden), told by the wall's line, not the ranges alone."""
    wall = [((1.0, 2.0), (4.0, 2.0))]
    for y, hidden in ((2.06, True), (1.95, False)):
        r = cast(wall + [((0.0, y), (0.97, y))])
        i = beam(np.arctan2(y, 0.9))  # the other surface, just past the wall's end
        j = beam(np.arctan2(2.0, 1.1))  # the wall's end
        assert abs(r[i] - r[j]) < 0.15
        assert behind_surface(scan(r), np.arange(i, i + 5), np.arange(j, j - 40, -1), 0.02) is hidden


def test_a_face_past_a_door_jambs_end_is_behind_the_wall_in_noise():
    """A couch's end face seen through a door, 4 cm past the end of the wall it stands behind (office
    ust-10lx seed 2's door-side couch): the wall hides the couch's part past the jamb, within the range gate
    of the face. At 0.25 deg and 2 cm noise two neighbouring wall returns, 4-8 mm apart, give the wall's
    line only to their noise; the line fitted to its returns over 0.3 m tells it in every draw, also where
    the junction's own beam is the wall's (the median of the face's first returns). A face meeting a wall
    from in front of it (a couch's end against the wall behind) is not behind it."""
    jamb = np.arctan2(1.0, 0.5)  # the wall's end, seen from the laser
    wall = np.arange(_fine_beam(jamb) - 1, _fine_beam(np.arctan2(1.0, 2.0)), -1)  # nearest the jamb first
    face = np.arange(_fine_beam(jamb), _fine_beam(np.arctan2(2.0, 0.54)))
    for seed in range(20):
        sc = _fine_scan([((0.5, 1.0), (3.0, 1.0)), ((0.54, 1.06), (0.54, 2.0))], seed)
        assert abs(sc.ranges[face[0]] - sc.ranges[wall[0]]) < 0.15 + 0.01  # within the jump gate
        assert behind_surface(sc, face, wall, 0.04)
        assert behind_surface(sc, np.concatenate([wall[:1], face]), wall[1:], 0.04)
    # the couch of the corner test above, its end face (y = 0.5 m) meeting the wall behind it (x = 1.9 m)
    corner = np.arctan2(0.5, 1.9)
    end_face = np.arange(_fine_beam(corner) + 1, _fine_beam(np.arctan2(0.5, 1.0)))  # from the corner inwards
    behind = np.arange(_fine_beam(corner) - 1, _fine_beam(np.arctan2(-1.0, 1.9)), -1)
    for seed in range(20):
        sc = _fine_scan([((1.0, 0.5), (1.0, 2.4)), ((1.0, 0.5), (1.9, 0.5)), ((1.9, -3.0), (1.9, 0.5))], seed)
        assert not behind_surface(sc, end_face, behind, 0.04)


def test_cut_sides_are_the_kept_run_and_the_surface_cut_off_nearest_first():
    """A silhouette of beams 350-359 and 0-9 on the 360-beam circle (it wraps), kept from beam 355 on: at the
    cut, the kept beams walk away from it and the cut-off ones towards the silhouette's other end."""
    idx = np.array(list(range(0, 10)) + list(range(350, 360)))
    keep = ~np.isin(idx, np.arange(350, 355))
    own, off = cut_sides(scan(np.full(N, 3.0)), idx, keep, 355)
    assert own.tolist() == [355, 356, 357, 358, 359, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    assert off.tolist() == [354, 353, 352, 351, 350]
    keep = idx < 5  # cut at beam 4, the rest cut off past it (and, round the wrap, on the other side)
    own, off = cut_sides(scan(np.full(N, 3.0)), idx, keep, 4)
    assert own.tolist() == [4, 3, 2, 1, 0] and off.tolist()[:2] == [5, 6]
    assert [a.tolist() for a in cut_sides(scan(np.full(N, 3.0)), idx, np.ones(len(idx), bool), 4)] == [[], []]


def test_a_round_object_is_not_cut():
    """A plant pot (0.25 m radius) 1.5 m away, as a 16-sided polygon, with 1.5 cm noise: no corner turns away
    from the laser."""
    c, rad = np.array([1.5, 0.3]), 0.25
    k = np.linspace(0, 2 * np.pi, 17)
    poly = c + rad * np.stack([np.cos(k), np.sin(k)], axis=1)
    r = cast([(tuple(a), tuple(b)) for a, b in zip(poly[:-1], poly[1:])])
    seeds = np.array([beam(np.arctan2(0.3, 1.25))])
    idx = beam_cluster(scan(r), seeds, max_beams=N, max_extent_m=1.0)
    assert len(idx) >= 8
    mask, cuts = convex_part(scan(r), idx, seeds)
    assert mask.all() and cuts == []


def test_stray_returns_on_a_noisy_wall_are_no_corner():
    """A straight wall 3.5 m away seen by a 0.25 deg LiDAR with 2 cm noise (UST-10LX class): single returns
    5-7 cm off the line are common among its ~200 beams. With the simplification at 4 sigma and sides of at
    least three beams and 0.1 m, nothing is cut; at 0.05 m with single-beam sides it was."""
    n = 1440
    ang = -np.pi + 2 * np.pi / n * np.arange(n)
    with np.errstate(divide="ignore"):
        r = np.where(np.abs(ang) < np.deg2rad(25), 3.5 / np.cos(ang), 9.0)
    r = r + np.random.default_rng(3).normal(0.0, 0.02, n)
    wall = Scan("/scan", 0, "laser", -np.pi, 2 * np.pi / n, 0.1, 20.0, r.astype(np.float32))
    seeds = np.array([n // 2])
    idx = beam_cluster(wall, seeds, max_beams=n, max_extent_m=2.0)
    assert len(idx) > 190  # the whole wall
    mask, cuts = convex_part(wall, idx, seeds, tol_m=0.08)
    assert mask.all() and cuts == []
    _, cuts = convex_part(wall, idx, seeds, tol_m=0.05, min_side_m=0.0, min_side_beams=1)
    assert cuts  # the stray returns the defaults are there for


def test_a_silhouette_goes_on_where_its_surface_reappears_past_an_occluder():
    """A couch's face seen obliquely (3.5 m long, nearest to the laser 1.66 m away at 60 deg) with a chair in
    front of it at 19-34 deg. Past the chair's shadow the face reappears on the line of the silhouette's last
    straight stretch -- nearer than its end beside the chair by more than the jump gate, so it is not more
    shadow: the silhouette goes on along it to the face's far end, and the gap is no end. Without the line
    tolerance, or where what reappears lies off the line (a wall 0.3 m behind), it ends at the chair."""
    face = ((3.0, 0.2), (-0.5, 2.2))
    chair = ((1.418, 0.488), (1.244, 0.839))  # 19 to 34 deg, 1.5 m away
    r = cast([face, chair])
    seeds = np.array([beam(np.deg2rad(a)) for a in (5, 8, 11)])
    on_face = [beam(np.deg2rad(a)) for a in (40, 60, 90)]
    idx = beam_cluster(scan(r), seeds, max_beams=N, max_extent_m=4.0, line_tol_m=0.05)
    assert set(on_face) <= set(idx.tolist())
    assert not {beam(np.deg2rad(a)) for a in (24, 28)} & set(idx.tolist())  # the chair is not the couch
    ends = silhouette_ends(scan(r), idx)
    assert sorted(e.kind for e in ends) == ["background", "background"]  # the face's two ends, no gap end
    plain = beam_cluster(scan(r), seeds, max_beams=N, max_extent_m=4.0)
    assert not set(on_face) & set(plain.tolist())
    assert "occluded" in {e.kind for e in silhouette_ends(scan(r), plain)}
    # past the chair the face lies 0.3 m back
    behind = cast([((3.0, 0.2), (2.04, 0.74)), ((1.85, 1.20), (-0.44, 2.52)), chair])
    idx = beam_cluster(scan(behind), seeds, max_beams=N, max_extent_m=4.0, line_tol_m=0.05)
    assert not set(on_face) & set(idx.tolist())
    assert "occluded" in {e.kind for e in silhouette_ends(scan(behind), idx)}


def test_a_few_agreeing_returns_do_not_rescale_an_outline_the_lidar_does_not_see():
    """A bench lower than the LiDAR plane, its face 3 m ahead: the plane passes over it, and the wall
    behind returns within the gate only beside the bench's end (3 of its 9 outline points, 0.25 m beyond).
    Those alone would stretch the outline by 8 %; with a minimum agreeing fraction of one half the outline
    is not rescaled and seeds no silhouette."""
    ys = np.linspace(-0.2, 0.2, 9)
    cam = np.array([0.3, 0.0])
    pts = np.stack([np.full_like(ys, 3.3), ys], axis=1)
    r = np.full(N, 10.0)
    for p in pts[:3]:
        r[beam(float(np.arctan2(p[1], p[0])))] = float(np.hypot(*p)) + 0.25
    args = (pts, cam, np.zeros(3), np.zeros(3), scan(r), 0.002, 0.01, 0.005, 0.3, 3.0, 0)
    factor, _, agreeing = lidar_scale(*args)
    assert len(agreeing) == 3 and factor == pytest.approx(1.08, abs=0.01)
    factor, raw, agreeing = lidar_scale(*args, min_fraction=0.5)
    assert factor is None and raw is None and len(agreeing) == 0
    r[[beam(float(np.arctan2(p[1], p[0]))) for p in pts[3:6]]] = np.hypot(pts[3:6, 0], pts[3:6, 1]) + 0.25
    factor, _, agreeing = lidar_scale(*args[:4], scan(r), *args[5:], min_fraction=0.5)
    assert len(agreeing) == 6 and factor == pytest.approx(1.08, abs=0.01)  # 6 of 9 agree: it sees it
