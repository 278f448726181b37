"""Association and memory (paper, Sec. II.C): a long-term list of confirmed objects, a short-term buffer
of candidates, and the promotion gate between them.

For each observation of a frame: nearest-neighbour search among same-class confirmed objects
(`LongTermMemory.nearest`); within the reuse radius it is `seen_again` (hits + 1, last seen, confidence;
the pose is left unchanged unless `refine_positions`). Otherwise the nearest same-class candidate within
the radius is updated (`ShortTermBuffer.update`) or a new one started (`ShortTermBuffer.start`); a
candidate passing `promotion_gate` is promoted to the long-term list. Candidates unseen for
`candidate_expiry_s` expire.

Graphmap-mode extensions (off in paper mode): `refine_positions` (Huber running mean of the sightings;
a dynamic-class object follows its latest full sighting instead), `revisit` (a candidate with enough hits is
kept across visits and its earlier hits count towards the gate; refined, its sightings of every visit are
kept (`history.SightingHistory`) and now and then (`history.refit_due`) the object is placed where most
of them agree: the running mean alone cannot leave a wrong first cluster), `confusion_ratio` (class vote: a
candidate on top of a much better supported confirmed object of another class is not promoted),
`footprint_merge` (a candidate closer than its class prior's width to a same-class confirmed object is merged
into it: two footprints cannot overlap, so it is that object seen ~1 m off along its length),
`distinct_in_frame` (one sighting per object and frame: of two same-class observations of a frame farther
apart than the prior's length that share their nearest object, the farther one feeds a candidate that is
never merged into that object -- two chairs 0.7 m apart, inside the reuse radius, stay two; a sighting
farther than the prior's length from its object also feeds a candidate kept aside, promoted only once a frame
shows both, so the second chair's earlier lone sightings count for it), and
sighting weights (`ObjectObservation.weight`: a partial view of an object counts as a hit but pulls the
candidate mean and the running mean only by its weight, and no candidate is promoted before a sighting that
sees the object's far end joins it: `ObjectObservation.places_object`, `Candidate.placed`), and with
`centre.joint_orientation` a refined elongated object placed at the direction of its length axis its
sightings agree on (`footprint.JointFootprint`, from its promoting sightings on; the candidate mean for
association stays the plain one).

The long-term NNS is a per-class spatial hash grid (`grid.py`) with cell = 2 x reuse radius, each object
filed under the four 2x2 blocks of cells holding its cell (O(1) insert, move, remove): any object within the
radius of a query lies in one block. A whole frame is one dict lookup per observation and a plain loop over
the few objects of its block; the frame's observations are read into columns once (`ObservationColumns`),
and the re-seen objects' float columns read in one gather, refined in one vectorised pass and written back in
one scatter. The short-term buffer uses the same grid
on the candidate means.
Object state is kept column-wise in numpy arrays; `ConfirmedObject` snapshots are made on demand.
"""

from __future__ import annotations

import heapq
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import chain

import numpy as np

from graphmap.config import Semantic
from graphmap.semantic.centre import DIRECTIONS
from graphmap.semantic.footprint import JointFootprint
from graphmap.semantic.grid import RADIUS_TOL_M, ClassGrid
from graphmap.semantic.history import SightingHistory
from graphmap.semantic.objects import Anchor, Candidate, ConfirmedObject, Footprint, ObjectObservation

NS = 1_000_000_000
SCORE_TOL = 1e-9
EARLIER_KEPT = 100  # a candidate's sightings kept after they leave the promotion window (earlier visits)
# Tukey's biweight cut-off (4.685 sigma) over Huber's width (1.345 sigma): ~3.5 x `refine_huber_m`
ROBUST_SCALE = 3.5


def promotion_gate(xs: Sequence[float], ys: Sequence[float], score_sum: float, min_hits: int,
                   min_mean_score: float, radius_m: float, weights: Sequence[float] | None = None) -> bool:
    """Sightings inside the window (given) promote when there are >= `min_hits`, their mean score is
    >= `min_mean_score` and all lie within `radius_m` of their mean position (weighted by `weights`)."""
    n = len(xs)
    if n < min_hits or score_sum / n < min_mean_score - SCORE_TOL:
        return False
    mx, my = weighted_mean(xs, ys, weights)
    r2 = (radius_m + RADIUS_TOL_M) ** 2
    return all((x - mx) ** 2 + (y - my) ** 2 <= r2 for x, y in zip(xs, ys))


def weighted_mean(xs: Sequence[float], ys: Sequence[float],
                  weights: Sequence[float] | None = None) -> tuple[float, float]:
    """Mean position of sightings, each weighted by how much of the object it saw (None: equally)."""
    if weights is None:
        return sum(xs) / len(xs), sum(ys) / len(ys)
    w = sum(weights)
    return (sum(wi * x for wi, x in zip(weights, xs)) / w, sum(wi * y for wi, y in zip(weights, ys)) / w)


def sighting_speed(stamps_ns: Sequence[int], xs: Sequence[float], ys: Sequence[float]) -> float | None:
    """Speed [m/s] of the least-squares line through sightings (x, y over time): a walking person drifts,
    a standing one only scatters. None with fewer than 3 sightings or no time spread."""
    if len(stamps_ns) < 3:
        return None
    t = (np.asarray(stamps_ns, np.int64) - int(stamps_ns[0])) / 1e9
    t = t - t.mean()
    var = float(t @ t)
    if var <= 0:
        return None
    vx = float(t @ (np.asarray(xs, float) - np.mean(xs))) / var
    vy = float(t @ (np.asarray(ys, float) - np.mean(ys))) / var
    return math.hypot(vx, vy)


