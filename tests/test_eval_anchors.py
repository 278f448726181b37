"""The object error split: an object's position with its anchor keyframe at the true pose."""

import numpy as np

from graphmap.evaluation.anchors import at_true_anchors

S = 10**9


def test_an_object_is_composed_with_its_anchors_true_pose():
    truth_stamps = np.array([0, 2 * S], np.int64)
    truth = np.array([[1.0, 2.0, np.pi / 2], [1.0, 2.0, np.pi / 2]])
    # 1 m ahead and 0.5 m to the left of a keyframe facing +y: 0.5 m towards -x, 1 m towards +y
    out = at_true_anchors(np.array([[1.0, 0.5, 0.3]]), np.array([S]), truth_stamps, truth)
    np.testing.assert_allclose(out, [[0.5, 3.0]], atol=1e-12)


def test_the_anchors_true_pose_is_interpolated_at_its_stamp():
    truth_stamps = np.array([0, 10 * S], np.int64)
    truth = np.array([[0.0, 0.0, 0.0], [10.0, 0.0, np.pi / 2]])
    rel = np.array([[2.0, 0.0, 0.0], [2.0, 0.0, 0.0]])
    out = at_true_anchors(rel, np.array([0, 5 * S]), truth_stamps, truth)
    # at 5 s the keyframe is at (5, 0) facing 45 deg
    np.testing.assert_allclose(out, [[2.0, 0.0], [5.0 + np.sqrt(2.0), np.sqrt(2.0)]], atol=1e-12)
