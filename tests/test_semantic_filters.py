"""Per-class confidence cutoffs and same-frame near-duplicate suppression."""

import numpy as np

from graphmap.config import load_config
from graphmap.semantic.filters import filter_by_confidence, near_duplicate_keep, suppress_near_duplicates
from graphmap.semantic.objects import ObjectObservation


def obs(cls: str, score: float, x: float = 0.0, y: float = 0.0) -> ObjectObservation:
    return ObjectObservation(0, cls, score, x, y, 0.0, 2.0, 0.0, (0.0, 0.0, 1.0, 1.0), (0, 0, 0), (0, 0, 0))


def test_default_cutoff_edge_and_float32_scores():
    cfg = load_config().semantic
    f32 = float(np.float32(0.65))  # 0.6499999762
    out = filter_by_confidence([obs("chair", 0.649), obs("chair", 0.65), obs("chair", f32)], cfg)
    assert [o.score for o in out] == [0.65, f32]


def test_per_class_override_and_whitelist():
    cfg = load_config(overrides=["semantic.class_cutoffs={person: 0.4}"]).semantic
    out = filter_by_confidence([obs("person", 0.45), obs("chair", 0.45), obs("chair", 0.7)], cfg)
    assert [(o.class_id, o.score) for o in out] == [("person", 0.45), ("chair", 0.7)]
    cfg = load_config(overrides=["semantic.classes=[chair]"]).semantic
    out = filter_by_confidence([obs("person", 0.9), obs("chair", 0.9)], cfg)
    assert [o.class_id for o in out] == ["chair"]
    assert filter_by_confidence([], cfg) == []


def test_merge_radius_edges_keep_the_highest_score():
    r = load_config().semantic.merge_radius_m
    near = suppress_near_duplicates([obs("chair", 0.7, 0.0), obs("chair", 0.9, 0.19)], r)
    assert [o.score for o in near] == [0.9]
    far = suppress_near_duplicates([obs("chair", 0.7, 0.0), obs("chair", 0.9, 0.21)], r)
    assert [o.score for o in far] == [0.7, 0.9]


def test_different_classes_are_not_merged():
    out = suppress_near_duplicates([obs("chair", 0.7), obs("person", 0.9, 0.05)], 0.2)
    assert [o.class_id for o in out] == ["chair", "person"]


def test_chains_are_greedy_by_score_like_nms():
    # a (0.9) suppresses b (0.8, 0.15 m away); c (0.7) is 0.15 m from b but 0.30 m from a: kept
    chain = [obs("chair", 0.7, 0.30), obs("chair", 0.8, 0.15), obs("chair", 0.9, 0.0)]
    out = suppress_near_duplicates(chain, 0.2)
    assert [o.score for o in out] == [0.7, 0.9]
    # ties keep the earlier detection
    xy, cls, scores = np.array([[0.0, 0.0], [0.1, 0.0]]), np.array(["a", "a"]), np.array([0.8, 0.8])
    keep = near_duplicate_keep(xy, cls, scores, 0.2)
    assert keep.tolist() == [0]
