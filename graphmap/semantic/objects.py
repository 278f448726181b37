"""Object records of the semantic layer and the published JSON form of the confirmed-object map.

Poses are planar (x, y, yaw) in the map frame [m, rad]; stamps are int nanoseconds (image header stamp).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from graphmap.geometry import se2_compose
from graphmap.semantic.footprint import FootprintHypotheses

Pose2 = tuple[float, float, float]
Box = tuple[float, float, float, float]  # centre u, centre v, width, height [px]


@dataclass(frozen=True, slots=True)
class ObjectObservation:
    """One detection fused with depth and flattened into the map (z = 0, roll = pitch = 0).

    `yaw` is the heading of the camera optical axis in the map; `range_m` the (optical-axis) depth used;
    `bearing_rad` the direction of the object from the base_link origin, in base_link. `camera_pose` and
    `base_pose` are where the object was seen from (map frame; camera yaw = optical-axis heading).
    """

    stamp_ns: int
    class_id: str
    score: float
    x: float
    y: float
    yaw: float
    range_m: float
    bearing_rad: float
    box: Box
    camera_pose: Pose2
    base_pose: Pose2
    weight: float = 1.0  # how much the sighting pulls positions (a partial view of the object: < 1)
    # whether it may place the object, i.e. let its candidate be promoted (a partial view only where it sees
    # the object's far end)
    places_object: bool = True
    # an elongated object's vote on its direction, where more than `weight` (a partial view shows which way
    # its face runs, not where the object ends); None: `weight`
    direction_weight: float | None = None
    # an elongated object's placements for every direction of its length axis (`footprint`), when fitted
    hypotheses: FootprintHypotheses | None = None


@dataclass(slots=True, eq=False)  # identity: candidates are removed from lists by `is`
class Candidate:
    """A short-term record: recent same-class sightings at about one place, not yet confirmed.

    `sightings` holds only those still inside the promotion window; `hits` and `score_sum` count all.
    """

    class_id: str
    first_seen_ns: int
    last_seen_ns: int
    sightings: list[ObjectObservation] = field(default_factory=list)
    # sightings that left the window (the latest `memory.EARLIER_KEPT`): earlier visits' views of the place
    earlier: list[ObjectObservation] = field(default_factory=list)
    hits: int = 0
    score_sum: float = 0.0
    x: float = 0.0  # mean of `sightings`
    y: float = 0.0
    distinct_from: set[int] = field(default_factory=set)  # confirmed objects seen beside it in one frame
    # sightings kept aside from this confirmed object (they lie beyond its size; they count on it too): not
    # promoted unless a frame shows both (the object in `distinct_from`)
    aside_from: int | None = None
    # seen in full at least once: started by partial views (`ObjectObservation.places_object` False), it
    # gathers their hits but is not promoted until a sighting that may place the object joins it
    placed: bool = True


@dataclass(frozen=True, slots=True)
class Anchor:
    """Object pose relative to a pose-graph keyframe (filled in by the graph layer)."""

    keyframe: int
    relative: Pose2

    def map_pose(self, keyframe_pose: np.ndarray) -> np.ndarray:
        """The object's (x, y, yaw) in the map when its keyframe is at `keyframe_pose`."""
        return se2_compose(np.asarray(keyframe_pose, float), np.asarray(self.relative, float))


@dataclass(frozen=True, slots=True)
class Footprint:
    """An elongated object's footprint rectangle in the map (graphmap mode): the direction of its length axis
    `yaw` in [-pi/2, pi/2) [rad] and its `length` x `width` [m] -- the class prior's, at the length and width
    multiples its sightings agree on (`centre.length_scales`, `centre.width_scales`)."""

    yaw: float
    length: float
    width: float


@dataclass(frozen=True, slots=True)
class ConfirmedObject:
    """A long-term object: stable id, pose in the map, hit count and mean confidence of its sightings.

    `seen_from` (camera pose in the map) and `seen_range_m` are those of the last sighting; `dynamic`
    comes from `semantic.dynamic_classes`. Both feed negative evidence and are not published.
    """

    id: int
    class_id: str
    x: float
    y: float
    yaw: float
    confidence: float
    hits: int
    first_seen_ns: int
    last_seen_ns: int
    anchor: Anchor | None = None
    dynamic: bool = False
    seen_from: Pose2 | None = None
    seen_range_m: float | None = None
    confirmed_ns: int | None = None  # stamp of the frame it was promoted in
    # drift speed of the sightings it was promoted from (walking: > 0.3); internal, not in objects.json
    speed_mps: float | None = field(default=None, compare=False)
    footprint: Footprint | None = None  # elongated objects whose sightings agree on one (graphmap mode)


