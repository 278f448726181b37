"""Per-frame filters on map-frame observations (paper, Sec. II.C): per-class confidence cutoffs and
same-frame near-duplicate suppression.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from graphmap.config import Semantic
from graphmap.semantic.objects import ObjectObservation

SCORE_TOL = 1e-6  # a float32 score of 0.65 (0.6499999762) still passes a 0.65 cutoff


def confidence_mask(class_ids: Sequence[str], scores: np.ndarray, cfg: Semantic) -> np.ndarray:
    """True where the class is mapped (`semantic.classes`, empty = all) and score >= its cutoff."""
    cutoffs = np.array([cfg.cutoff(c) for c in class_ids], dtype=float)
    keep = np.asarray(scores, float) >= cutoffs - SCORE_TOL
    if cfg.classes:
        wanted = set(cfg.classes)
        keep &= np.array([c in wanted for c in class_ids], dtype=bool)
    return keep


def filter_by_confidence(observations: Sequence[ObjectObservation], cfg: Semantic) -> list[ObjectObservation]:
    """Drop low-score detections with the per-class cutoffs, and classes outside the whitelist."""
    if not observations:
        return []
    keep = confidence_mask([o.class_id for o in observations], np.array([o.score for o in observations]), cfg)
    return [o for o, k in zip(observations, keep.tolist()) if k]


def near_duplicate_keep(xy: np.ndarray, classes: np.ndarray, scores: np.ndarray,
                        radius_m: float) -> np.ndarray:
    """Greedy suppression on map distance, like NMS: by descending score, keep a detection unless a kept
    one of the same class is closer than `radius_m`. Returns the kept indices in input order.

    `classes` is any array of per-detection labels (compared for equality). Ties keep the earlier index.
    """
    n = len(xy)
    if n < 2:
        return np.arange(n)
    d2 = np.sum((xy[:, None, :] - xy[None, :, :]) ** 2, axis=-1)
    close = (d2 < radius_m * radius_m) & (classes[:, None] == classes[None, :])
    np.fill_diagonal(close, False)
    if not close.any():
        return np.arange(n)
    order = np.argsort(-np.asarray(scores, float), kind="stable")
    suppressed = np.zeros(n, dtype=bool)
    for i in order.tolist():
        if not suppressed[i]:
            suppressed |= close[i]
    # a suppressed detection never suppresses: `close[i]` is only applied for kept i
    return np.flatnonzero(~suppressed)


def suppress_near_duplicates(observations: Sequence[ObjectObservation],
                             radius_m: float) -> list[ObjectObservation]:
    """Within one frame keep the highest-score detection of a class among those closer than `radius_m`."""
    if len(observations) < 2:
        return list(observations)
    xy = np.array([(o.x, o.y) for o in observations], dtype=float)
    classes = np.array([o.class_id for o in observations])
    scores = np.array([o.score for o in observations], dtype=float)
    return [observations[i] for i in near_duplicate_keep(xy, classes, scores, radius_m).tolist()]
