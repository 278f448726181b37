"""Object-map evaluation: a run's `objects.json` against the simulator's `ground_truth.json`.

Definitions (all positions in the map frame, planar x, y):

- Static matching: per class, estimates in the final map and static true objects are paired by the
  Hungarian method on Euclidean distance, only pairs within `match_radius` are admissible. The solver
  maximises the number of admissible pairs first, then minimises their summed distance; inadmissible
  pairs are never reported as matches. TP = pairs, FP = unpaired estimates, FN = unpaired truths;
  precision = TP/(TP+FP), recall = TP/(TP+FN), F1 = 2TP/(2TP+FP+FN) (None when undefined).
- Position error: distance of each pair; mean and RMSE over the pairs.
- Duplicates: unpaired estimates within `duplicate_radius` of a paired true object of their class
  (a subset of the FPs).
- Confirmation latency: `confirmed_ns - first_seen_ns` of paired estimates (None when objects.json has
  no `confirmed_ns`).
- Dynamic objects (`static: false`): an estimate not paired to a static truth is attributed to the
  dynamic truth of its class whose trajectory, over the estimate's observed window
  [first_seen_ns, last_seen_ns], comes within `match_radius` of the estimate's position. Its
  linger time is `end - left`, where `left` is the first time at or after `last_seen_ns` at which the
  true object is farther than `match_radius` from the estimate (or leaves the scene at `t_end_ns`),
  and `end` is the estimate's `removed_ns`, or, if it is still in the final map, the map's `stamp_ns`
  (then the linger is a lower bound, `censored`). Sampled every 20 ms. Attributed estimates are not
  static FPs; with `static_only=False` a `combined` section also counts each dynamic truth as one
  true object (TP if at least one attributed estimate is in the final map, extra ones are duplicates;
  position errors there stay those of the static pairs).
- Observability: a static truth marked `observable: false` (the simulator marks objects never in the
  camera's view within the depth gate for 10 frames) is matched like any other, but neither it nor an
  estimate paired with it counts (no FN, no TP, no FP); their numbers are reported. Truths without the
  key count.
- Classes: estimates and truths are compared by class name as the semantic layer names them
  (`semantic.classes.canonical_class` with the default `semantic.class_aliases`: 'Sofa', 'sofa' and
  'couch' are one class).
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import linear_sum_assignment

from graphmap.config import load_config
from graphmap.errors import InputError
from graphmap.semantic.classes import canonical_class

NS = 1_000_000_000
SAMPLE_STEP_NS = 20_000_000  # trajectory sampling for dynamic objects
BAR = {"f1_min": 0.95, "rmse_max_m": 0.10, "duplicates_max": 0}


@dataclass(frozen=True)
class TrueObject:
    """A ground-truth object. Dynamic ones exist over [t_start_ns, t_end_ns] (None: unbounded) and walk
    `path` ping-pong at `speed_mps` from t_start_ns (no path or speed: they stay at x, y)."""

    id: int | str
    cls: str
    x: float
    y: float
    yaw: float = 0.0
    static: bool = True
    path: tuple[tuple[float, float], ...] = ()
    speed_mps: float = 0.0
    t_start_ns: int | None = None
    t_end_ns: int | None = None
    observable: bool = True
    size: tuple[float, float] | None = None  # footprint length >= width [m] along / across yaw, when known

    def positions(self, t_ns: np.ndarray) -> np.ndarray:
        """(N, 2) positions at stamps (no bounds check against the time span)."""
        t_ns = np.asarray(t_ns, dtype=np.int64)
        if self.static or len(self.path) < 2 or self.speed_mps <= 0:
            return np.tile([self.x, self.y], (t_ns.size, 1))
        pts = np.asarray(self.path, float)
        cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
        total = cum[-1]
        if total <= 0:
            return np.tile(pts[0], (t_ns.size, 1))
        s = (self.speed_mps * (t_ns - (self.t_start_ns or 0)) / NS) % (2 * total)
        s = np.where(s > total, 2 * total - s, s)
        return np.stack([np.interp(s, cum, pts[:, 0]), np.interp(s, cum, pts[:, 1])], axis=1)

    def polyline_distance(self, p: np.ndarray) -> float:
        """Distance from point p to the path (or to x, y), ignoring time."""
        pts = np.asarray(self.path or ((self.x, self.y),), float)
        if len(pts) == 1:
            return float(np.linalg.norm(p - pts[0]))
        a, b = pts[:-1], pts[1:]
        ab = b - a
        u = np.clip(np.sum((p - a) * ab, 1) / np.maximum(np.sum(ab * ab, 1), 1e-12), 0.0, 1.0)
        return float(np.min(np.linalg.norm(p - (a + u[:, None] * ab), axis=1)))


@dataclass(frozen=True)
class EstimatedObject:
    """An object of a run's map. `removed_ns` is set for objects the map dropped (then
    `in_final_map` is False); `map_stamp_ns` is the stamp of the objects.json snapshot."""

    id: int | str
    cls: str
    x: float
    y: float
    yaw: float | None = None
    confidence: float | None = None
    hits: int | None = None
    first_seen_ns: int | None = None
    last_seen_ns: int | None = None
    confirmed_ns: int | None = None
    removed_ns: int | None = None
    in_final_map: bool = True
    map_stamp_ns: int | None = None
    footprint: tuple[float, float, float] | None = None  # (yaw of the length axis, length, width)


# ---------------------------------------------------------------------------------------------- loading


@cache
def _default_aliases() -> Mapping[str, str]:
    return load_config().semantic.class_aliases


def normalise_class(name: str) -> str:
    """The semantic layer's class name: lower case, single spaces, other vocabularies' names mapped
    ('Dining_Table' and 'diningtable' -> 'dining table'; see the module doc)."""
    return canonical_class(name, _default_aliases())


def _read_json(path: Path) -> Any:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot read ({getattr(exc, 'strerror', None) or exc})") from None
    try:
        return json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}:{exc.lineno}: invalid JSON ({exc.msg})") from None


class _Fields:
    """Typed access to one JSON object; errors name the file and the field path."""

    def __init__(self, path: Path, where: str, obj: Any) -> None:
        if not isinstance(obj, dict):
            raise InputError(f"{path}: {where}: expected an object, got {type(obj).__name__}")
        self.path, self.where, self.obj = path, where, obj

    def fail(self, key: str, what: str) -> InputError:
        return InputError(f"{self.path}: {self.where}.{key}: {what}, got {self.obj.get(key)!r}")

    def present(self, key: str) -> bool:
        return self.obj.get(key) is not None

    def num(self, key: str, default: float | None = None, required: bool = False) -> float | None:
        v = self.obj.get(key)
        if v is None:
            if required:
                raise InputError(f"{self.path}: {self.where}: missing field {key!r}")
            return default
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            raise self.fail(key, "expected a finite number")
        return float(v)

    def stamp(self, key: str) -> int | None:
        v = self.obj.get(key)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v != int(v):
            raise self.fail(key, "expected an integer nanosecond stamp")
        return int(v)

    def ident(self, key: str = "id") -> int | str:
        v = self.obj.get(key)
        if v is None:
            raise InputError(f"{self.path}: {self.where}: missing field {key!r}")
        if isinstance(v, bool) or not isinstance(v, int | str):
            raise self.fail(key, "expected an integer or string id")
        return v

    def cls(self, key: str = "class") -> str:
        v = self.obj.get(key)
        if v is None:
            raise InputError(f"{self.path}: {self.where}: missing field {key!r}")
        if not isinstance(v, str) or not v.strip():
            raise self.fail(key, "expected a class name")
        return normalise_class(v)


def _object_list(path: Path, doc: Any, key: str, required: bool = True) -> list[Any]:
    if not isinstance(doc, dict):
        raise InputError(f"{path}: expected a JSON object at the top level, got {type(doc).__name__}")
    v = doc.get(key)
    if v is None and not required:
        return []
    if not isinstance(v, list):
        raise InputError(f"{path}: {key}: expected a list of objects, got {v!r:.60}")
    return v


def load_ground_truth(path: str | Path) -> list[TrueObject]:
    """True objects of a `ground_truth.json` (the simulator's, or any file with its `objects` schema:
    id, class, x, y, optional yaw, static; dynamic: path, speed_mps, motion 'ping-pong', t_start_ns,
    t_end_ns). A run directory holding ground_truth.json is accepted too."""
    path = Path(path)
    if path.is_dir():
        path = path / "ground_truth.json"
    doc = _read_json(path)
    items = _object_list(path, doc, "objects")
    t0 = _Fields(path, "(top level)", doc).stamp("t0_ns")
    out: list[TrueObject] = []
    for i, item in enumerate(items):
        f = _Fields(path, f"objects[{i}]", item)
        static = item.get("static", True)
        if not isinstance(static, bool):
            raise f.fail("static", "expected true or false")
        x, y = f.num("x", required=True), f.num("y", required=True)
        assert x is not None and y is not None
        ident, cls, yaw = f.ident(), f.cls(), f.num("yaw", 0.0) or 0.0
        observable = item.get("observable", True)
        if not isinstance(observable, bool):
            raise f.fail("observable", "expected true or false")
        if static:
            out.append(TrueObject(ident, cls, x, y, yaw, observable=observable, size=_size(f, item)))
            continue
        raw_path = item.get("path") or []
        if not isinstance(raw_path, list) or not all(
            isinstance(q, list) and len(q) == 2 and all(isinstance(c, int | float) and not isinstance(c, bool)
                                                        and math.isfinite(c) for c in q) for q in raw_path):
            raise f.fail("path", "expected a list of [x, y] points")
        speed = f.num("speed_mps", 0.0) or 0.0
        if speed < 0:
            raise f.fail("speed_mps", "expected a non-negative speed")
        motion = item.get("motion", "ping-pong")
        if len(raw_path) >= 2 and speed > 0 and motion != "ping-pong":
            raise f.fail("motion", "unsupported motion (expected 'ping-pong')")
        t_start, t_end = f.stamp("t_start_ns"), f.stamp("t_end_ns")
        t_start = t0 if t_start is None else t_start
        if len(raw_path) >= 2 and speed > 0 and t_start is None:
            raise InputError(f"{path}: objects[{i}]: a moving object needs t_start_ns (or a top-level t0_ns)")
        if t_start is not None and t_end is not None and t_end < t_start:
            raise f.fail("t_end_ns", f"ends before t_start_ns {t_start}")
        pts = tuple((float(a), float(b)) for a, b in raw_path)
        out.append(TrueObject(ident, cls, x, y, yaw, False, pts, speed, t_start, t_end))
    return out


def _size(f: _Fields, item: dict[str, Any]) -> tuple[float, float] | None:
    """A truth's optional `size` [length, width, ...] (length along its yaw), when it is a box."""
    size = item.get("size")
    if size is None or item.get("shape", "box") != "box":
        return None
    if not (isinstance(size, list) and len(size) >= 2 and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) and v > 0
            for v in size)):
        raise f.fail("size", "expected [length, width, ...] in metres")
    return float(size[0]), float(size[1])


