"""Association and memory: reuse radius, promotion gate, expiry, stable ids, removal, JSON."""

import json
from dataclasses import replace

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.semantic.history import SightingHistory, next_refit, refit_due, robust_location
from graphmap.semantic.memory import SemanticMemory, promotion_gate
from graphmap.semantic.objects import (Anchor, ConfirmedObject, Footprint, ObjectObservation,
                                       objects_from_json, objects_to_json)

NS = 1_000_000_000


def obs(t_s: float, cls: str = "chair", x: float = 0.0, y: float = 0.0, score: float = 0.8,
        cam: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> ObjectObservation:
    return ObjectObservation(round(t_s * NS), cls, score, x, y, 0.3, 2.0, 0.1, (1.0, 2.0, 3.0, 4.0), cam, cam)


def memory(*overrides: str) -> SemanticMemory:
    """Paper mode (Table I) unless overridden."""
    return SemanticMemory(load_config(overrides=["semantic.mode=paper", *overrides]).semantic)


def feed(mem: SemanticMemory, n: int, span_s: float, t0: float = 0.0, **kw: object) -> list:
    """`n` single-observation frames evenly over `span_s` seconds; returns the FrameUpdates."""
    stamps = [t0 + span_s * i / max(n - 1, 1) for i in range(n)]
    return [mem.update([obs(t, **kw)]) for t in stamps]  # type: ignore[arg-type]


def confirmed(mem: SemanticMemory, cls: str = "chair", x: float = 0.0, y: float = 0.0, oid: int = 7) -> None:
    mem.insert(ConfirmedObject(id=oid, class_id=cls, x=x, y=y, yaw=0.5, confidence=0.8, hits=10,
                               first_seen_ns=0, last_seen_ns=0))


@pytest.mark.parametrize(("dist", "seen"), [(0.79, True), (0.81, False)])
def test_reuse_radius_edge(dist: float, seen: bool):
    mem = memory()
    confirmed(mem)
    up = mem.update([obs(1.0, x=dist * 0.6, y=dist * 0.8, score=0.6, cam=(1.0, 2.0, 3.0))])
    o = mem.get(7)
    assert (o.x, o.y, o.yaw) == (0.0, 0.0, 0.5)  # paper mode: pose unchanged
    if seen:
        assert up.object_ids == (7,) and o.hits == 11 and o.last_seen_ns == NS
        assert o.confidence == pytest.approx((8.0 + 0.6) / 11)
        assert o.seen_from == (1.0, 2.0, 3.0) and o.seen_range_m == 2.0
        assert mem.objects() == [o]
        assert mem.candidates == []
    else:
        assert up.object_ids == (-1,) and o.hits == 10 and len(mem.candidates) == 1


def test_other_class_is_not_seen_again():
    mem = memory()
    confirmed(mem)
    assert mem.update([obs(1.0, cls="person", x=0.1)]).object_ids == (-1,)
    assert [c.class_id for c in mem.candidates] == ["person"]


@pytest.mark.parametrize(("hits", "promoted"), [(9, False), (10, True)])
def test_promotion_hits_edge(hits: int, promoted: bool):
    mem = memory()
    ups = feed(mem, hits, 0.9, t0=3.0, x=1.0, score=0.7)
    assert len(mem.objects()) == int(promoted)
    if promoted:
        assert ups[-1].promoted == (1,) and ups[-1].object_ids == (1,)
        (o,) = mem.objects()
        assert (o.id, o.class_id, o.hits) == (1, "chair", 10)
        assert (o.first_seen_ns, o.last_seen_ns) == (3 * NS, round(3.9 * NS))
        assert o.confidence == pytest.approx(0.7) and (o.x, o.y, o.yaw) == pytest.approx((1.0, 0.0, 0.3))
        assert not o.dynamic and mem.candidates == []


@pytest.mark.parametrize(("span_s", "promoted"), [(1.9, True), (2.0, True), (2.1, False)])
def test_promotion_window_edge(span_s: float, promoted: bool):
    mem = memory()
    feed(mem, 10, span_s)
    assert len(mem.objects()) == int(promoted)
    if not promoted:  # the first sighting left the window; one more inside it promotes
        assert mem.candidates[0].hits == 10 and len(mem.candidates[0].sightings) == 9
        mem.update([obs(span_s + 0.1)])
        assert mem.objects()[0].hits == 11 and mem.objects()[0].first_seen_ns == 0


@pytest.mark.parametrize(("score", "promoted"), [(0.49, False), (0.50, True)])
def test_promotion_mean_score_edge(score: float, promoted: bool):
    mem = memory("semantic.confidence_cutoff=0.3")
    feed(mem, 10, 1.0, score=score)
    assert len(mem.objects()) == int(promoted)


def test_promotion_needs_all_sightings_near_their_mean():
    assert promotion_gate([0.0] * 9 + [0.85], [0.0] * 10, 5.0, 10, 0.5, 0.8)
    assert not promotion_gate([0.0] * 9 + [1.0], [0.0] * 10, 5.0, 10, 0.5, 0.8)


def test_candidate_expiry():
    mem = memory()
    mem.update([obs(0.0)])
    mem.update([], stamp_ns=round(1.5 * NS))
    assert len(mem.candidates) == 1  # exactly 1.5 s: kept
    up = mem.update([obs(1.6, cls="person", x=5.0)])
    assert up.expired == 1 and [c.class_id for c in mem.candidates] == ["person"]
    mem.update([obs(3.2)])  # the chair again: a fresh candidate
    (c,) = [c for c in mem.candidates if c.class_id == "chair"]
    assert c.hits == 1 and c.first_seen_ns == round(3.2 * NS)



def test_candidates_expire_exactly_when_unseen_past_their_expiry_stamps_out_of_order():
    """Expiry by a deadline queue (`ShortTermBuffer.expire` pops only what is due) drops, frame by frame,
    exactly the candidates unseen for longer than their expiry: 1.5 s, or revisit's keep_s with 5 hits."""
    mem = memory("semantic.revisit.enabled=true", "semantic.revisit.keep_s=4.0",
                 "semantic.promotion.min_hits=50")
    rng = np.random.default_rng(11)
    spots = rng.uniform(0.0, 40.0, (12, 2))
    dropped = 0
    for f in range(600):
        now = f / 15
        frame = [obs(max(0.0, now - rng.uniform(0.0, 0.3)), x=float(x), y=float(y))  # stamps out of order
                 for x, y in spots[rng.random(12) < 0.06]]
        before = {id(c): c for c in mem.candidates}
        up = mem.update(frame, stamp_ns=round(now * NS))
        newest = max([o.stamp_ns for o in frame], default=0)
        t = max(newest, round(now * NS))
        due = [c for c in before.values()
               if t - c.last_seen_ns > (4 * NS if c.hits >= 5 else round(1.5 * NS))]
        assert up.expired == len(due)
        assert not {id(c) for c in due} & {id(c) for c in mem.candidates}
        dropped += up.expired
    assert dropped > 20 and any(c.hits >= 5 for c in mem.candidates)


def test_ids_are_stable_across_promotions_and_removals():
    mem = memory()
    feed(mem, 10, 1.0, x=0.0)
    feed(mem, 10, 1.0, t0=2.0, x=5.0)
    assert [o.id for o in mem.objects()] == [1, 2]
    gone = mem.remove(1, "negative evidence")
    assert gone.id == 1 and mem.long_term.removed == {1: "negative evidence"}
    feed(mem, 10, 1.0, t0=4.0, x=10.0)
    assert [(o.id, o.x) for o in mem.objects()] == [(2, 5.0), (3, 10.0)]
    up = mem.update([obs(6.0, x=0.0)])  # where the removed object was: a new candidate, not id 1
    assert up.object_ids == (-1,)
    with pytest.raises(KeyError):
        mem.get(1)


def test_dynamic_classes_are_flagged():
    mem = memory()
    feed(mem, 10, 1.0, cls="person")
    assert mem.objects()[0].dynamic


def test_second_observation_in_the_promoting_frame_is_seen_again():
    mem = memory("semantic.merge_radius_m=0.05")
    feed(mem, 9, 0.8)
    up = mem.update([obs(0.9), obs(0.9, x=0.3)])
    assert up.promoted == (1,) and up.object_ids == (1, 1) and mem.get(1).hits == 11


def test_refine_positions_is_a_robust_running_mean():
    mem = memory("semantic.refine_positions=true")
    confirmed(mem)
    for i in range(200):
        mem.update([obs(1.0 + i / 15, x=0.3 + (0.45 if i % 10 == 0 else 0.0))])  # 10 % outliers 0.45 m off
    o = mem.get(7)
    assert o.x == pytest.approx(0.3, abs=0.05) and o.y == 0.0 and o.hits == 210
    mem.update([obs(20.0, x=o.x + 0.7)])  # the grid follows the moved object
    assert mem.get(7).hits == 211


def test_move_rebuckets_and_nearest_matches_brute_force():
    mem = memory()
    rng = np.random.default_rng(1)
    xy = rng.uniform(-20.0, 20.0, (2000, 2))
    cls = rng.integers(0, 3, 2000)
    for i, (p, c) in enumerate(zip(xy, cls)):
        confirmed(mem, f"c{c}", float(p[0]), float(p[1]), oid=i + 1)
    q = rng.uniform(-20.0, 20.0, (500, 2))
    qc = rng.integers(0, 3, 500)
    got = mem.long_term.nearest(np.array([mem.class_index(f"c{c}") for c in qc]), q[:, 0], q[:, 1])
    d = np.hypot(*(q[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))
    d[qc[:, None] != cls[None, :]] = np.inf
    want = np.where(d.min(axis=1) <= 0.8, d.argmin(axis=1), -1)  # slot == insertion order
    assert (got == want).all() and (want >= 0).sum() > 50
    mem.move(1, 100.0, 100.0)
    assert mem.update([obs(1.0, cls=f"c{cls[0]}", x=100.5, y=99.5)]).object_ids == (1,)
    assert mem.update([obs(1.0, cls=f"c{cls[0]}", x=float(xy[0, 0]), y=float(xy[0, 1]))]).object_ids != (1,)


def test_json_round_trip():
    mem = memory()
    feed(mem, 10, 1.0, cls="person", x=1.5, y=-2.0)
    feed(mem, 10, 1.0, t0=2.0, x=5.0)
    mem.set_anchor(2, Anchor(12, (0.5, -0.25, 1.0)))
    data = json.loads(json.dumps(objects_to_json(mem.objects(), 42)))
    assert data["frame_id"] == "map" and data["stamp_ns"] == 42
    assert set(data["objects"][0]) == {"id", "class", "x", "y", "yaw", "confidence", "hits", "first_seen_ns",
                                       "last_seen_ns", "confirmed_ns", "anchor", "footprint"}
    assert data["objects"][0]["footprint"] is None  # round objects have none
    assert data["objects"][0]["confirmed_ns"] == 1 * NS  # promoted at the 10th sighting
    assert data["objects"][0]["anchor"] is None
    assert data["objects"][1]["anchor"] == {"keyframe": 12, "relative": [0.5, -0.25, 1.0]}
    back = objects_from_json(data, dynamic_classes=["person"])
    assert back == [replace(o, seen_from=None, seen_range_m=None) for o in mem.objects()]  # not published
    restored = memory()
    for o in back:
        restored.insert(o)
    assert objects_to_json(restored.objects(), 42) == data
    data["objects"][1]["footprint"] = {"yaw": -0.5, "length": 1.5, "width": 0.85}  # kept as is when restored
    again = memory()
    for o in objects_from_json(data):
        again.insert(o)
    assert objects_to_json(again.objects(), 42) == data


def test_candidate_next_to_a_confirmed_object_is_merged_not_duplicated():
    mem = memory()
    confirmed(mem)
    for i in range(10):  # every sighting 0.81 m away, alternating +-20 deg: their mean is 0.76 m away
        a = np.deg2rad(20.0 if i % 2 else -20.0)
        up = mem.update([obs(i * 0.1, x=0.81 * np.cos(a), y=0.81 * np.sin(a))])
    assert up.object_ids == (7,) and up.promoted == ()
    assert [o.id for o in mem.objects()] == [7] and mem.get(7).hits == 20 and mem.candidates == []


@pytest.mark.parametrize("bad", ["semantic.candidate_expiry_s=0", "semantic.refine_positions=maybe",
                                 "semantic.dynamic_classes=person", "semantic.refine_huber_m=-1"])
def test_new_config_keys_are_validated(bad: str):
    from graphmap.errors import ConfigError

    with pytest.raises(ConfigError, match=bad.split("=")[0]):
        load_config(overrides=[bad])


def test_simulated_run_maps_the_objects_it_passes():
    """Projection -> cutoffs -> near-duplicates -> memory on 12 s of the simulator (true poses)."""
    from graphmap.semantic.filters import filter_by_confidence, suppress_near_duplicates
    from graphmap.semantic.projection import project_detections
    from graphmap.sim.simulate import Simulation
    from graphmap.sim.world import default_world

    cfg = load_config()
    world = default_world(0)
    sim = Simulation(world, cfg, 12.0, seed=0)
    mem = SemanticMemory(cfg.semantic)
    for i in range(len(sim.camera_stamps)):
        fr = sim.camera_frame(i)
        obs = project_detections(fr.detections, fr.depth, fr.info, sim.mounting.base_to_optical,
                                 sim.true_pose(fr.detections.stamp_ns), cfg.semantic.depth)
        obs = suppress_near_duplicates(filter_by_confidence(obs, cfg.semantic), cfg.semantic.merge_radius_m)
        mem.update(obs, fr.detections.stamp_ns)
    static = [o for o in mem.objects() if not o.dynamic]
    assert len(static) >= 2
    for o in static:  # a box centre sees the front surface: within the object's bounding radius + 0.3 m
        d = min(np.hypot(o.x - w.x, o.y - w.y) - w.radius
                for w in world.objects if w.class_id == o.class_id and w.static)
        assert d < 0.3, (o, d)


def test_promotion_records_the_sightings_drift_speed():
    """A person promoted from sightings that walk 0.9 m/s carries that speed (both read paths agree); one
    standing still carries ~0."""
    mem = memory()
    for i in range(10):
        mem.update([obs(i / 15, cls="person", x=0.9 * i / 15)], stamp_ns=round(i / 15 * 1e9))
        mem.update([obs(i / 15, cls="person", x=0.0, y=5.0)], stamp_ns=round(i / 15 * 1e9))
    objs = mem.objects()
    assert len(objs) == 2
    walker, stander = sorted(objs, key=lambda o: o.y)
    assert walker.speed_mps == pytest.approx(0.9, abs=1e-6) and stander.speed_mps == pytest.approx(0.0, abs=1e-9)
    assert [mem.get(o.id) for o in objs] == objs


def test_partial_views_add_hits_but_do_not_place_objects():
    """A partial view (weight < 1: an elongated object cut by the image border) counts as a sighting of a
    candidate or object seen in full, pulls its position with its weight only, and places nothing alone
    unless it sees the object's far end (`places_object`): its hits count once a full view joins them,
    before or after it."""
    mem = memory("semantic.mode=graphmap")
    alone = [mem.update([replace(obs(i / 15, "couch", x=1.0), weight=0.01, places_object=False)])
             for i in range(15)]
    assert all(u.object_ids == (-1,) for u in alone) and not mem.objects()
    (kept,) = mem.short_term.items
    assert kept.hits == 15 and not kept.placed
    up = mem.update([obs(15 / 15, "couch", x=1.3)])  # one full view: the window's 15 partial hits count
    (first,) = mem.objects()
    assert up.promoted == (first.id,) and first.hits == 16
    assert first.x == pytest.approx((0.01 * 15 * 1.0 + 1.3) / 1.15)  # the weighted mean
    mem = memory("semantic.mode=graphmap")
    ends_seen = memory("semantic.mode=graphmap")
    for i in range(10):
        up = ends_seen.update([replace(obs(i / 15, "couch", x=1.0 + 0.01 * i), weight=0.01)])
    (placed,) = ends_seen.objects()
    assert up.promoted == (placed.id,) and placed.x == pytest.approx(1.045)  # their (equally weighted) mean
    full = [obs(1.0 + i / 15, "couch") for i in range(5)]
    partial = [replace(obs(1.4 + i / 15, "couch", x=0.5), weight=0.01, places_object=False)
               for i in range(5)]
    for o in full + partial:
        up = mem.update([o])
    (obj,) = mem.objects()  # 5 full + 5 partial sightings: 10 hits in the window
    assert up.promoted == (obj.id,) and obj.hits == 10
    assert abs(obj.x - 0.5 * 0.05 / 5.05) < 1e-9  # the weighted mean: the full views' position
    mem.update([replace(obs(2.0, "couch", x=0.05), weight=0.01)])  # refinement: weighted too
    assert 0.0 < mem.objects()[0].x - obj.x < 0.001


def test_weighted_mean_and_weighted_gate():
    from graphmap.semantic.memory import weighted_mean
    assert weighted_mean([0.0, 1.0], [0.0, 2.0]) == (0.5, 1.0)
    assert weighted_mean([0.0, 1.0], [0.0, 2.0], [3.0, 1.0]) == (0.25, 0.5)
    xs = [0.0] * 9 + [0.9]
    # plain mean 0.09: the far sighting is 0.81 from it (outside 0.8); weighted towards it, all are within
    assert not promotion_gate(xs, [0.0] * 10, 8.0, 10, 0.5, 0.8)
    assert promotion_gate(xs, [0.0] * 10, 8.0, 10, 0.5, 0.8, [1.0] * 9 + [2.0])


@pytest.mark.parametrize(("cls", "mode", "merged"), [("bed", "graphmap", True), ("chair", "graphmap", False),
                                                     ("bed", "paper", False)])
def test_candidate_inside_a_confirmed_footprint_is_that_object(cls: str, mode: str, merged: bool):
    """graphmap: 10 sightings 1.1 m from a confirmed bed (beyond the 0.8 m reuse radius, within the bed
    prior's 1.5 m width) are that bed seen off along its length -- hits, no move, no second bed; a chair's
    prior is 0.5 m wide, so a chair 1.1 m away is another chair; paper mode keeps Table I."""
    mem = memory(f"semantic.mode={mode}")
    confirmed(mem, cls, 0.0, 0.0)
    feed(mem, 10, 1.0, cls=cls, x=1.1)
    objs = mem.objects()
    if merged:
        (obj,) = objs
        assert obj.hits == 20 and (obj.x, obj.y) == (0.0, 0.0)
    else:
        assert len(objs) == 2


def test_static_near_lists_confirmed_static_objects_within_the_radius():
    mem = memory()
    confirmed(mem, "chair", 1.0, 0.0, oid=1)
    confirmed(mem, "dining table", 0.0, 2.9, oid=2)
    confirmed(mem, "tv", 3.1, 0.0, oid=3)  # just outside
    confirmed(mem, "person", 0.5, 0.5, oid=4)  # dynamic: it moves, its place says nothing
    confirmed(mem, "potted plant", -1.0, 0.0, oid=5)
    mem.remove(5, "test")
    names, xy, rect = mem.static_near(0.0, 0.0, 3.0)
    assert sorted(zip(names, xy.tolist())) == [("chair", [1.0, 0.0]), ("dining table", [0.0, 2.9])]
    assert np.isnan(rect).all()  # confirmed without sightings: no agreed footprint
    names, xy, rect = mem.static_near(50.0, 0.0, 3.0)
    assert names == [] and xy.shape == (0, 2) and rect.shape == (0, 3)
    mem.insert(ConfirmedObject(id=9, class_id="bench", x=20.0, y=0.0, yaw=0.0, confidence=0.8, hits=10,
                               first_seen_ns=0, last_seen_ns=0, footprint=Footprint(0.3, 1.65, 0.45)))
    names, _, rect = mem.static_near(20.0, 0.0, 1.0)
    assert names == ["bench"] and rect.tolist() == [[0.3, 1.65, 0.45]]  # its agreed footprint: yaw, size


@pytest.mark.parametrize(("distinct", "apart", "objects"), [(True, 0.7, 2), (False, 0.7, 1), (True, 0.5, 1)])
def test_two_same_class_detections_of_one_frame_are_two_objects(distinct: bool, apart: float, objects: int):
    """A confirmed chair and, in each of 10 frames, it and another chair `apart` m away (inside the 0.8 m
    reuse radius). With distinct_in_frame the confirmed chair takes only the nearer detection; the other
    feeds a candidate, promoted as a second chair and not merged back into the first. Detections closer
    than the chair prior's length (0.55 m) may be one chair's two boxes: both stay sightings of it."""
    mem = memory(f"semantic.distinct_in_frame={str(distinct).lower()}")
    confirmed(mem)
    for i in range(10):
        mem.update([obs(i * 0.1, x=0.02), obs(i * 0.1, x=apart)])
    objs = sorted(mem.objects(), key=lambda o: o.x)
    assert len(objs) == objects
    if objects == 2:
        assert (objs[0].id, objs[0].hits) == (7, 20) and objs[1].hits == 10
        assert objs[1].x == pytest.approx(apart)
        up = mem.update([obs(1.5, x=apart + 0.05)])  # seen alone: the nearest object, the new chair
        assert up.object_ids == (objs[1].id,)
    else:
        assert objs[0].hits == 30 and mem.candidates == []


def test_a_candidate_seen_beside_an_object_keeps_its_lone_sightings():
    """Frames alternate between both chairs and the second chair alone: its lone detections (nearer the
    candidate seen beside the confirmed chair than the chair) go to the candidate, so it is promoted
    after 10 of its sightings within the window instead of feeding the confirmed chair."""
    mem = memory("semantic.distinct_in_frame=true")
    confirmed(mem)
    for i in range(10):
        t = i * 0.15
        mem.update([obs(t, x=0.0), obs(t, x=0.7)] if i % 2 == 0 else [obs(t, x=0.7)])
    objs = sorted(mem.objects(), key=lambda o: o.x)
    assert [o.hits for o in objs] == [15, 10] and objs[1].x == pytest.approx(0.7)


@pytest.mark.parametrize("distinct", [True, False])
def test_lone_sightings_beyond_an_objects_size_count_once_a_frame_shows_both(distinct: bool):
    """A confirmed chair; 10 frames of a lone chair 0.7 m away (inside the 0.8 m reuse radius, beyond the
    chair prior's 0.55 m length): hits on the confirmed chair, and, with distinct_in_frame, sightings of a
    candidate kept aside, never promoted alone. The frame that shows both promotes it at once: its earlier
    sightings count (without them it would need 10 more frames)."""
    mem = memory(f"semantic.distinct_in_frame={str(distinct).lower()}")
    confirmed(mem)
    ups = feed(mem, 10, 1.0, x=0.7)
    assert all(u.promoted == () for u in ups) and mem.get(7).hits == 20
    up = mem.update([obs(1.1, x=0.0), obs(1.1, x=0.7)])
    objs = sorted(mem.objects(), key=lambda o: o.x)
    if distinct:
        assert len(objs) == 2 and up.promoted == (objs[1].id,) and objs[1].hits == 11
        assert objs[1].x == pytest.approx(0.7)
    else:
        assert len(objs) == 1 and objs[0].hits == 22


def test_a_candidates_footprint_is_where_its_placements_agree_in_any_mode():
    """Paper mode does not refine (no joint footprint on confirmed objects), but an elongated candidate's
    placements still say where it stands, for the neighbour filter; a candidate without placements: None."""
    from graphmap.semantic.centre import DIRECTIONS
    from graphmap.semantic.footprint import FootprintHypotheses

    mem = memory()
    theta = np.pi * np.arange(DIRECTIONS) / DIRECTIONS
    cost = np.abs(np.sin(theta - np.pi / 4))  # the length axis at 45 deg fits best
    centre = np.tile([2.0, 3.0], (DIRECTIONS, 1))
    for i in range(3):
        sighting = obs(i * 0.1, "dining table", 2.0, 3.0)
        mem.update([replace(sighting, hypotheses=FootprintHypotheses(cost, centre))])
    mem.update([obs(0.3, "chair", 6.0, 0.0)])
    by_class = {c.class_id: c for c in mem.candidates}
    x, y, fp = mem.candidate_footprint(by_class["dining table"])
    assert (x, y) == (2.0, 3.0) and fp.yaw == pytest.approx(np.pi / 4)
    assert (fp.length, fp.width) == (1.5, 0.85)
    assert mem.candidate_footprint(by_class["chair"]) is None


def test_refining_a_frame_of_objects_at_once_is_each_objects_running_mean():
    """Graphmap mode refines the distinct objects of a frame in one vectorised pass: per object the Huber
    running mean of its sightings (far ones weighted huber / r), re-bucketed when it crosses a cell."""
    mem = memory("semantic.mode=graphmap", "semantic.distinct_in_frame=false")
    huber = mem.cfg.refine_huber_m
    rng = np.random.default_rng(5)
    xy = np.column_stack([np.arange(20) * 3.2 + 1.55, np.full(20, 0.05)])  # 5 cm below cell borders (1.6 m)
    for i, (x, y) in enumerate(xy):
        confirmed(mem, "chair", float(x), float(y), oid=i + 1)
    confirmed(mem, "person", 0.0, 5.0, oid=21)  # dynamic, in the same frames: follows its latest sighting
    want, weight = xy.copy(), np.full(20, 10.0)  # an inserted object weighs its hits
    for k in range(30):
        sight = xy + rng.normal(0.0, 0.1, xy.shape)
        sight[:, 0] += 0.1 + 0.005 * k  # off and drifting: across cells
        sight[:, 1] += 0.3 if k % 5 == 0 else 0.0  # and outliers
        frame = [obs(1.0 + k / 15, x=float(p[0]), y=float(p[1])) for p in sight]
        frame.insert(3, obs(1.0 + k / 15, "person", x=0.03 * k, y=5.0))
        assert mem.update(frame).object_ids == (1, 2, 3, 21, *range(4, 21))
        for i, (x, y) in enumerate(sight):  # the running mean, object by object
            d = np.array([x, y]) - want[i]
            w = 1.0 if np.hypot(*d) <= huber else huber / np.hypot(*d)
            weight[i] += w
            want[i] += w / weight[i] * d
    *chairs, person = mem.objects()
    got = np.array([(o.x, o.y) for o in chairs])
    assert np.allclose(got, want, rtol=0, atol=1e-12) and [o.hits for o in chairs] == [40] * 20
    assert (person.x, person.y, person.hits) == (0.03 * 29, 5.0, 40)
    cell = mem.long_term.grid.cell_m
    crossed = np.floor(xy[:, 0] / cell) != np.floor(got[:, 0] / cell)
    assert crossed.sum() >= 5  # several objects changed cell
    # the grid followed them: a sighting at each object's refined place finds it
    last = [obs(9.0, x=float(x) + 0.75, y=float(y)) for x, y in got]
    assert mem.update(last).object_ids == tuple(range(1, 21))


def test_a_person_follows_its_full_sightings_not_a_view_cut_by_the_border():
    """A dynamic-class object follows its latest sighting (it may walk), but not a partial view (an elongated
    prior's box cut by the image border, weight below 1): a standing person seen last at the border's edge,
    0.66 m off (default world seed 6, camera turned down 20 deg), stays where its full views put it."""
    mem = memory("semantic.mode=graphmap")
    confirmed(mem, "person", 2.0, 1.0, oid=3)
    mem.update([obs(5.0, "person", x=2.1, y=1.0)])
    partial = replace(obs(5.1, "person", x=2.2, y=0.4), weight=mem.cfg.centre.partial_weight)
    mem.update([partial])
    (person,) = mem.objects()
    assert (person.x, person.y) == (2.1, 1.0) and person.hits >= 2
    mem.update([obs(5.2, "person", x=2.3, y=1.1)])
    assert (mem.objects()[0].x, mem.objects()[0].y) == (2.3, 1.1)


@pytest.mark.parametrize("refine", [True, False])
def test_an_object_promoted_from_a_wrong_cluster_moves_to_where_most_sightings_agree(refine: bool):
    """Seven sightings on a first pass (under the 10-hit gate, kept: `revisit`), then three 0.45 m off on
    a second (office seed 6's chair: views of the neighbouring table's corner, within the reuse radius):
    the gate counts all ten hits and the object is promoted at this window's mean. Six more sightings on
    the first spot: refined, the refit over all its sightings (every `REFIT_EVERY`) puts it there, where
    the running mean alone would still lag; the paper's frozen objects stay."""
    mem = memory("semantic.mode=graphmap", f"semantic.refine_positions={str(refine).lower()}")
    assert not any(u.promoted for u in feed(mem, 7, 0.5, x=0.0))
    updates = feed(mem, 3, 0.2, t0=5.0, x=0.45)
    assert [len(u.promoted) for u in updates] == [0, 0, 1]
    (o,) = mem.objects()
    assert o.hits == 10 and (o.x, o.y) == pytest.approx((0.45, 0.0), abs=1e-9)
    feed(mem, 5, 0.3, t0=5.5, x=0.0)
    (o,) = mem.objects()
    assert o.x > 0.1 if refine else o.x == pytest.approx(0.45)  # the running mean lags
    feed(mem, 1, 0.0, t0=6.0, x=0.0)  # the 16th sighting: refitted
    (o,) = mem.objects()
    assert o.hits == 16 and (o.x, o.y) == pytest.approx((0.0 if refine else 0.45, 0.0), abs=1e-9)
    if refine:  # re-anchored 1 m along x: its kept sightings move with it, the next refit keeps it there
        mem.move(o.id, 1.0, 0.0)
        feed(mem, 8, 0.5, t0=7.0, x=1.0)
        (o,) = mem.objects()
        assert (o.x, o.y) == pytest.approx((1.0, 0.0), abs=1e-9)


def test_robust_location_ignores_a_minority_cluster_and_keeps_weights():
    xs = np.r_[np.full(6, 1.0), np.full(4, 1.45)]
    assert robust_location(xs, np.zeros(10), np.ones(10), 0.35) == pytest.approx((1.0, 0.0))
    # weighted: the four count more than the six
    w = np.r_[np.full(6, 0.1), np.ones(4)]
    assert robust_location(xs, np.zeros(10), w, 0.35) == pytest.approx((1.45, 0.0))
    # one cluster: its weighted mean
    assert robust_location(np.array([0.0, 0.1]), np.array([0.0, 0.0]), np.array([1.0, 3.0]), 1.0) == \
        pytest.approx((0.075, 0.0), abs=0.01)


def test_refits_come_every_eight_hits_then_twice_per_doubling():
    due = [h for h in range(1, 2048) if refit_due(h)]
    assert [h for h in due if h <= 32] == [8, 16, 24, 32]
    for k in range(5, 11):  # [32, 64), ..., [1024, 2048)
        assert len([h for h in due if 2 ** k <= h < 2 ** (k + 1)]) == 2
    assert all(next_refit(h) == next(d for d in due if d > h) for h in range(1, 1024))
    history, added = SightingHistory([(0.0, 0.0, 1.0)] * 5), []
    for n in range(6, 200):
        if history.add(0.0, 0.0, 1.0):
            added.append(n)
    assert added == [d for d in due if d < 200]


def test_a_sighting_history_keeps_the_latest_and_moves_with_its_object():
    h = SightingHistory([(5.0, 0.0, 1.0)] * 3)
    for _ in range(97):
        h.add(5.0, 0.0, 1.0)
    assert len(h) == 100 and h.location(0.35) == pytest.approx((5.0, 0.0))
    for i in range(200):  # the ring keeps the latest 256: 56 at x = 5, 200 at x = 0
        h.add(0.0, 0.01 * (i % 3 - 1), 1.0)
    assert len(h) == 256 and h.location(0.35) == pytest.approx((0.0, 0.0), abs=2e-3)
    h.shift(1.0, -0.5)  # the object was moved (re-anchored): its sightings with it
    h.add(1.0, -0.5, 1.0)
    assert h.location(0.35) == pytest.approx((1.0, -0.5), abs=2e-3)
