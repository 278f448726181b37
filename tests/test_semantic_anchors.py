"""Objects riding on every keyframe they were seen from: the per-keyframe sums and the move they give."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.semantic.anchors import KeyframeSightings


def test_an_unmoved_graph_does_not_move_the_object():
    s = KeyframeSightings()
    poses = np.array([[0.0, 0.0, 0.0], [2.0, 1.0, 0.5]])
    s.add(7, 0, poses[0], (1.0, 0.5), 3.0)
    s.add(7, 1, poses[1], (1.1, 0.4), 1.0)
    assert s.shift(7, {0: poses[0], 1: poses[1]}, poses) == pytest.approx([0.0, 0.0], abs=1e-12)


def test_the_object_moves_with_the_weighted_mean_of_its_keyframes_moves():
    s = KeyframeSightings()
    old = np.array([[0.0, 0.0, 0.0], [4.0, 0.0, np.pi]])
    s.add(1, 0, old[0], (2.0, 0.0), 3.0)  # seen 3x (weight) from keyframe 0, once from keyframe 1
    s.add(1, 1, old[1], (2.0, 0.0), 1.0)
    new = old.copy()
    new[1, :2] += [0.0, 0.4]  # a loop closure moves keyframe 1 only
    assert s.shift(1, {0: old[0], 1: old[1]}, new) == pytest.approx([0.0, 0.1])
    turned = old.copy()
    turned[0, 2] = 0.1  # keyframe 0 turns: its sighting 2 m ahead moves sideways
    expected = 0.75 * (2.0 * np.array([np.cos(0.1), np.sin(0.1)]) - [2.0, 0.0])
    assert s.shift(1, {0: old[0], 1: old[1]}, turned) == pytest.approx(expected)


def test_sightings_sum_per_keyframe_and_unknown_objects_have_no_shift():
    s = KeyframeSightings()
    kf = np.array([1.0, 1.0, np.pi / 2])
    s.add(3, 5, kf, (1.0, 2.0), 1.0)  # 1 m ahead of the keyframe
    s.add(3, 5, kf, (1.0, 4.0), 1.0)  # 3 m ahead: the keyframe's entry is the mean, 2 m ahead
    s.add(3, 5, kf, (9.0, 9.0), 0.0)  # no weight: ignored
    moved = kf + [0.0, 0.0, np.pi / 2]  # turned a quarter: 2 m ahead was +y, is now -x
    assert s.shift(3, {5: kf}, np.array([[0, 0, 0]] * 5 + [moved])) == pytest.approx([-2.0, -2.0])
    assert s.shift(4, {5: kf}, np.array([kf] * 6)) is None
    s.drop(3)
    assert 3 not in s and s.shift(3, {5: kf}, np.array([kf] * 6)) is None
