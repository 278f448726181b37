"""The surfaces of confirmed neighbours in an outline: core discs, runs into the outer region, footprints."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.semantic.neighbours import Neighbours, on_neighbours

FRIDGE = Neighbours.from_priors(np.zeros((1, 2)), np.array([[0.75, 0.7]]), np.array([np.nan]))


def _line(a: tuple[float, float], b: tuple[float, float], step: float = 0.02) -> np.ndarray:
    n = int(np.ceil(np.hypot(b[0] - a[0], b[1] - a[1]) / step)) + 1
    return np.linspace(a, b, n)


def test_a_neighbours_whole_face_is_its_surface_and_the_object_behind_is_not():
    """A refrigerator's side face seen obliquely, then (after a step in depth) the face of a TV behind it:
    the face is the refrigerator's up to its corners, beyond its core disc; the TV's points all stay."""
    side = _line((0.33, 0.33), (0.33, -0.33))
    tv = _line((0.4, -0.62), (1.2, -0.62))
    on = on_neighbours(np.concatenate([side, tv]), FRIDGE)
    assert on[: len(side)].all() and not on[len(side):].any()
    core_only = on_neighbours(side, FRIDGE, gap_m=0.0)  # no runs: only the disc of half the smaller side
    assert 0 < core_only.sum() < len(side)


def test_a_surface_that_passes_a_neighbours_corner_without_entering_its_core_stays():
    passing = _line((0.45, 0.6), (0.45, -0.6))  # within half the prior's diagonal, outside the core
    assert np.hypot(0.45, 0.0) < FRIDGE.outer_r[0]
    assert not on_neighbours(passing, FRIDGE).any()
    assert not on_neighbours(np.zeros((0, 2)), FRIDGE).any()
    assert not on_neighbours(passing, Neighbours.empty()).any()


def test_an_elongated_neighbour_ends_at_its_footprint_rectangle():
    """A table's long face, then a chair standing on at its end (a step within the gap): the run is the
    table's within its agreed footprint (turned by 30 deg in the frame), the chair beyond it is not; turned
    the other way the rectangle does not hold the face's ends."""
    yaw = np.pi / 6
    rot = np.array([[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]])
    centre = np.array([2.0, 1.0])
    face = _line((-0.75, 0.43), (0.75, 0.43))
    chair = _line((0.86, 0.43), (1.3, 0.43))  # 0.11 m on: one run with the face
    pts = np.concatenate([face, chair]) @ rot.T + centre
    table = Neighbours.from_priors(centre[None], np.array([[1.5, 0.85]]), np.array([yaw]))
    on = on_neighbours(pts, table)
    assert on[: len(face)].all() and not on[len(face):].any()
    across = Neighbours.from_priors(centre[None], np.array([[1.5, 0.85]]), np.array([yaw + np.pi / 2]))
    assert 0 < on_neighbours(pts, across)[: len(face)].sum() < len(face)


def test_the_detections_own_object_keeps_its_surface_beside_a_neighbour():
    """A table's long face runs on into a chair pushed against it: seen as the table, the chair's surface is
    the chair's, but the table's face within the chair's outer disc stays the table's once the table itself
    is known (its own footprint); unknown, the run takes it."""
    chair = Neighbours.from_priors(np.array([[0.0, 0.0]]), np.array([[0.55, 0.5]]), np.array([np.nan]))
    seat = _line((-0.1, 0.24), (0.1, 0.24))  # the chair's surface, in its core (0.3 m)
    face = _line((0.2, 0.24), (0.8, 0.24))  # the table's, 0.1 m on: one run with the chair's
    pts = np.concatenate([seat, face])
    table = Neighbours.from_priors(np.array([[0.85, 0.64]]), np.array([[1.4, 0.8]]), np.array([0.0]))
    known = on_neighbours(pts, chair, own=table)
    assert known[: len(seat)].all() and not known[len(seat):].any()
    unknown = on_neighbours(pts, chair)
    in_outer = np.hypot(pts[:, 0], pts[:, 1]) <= chair.outer_r[0]
    assert unknown[in_outer].all() and not unknown[~in_outer].any() and in_outer[len(seat):].any()


def test_an_elongated_neighbours_spine_is_its_length_axis_inside_the_footprint():
    """The class vote measures to the spine: a point off a table's end is as near it as one off its middle."""
    pts = np.array([[0.9, 0.0], [0.2, 0.3], [0.0, 0.0]])
    sizes = np.array([[1.5, 0.85]])
    agreed = Neighbours.from_priors(np.zeros((1, 2)), sizes, np.array([0.0])).spine_distance(pts)[:, 0]
    assert agreed == pytest.approx([0.9 - (0.75 - 0.425), 0.3, 0.0])
    turned = Neighbours.from_priors(np.zeros((1, 2)), sizes, np.array([np.pi / 2])).spine_distance(pts)[:, 0]
    assert turned == pytest.approx([0.9, 0.2, 0.0])  # (0.2, 0.3): beside the spine, 0.2 m across
    unknown = Neighbours.from_priors(np.zeros((1, 2)), sizes, np.array([np.nan])).spine_distance(pts)[:, 0]
    assert unknown == pytest.approx(np.hypot(pts[:, 0], pts[:, 1]))