def _footprint(f: _Fields, item: dict[str, Any]) -> tuple[float, float, float] | None:
    """An estimate's optional `footprint` {yaw, length, width}."""
    fp = item.get("footprint")
    if fp is None:
        return None
    if not isinstance(fp, dict):
        raise f.fail("footprint", "expected {yaw, length, width} or null")
    g = _Fields(f.path, f"{f.where}.footprint", fp)
    yaw, length, width = (g.num(k, required=True) for k in ("yaw", "length", "width"))
    assert yaw is not None and length is not None and width is not None
    return yaw, length, width


def load_estimates(path_or_run_dir: str | Path, expected_frame: str | None = "map") -> list[EstimatedObject]:
    """Objects of a run's `objects.json` (or of `RUN_DIR/objects.json`): `objects` is the final map; an
    optional `removed` list holds dropped objects with `removed_ns`. Per object: id, class, x, y required;
    yaw, confidence, hits, first_seen_ns, last_seen_ns, confirmed_ns optional."""
    path = Path(path_or_run_dir)
    if path.is_dir():
        if not (path / "objects.json").exists():
            raise InputError(f"{path}: no objects.json in this directory (is it a graphmap run directory?)")
        path = path / "objects.json"
    doc = _read_json(path)
    current = _object_list(path, doc, "objects")
    removed = _object_list(path, doc, "removed", required=False)
    top = _Fields(path, "(top level)", doc)
    frame = doc.get("frame_id")
    if expected_frame is not None and frame is not None and frame != expected_frame:
        raise top.fail("frame_id", f"objects must be in the {expected_frame!r} frame")
    stamp = top.stamp("stamp_ns")
    out: list[EstimatedObject] = []
    for key, items in (("objects", current), ("removed", removed)):
        for i, item in enumerate(items):
            f = _Fields(path, f"{key}[{i}]", item)
            x, y = f.num("x", required=True), f.num("y", required=True)
            assert x is not None and y is not None
            hits = f.num("hits")
            if hits is not None and hits != int(hits):
                raise f.fail("hits", "expected an integer")
            gone = key == "removed"
            removed_ns = f.stamp("removed_ns")
            if gone and removed_ns is None:
                raise InputError(f"{path}: {key}[{i}]: missing field 'removed_ns'")
            out.append(EstimatedObject(
                f.ident(), f.cls(), x, y, f.num("yaw"), f.num("confidence"),
                None if hits is None else int(hits), f.stamp("first_seen_ns"), f.stamp("last_seen_ns"),
                f.stamp("confirmed_ns"), removed_ns if gone else None, not gone, stamp, _footprint(f, item),
            ))
    return out


