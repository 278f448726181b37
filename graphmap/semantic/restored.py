"""Confirmed objects read back from a run's `objects.json`, for `graphmap optimize RUN_DIR`: after the
whole run is optimised again, each anchored object is re-expressed from its keyframe's new pose (as the
mapper does after every online optimisation); frozen objects (no anchor) keep their pose."""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np

from graphmap.errors import InputError
from graphmap.semantic.objects import ConfirmedObject, RemovedObject, objects_from_json, removed_from_json


class RestoredObjects:
    """The object layer of a finished run: `reanchor`, `objects`, `removed` like `SemanticMapper`."""

    def __init__(self, objects: list[ConfirmedObject], removed: list[RemovedObject]) -> None:
        self._objects, self._removed = list(objects), list(removed)

    @classmethod
    def load(cls, path: Path, dynamic_classes: Sequence[str] = ()) -> RestoredObjects:
        """Read objects.json; a malformed file is an InputError naming it."""
        try:
            doc = json.loads(Path(path).read_text())
            return cls(objects_from_json(doc, dynamic_classes), removed_from_json(doc, dynamic_classes))
        except (OSError, ValueError, KeyError, TypeError, IndexError) as exc:
            raise InputError(f"{path}: not a readable objects.json ({type(exc).__name__}: {exc})") from exc

    def reanchor(self, keyframe_poses: np.ndarray) -> None:
        """Re-express every anchored object from its keyframe's pose; anchors past the graph are an error."""
        poses = np.asarray(keyframe_poses, float)
        out = []
        for o in self._objects:
            if o.anchor is not None:
                if not 0 <= o.anchor.keyframe < len(poses):
                    raise InputError(f"object {o.id}: anchor keyframe {o.anchor.keyframe} is not in the graph "
                                     f"({len(poses)} keyframes)")
                x, y, yaw = o.anchor.map_pose(poses[o.anchor.keyframe])
                o = replace(o, x=float(x), y=float(y), yaw=float(yaw))
            out.append(o)
        self._objects = out

    def objects(self) -> list[ConfirmedObject]:
        return list(self._objects)

    def removed(self) -> list[RemovedObject]:
        return list(self._removed)
