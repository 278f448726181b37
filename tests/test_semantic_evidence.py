"""Negative evidence: when a confirmed object should have been seen (frustum, range, occlusion) and the
unseen-while-expected horizons for dynamic and static classes."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from graphmap.semantic.evidence import NegativeEvidence, expected_visible
from graphmap.semantic.memory import sighting_speed
from graphmap.semantic.objects import ConfirmedObject
from graphmap.semantic.projection import planar_to_matrix

from test_semantic_centre import CAM, t_base_optical, tilted_mounting

NS = 1_000_000_000


def visible(xy: list[tuple[float, float]], depth_value: float, base_pose=(0.0, 0.0, 0.0),
            t_bo: np.ndarray | None = None) -> np.ndarray:
    depth = np.full((CAM.height, CAM.width), depth_value, np.float32)
    t_bo = t_base_optical() if t_bo is None else t_bo
    t_map_optical = planar_to_matrix(np.array(base_pose, float)) @ t_bo
    return expected_visible(np.array(xy, float), np.full(len(xy), 0.25), t_map_optical, CAM.k, CAM.width,
                            depth, (1.0, 1.0), 0.3, 5.0, 20.0, 0.3)


def test_in_view_not_occluded_is_expected():
    # 3 m ahead of the camera (at x = 0.3): the depth shows the wall 6 m away, or the object itself
    assert visible([(3.3, 0.0)], 6.0).tolist() == [True]
    assert visible([(3.3, 0.0)], 3.0 - 0.25).tolist() == [True]


def test_occluded_is_not_expected():
    assert visible([(3.3, 0.0)], 1.0).tolist() == [False]  # something 1 m ahead hides it


def test_outside_frustum_or_range_is_not_expected():
    pts = [(3.3, 3.0), (-3.0, 0.0), (7.0, 0.0), (0.45, 0.0)]  # beside, behind, beyond 5 m, too close
    assert visible(pts, 6.0).tolist() == [False, False, False, False]


def test_no_valid_depth_is_unknown():
    assert visible([(3.3, 0.0)], 0.0).tolist() == [False]


def test_a_camera_turned_down_past_the_horizon_looks_lower_on_the_object():
    """Turned down 35 deg (the image's top row 8 deg below level), the camera's height is above the image: an
    object 1.3 m ahead is looked at lower on its axis, where the camera sees it; 3 m ahead the image shows it
    only below base_link's height (the floor's is not known): not expected. Turned down 60 deg, neither."""
    for pitch_deg, near_in_view in ((35.0, True), (60.0, False)):
        t_bo = tilted_mounting(pitch_deg)
        assert visible([(1.6, 0.0), (3.3, 0.0)], 6.0, t_bo=t_bo).tolist() == [near_in_view, False]
        assert visible([(1.6, 0.0)], 0.5, t_bo=t_bo).tolist() == [False]  # occluded


def obj(oid: int, dynamic: bool, x: float = 3.3, y: float = 0.0, last_ns: int = 0) -> ConfirmedObject:
    return ConfirmedObject(oid, "person" if dynamic else "chair", x, y, 0.0, 0.8, 10, 0, last_ns,
                           dynamic=dynamic)


def test_horizons_for_dynamic_and_static_objects():
    ev = NegativeEvidence(dynamic_horizon_s=2.0, static_horizon_s=30.0, max_frame_gap_s=0.2, moving_m=1.0,
                          moving_unseen_s=2.0)
    objects = [obj(1, True), obj(2, False), obj(3, True)]
    removed_at: dict[int, float] = {}
    for i in range(1, 15 * 40):
        t = i / 15
        alive = [o for o in objects if o.id not in removed_at]
        expected = np.array([o.id != 3 for o in alive])  # 3 is occluded / outside the view all along
        for oid, reason in ev.update(alive, set(), expected, round(t * NS)):
            removed_at[oid] = t
            assert reason == "not seen while in view"
    assert 2.0 < removed_at[1] < 2.2
    assert 30.0 < removed_at[2] < 30.2
    assert 3 not in removed_at


def test_a_detection_resets_the_unseen_time():
    ev = NegativeEvidence(2.0, 30.0, 0.2, 1.0, 2.0)
    person = obj(1, True)
    for i in range(1, 15 * 10):
        detected = {1} if i % 20 == 0 else set()  # seen every 1.33 s
        assert ev.update([person], detected, np.array([True]), round(i / 15 * NS)) == []


def test_a_tracked_walker_is_dropped_when_lost_even_out_of_view():
    ev = NegativeEvidence(2.0, 30.0, 0.2, moving_m=1.0, moving_unseen_s=2.0)
    walker = obj(1, True, x=0.0)
    ev.update([walker], {1}, np.array([True]), 0)
    walker = obj(1, True, x=1.5, last_ns=NS)  # it walked 1.5 m while tracked
    ev.update([walker], {1}, np.array([True]), NS)
    out = []
    for i in range(1, 60):
        out = ev.update([walker], set(), np.array([False]), NS + round(i / 15 * NS))
        if out:
            break
    assert out == [(1, "moving object lost")] and 2.0 < i / 15 < 2.2


@pytest.mark.parametrize("speed,dynamic,lost", [(1.0, True, True), (0.29, True, False), (None, True, False),
                                                (1.0, False, False)])
def test_confirmed_while_walking_is_dropped_when_lost_out_of_view(speed, dynamic, lost):
    """A person promoted from sightings that drifted at >= moving_speed_mps (0.3) was walking: once not
    detected for moving_unseen_s it is dropped even out of view; a standing one (or a static class) stays."""
    ev = NegativeEvidence(2.0, 30.0, 0.2, moving_m=1.0, moving_unseen_s=2.0, moving_speed_mps=0.3)
    person = replace(obj(1, dynamic, last_ns=0), speed_mps=speed)
    removed = []
    for i in range(1, 15 * 10):
        removed += ev.update([person], set(), np.array([False]), round(i / 15 * NS))
        if removed:
            break
    assert bool(removed) == lost
    if lost:
        assert removed == [(1, "moving object lost")] and 2.0 < i / 15 < 2.2


def test_sighting_speed_fits_the_drift_not_the_scatter():
    rng = np.random.default_rng(0)
    t = np.arange(12) / 15 * NS
    walk = sighting_speed(t.astype(np.int64), 0.8 * t / NS + rng.normal(0, 0.05, 12),
                          -0.6 * t / NS + rng.normal(0, 0.05, 12))
    assert walk == pytest.approx(1.0, abs=0.15)
    stand = sighting_speed(t.astype(np.int64), rng.normal(0, 0.05, 12), rng.normal(0, 0.05, 12))
    assert stand < 0.3
    assert sighting_speed([0, 1, 2][:2], [0.0, 1.0], [0.0, 0.0]) is None
    assert sighting_speed([5, 5, 5], [0.0, 1.0, 2.0], [0.0, 0.0, 0.0]) is None