# ------------------------------------------------------------------------------------------- matching


def match_within(est_xy: np.ndarray, true_xy: np.ndarray, radius: float) -> list[tuple[int, int, float]]:
    """Maximum-cardinality, then minimum-distance, one-to-one pairs (est index, true index, distance)
    with distance <= radius."""
    if len(est_xy) == 0 or len(true_xy) == 0:
        return []
    d = np.linalg.norm(est_xy[:, None, :] - true_xy[None, :, :], axis=2)
    ok = d <= radius
    if not ok.any():
        return []
    # Any inadmissible pair costs more than every admissible assignment together, so the optimum has the
    # fewest inadmissible pairs (= most matches); those pairs are then dropped, never reported.
    big = radius * min(d.shape) + 1.0
    rows, cols = linear_sum_assignment(np.where(ok, d, big))
    return [(int(r), int(c), float(d[r, c])) for r, c in zip(rows, cols) if ok[r, c]]


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def _metrics(n_true: int, n_est: int, tp: int, errors: Sequence[float], duplicates: int,
             latencies: Sequence[float]) -> dict[str, Any]:
    fp, fn = n_est - tp, n_true - tp
    e = np.asarray(errors, float)
    lat = np.asarray(latencies, float)
    return {
        "n_true": n_true, "n_est": n_est, "tp": tp, "fp": fp, "fn": fn,
        "precision": _ratio(tp, tp + fp), "recall": _ratio(tp, tp + fn),
        "f1": _ratio(2 * tp, 2 * tp + fp + fn),
        "duplicates": duplicates,
        "mean_error_m": float(e.mean()) if e.size else None,
        "rmse_m": float(np.sqrt(np.mean(e ** 2))) if e.size else None,
        "confirm_latency_mean_s": float(lat.mean()) if lat.size else None,
        "confirm_latency_median_s": float(np.median(lat)) if lat.size else None,
        "n_confirm_latency": int(lat.size),
    }


