"""A YOLO-like detector: projected 3D boxes of visible objects, with misses, false positives,
duplicate boxes and class confusions. Every output carries its truth (kind, object id) for tests.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from graphmap.records import Detection
from graphmap.sim.camera import CameraModel, Render
from graphmap.sim.world import World, WorldObject

CONFUSIONS = {"chair": "dining table", "dining table": "chair"}
BOX_KINDS = ("amodal", "modal")  # `DetectorModel.boxes`
FALSE_POSITIVE_CLASSES = ("chair", "dining table", "potted plant", "tv", "person", "bottle", "couch")


def visible_box(labels: np.ndarray, index: int) -> tuple[float, float, float, float]:
    """(x0, y0, x1, y1) pixel-edge bounding box of the rendered pixels labelled `index` (a modal box)."""
    rows, cols = np.nonzero(labels == index)
    return float(cols.min()), float(rows.min()), cols.max() + 1.0, rows.max() + 1.0


@dataclass(frozen=True)
class DetectorModel:
    """Detection probability, score and artefact rates."""

    p_detect_max: float = 0.95
    p_detect_drop_per_m: float = 0.08  # beyond 2 m
    p_detect_min: float = 0.3
    min_visible_fraction: float = 0.25
    min_visible_px_fraction: float = 0.0004  # of the image
    max_range_m: float = 9.0
    score_concentration: float = 30.0
    box_sigma_rel: float = 0.03
    confusion_rate: float = 0.04
    duplicate_rate: float = 0.06
    false_positives_per_frame: float = 0.15
    # "amodal": the box of the whole projected object, also where something hides part of it; "modal": the
    # box of its visible pixels, as a COCO-trained detector draws it
    boxes: str = "amodal"

    def __post_init__(self) -> None:
        if self.boxes not in BOX_KINDS:
            raise ValueError(f"DetectorModel.boxes: {self.boxes!r} is not one of {', '.join(BOX_KINDS)}")


@dataclass(frozen=True)
class DetectionTruth:
    """What a detection is: "true", "confused", "duplicate" (of object_id) or "false_positive" (-1)."""

    kind: str
    object_id: int


@dataclass(frozen=True)
class FrameTruth:
    """Truth of one frame: per detection, the objects visible and missed, and their projected centres."""

    detections: tuple[DetectionTruth, ...]
    missed: tuple[int, ...]
    visible: dict[int, tuple[float, float, float, float]]  # id -> (visible fraction, optical z, u, v)


def object_outline(obj: WorldObject, t_s: float) -> np.ndarray:
    """(P, 3) points on the object's bottom and top outlines in the map frame."""
    if obj.shape == "box":
        xy = obj.footprint_segments(t_s)[:, 0, :]
    else:
        ang = np.linspace(0, 2 * np.pi, 24, endpoint=False)
        xy = np.array(obj.position(t_s)) + obj.radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    bottom = np.column_stack([xy, np.zeros(len(xy))])
    top = np.column_stack([xy, np.full(len(xy), obj.height)])
    return np.concatenate([bottom, top])


def project(points_map: np.ndarray, map_to_optical: np.ndarray,
            k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixel coordinates (P, 2) and optical depths (P,) of map points, given the optical frame's map pose."""
    rot, trans = map_to_optical[:3, :3], map_to_optical[:3, 3]
    p = (points_map - trans) @ rot  # = R^T (p - t)
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = np.stack([k[0, 0] * p[:, 0] / z + k[0, 2], k[1, 1] * p[:, 1] / z + k[1, 2]], axis=1)
    return uv, z


Box = tuple[float, float, float, float]  # x0, y0, x1, y1 [px]


def image_box(uv: np.ndarray, width: int, height: int) -> Box | None:
    """Bounding box of the part inside the image ([0, width - 1] x [0, height - 1]) of the convex outline
    of projected points (a prism's corners): what a detector can draw of an object the border cuts --
    not the clipped box of the whole projection, which is wider where the part outside the image spreads
    (the top of an object seen by a camera turned down). None when no part is inside."""
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    if lo[0] >= 0 and lo[1] >= 0 and hi[0] <= width - 1 and hi[1] <= height - 1:
        return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])
    hull = cv2.convexHull(uv.astype(np.float32))
    frame = np.array([[0, 0], [width - 1, 0], [width - 1, height - 1], [0, height - 1]], np.float32)
    area, inside = cv2.intersectConvexConvex(hull, frame)
    if inside is None or area <= 0:
        return None
    pts = inside.reshape(-1, 2).astype(float)
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    return float(x0), float(y0), float(x1), float(y1)


