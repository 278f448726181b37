"""Class labels onto one vocabulary: the COCO names the per-class settings use.

Detections arrive labelled however their producer names classes: a COCO-trained YOLO says "dining table",
a VOC-trained MobileNet-SSD "diningtable", a ROS 1 `vision_msgs` 1.x array carries an integer id, and
Isaac ROS-style decoders publish the index as a string ("60"). The size priors, confidence cutoffs,
dynamic classes and whitelist are keyed by COCO names, so a label that is not one silently gets the
defaults (a sofa placed as a 0.4 m object). `ClassVocabulary` maps each label once, at the semantic
layer's entry: lower case with '_' and '-' as spaces (`tidy_class_name`), a numeric id through
`semantic.class_names` (an index -> name list, or COCO's 80 classes), then `semantic.class_aliases`
(`canonical_class`; `graphmap eval`'s `normalise_class` is it with the default aliases).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import replace

from graphmap.records import Detections

# COCO's 80 detection classes in the order of their contiguous indices (ultralytics, YOLOv5/8/11 exports)
COCO80: tuple[str, ...] = (
    "person", "bicycle", "car", "motorcycle", "airplane", "bus", "train", "truck", "boat", "traffic light",
    "fire hydrant", "stop sign", "parking meter", "bench", "bird", "cat", "dog", "horse", "sheep", "cow",
    "elephant", "bear", "zebra", "giraffe", "backpack", "umbrella", "handbag", "tie", "suitcase", "frisbee",
    "skis", "snowboard", "sports ball", "kite", "baseball bat", "baseball glove", "skateboard", "surfboard",
    "tennis racket", "bottle", "wine glass", "cup", "fork", "knife", "spoon", "bowl", "banana", "apple",
    "sandwich", "orange", "broccoli", "carrot", "hot dog", "pizza", "donut", "cake", "chair", "couch",
    "potted plant", "bed", "dining table", "toilet", "tv", "laptop", "mouse", "remote", "keyboard",
    "cell phone", "microwave", "oven", "toaster", "sink", "refrigerator", "book", "clock", "vase", "scissors",
    "teddy bear", "hair drier", "toothbrush",
)  # fmt: skip

NAMED_LISTS: dict[str, tuple[str, ...]] = {"coco80": COCO80}


def tidy_class_name(name: str) -> str:
    """Lower case, '_' and '-' as spaces, single spaces: 'Dining_Table' -> 'dining table'."""
    return " ".join(str(name).replace("_", " ").replace("-", " ").lower().split())


def index_names(spec: str | Sequence[str] | None) -> tuple[str, ...] | None:
    """The index -> name list of `semantic.class_names`: None, a named list ('coco80') or the names."""
    if spec is None:
        return None
    if isinstance(spec, str):
        key = tidy_class_name(spec).replace(" ", "")
        if key not in NAMED_LISTS:
            known = ", ".join(NAMED_LISTS)
            raise ValueError(f"unknown class list {spec!r} (known: {known}, or a list of names)")
        return NAMED_LISTS[key]
    return tuple(str(n) for n in spec)


def canonical_class(label: str, aliases: Mapping[str, str] = {},
                    names: Sequence[str] | None = None) -> str:
    """The vocabulary's name for one label (see the module doc); a numeric id outside `names`, or without
    them, stays the id."""
    name = tidy_class_name(label)
    if names is not None and name.isdigit() and int(name) < len(names):
        name = tidy_class_name(names[int(name)])
    return tidy_class_name(aliases.get(name, name))


class ClassVocabulary:
    """Relabels detections onto the settings' class names and counts what it renamed, for the run report."""

    def __init__(self, aliases: Mapping[str, str], names: str | Sequence[str] | None = None) -> None:
        self.aliases = {tidy_class_name(k): tidy_class_name(v) for k, v in aliases.items()}
        self.names = index_names(names)
        self.renamed: Counter[str] = Counter()  # "label -> name": detections
        self.unnamed_ids: Counter[str] = Counter()  # numeric ids no name list covers: detections

    def canonical(self, label: str) -> str:
        name = canonical_class(label, self.aliases, self.names)
        if name != label:
            self.renamed[f"{label} -> {name}"] += 1
        if name.isdigit():
            self.unnamed_ids[name] += 1
        return name

    def relabel(self, detections: Detections) -> Detections:
        """The frame with every detection's class in the vocabulary (the same object when nothing changes)."""
        dets = detections.detections
        named = [self.canonical(d.class_id) for d in dets]
        if all(n == d.class_id for n, d in zip(named, dets)):
            return detections
        return replace(detections, detections=tuple(replace(d, class_id=n) for d, n in zip(dets, named)))

    def summary(self) -> dict[str, dict[str, int]]:
        """For report.json: labels renamed and numeric ids left unnamed (set `semantic.class_names`)."""
        return {"renamed": dict(self.renamed), "unnamed_ids": dict(self.unnamed_ids)}