def _xy(objs: Sequence[EstimatedObject | TrueObject]) -> np.ndarray:
    return np.array([[o.x, o.y] for o in objs], float).reshape(-1, 2)


def _times(lo: int, hi: int) -> np.ndarray:
    """Stamps from lo to hi inclusive every SAMPLE_STEP_NS (at most 200k samples)."""
    step = max(SAMPLE_STEP_NS, (hi - lo) // 200_000 + 1)
    return np.append(np.arange(lo, hi, step, dtype=np.int64), hi)


def _window_distance(est: EstimatedObject, truth: TrueObject) -> float:
    """Closest approach of the true object to the estimate while the estimate was observed."""
    p = np.array([est.x, est.y])
    los = [v for v in (est.first_seen_ns, truth.t_start_ns) if v is not None]
    his = [v for v in (est.last_seen_ns, truth.t_end_ns) if v is not None]
    if not los or not his:
        return truth.polyline_distance(p)  # no time window: geometry only
    lo, hi = max(los), min(his)
    if hi < lo:
        return math.inf  # observed while the true object was not in the scene
    ts = _times(lo, hi)
    return float(np.min(np.linalg.norm(truth.positions(ts) - p, axis=1)))


def _linger(est: EstimatedObject, truth: TrueObject, radius: float) -> dict[str, Any]:
    """Left time, end time and linger of one estimate attributed to a dynamic truth (see module doc)."""
    end = est.removed_ns if est.removed_ns is not None else est.map_stamp_ns
    out: dict[str, Any] = {"left_ns": None, "end_ns": end, "linger_s": None, "censored": est.in_final_map,
                           "note": None}
    if est.last_seen_ns is None:
        out["note"] = "no last_seen_ns"
        return out
    horizons = [v for v in (truth.t_end_ns, est.map_stamp_ns) if v is not None]
    if not horizons:
        out["note"] = "neither the true object's t_end_ns nor the map's stamp_ns is known"
        return out
    horizon = min(horizons)
    p = np.array([est.x, est.y])
    left: int | None = None
    if est.last_seen_ns <= horizon:
        ts = _times(est.last_seen_ns, horizon)
        away = np.nonzero(np.linalg.norm(truth.positions(ts) - p, axis=1) > radius)[0]
        if away.size:
            left = int(ts[away[0]])
    if left is None and truth.t_end_ns is not None and (est.map_stamp_ns is None
                                                         or truth.t_end_ns < est.map_stamp_ns):
        left = truth.t_end_ns  # left the scene
    if left is None:
        out["note"] = "true object still at the place when the map was written"
        return out
    out["left_ns"] = left
    if end is None:
        out["note"] = "objects.json has no stamp_ns: end of the estimate unknown"
        return out
    out["linger_s"] = (end - left) / NS
    return out


# ----------------------------------------------------------------------------------------- evaluation


def evaluate_objects(estimates: Sequence[EstimatedObject], truths: Sequence[TrueObject],
                     match_radius: float = 0.5, duplicate_radius: float = 1.0,
                     classes: Iterable[str] | None = None, static_only: bool = True) -> dict[str, Any]:
    """Precision/recall/F1, position error, duplicates and confirmation latency per class and overall for
    static objects; attribution and linger time for dynamic ones; the static bar. JSON-serialisable.
    `static_only=False` adds a `combined` section counting dynamic truths too (see module doc)."""
    if not match_radius > 0 or not duplicate_radius > 0:
        raise ValueError("match_radius and duplicate_radius must be positive")
    keep = None if classes is None else {normalise_class(c) for c in classes}
    ests = [replace(e, cls=normalise_class(e.cls)) for e in estimates]
    trs = [replace(t, cls=normalise_class(t.cls)) for t in truths]
    ests = [e for e in ests if keep is None or e.cls in keep]
    trs = [t for t in trs if keep is None or t.cls in keep]
    static_t = [t for t in trs if t.static]
    dynamic_t = [t for t in trs if not t.static]
    in_map = [e for e in ests if e.in_final_map]
    notes: list[str] = []
    has_confirm = any(e.confirmed_ns is not None for e in ests)
    if not has_confirm:
        notes.append("objects.json has no confirmed_ns: confirmation latency not available")

    # static: Hungarian per class
    matched: dict[int, tuple[TrueObject, float]] = {}  # id(estimate) -> (truth, distance)
    for c in sorted({t.cls for t in static_t}):
        es = [e for e in in_map if e.cls == c]
        ts = [t for t in static_t if t.cls == c]
        for r, k, d in match_within(_xy(es), _xy(ts), match_radius):
            matched[id(es[r])] = (ts[k], d)

    # dynamic: attribute leftover estimates (in the map or removed) to the nearest same-class trajectory
    attributed: dict[int, tuple[TrueObject, float]] = {}
    for e in ests:
        if id(e) in matched:
            continue
        cands = [(_window_distance(e, t), i) for i, t in enumerate(dynamic_t) if t.cls == e.cls]
        if cands:
            d, i = min(cands)
            if d <= match_radius:
                attributed[id(e)] = (dynamic_t[i], d)

    ignored = {k for k, (t, _) in matched.items() if not t.observable}  # paired with a never-seen truth
    unobservable = [t for t in static_t if not t.observable]
    static_t = [t for t in static_t if t.observable]
    for k in ignored:
        del matched[k]
    static_e = [e for e in in_map if id(e) not in attributed and id(e) not in ignored]
    matched_truth_ids = {id(t) for t, _ in matched.values()}

    def section(cls_list: list[str], with_dynamic: bool) -> dict[str, Any]:
        per_class: dict[str, Any] = {}
        tot: dict[str, Any] = {"n_true": 0, "n_est": 0, "tp": 0, "errors": [], "dup": 0, "lat": []}
        for c in cls_list:
            ts = [t for t in static_t if t.cls == c]
            es = [e for e in static_e if e.cls == c]
            pairs = [(e, *matched[id(e)]) for e in es if id(e) in matched]
            matched_xy = _xy([t for _, t, _ in pairs])
            dup = sum(1 for e in es if id(e) not in matched and len(matched_xy)
                      and np.min(np.linalg.norm(matched_xy - [e.x, e.y], axis=1)) <= duplicate_radius)
            errors = [d for _, _, d in pairs]
            lat = [(e.confirmed_ns - e.first_seen_ns) / NS for e, _, _ in pairs
                   if e.confirmed_ns is not None and e.first_seen_ns is not None]
            n_true, n_est, tp = len(ts), len(es), len(pairs)
            if with_dynamic:  # a dynamic truth: TP if >= 1 attributed estimate in the map; extras: dup
                for t in (t for t in dynamic_t if t.cls == c):
                    mine = [e for e in in_map if id(e) in attributed and attributed[id(e)][0] is t]
                    n_true += 1
                    n_est += len(mine)
                    dup += max(len(mine) - 1, 0)
                    tp += bool(mine)
            per_class[c] = _metrics(n_true, n_est, tp, errors, dup, lat)
            for k, v in (("n_true", n_true), ("n_est", n_est), ("tp", tp), ("errors", errors), ("dup", dup),
                         ("lat", lat)):
                tot[k] += v
        overall = _metrics(tot["n_true"], tot["n_est"], tot["tp"], tot["errors"], tot["dup"], tot["lat"])
        return {"overall": overall, "per_class": per_class}

    static_classes = sorted({t.cls for t in static_t} | {e.cls for e in static_e})
    static = section(static_classes, False)
    static["matches"] = [{"est_id": e.id, "true_id": matched[id(e)][0].id, "class": e.cls,
                          "error_m": matched[id(e)][1]} for e in static_e if id(e) in matched]
    static["unmatched_true"] = [{"true_id": t.id, "class": t.cls} for t in static_t
                                if id(t) not in matched_truth_ids]
    static["unmatched_est"] = [{"est_id": e.id, "class": e.cls} for e in static_e if id(e) not in matched]
    static["unobservable_true"] = len(unobservable)
    static["ignored_estimates"] = len(ignored)
    static["footprints"] = _footprint_errors([(e, matched[id(e)][0]) for e in static_e if id(e) in matched])

    dyn_objects = []
    for t in dynamic_t:
        rows = []
        for e in ests:
            if id(e) in attributed and attributed[id(e)][0] is t:
                rows.append({"est_id": e.id, "in_final_map": e.in_final_map,
                             "distance_m": attributed[id(e)][1], "last_seen_ns": e.last_seen_ns,
                             **_linger(e, t, match_radius)})
        dyn_objects.append({"true_id": t.id, "class": t.cls, "t_start_ns": t.t_start_ns,
                            "t_end_ns": t.t_end_ns, "n_estimates": len(rows),
                            "n_in_final_map": sum(r["in_final_map"] for r in rows), "estimates": rows})
    lingers = [r["linger_s"] for o in dyn_objects for r in o["estimates"] if r["linger_s"] is not None]
    dynamic = {
        "n_true": len(dynamic_t), "n_detected": sum(o["n_estimates"] > 0 for o in dyn_objects),
        "n_estimates": sum(o["n_estimates"] for o in dyn_objects),
        "n_in_final_map": sum(o["n_in_final_map"] for o in dyn_objects),
        "linger_mean_s": float(np.mean(lingers)) if lingers else None,
        "linger_median_s": float(np.median(lingers)) if lingers else None,
        "linger_max_s": float(np.max(lingers)) if lingers else None,
        "n_linger": len(lingers),
        "n_censored": sum(1 for o in dyn_objects for r in o["estimates"]
                          if r["linger_s"] is not None and r["censored"]),
        "objects": dyn_objects,
    }
    if dynamic_t and not any(e.removed_ns is not None for e in ests):
        notes.append("objects.json lists no removed objects (field 'removed'): linger of estimates still "
                     "in the map is a lower bound (until stamp_ns)")

    combined = None
    if not static_only:
        combined = section(sorted(set(static_classes) | {t.cls for t in dynamic_t}), True)

    o = static["overall"]
    failures = []
    if o["f1"] is None or o["f1"] < BAR["f1_min"]:
        failures.append(f"static F1 {_fmt(o['f1'])} < {BAR['f1_min']}")
    if o["rmse_m"] is None or o["rmse_m"] > BAR["rmse_max_m"]:
        failures.append(f"static RMSE {_fmt(o['rmse_m'])} m > {BAR['rmse_max_m']} m")
    if o["duplicates"] > BAR["duplicates_max"]:
        failures.append(f"static duplicates {o['duplicates']} > {BAR['duplicates_max']}")
    return {
        "params": {"match_radius_m": match_radius, "duplicate_radius_m": duplicate_radius,
                   "classes": None if keep is None else sorted(keep), "static_only": static_only},
        "static": static, "dynamic": dynamic, "combined": combined,
        "bar": {**BAR, "pass": not failures, "failures": failures},
        "n_estimates_ignored": sum(1 for e in ests if not e.in_final_map and id(e) not in attributed),
        "notes": notes,
    }


ELONGATED = 1.25  # a truth longer than this times its width has a direction to score


def _footprint_errors(pairs: Sequence[tuple[EstimatedObject, TrueObject]]) -> dict[str, Any]:
    """Published footprints of matched elongated truths of known size: the error of the length axis'
    direction (modulo 180 deg) and of the length."""
    rows = [(e.footprint, t.yaw, t.size) for e, t in pairs if e.footprint is not None and t.size is not None
            and t.size[0] >= ELONGATED * t.size[1]]
    if not rows:
        return {"n": 0, "orientation_median_deg": None, "orientation_max_deg": None,
                "length_error_median_m": None, "length_abs_error_max_m": None}
    turn = np.array([abs((fp[0] - yaw + 0.5 * np.pi) % np.pi - 0.5 * np.pi) for fp, yaw, _ in rows])
    length = np.array([fp[1] - size[0] for fp, _, size in rows])
    return {"n": len(rows), "orientation_median_deg": float(np.degrees(np.median(turn))),
            "orientation_max_deg": float(np.degrees(np.max(turn))),
            "length_error_median_m": float(np.median(length)),
            "length_abs_error_max_m": float(np.max(np.abs(length)))}


# ------------------------------------------------------------------------------------------ formatting


def _fmt(v: float | None, digits: int = 3) -> str:
    return "-" if v is None else f"{v:.{digits}f}"


def _table(section: dict[str, Any]) -> list[str]:
    head = (f"{'class':<14}{'true':>5}{'est':>5}{'TP':>4}{'FP':>4}{'FN':>4}{'prec':>7}{'recall':>7}{'F1':>7}"
            f"{'mean m':>8}{'rmse m':>8}{'dup':>4}{'conf s':>8}")
    lines = [head, "-" * len(head)]
    rows = [*section["per_class"].items(), ("overall", section["overall"])]
    for i, (name, m) in enumerate(rows):
        if i == len(rows) - 1:
            lines.append("-" * len(head))
        lines.append(f"{name:<14.14}{m['n_true']:>5}{m['n_est']:>5}{m['tp']:>4}{m['fp']:>4}{m['fn']:>4}"
                     f"{_fmt(m['precision']):>7}{_fmt(m['recall']):>7}{_fmt(m['f1']):>7}"
                     f"{_fmt(m['mean_error_m']):>8}{_fmt(m['rmse_m']):>8}{m['duplicates']:>4}"
                     f"{_fmt(m['confirm_latency_median_s'], 2):>8}")
    return lines


def pool_static(results: Sequence[dict]) -> dict:
    """Static objects' scores pooled over several runs (`evaluate_objects` results): F1 of the summed
    TP/FP/FN, RMSE over every run's matches, summed duplicates, and whether the pooled scores hold `BAR`."""
    tp, fp, fn, dup = (sum(int(r["static"]["overall"][k]) for r in results)
                       for k in ("tp", "fp", "fn", "duplicates"))
    errors = np.array([m["error_m"] for r in results for m in r["static"]["matches"]], float)
    f1 = _ratio(2 * tp, 2 * tp + fp + fn)
    rmse = float(np.sqrt(np.mean(errors**2))) if len(errors) else None
    ok = (f1 is not None and f1 >= BAR["f1_min"] and rmse is not None and rmse <= BAR["rmse_max_m"]
          and dup <= BAR["duplicates_max"])
    return {"runs": len(results), "tp": tp, "fp": fp, "fn": fn, "duplicates": dup, "f1": f1, "rmse_m": rmse,
            "matches": len(errors), "pass": ok}


def format_eval(result: dict[str, Any]) -> str:
    """A terminal report of `evaluate_objects`: static table per class + overall, bar, dynamic objects."""
    p = result["params"]
    out = [f"Static objects (match <= {p['match_radius_m']:.2f} m, "
           f"duplicate <= {p['duplicate_radius_m']:.2f} m, conf s = median confirmation latency)",
           *_table(result["static"])]
    st = result["static"]
    if st.get("unobservable_true"):
        out.append(f"not counted: {st['unobservable_true']} true objects never in view (observable: false), "
                   f"{st['ignored_estimates']} estimates paired with them")
    fp = st.get("footprints") or {}
    if fp.get("n"):
        out.append(f"footprints of {fp['n']} elongated objects: direction off by "
                   f"{fp['orientation_median_deg']:.1f} deg (median, max {fp['orientation_max_deg']:.1f}), "
                   f"length off by {fp['length_error_median_m']:+.2f} m (median, max "
                   f"|{fp['length_abs_error_max_m']:.2f}| m)")
    bar = result["bar"]
    out.append(f"Bar (F1 >= {bar['f1_min']}, RMSE <= {bar['rmse_max_m']} m, "
               f"duplicates <= {bar['duplicates_max']}): "
               + ("PASS" if bar["pass"] else "FAIL: " + "; ".join(bar["failures"])))
    dyn = result["dynamic"]
    if dyn["n_true"]:
        out += ["", f"Dynamic objects: {dyn['n_detected']}/{dyn['n_true']} seen, {dyn['n_estimates']} "
                f"estimates ({dyn['n_in_final_map']} in the final map); linger mean "
                f"{_fmt(dyn['linger_mean_s'], 2)} s, max {_fmt(dyn['linger_max_s'], 2)} s "
                f"({dyn['n_censored']} of {dyn['n_linger']} lower bounds)"]
        for o in dyn["objects"]:
            for r in o["estimates"]:
                lb = ">= " if r["censored"] and r["linger_s"] is not None else ""
                where = "in map" if r["in_final_map"] else "removed"
                out.append(f"  true {o['true_id']} ({o['class']}) <- est {r['est_id']}: {where}, "
                           f"linger {lb}{_fmt(r['linger_s'], 2)} s"
                           + (f" ({r['note']})" if r["note"] else ""))
    if result["combined"] is not None:
        out += ["", "All objects (each dynamic object counted once)", *_table(result["combined"])]
    out += [f"note: {n}" for n in result["notes"]]
    return "\n".join(out)