def _clip_box(x0: float, y0: float, x1: float, y1: float, cam: CameraModel) -> Box:
    return max(x0, 0.0), max(y0, 0.0), min(x1, cam.width - 1.0), min(y1, cam.height - 1.0)


def _as_detection(cls: str, score: float, box: Box) -> Detection:
    x0, y0, x1, y1 = box
    return Detection(cls, float(np.clip(score, 0.0, 1.0)), (x0 + x1) / 2, (y0 + y1) / 2, x1 - x0, y1 - y0)


def detect(world: World, r: Render, map_to_optical: np.ndarray, t_s: float, cam: CameraModel,
           model: DetectorModel, rng: np.random.Generator) -> tuple[tuple[Detection, ...], FrameTruth]:
    """Detections of one frame and their truth."""
    k = cam.k
    dets: list[Detection] = []
    truth: list[DetectionTruth] = []
    missed: list[int] = []
    visible: dict[int, tuple[float, float, float, float]] = {}
    min_px = model.min_visible_px_fraction * cam.width * cam.height
    for j, full in sorted(r.full_px.items()):
        obj = world.objects[j]
        frac = r.visible_px[j] / full if full else 0.0
        centre = np.array([[*obj.position(t_s), obj.height / 2]])
        uv_c, z_c = project(centre, map_to_optical, k)
        (uc, vc), zc = uv_c[0], float(z_c[0])
        if r.visible_px[j] < min_px or frac < model.min_visible_fraction or not 0 < zc <= model.max_range_m:
            continue
        uv, z = project(object_outline(obj, t_s), map_to_optical, k)
        if np.any(z <= 0.05):
            continue
        visible[j] = (frac, float(zc), float(uc), float(vc))
        range_factor = max(1.0 - model.p_detect_drop_per_m * max(zc - 2.0, 0.0), model.p_detect_min)
        p_det = model.p_detect_max * range_factor
        p_det *= 0.4 + 0.6 * frac
        if rng.random() >= p_det:
            missed.append(j)
            continue
        if model.boxes == "modal":
            x0, y0, x1, y1 = visible_box(r.labels, j)
        else:
            inside = image_box(uv, cam.width, cam.height)
            if inside is None:
                continue
            x0, y0, x1, y1 = inside
        w, h = x1 - x0, y1 - y0
        noise = rng.normal(0.0, model.box_sigma_rel, 4) * np.array([w, h, w, h])
        box = _clip_box(x0 + noise[0], y0 + noise[1], x1 + noise[2], y1 + noise[3], cam)
        if box[2] - box[0] < 2 or box[3] - box[1] < 2:
            continue
        mean = float(np.clip(0.88 - 0.025 * zc - 0.25 * (1.0 - frac), 0.3, 0.95))
        score = rng.beta(mean * model.score_concentration, (1 - mean) * model.score_concentration)
        cls, kind = obj.class_id, "true"
        if obj.class_id in CONFUSIONS and rng.random() < model.confusion_rate:
            cls, kind = CONFUSIONS[obj.class_id], "confused"
        dets.append(_as_detection(cls, score, box))
        truth.append(DetectionTruth(kind, j))
        if rng.random() < model.duplicate_rate:
            shift = rng.normal(0.0, 0.08, 4) * np.array([w, h, w, h])
            dup = _clip_box(box[0] + shift[0], box[1] + shift[1], box[2] + shift[2], box[3] + shift[3], cam)
            if dup[2] - dup[0] >= 2 and dup[3] - dup[1] >= 2:
                dets.append(_as_detection(cls, score * rng.uniform(0.5, 0.85), dup))
                truth.append(DetectionTruth("duplicate", j))
    for _ in range(rng.poisson(model.false_positives_per_frame)):
        scale = cam.width / 320.0
        bw, bh = rng.uniform(15, 100, 2) * scale
        cx, cy = rng.uniform(0, cam.width), rng.uniform(0, cam.height)
        box = _clip_box(cx - bw / 2, cy - bh / 2, cx + bw / 2, cy + bh / 2, cam)
        cls = FALSE_POSITIVE_CLASSES[rng.integers(len(FALSE_POSITIVE_CLASSES))]
        dets.append(_as_detection(cls, rng.beta(4.5, 5.5), box))
        truth.append(DetectionTruth("false_positive", -1))
    return tuple(dets), FrameTruth(tuple(truth), tuple(missed), visible)