@dataclass(frozen=True, slots=True)
class RemovedObject:
    """A confirmed object dropped from the map (negative evidence): its last state, when and why."""

    obj: ConfirmedObject
    removed_ns: int
    reason: str


def _object_json(o: ConfirmedObject) -> dict[str, Any]:
    return {
        "id": o.id,
        "class": o.class_id,
        "x": float(o.x),
        "y": float(o.y),
        "yaw": float(o.yaw),
        "confidence": float(o.confidence),
        "hits": int(o.hits),
        "first_seen_ns": int(o.first_seen_ns),
        "last_seen_ns": int(o.last_seen_ns),
        "confirmed_ns": None if o.confirmed_ns is None else int(o.confirmed_ns),
        "anchor": None if o.anchor is None else
        {"keyframe": int(o.anchor.keyframe), "relative": [float(v) for v in o.anchor.relative]},
        "footprint": None if (f := o.footprint) is None else
        {"yaw": float(f.yaw), "length": float(f.length), "width": float(f.width)},
    }


def removed_to_json(removed: Sequence[RemovedObject]) -> list[dict[str, Any]]:
    """The `removed` list of objects.json: each object's last state plus `removed_ns` and `reason`."""
    return [{**_object_json(r.obj), "removed_ns": int(r.removed_ns), "reason": r.reason} for r in removed]


def objects_to_json(objects: list[ConfirmedObject], stamp_ns: int,
                    removed: Sequence[RemovedObject] | None = None) -> dict[str, Any]:
    """The published map: `{"frame_id": "map", "stamp_ns", "objects": [...]}` (anchor null or dict,
    `confirmed_ns` null for objects restored without it); with `removed`, also a top-level `"removed"`
    list (`removed_to_json`)."""
    doc: dict[str, Any] = {"frame_id": "map", "stamp_ns": int(stamp_ns),
                           "objects": [_object_json(o) for o in objects]}
    if removed is not None:
        doc["removed"] = removed_to_json(removed)
    return doc


def objects_from_json(data: dict[str, Any], dynamic_classes: Sequence[str] = ()) -> list[ConfirmedObject]:
    """Read back `objects_to_json` output; `dynamic` is set from `dynamic_classes` (it is not published)."""
    if data.get("frame_id", "map") != "map":
        raise ValueError(f"objects are in frame {data['frame_id']!r}, expected 'map'")
    return [_object_from_json(o, dynamic_classes) for o in data["objects"]]


def removed_from_json(data: dict[str, Any], dynamic_classes: Sequence[str] = ()) -> list[RemovedObject]:
    """Read back the top-level `removed` list of objects.json (empty when there is none)."""
    return [RemovedObject(_object_from_json(o, dynamic_classes), int(o["removed_ns"]), str(o["reason"]))
            for o in data.get("removed") or []]


def _object_from_json(o: dict[str, Any], dynamic_classes: Sequence[str]) -> ConfirmedObject:
    a = o.get("anchor")
    anchor = None
    if a is not None:
        r = [float(v) for v in a["relative"]]
        anchor = Anchor(int(a["keyframe"]), (r[0], r[1], r[2]))
    f = o.get("footprint")
    footprint = None if f is None else Footprint(float(f["yaw"]), float(f["length"]), float(f["width"]))
    return ConfirmedObject(
        id=int(o["id"]), class_id=str(o["class"]), x=float(o["x"]), y=float(o["y"]), yaw=float(o["yaw"]),
        confidence=float(o["confidence"]), hits=int(o["hits"]), first_seen_ns=int(o["first_seen_ns"]),
        last_seen_ns=int(o["last_seen_ns"]), anchor=anchor, dynamic=o["class"] in dynamic_classes,
        confirmed_ns=None if o.get("confirmed_ns") is None else int(o["confirmed_ns"]), footprint=footprint)