_X, _Y, _SCORE, _RANGE, _WEIGHT = range(5)  # columns of `ObservationColumns.values`
_CAMERA = slice(5, 8)
_FX, _FY, _FYAW, _FSCORE, _FWEIGHT, _FRANGE, _FSPEED = range(7)  # columns of `LongTermMemory.floats`
_FSEEN, _NFLOATS = slice(7, 10), 10


def huber_step(rows: np.ndarray, xy: np.ndarray, weight: np.ndarray, huber_m: float) -> None:
    """One sighting (`xy` (n, 2), weight) per object row (`LongTermMemory.floats` rows, updated in place)
    into its Huber-weighted running mean: a sighting farther than `huber_m` pulls with weight huber / r."""
    d = xy - rows[:, :2]
    w = weight * np.minimum(1.0, huber_m / np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-12))
    rows[:, _FWEIGHT] += w
    a = w / rows[:, _FWEIGHT]
    d *= a[:, None]
    rows[:, :2] += d


@dataclass(frozen=True, slots=True)
class ObservationColumns:
    """A frame's observations column-wise: `values` (n, 8) = x, y, score, range, weight, camera pose
    (x, y, yaw); `stamps_ns` (n,)."""

    values: np.ndarray
    stamps_ns: np.ndarray

    @classmethod
    def of(cls, obs: Sequence[ObjectObservation]) -> ObservationColumns:
        n = len(obs)
        values = np.fromiter(chain.from_iterable([(o.x, o.y, o.score, o.range_m, o.weight, *o.camera_pose)
                                                  for o in obs]), float, 8 * n)
        return cls(values.reshape(n, 8), np.fromiter([o.stamp_ns for o in obs], np.int64, n))

    def take(self, idx: np.ndarray) -> ObservationColumns:
        return ObservationColumns(self.values[idx], self.stamps_ns[idx])


class LongTermMemory:
    """Confirmed objects, column-wise, with stable ids and a per-class hash grid for NNS."""

    # integer/bool columns, one array each; float columns are views into one (cap, 10) array, so a frame's
    # re-seen objects are read and written back in one gather and one scatter (`seen_again`)
    _COLUMNS = {"ids": np.int64, "cls": np.int64, "hits": np.int64, "first_ns": np.int64, "last_ns": np.int64,
                "alive": bool, "key": np.int64, "confirmed_ns": np.int64}
    _FLOATS = {"x": _FX, "y": _FY, "yaw": _FYAW, "score_sum": _FSCORE, "weight": _FWEIGHT,
               "seen_range": _FRANGE, "speed": _FSPEED, "seen_from": _FSEEN}
    ids: np.ndarray  # one entry per slot (slots are never reused; `alive` marks removed ones)
    cls: np.ndarray
    hits: np.ndarray
    first_ns: np.ndarray
    last_ns: np.ndarray
    alive: np.ndarray
    key: np.ndarray  # grid cell key
    confirmed_ns: np.ndarray  # promotion stamp (-1: unknown, e.g. restored without it)
    floats: np.ndarray  # (cap, 10): the float columns below
    x: np.ndarray
    y: np.ndarray
    yaw: np.ndarray
    score_sum: np.ndarray
    weight: np.ndarray  # refine mode: sum of Huber weights
    seen_range: np.ndarray
    speed: np.ndarray  # speed [m/s] of the sightings' drift when promoted (NaN: unknown)
    seen_from: np.ndarray  # (cap, 3) camera pose of the last sighting

    def __init__(self, reuse_radius_m: float, huber_m: float) -> None:
        self.radius_m = reuse_radius_m
        self.huber_m = huber_m
        # 3 x 3 blocks: a query compares 9 r^2 of objects, not 16 r^2 (objects are queried far more often than
        # filed; the candidates' grid, filed and dropped all the time, keeps 2 x 2)
        self.grid: ClassGrid[int] = ClassGrid(reuse_radius_m, cells=3)
        self.n = 0
        self.next_id = 1
        self.slot_of: dict[int, int] = {}
        self.class_names: list[str] = []
        self.anchors: dict[int, Anchor] = {}
        self.removed: dict[int, str] = {}
        self.footprints: dict[int, JointFootprint] = {}  # slot -> joint orientation of an elongated object
        self.restored_footprints: dict[int, Footprint] = {}  # slot -> footprint of an object inserted as is
        self.dynamic_slots: set[int] = set()  # slots of dynamic-class objects (they follow their sightings)
        # slot -> its kept sightings: refined static objects promoted from candidates are refitted from them
        self.history: dict[int, SightingHistory] = {}
        self._alloc(64)

    def _alloc(self, cap: int) -> None:
        for name, dtype in self._COLUMNS.items():
            new = np.zeros(cap, dtype=dtype)
            if self.n:
                new[: self.n] = getattr(self, name)[: self.n]
            setattr(self, name, new)
        floats = np.full((cap, _NFLOATS), np.nan)
        if self.n:
            floats[: self.n] = self.floats[: self.n]
        self.floats = floats
        for name, col in self._FLOATS.items():
            setattr(self, name, floats[:, col])

    def __len__(self) -> int:
        return len(self.slot_of)

    def add(self, class_id: str, cls_idx: int, x: float, y: float, yaw: float, hits: int, score_sum: float,
            first_ns: int, last_ns: int, weight: float, dynamic: bool, seen_from: tuple[float, ...] | None,
            seen_range: float | None, object_id: int | None = None, confirmed_ns: int | None = None,
            speed_mps: float | None = None) -> int:
        """Append a confirmed object; returns its id (`object_id` when given, else the next free one)."""
        oid = self.next_id if object_id is None else int(object_id)
        if oid in self.slot_of:
            raise ValueError(f"object id {oid} exists already")
        self.next_id = max(self.next_id, oid + 1)
        if self.n == len(self.ids):
            self._alloc(2 * len(self.ids))
        s = self.n
        self.n += 1
        key = self.grid.key(cls_idx, x, y)
        for name, value in (("ids", oid), ("cls", cls_idx), ("x", x), ("y", y), ("yaw", yaw), ("hits", hits),
                            ("score_sum", score_sum), ("first_ns", first_ns), ("last_ns", last_ns),
                            ("weight", weight), ("alive", True), ("key", key),
                            ("seen_range", np.nan if seen_range is None else seen_range),
                            ("confirmed_ns", -1 if confirmed_ns is None else confirmed_ns),
                            ("speed", np.nan if speed_mps is None else speed_mps)):
            getattr(self, name)[s] = value
        if seen_from is not None:
            self.seen_from[s] = seen_from
        if dynamic:
            self.dynamic_slots.add(s)
        self.grid.insert(key, s)
        self.slot_of[oid] = s
        return oid

    def nearest(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Slot of the nearest same-class object within the reuse radius per query, else -1."""
        return self.nearest_with_distance(cls_idx, x, y)[0]

    def nearest_with_distance(self, cls_idx: np.ndarray, x: np.ndarray, y: np.ndarray
                              ) -> tuple[np.ndarray, np.ndarray]:
        """`nearest`, and the squared distance to it (inf for none)."""
        return self.grid.nearest(cls_idx, x, y, self.x, self.y, self.radius_m)

    def nearest_in_radius(self, cls_idx: int, x: float, y: float, radius_m: float) -> int:
        """Slot of the nearest live same-class object within any `radius_m` (brute force: for the rare
        promotion-time check), else -1."""
        n = self.n
        cand = np.flatnonzero(self.alive[:n] & (self.cls[:n] == cls_idx))
        if not len(cand):
            return -1
        d = np.hypot(self.x[cand] - x, self.y[cand] - y)
        k = int(np.argmin(d))
        return int(cand[k]) if d[k] <= radius_m + RADIUS_TOL_M else -1

    def seen_again(self, slots: np.ndarray, obs: Sequence[ObjectObservation], refine: bool,
                   columns: ObservationColumns | None = None) -> None:
        """Count one hit per observation on its object; last seen, confidence, where it was seen from
        (`columns`: the observations' columns, when the caller has them)."""
        cols = ObservationColumns.of(obs) if columns is None else columns
        values, stamps = cols.values, cols.stamps_ns
        slot_list = slots.tolist()
        if len(set(slot_list)) < len(slot_list):  # an object seen twice: one by one
            np.add.at(self.hits, slots, 1)
            np.add.at(self.score_sum, slots, values[:, _SCORE])
            np.maximum.at(self.last_ns, slots, stamps)
            self.seen_from[slots] = values[:, _CAMERA]
            self.seen_range[slots] = values[:, _RANGE]
            for i in range(len(obs)) if refine else ():
                self._refine(slot_list[i], obs[i].x, obs[i].y, obs[i].weight, obs[i])
            if refine and self.history:
                self._add_to_history(slot_list, obs)
            return
        self.hits[slots] += 1
        self.last_ns[slots] = np.maximum(self.last_ns[slots], stamps)
        rows = self.floats[slots]
        rows[:, _FSCORE] += values[:, _SCORE]
        rows[:, _FRANGE] = values[:, _RANGE]
        rows[:, _FSEEN] = values[:, _CAMERA]
        # static objects without a joint footprint in one pass, the others one by one
        fps, dyn = self.footprints, self.dynamic_slots
        special = [i for i, (s, o) in enumerate(zip(slot_list, obs))
                   if s in dyn or (s in fps and o.hypotheses is not None)] if refine and (fps or dyn) else []
        if refine:
            before = rows[:, :2].copy()
        if refine and not special:
            huber_step(rows, values[:, :2], values[:, _WEIGHT], self.huber_m)
        elif refine:
            plain = np.ones(len(slot_list), dtype=bool)
            plain[special] = False
            part = rows[plain]
            huber_step(part, values[plain, :2], values[plain, _WEIGHT], self.huber_m)
            rows[plain] = part
        self.floats[slots] = rows
        if refine:  # objects refined into another cell are re-bucketed (cells as `ClassGrid.key` computes them)
            cell_m = self.grid.cell_m
            moved = np.floor(rows[:, :2] / cell_m) != np.floor(before / cell_m)
            for i in (moved[:, 0] | moved[:, 1]).nonzero()[0].tolist():
                self.move_slot(slot_list[i], float(rows[i, _FX]), float(rows[i, _FY]))
        for i in special:
            o = obs[i]
            self._refine(slot_list[i], o.x, o.y, o.weight, o)
        if refine and self.history:
            self._add_to_history(slot_list, obs)

    def keep_sightings(self, object_id: int, sightings: Sequence[ObjectObservation]) -> None:
        """Start an object's sighting history (its candidate's sightings)."""
        s = self.slot_of[object_id]
        self.history[s] = SightingHistory((o.x, o.y, o.weight) for o in sightings)

    def _add_to_history(self, slot_list: list[int], obs: Sequence[ObjectObservation]) -> None:
        """Keep the sightings of objects with a history; when a refit is due (`history.refit_due`), place it
        where most of them agree: the running mean cannot leave a wrong first cluster -- views of a
        neighbour's corner that promoted it -- when the right one comes later."""
        history = self.history
        for s, o in zip(slot_list, obs):
            h = history.get(s)
            if h is None:
                continue
            if h.add(o.x, o.y, o.weight):
                self.move_slot(s, *h.location(ROBUST_SCALE * self.huber_m))

    def _refine(self, s: int, x: float, y: float, weight: float = 1.0,
                o: ObjectObservation | None = None) -> None:
        """Huber-weighted running mean of the sightings: far sightings pull with weight huber / r (times
        the sighting's own weight). A dynamic object (it may walk) follows its latest full sighting instead
        (a partial view -- cut by the image border, weight below 1 -- says little of where it stands). An
        object with a joint footprint takes the sighting's placements and sits at their agreed direction."""
        if s in self.dynamic_slots:
            if weight >= 1.0:
                self.move_slot(s, x, y)
            return
        fp = self.footprints.get(s)
        if fp is not None and o is not None and o.hypotheses is not None:
            fp.add(o.hypotheses, weight, o.direction_weight)
            self.weight[s] += weight
            self.move_slot(s, *fp.position())
            return
        dx, dy = x - self.x[s], y - self.y[s]
        r = math.hypot(dx, dy)
        w = weight * (1.0 if r <= self.huber_m else self.huber_m / r)
        self.weight[s] += w
        a = w / self.weight[s]
        self.move_slot(s, self.x[s] + a * dx, self.y[s] + a * dy)

    def move_slot(self, s: int, x: float, y: float, yaw: float | None = None) -> None:
        """Set an object's pose, re-bucketing it when it changes cell."""
        key = self.grid.key(int(self.cls[s]), x, y)
        if key != self.key[s]:
            self.grid.remove(int(self.key[s]), s)
            self.grid.insert(key, s)
            self.key[s] = key
        self.x[s], self.y[s] = x, y
        if yaw is not None:
            self.yaw[s] = yaw

    def remove(self, object_id: int, reason: str) -> ConfirmedObject:
        """Drop an object from association and publication; the reason is kept in `removed`."""
        obj = self.snapshot(self.slot_of[object_id])
        s = self.slot_of.pop(object_id)
        self.grid.remove(int(self.key[s]), s)
        self.alive[s] = False
        self.dynamic_slots.discard(s)
        self.anchors.pop(object_id, None)
        self.footprints.pop(s, None)
        self.restored_footprints.pop(s, None)
        self.history.pop(s, None)
        self.removed[object_id] = reason
        return obj

    def snapshot(self, s: int) -> ConfirmedObject:
        oid, hits = int(self.ids[s]), int(self.hits[s])
        seen = self.seen_from[s]
        rng = float(self.seen_range[s])
        return ConfirmedObject(
            id=oid, class_id=self.class_names[int(self.cls[s])], x=float(self.x[s]), y=float(self.y[s]),
            yaw=float(self.yaw[s]), confidence=float(self.score_sum[s]) / max(hits, 1), hits=hits,
            first_seen_ns=int(self.first_ns[s]), last_seen_ns=int(self.last_ns[s]),
            anchor=self.anchors.get(oid), dynamic=s in self.dynamic_slots,
            seen_from=None if np.isnan(seen[0]) else (float(seen[0]), float(seen[1]), float(seen[2])),
            seen_range_m=None if math.isnan(rng) else rng,
            confirmed_ns=None if self.confirmed_ns[s] < 0 else int(self.confirmed_ns[s]),
            speed_mps=None if np.isnan(self.speed[s]) else float(self.speed[s]), footprint=self.footprint(s))

    def footprint(self, s: int) -> Footprint | None:
        """The rectangle an elongated object's sightings agree on (a restored object: the one it was saved
        with; None for others)."""
        fp = self.footprints.get(s)
        return self.restored_footprints.get(s) if fp is None else Footprint(*fp.rectangle())


class ShortTermBuffer:
    """Candidates, each holding its sightings inside the promotion window, in a hash grid on their mean."""

    def __init__(self, reuse_radius_m: float, window_ns: int, expiry_ns: int, keep_min_hits: int = 0,
                 keep_ns: int = 0) -> None:
        self.radius_m = reuse_radius_m
        self.window_ns = window_ns
        self.expiry_ns = expiry_ns
        self.keep_min_hits = keep_min_hits  # revisit: candidates with this many hits expire after keep_ns
        self.keep_ns = keep_ns
        self._items: dict[int, Candidate] = {}  # id(candidate) -> candidate, in start order
        self.grid: ClassGrid[Candidate] = ClassGrid(reuse_radius_m)
        self._where: dict[int, tuple[int, int]] = {}  # id(candidate) -> (class index, grid key)
        self._rivalled: set[int] = set()  # ids of candidates seen beside a confirmed object
        # (stamp past which a candidate expired when queued, id, candidate), one per live candidate: a
        # candidate's deadline only moves later (last seen, hits), so `expire` pops only the entries that are
        # due and queues again those whose candidate was seen since
        self._deadlines: list[tuple[int, int, Candidate]] = []

    def __len__(self) -> int:
        return len(self._items)

    @property
    def items(self) -> list[Candidate]:
        return list(self._items.values())

    @property
    def any_rivalled(self) -> bool:
        """Whether some candidate was seen beside a confirmed object in one frame (`distinct_from`)."""
        return bool(self._rivalled)

    def seen_beside(self, c: Candidate, object_id: int) -> None:
        """Record that `c` was seen in one frame beside confirmed object `object_id`: it is another one."""
        c.distinct_from.add(object_id)
        self._rivalled.add(id(c))

    def _expiry(self, c: Candidate) -> int:
        if self.keep_min_hits > 0 and c.hits >= self.keep_min_hits:
            return max(self.keep_ns, self.expiry_ns)
        return self.expiry_ns

    def expire(self, now_ns: int) -> int:
        """Drop candidates not seen for longer than the expiry (revisit: the long expiry for candidates
        with enough hits); returns how many."""
        heap, items, old = self._deadlines, self._items, 0
        while heap and heap[0][0] < now_ns:
            c = heapq.heappop(heap)[2]
            if items.get(id(c)) is not c:  # discarded since (promoted, merged)
                continue
            deadline = c.last_seen_ns + self._expiry(c)
            if deadline < now_ns:
                self.discard(c)
                old += 1
            else:
                heapq.heappush(heap, (deadline, id(c), c))
        return old

    def nearest(self, cls_idx: int, o: ObjectObservation) -> Candidate | None:
        """The same-class candidate whose mean is nearest to `o`, if within the reuse radius."""
        best, best_d2 = None, (self.radius_m + RADIUS_TOL_M) ** 2
        for c in self.grid.near(cls_idx, o.x, o.y):
            d2 = (c.x - o.x) ** 2 + (c.y - o.y) ** 2
            if d2 <= best_d2:
                best, best_d2 = c, d2
        return best

    def start(self, cls_idx: int, o: ObjectObservation) -> Candidate:
        """A new short-term record from one sighting."""
        c = Candidate(class_id=o.class_id, first_seen_ns=o.stamp_ns, last_seen_ns=o.stamp_ns,
                      sightings=[o], hits=1, score_sum=o.score, x=o.x, y=o.y)
        self._items[id(c)] = c
        key = self.grid.key(cls_idx, c.x, c.y)
        self.grid.insert(key, c)
        self._where[id(c)] = (cls_idx, key)
        heapq.heappush(self._deadlines, (c.last_seen_ns + self._expiry(c), id(c), c))
        return c

    def update(self, c: Candidate, o: ObjectObservation) -> None:
        """Append a sighting, drop those that left the window, refresh the mean (and its grid cell)."""
        c.sightings.append(o)
        c.hits += 1
        c.score_sum += o.score
        c.last_seen_ns = max(c.last_seen_ns, o.stamp_ns)
        start = c.last_seen_ns - self.window_ns
        if min(s.stamp_ns for s in c.sightings) < start:  # arrival order need not be stamp order
            c.earlier += [s for s in c.sightings if s.stamp_ns < start]
            del c.earlier[:-EARLIER_KEPT]
            c.sightings = [s for s in c.sightings if s.stamp_ns >= start]
        c.x, c.y = weighted_mean([s.x for s in c.sightings], [s.y for s in c.sightings],
                                 [s.weight for s in c.sightings])
        cls_idx, key = self._where[id(c)]
        new = self.grid.key(cls_idx, c.x, c.y)
        if new != key:
            self.grid.remove(key, c)
            self.grid.insert(new, c)
            self._where[id(c)] = (cls_idx, new)

    def discard(self, c: Candidate) -> None:
        """Remove a candidate (promoted, merged or expired)."""
        _, key = self._where.pop(id(c))
        self.grid.remove(key, c)
        del self._items[id(c)]
        self._rivalled.discard(id(c))


@dataclass(frozen=True, slots=True)
class FrameUpdate:
    """Outcome of one frame: per observation the object id it ended in (seen again or promoted), -1 when
    it is held in the short-term buffer; the ids promoted in this frame; candidates expired before it."""

    object_ids: tuple[int, ...]
    promoted: tuple[int, ...]
    expired: int


def _circular_mean(angles: Iterable[float]) -> float:
    c = s = 0.0
    for a in angles:
        c += math.cos(a)
        s += math.sin(a)
    return math.atan2(s, c)


class SemanticMemory:
    """The two memories and the per-frame association of the paper (Sec. II.C, Fig. 3)."""

    def __init__(self, cfg: Semantic) -> None:
        self.cfg = cfg
        self.long_term = LongTermMemory(cfg.reuse_radius_m, cfg.refine_huber_m)
        rv = cfg.revisit
        self.short_term = ShortTermBuffer(cfg.reuse_radius_m, round(cfg.promotion.window_s * NS),
                                          round(cfg.candidate_expiry_s * NS),
                                          rv.min_hits_per_visit if rv.enabled else 0, round(rv.keep_s * NS))
        self._cls_idx: dict[str, int] = {}
        self._lengths = np.zeros(0)  # class index -> its size prior's length
        self._dynamic = frozenset(cfg.dynamic_classes)

    def class_index(self, class_id: str) -> int:
        idx = self._cls_idx.get(class_id)
        if idx is None:
            idx = self._cls_idx[class_id] = len(self._cls_idx)
            self.long_term.class_names.append(class_id)
            self._lengths = np.append(self._lengths, self.cfg.prior(class_id).length)
        return idx

    def _class_indices(self, obs: Sequence[ObjectObservation]) -> np.ndarray:
        get = self._cls_idx.get
        idx = [get(o.class_id, -1) for o in obs]
        if -1 in idx:
            idx = [self.class_index(o.class_id) for o in obs]
        return np.array(idx, dtype=np.int64)

    def update(self, observations: Sequence[ObjectObservation], stamp_ns: int | None = None) -> FrameUpdate:
        """Associate the (filtered, de-duplicated) observations of one frame, in order."""
        if not observations:
            return FrameUpdate((), (), 0 if stamp_ns is None else self.short_term.expire(stamp_ns))
        cols = ObservationColumns.of(observations)
        newest = int(cols.stamps_ns.max())
        expired = self.short_term.expire(newest if stamp_ns is None else max(newest, stamp_ns))
        lt = self.long_term
        cls = self._class_indices(observations)
        x, y = cols.values[:, _X], cols.values[:, _Y]
        slots, d2 = lt.nearest_with_distance(cls, x, y)
        rivals: dict[int, int] = {}
        aside: dict[int, int] = {}
        if self.cfg.distinct_in_frame:
            slots, rivals = self._distinct_in_frame(slots, cls, observations)
            aside = self._beyond_size(slots, cls, d2)
        hit = slots >= 0
        n_hit = np.count_nonzero(hit)
        if n_hit == len(observations):
            lt.seen_again(slots, observations, self.cfg.refine_positions, cols)
            self._keep_aside(aside, cls, observations)
            return FrameUpdate(tuple(lt.ids[slots].tolist()), (), expired)
        ids = np.where(hit, lt.ids[slots], -1).tolist()  # (slot -1 reads the last row: not taken)
        if n_hit:
            idx = hit.nonzero()[0]
            lt.seen_again(slots[idx], [observations[i] for i in idx.tolist()], self.cfg.refine_positions,
                          cols.take(idx))
            self._keep_aside(aside, cls, observations)
        promoted: list[int] = []
        fresh_ids: list[int] = []  # objects promoted or merged into earlier in this frame
        for i in (~hit).nonzero()[0].tolist():
            o = observations[i]
            fresh = self._near_fresh(fresh_ids, int(cls[i]), o) if fresh_ids else None
            if fresh is not None:
                lt.seen_again(np.array([fresh]), [o], self.cfg.refine_positions)
                ids[i] = int(lt.ids[fresh])
                continue
            c = self.short_term.nearest(int(cls[i]), o)
            if c is None:
                c = self.short_term.start(int(cls[i]), o)
                # a partial view adds hits to an object seen in full, it does not place one: the views
                # before the first full one count when it comes (the border cuts an object first)
                c.placed = o.places_object
            else:
                self.short_term.update(c, o)
                c.placed = c.placed or o.places_object
            if i in rivals:
                self.short_term.seen_beside(c, rivals[i])
            if self._promotable(c) and not self._confused(c) and c.aside_from in c.distinct_from | {None}:
                merged = self._merge_into_confirmed(c)
                if merged is not None:
                    ids[i] = merged
                else:
                    ids[i] = self.promote(c)
                    promoted.append(ids[i])
                fresh_ids.append(ids[i])
        return FrameUpdate(tuple(ids), tuple(promoted), expired)

    def _beyond_size(self, slots: np.ndarray, cls: np.ndarray, d2: np.ndarray) -> dict[int, int]:
        """Sightings (class indices, squared distances to their objects) of static objects farther from them
        than the class prior's length: observation index -> object id (maybe a second object the reuse radius
        cannot tell apart)."""
        lt = self.long_term
        far = d2 > self._lengths[cls] ** 2
        far &= slots >= 0
        if not np.count_nonzero(far):
            return {}
        return {i: int(lt.ids[s]) for i, s in zip(far.nonzero()[0].tolist(), slots[far].tolist())
                if s not in lt.dynamic_slots}

    def _keep_aside(self, aside: dict[int, int], cls: np.ndarray, obs: Sequence[ObjectObservation]) -> None:
        """Also feed sightings beyond their object's size to a candidate kept aside from it: when a frame
        then shows both (`_distinct_in_frame`), the second object's earlier sightings count for it."""
        for i, oid in aside.items():
            c = self.short_term.nearest(int(cls[i]), obs[i])
            if c is None:
                c = self.short_term.start(int(cls[i]), obs[i])
                c.aside_from = oid
            elif c.aside_from == oid:
                self.short_term.update(c, obs[i])

    def _distinct_in_frame(self, slots: np.ndarray, cls: np.ndarray, obs: Sequence[ObjectObservation]
                           ) -> tuple[np.ndarray, dict[int, int]]:
        """One object, one sighting per frame: of same-class observations of the frame farther apart than
        the class prior's length whose nearest confirmed object is the same, only the one nearest to it is
        a sighting of it; the others are another object (they go to the short-term buffer). So is an
        observation nearer to a candidate already seen beside its nearest object than to that object.
        Returns the slots (-1 where moved) and, per moved observation, the id of the object it is not."""
        lt, slots, rivals = self.long_term, slots.copy(), {}
        seen = [s for s in slots.tolist() if s >= 0]
        if len(set(seen)) < len(seen):  # an object nearest to two observations
            by_slot: dict[int, list[int]] = {}
            for i, s in enumerate(slots.tolist()):
                if s >= 0:
                    by_slot.setdefault(s, []).append(i)
            for s, idx in ((s, v) for s, v in by_slot.items() if len(v) > 1):
                keep = min(idx, key=lambda i: math.hypot(obs[i].x - lt.x[s], obs[i].y - lt.y[s]))
                apart = float(self._lengths[int(cls[keep])])
                for i in idx:
                    if math.hypot(obs[i].x - obs[keep].x, obs[i].y - obs[keep].y) > apart:
                        slots[i], rivals[i] = -1, int(lt.ids[s])
        if self.short_term.any_rivalled:
            for i in np.flatnonzero(slots >= 0).tolist():
                c, s, o = self.short_term.nearest(int(cls[i]), obs[i]), int(slots[i]), obs[i]
                if (c is not None and int(lt.ids[s]) in c.distinct_from
                        and math.hypot(o.x - c.x, o.y - c.y) < math.hypot(o.x - lt.x[s], o.y - lt.y[s])):
                    slots[i], rivals[i] = -1, int(lt.ids[s])
        return slots, rivals

    def _near_fresh(self, fresh_ids: list[int], cls_idx: int, o: ObjectObservation) -> int | None:
        """Slot of the nearest object among `fresh_ids` of the class within the reuse radius, else None."""
        lt, r2 = self.long_term, (self.cfg.reuse_radius_m + RADIUS_TOL_M) ** 2
        best, best_d2 = None, r2
        for oid in fresh_ids:
            s = lt.slot_of.get(oid)
            if s is not None and lt.cls[s] == cls_idx:
                d2 = (lt.x[s] - o.x) ** 2 + (lt.y[s] - o.y) ** 2
                if d2 <= best_d2:
                    best, best_d2 = s, d2
        return best

    def _promotable(self, c: Candidate) -> bool:
        p, rv = self.cfg.promotion, self.cfg.revisit
        # fewer hits all told, or no view that places the object: neither gate can pass
        if c.hits < p.min_hits or not c.placed:
            return False
        if len(c.sightings) < p.min_hits:
            # revisit: the hits of earlier visits count (all sightings of this visit must agree)
            if not (rv.enabled and len(c.sightings) >= rv.min_hits_this_visit
                    and c.score_sum / c.hits >= p.min_mean_score - SCORE_TOL):
                return False
            min_hits = 1
        else:
            min_hits = p.min_hits
        return promotion_gate([s.x for s in c.sightings], [s.y for s in c.sightings],
                              sum(s.score for s in c.sightings), min_hits, p.min_mean_score,
                              self.cfg.reuse_radius_m, [s.weight for s in c.sightings])

    def _confused(self, c: Candidate) -> bool:
        """Class vote (`confusion_ratio` > 0): a candidate within the reuse radius of a confirmed object of
        another class with `confusion_ratio` times its hits is that object misclassified, not promoted."""
        ratio = self.cfg.confusion_ratio
        if ratio <= 0:
            return False
        lt, own = self.long_term, self.class_index(c.class_id)
        others = [i for i in range(len(lt.class_names)) if i != own]
        if not others or not len(lt):
            return False
        n = len(others)
        slots = lt.nearest(np.array(others, dtype=np.int64), np.full(n, c.x), np.full(n, c.y))
        return bool(np.any((slots >= 0) & (lt.hits[np.maximum(slots, 0)] >= ratio * c.hits)))

    def _merge_into_confirmed(self, c: Candidate) -> int | None:
        """A candidate whose mean lies within the reuse radius of a same-class confirmed object (possible:
        every sighting was just outside it) is counted as sightings of that object, not a duplicate. With
        `footprint_merge`, so is one within the class prior's width (the object seen ~1 m off along its
        length): those sightings add hits but do not move it."""
        lt = self.long_term
        cls_idx = self.class_index(c.class_id)
        s = int(lt.nearest(np.array([cls_idx]), np.array([c.x]), np.array([c.y]))[0])
        refine = self.cfg.refine_positions
        if s < 0 and self.cfg.footprint_merge:
            s, refine = lt.nearest_in_radius(cls_idx, c.x, c.y, self.cfg.prior(c.class_id).width), False
        if s < 0 or int(lt.ids[s]) in c.distinct_from:  # seen beside that object: another one
            return None
        self.short_term.discard(c)
        lt.seen_again(np.full(len(c.sightings), s), c.sightings, refine)
        lt.hits[s] += c.hits - len(c.sightings)  # sightings that already left the window
        lt.score_sum[s] += c.score_sum - sum(o.score for o in c.sightings)
        return int(lt.ids[s])

    def promote(self, c: Candidate) -> int:
        """Move a candidate to the long-term list at the mean of its window sightings (refined with
        `centre.joint_orientation`: an elongated object's at the direction they agree on); returns its id."""
        self.short_term.discard(c)
        last = max(c.sightings, key=lambda s: s.stamp_ns)
        footprint = self._joint_footprint(c.sightings)
        x, y = (c.x, c.y) if footprint is None else footprint.position()
        oid = self.long_term.add(
            c.class_id, self.class_index(c.class_id), x, y, _circular_mean(s.yaw for s in c.sightings),
            hits=c.hits, score_sum=c.score_sum, first_ns=c.first_seen_ns, last_ns=c.last_seen_ns,
            weight=float(sum(s.weight for s in c.sightings)), dynamic=c.class_id in self._dynamic,
            seen_from=last.camera_pose, seen_range=last.range_m, confirmed_ns=c.last_seen_ns,
            speed_mps=sighting_speed([o.stamp_ns for o in c.sightings], [o.x for o in c.sightings],
                                     [o.y for o in c.sightings]))
        if footprint is not None:
            self.long_term.footprints[self.long_term.slot_of[oid]] = footprint
        elif self.cfg.refine_positions and c.class_id not in self._dynamic:
            # every sighting of its visits, for the periodic robust refit of its position (`seen_again`)
            self.long_term.keep_sightings(oid, c.earlier + c.sightings)
        return oid

    def _joint_footprint(self, sightings: Sequence[ObjectObservation]) -> JointFootprint | None:
        """The joint footprint of a static elongated object's sightings (`centre.joint_orientation`, a
        refinement: frozen objects keep the paper's mean), when they carry placements; None otherwise."""
        cfg = self.cfg
        if not (cfg.refine_positions and cfg.centre.enabled and cfg.centre.joint_orientation):
            return None
        if sightings[0].class_id in self._dynamic:
            return None
        return self._placements(sightings)

    def _placements(self, sightings: Sequence[ObjectObservation]) -> JointFootprint | None:
        """The sightings' placements fused (in stamp order), in any mode; None when none carries any."""
        placed = [(o.hypotheses, o.weight, o.direction_weight)
                  for o in sorted(sightings, key=lambda o: o.stamp_ns) if o.hypotheses is not None]
        if not placed or sum(w for _, w, _ in placed) <= 0:
            return None
        prior = self.cfg.prior(sightings[0].class_id)
        lengths = [prior.length * v for v in self.cfg.placement_scales()]
        widths = [prior.width * v for v in self.cfg.placement_width_scales()]
        assert len(placed[0][0].cost) == DIRECTIONS * len(lengths) * len(widths), \
            "placements: one per direction and size"
        fp = JointFootprint(DIRECTIONS, self.cfg.refine_huber_m, lengths, prior.width, widths)
        for h, w, dw in placed:
            fp.add(h, w, dw)
        return fp

    def candidate_footprint(self, c: Candidate) -> tuple[float, float, Footprint] | None:
        """Where an elongated candidate's sightings agree it stands: map centre and footprint rectangle (None
        without placements), in any mode -- the candidate's own surface, for the neighbour filter."""
        if not c.sightings:
            return None
        fp = self._placements(c.sightings)
        if fp is None:
            return None
        x, y = fp.position()
        return x, y, Footprint(*fp.rectangle())

    def insert(self, obj: ConfirmedObject) -> int:
        """Add a confirmed object as is (restoring a saved map); keeps its id."""
        oid = self.long_term.add(
            obj.class_id, self.class_index(obj.class_id), obj.x, obj.y, obj.yaw, hits=obj.hits,
            score_sum=obj.confidence * obj.hits, first_ns=obj.first_seen_ns, last_ns=obj.last_seen_ns,
            weight=float(max(obj.hits, 1)), dynamic=obj.dynamic or obj.class_id in self._dynamic,
            seen_from=obj.seen_from, seen_range=obj.seen_range_m, object_id=obj.id,
            confirmed_ns=obj.confirmed_ns, speed_mps=obj.speed_mps)
        if obj.anchor is not None:
            self.long_term.anchors[oid] = obj.anchor
        if obj.footprint is not None:
            self.long_term.restored_footprints[self.long_term.slot_of[oid]] = obj.footprint
        return oid

    def remove(self, object_id: int, reason: str) -> ConfirmedObject:
        """Remove a confirmed object (e.g. negative evidence, a person who left); returns its last state."""
        return self.long_term.remove(object_id, reason)

    def move(self, object_id: int, x: float, y: float, yaw: float | None = None) -> None:
        """Set a confirmed object's pose (e.g. re-derived from its anchor after a loop closure); its joint
        footprint and its kept sightings move with it."""
        lt = self.long_term
        s = lt.slot_of[object_id]
        dx, dy = x - float(lt.x[s]), y - float(lt.y[s])
        for moved in (lt.footprints.get(s), lt.history.get(s)):
            if moved is not None:
                moved.shift(dx, dy)
        lt.move_slot(s, x, y, yaw)

    def set_anchor(self, object_id: int, anchor: Anchor | None) -> None:
        if object_id not in self.long_term.slot_of:
            raise KeyError(object_id)
        if anchor is None:
            self.long_term.anchors.pop(object_id, None)
        else:
            self.long_term.anchors[object_id] = anchor

    def get(self, object_id: int) -> ConfirmedObject:
        return self.long_term.snapshot(self.long_term.slot_of[object_id])

    def static_near(self, x: float, y: float, radius_m: float) -> tuple[list[str], np.ndarray, np.ndarray]:
        """Class names, (n, 2) map positions and (n, 3) agreed footprints (yaw in the map, length, width;
        NaN: none) of the confirmed static objects within `radius_m` of (x, y) (one vectorised distance
        over the columns)."""
        lt = self.long_term
        n = lt.n
        ok = lt.alive[:n] & ((lt.x[:n] - x) ** 2 + (lt.y[:n] - y) ** 2 <= radius_m ** 2)
        slots = np.array([s for s in np.flatnonzero(ok).tolist() if s not in lt.dynamic_slots], dtype=np.int64)
        names = [lt.class_names[c] for c in lt.cls[slots].tolist()]
        shapes = [lt.footprint(s) for s in slots.tolist()]
        rect = np.array([(np.nan,) * 3 if f is None else (f.yaw, f.length, f.width) for f in shapes], float)
        return names, np.stack([lt.x[slots], lt.y[slots]], axis=1), rect.reshape(-1, 3)

    def objects(self) -> list[ConfirmedObject]:
        """Snapshots of all confirmed objects, by id (column-wise gather: ~3 us per object)."""
        lt = self.long_term
        slots = np.array([s for _, s in sorted(lt.slot_of.items())], dtype=np.int64)
        if len(slots) == 0:
            return []
        hits = lt.hits[slots]
        conf = (lt.score_sum[slots] / np.maximum(hits, 1)).tolist()
        seen = lt.seen_from[slots]
        seen_list = [None if np.isnan(r[0]) else tuple(r) for r in seen.tolist()]
        rng = [None if np.isnan(r) else r for r in lt.seen_range[slots].tolist()]
        names, anchors = lt.class_names, lt.anchors
        confirmed = [None if v < 0 else v for v in lt.confirmed_ns[slots].tolist()]
        speed = [None if np.isnan(v) else v for v in lt.speed[slots].tolist()]
        slot_list = slots.tolist()
        shapes = [lt.footprint(s) for s in slot_list]
        dynamic = [s in lt.dynamic_slots for s in slot_list]
        return [
            ConfirmedObject(id=i, class_id=names[c], x=x, y=y, yaw=yaw, confidence=cf, hits=h,
                            first_seen_ns=f, last_seen_ns=last, anchor=anchors.get(i), dynamic=dyn,
                            seen_from=sf, seen_range_m=r, confirmed_ns=cn, speed_mps=v, footprint=fp)
            for i, c, x, y, yaw, cf, h, f, last, dyn, sf, r, cn, v, fp in zip(
                lt.ids[slots].tolist(), lt.cls[slots].tolist(), lt.x[slots].tolist(), lt.y[slots].tolist(),
                lt.yaw[slots].tolist(), conf, hits.tolist(), lt.first_ns[slots].tolist(),
                lt.last_ns[slots].tolist(), dynamic, seen_list, rng, confirmed, speed,
                shapes)
        ]

    @property
    def candidates(self) -> list[Candidate]:
        return self.short_term.items
