"""Object-map evaluation: matching, duplicates, dynamic linger, loaders' errors, sim schema."""

import json
import math

import numpy as np
import pytest

from graphmap.errors import InputError
from graphmap.evaluation.objects import (
    EstimatedObject, TrueObject, evaluate_objects, format_eval, load_estimates, load_ground_truth,
    match_within, pool_static,
)

T0 = 1_700_000_000 * 10**9
S = 10**9


def write(path, doc):
    path.write_text(json.dumps(doc))
    return path


def gt_doc(objects, **top):
    return {"format": "graphmap-sim-ground-truth/1", "t0_ns": T0, "objects": objects, **top}


def gt_obj(i, cls, x, y, **kw):
    return {"id": i, "class": cls, "x": x, "y": y, "yaw": 0.0, "static": True, **kw}


def est_obj(i, cls, x, y, **kw):
    return {"id": i, "class": cls, "x": x, "y": y, "yaw": 0.0, "confidence": 0.9, "hits": 5,
            "first_seen_ns": T0 + S, "last_seen_ns": T0 + 5 * S, "anchor": 0, **kw}


def est_doc(objects, **top):
    return {"frame_id": "map", "stamp_ns": T0 + 20 * S, "objects": objects, **top}


def truth(i, cls, x, y):
    return TrueObject(i, cls, x, y)


def est(i, cls, x, y, **kw):
    return EstimatedObject(i, cls, x, y, **kw)


TRUTHS = [truth(0, "chair", 0.0, 0.0), truth(1, "chair", 3.0, 0.0), truth(2, "tv", 0.0, 3.0),
          truth(3, "dining table", 5.0, 5.0)]


def test_perfect_estimates_from_files(tmp_path):
    gt = write(tmp_path / "ground_truth.json", gt_doc([gt_obj(t.id, t.cls, t.x, t.y) for t in TRUTHS]))
    run = tmp_path / "run"
    run.mkdir()
    write(run / "objects.json", est_doc([est_obj(10 + t.id, t.cls, t.x, t.y) for t in TRUTHS]))
    r = evaluate_objects(load_estimates(run), load_ground_truth(gt))
    o = r["static"]["overall"]
    assert (o["tp"], o["fp"], o["fn"], o["f1"], o["rmse_m"], o["duplicates"]) == (4, 0, 0, 1.0, 0.0, 0)
    assert r["bar"]["pass"]
    assert o["confirm_latency_mean_s"] is None and any("confirmed_ns" in n for n in r["notes"])
    json.dumps(r, allow_nan=False)  # report.json-ready
    assert "overall" in format_eval(r) and "PASS" in format_eval(r)


@pytest.mark.parametrize("offset, matched", [(0.49, True), (0.5, True), (0.51, False)])
def test_match_radius_is_inclusive_and_strict(offset, matched):
    r = evaluate_objects([est(0, "chair", offset, 0.0)], [truth(0, "chair", 0.0, 0.0)])
    o = r["static"]["overall"]
    assert o["tp"] == int(matched) and o["fp"] == o["fn"] == int(not matched)
    if matched:
        assert o["mean_error_m"] == pytest.approx(offset)


def test_wrong_class_is_false_positive_and_false_negative():
    r = evaluate_objects([est(0, "potted plant", 0.1, 0.0)], [truth(0, "chair", 0.0, 0.0)])
    pc = r["static"]["per_class"]
    assert (pc["chair"]["tp"], pc["chair"]["fn"], pc["potted plant"]["fp"]) == (0, 1, 1)
    assert r["static"]["overall"]["f1"] == 0.0 and not r["bar"]["pass"]


def greedy_matches(est_xy, true_xy, radius):
    d = np.linalg.norm(est_xy[:, None] - true_xy[None], axis=2)
    used_e, used_t, n = set(), set(), 0
    for flat in np.argsort(d, axis=None):
        i, j = np.unravel_index(flat, d.shape)
        if d[i, j] <= radius and i not in used_e and j not in used_t:
            used_e.add(i), used_t.add(j)
            n += 1
    return n


def test_hungarian_beats_greedy():
    # E0 is nearest T0 (0.1 m) but also within reach of T1 (0.45 m); E1 only reaches T0 (0.4 m).
    true_xy = np.array([[0.0, 0.0], [0.55, 0.0]])
    est_xy = np.array([[0.1, 0.0], [-0.4, 0.0]])
    assert greedy_matches(est_xy, true_xy, 0.5) == 1
    assert sorted((e, t) for e, t, _ in match_within(est_xy, true_xy, 0.5)) == [(0, 1), (1, 0)]
    r = evaluate_objects([est(i, "chair", *p) for i, p in enumerate(est_xy)],
                         [truth(i, "chair", *p) for i, p in enumerate(true_xy)])
    assert r["static"]["overall"]["tp"] == 2


def test_no_bogus_match_beyond_radius():
    # one feasible pair; the far estimate must stay unmatched even though the assignment pairs it
    pairs = match_within(np.array([[0.0, 0.0], [5.0, 0.0]]), np.array([[0.2, 0.0], [9.0, 9.0]]), 0.5)
    assert pairs == [(0, 0, pytest.approx(0.2))]


def test_duplicates_counted():
    truths = [truth(0, "chair", 0.0, 0.0), truth(1, "chair", 4.0, 0.0)]
    ests = [est(0, "chair", 0.05, 0.0), est(1, "chair", 0.7, 0.0),  # duplicate of the matched chair 0
            est(2, "chair", 4.0, 0.0), est(3, "chair", 8.0, 0.0)]   # a plain false positive
    r = evaluate_objects(ests, truths)
    o = r["static"]["overall"]
    assert (o["tp"], o["fp"], o["fn"], o["duplicates"]) == (2, 2, 0, 1)
    assert "static duplicates 1 > 0" in r["bar"]["failures"]


def test_per_class_breakdown_and_class_filter():
    ests = [est(0, "chair", 0.0, 0.0), est(1, "chair", 3.05, 0.0), est(2, "tv", 0.0, 3.2),
            est(3, "Dining_Table", 9.0, 9.0)]
    r = evaluate_objects(ests, TRUTHS)
    pc = r["static"]["per_class"]
    assert pc["chair"]["f1"] == 1.0 and pc["chair"]["rmse_m"] == pytest.approx(math.sqrt(0.05**2 / 2))
    assert pc["tv"]["mean_error_m"] == pytest.approx(0.2)
    assert (pc["dining table"]["fp"], pc["dining table"]["fn"]) == (1, 1)
    assert r["static"]["overall"]["precision"] == pytest.approx(0.75)
    only = evaluate_objects(ests, TRUTHS, classes=["chair", "tv"])
    assert set(only["static"]["per_class"]) == {"chair", "tv"} and only["static"]["overall"]["f1"] == 1.0
    text = format_eval(r)
    assert all(c in text for c in ("chair", "tv", "dining table", "overall"))


def test_confirmation_latency(tmp_path):
    p = write(tmp_path / "objects.json", est_doc([
        est_obj(0, "chair", 0.0, 0.0, confirmed_ns=T0 + 2 * S),      # latency 1 s
        est_obj(1, "chair", 3.0, 0.0, confirmed_ns=T0 + 4 * S),      # 3 s
        est_obj(2, "tv", 0.0, 3.0)]))                                # no confirmed_ns
    o = evaluate_objects(load_estimates(p), TRUTHS)["static"]["overall"]
    assert o["confirm_latency_mean_s"] == o["confirm_latency_median_s"] == 2.0
    assert o["n_confirm_latency"] == 2


def walker(**kw):
    # walks (0,0) -> (4,0) at 1 m/s ping-pong from T0, exists 0-20 s
    return gt_obj(9, "person", 0.0, 0.0, static=False, path=[[0.0, 0.0], [4.0, 0.0]], speed_mps=1.0,
                  motion="ping-pong", t_start_ns=T0, t_end_ns=T0 + 20 * S, **kw)


def test_dynamic_linger_and_static_separation(tmp_path):
    gt = load_ground_truth(write(tmp_path / "gt.json", gt_doc([gt_obj(0, "chair", 10.0, 10.0), walker()])))
    # person seen around x=1 during 0.5-1.2 s; the walker is > 0.5 m from x=1 from t=1.5 s on
    doc = est_doc([est_obj(0, "chair", 10.0, 10.0),
                   est_obj(1, "person", 1.0, 0.0, first_seen_ns=T0 + S // 2, last_seen_ns=T0 + 12 * S // 10)],
                  stamp_ns=T0 + 10 * S)
    doc["removed"] = [est_obj(2, "person", 3.0, 0.0, first_seen_ns=T0 + 2 * S, last_seen_ns=T0 + 3 * S,
                              removed_ns=T0 + 6 * S)]  # walker leaves x=3 at 3.5 s -> linger 2.5 s
    r = evaluate_objects(load_estimates(write(tmp_path / "objects.json", doc)), gt)
    assert r["static"]["overall"]["fp"] == 0 and r["bar"]["pass"]  # the person is not a static FP
    d = r["dynamic"]
    assert (d["n_true"], d["n_detected"], d["n_estimates"], d["n_in_final_map"]) == (1, 1, 2, 1)
    rows = {row["est_id"]: row for row in d["objects"][0]["estimates"]}
    assert rows[1]["left_ns"] == T0 + 3 * S // 2 + 20_000_000  # first 20 ms sample beyond 0.5 m
    assert rows[1]["linger_s"] == pytest.approx(8.48) and rows[1]["censored"]
    assert rows[2]["left_ns"] == pytest.approx(T0 + 3.5 * S, abs=0.03 * S)
    assert rows[2]["linger_s"] == pytest.approx(2.5, abs=0.03) and not rows[2]["censored"]
    assert d["n_censored"] == 1
    comb = evaluate_objects(load_estimates(tmp_path / "objects.json"), gt, static_only=False)["combined"]
    assert comb["per_class"]["person"]["tp"] == 1 and comb["overall"]["n_true"] == 2
    assert "Dynamic objects" in format_eval(r)


def test_person_off_the_walker_path_is_a_false_positive(tmp_path):
    gt = load_ground_truth(write(tmp_path / "gt.json", gt_doc([walker()])))
    r = evaluate_objects([est(0, "person", 2.0, 1.0, first_seen_ns=T0, last_seen_ns=T0 + S)], gt)
    assert r["static"]["overall"]["fp"] == 1 and r["dynamic"]["n_estimates"] == 0


def test_linger_unknown_when_walker_is_still_there():
    # a person standing still for 30 s
    gt = [TrueObject(9, "person", 0.0, 0.0, static=False, t_start_ns=T0, t_end_ns=T0 + 30 * S)]
    e = est(0, "person", 0.1, 0.0, first_seen_ns=T0, last_seen_ns=T0 + S, map_stamp_ns=T0 + 10 * S)
    row = evaluate_objects([e], gt)["dynamic"]["objects"][0]["estimates"][0]
    assert row["linger_s"] is None and "still" in row["note"]
    # ... but when it leaves the scene at 5 s the estimate kept to 10 s lingers >= 5 s
    gone = [TrueObject(9, "person", 0.0, 0.0, static=False, t_start_ns=T0, t_end_ns=T0 + 5 * S)]
    assert evaluate_objects([e], gone)["dynamic"]["linger_max_s"] == pytest.approx(5.0)


@pytest.mark.parametrize("doc, field", [
    ({"objects": [{"id": 1, "class": "chair", "x": "a", "y": 0}]}, "objects[0].x"),
    ({"objects": [{"id": 1, "class": "chair", "y": 0}]}, "'x'"),
    ({"objects": [{"id": 1, "x": 0, "y": 0}]}, "'class'"),
    ({"objects": [{"id": 1, "class": "chair", "x": 0, "y": 0, "static": "no"}]}, "objects[0].static"),
    ({"objects": [{"id": 1, "class": "person", "x": 0, "y": 0, "static": False, "path": [[0, 0], [1]],
                   "speed_mps": 1}]}, "objects[0].path"),
    ({"objects": {"id": 1}}, "objects"),
    ([], "top level"),
    ({"objects": [{"id": 1, "class": "tv", "x": 0, "y": 0, "shape": "box", "size": [1.2]}]},
     "objects[0].size"),
])
def test_malformed_ground_truth_names_file_and_field(tmp_path, doc, field):
    p = write(tmp_path / "bad_gt.json", doc)
    with pytest.raises(InputError, match="bad_gt.json") as exc:
        load_ground_truth(p)
    assert field in str(exc.value)


@pytest.mark.parametrize("doc, field", [
    (est_doc([est_obj(0, "chair", 0, 0, first_seen_ns=1.5)]), "objects[0].first_seen_ns"),
    (est_doc([est_obj(0, "chair", float("nan"), 0)]), "objects[0].x"),
    (est_doc([{"class": "chair", "x": 0, "y": 0}]), "'id'"),
    (est_doc([], removed=[est_obj(0, "person", 0, 0)]), "removed_ns"),
    (est_doc([], frame_id="odom"), "frame_id"),
    (est_doc([est_obj(0, "tv", 0, 0, footprint={"yaw": 0.1, "length": 1.0})]),
     "objects[0].footprint: missing field 'width'"),
    (est_doc([est_obj(0, "tv", 0, 0, footprint=[0.1, 1.0, 0.2])]), "objects[0].footprint"),
])
def test_malformed_estimates_name_file_and_field(tmp_path, doc, field):
    p = tmp_path / "objects.json"
    p.write_text(json.dumps(doc))  # NaN written as the JSON token NaN
    with pytest.raises(InputError, match="objects.json") as exc:
        load_estimates(p)
    assert field in str(exc.value)


def test_unreadable_inputs(tmp_path):
    with pytest.raises(InputError, match="no objects.json"):
        load_estimates(tmp_path)
    (tmp_path / "objects.json").write_text("{not json")
    with pytest.raises(InputError, match=r"objects.json:1: invalid JSON"):
        load_estimates(tmp_path)
    with pytest.raises(InputError, match="missing.json"):
        load_ground_truth(tmp_path / "missing.json")


def test_simulator_ground_truth_schema(tmp_path, config):
    from graphmap.sim.simulate import simulate
    from graphmap.sim.world import default_world

    res = simulate(tmp_path / "sim", seed=1, duration_s=3.0, config=config)
    truths = load_ground_truth(res.ground_truth_json)
    world = default_world(1)
    assert [t.id for t in truths] == [o.id for o in world.objects]
    assert {t.cls for t in truths} == {"chair", "dining table", "potted plant", "tv", "person"}
    (walk,) = [t for t in truths if not t.static]
    w_obj = world.objects[walk.id]
    stamps = T0 + np.array([0, 1, 4, 7, 11]) * S // 2
    expected = np.array([w_obj.position((s - T0) / S) for s in stamps])
    assert np.allclose(walk.positions(stamps), expected)
    assert walk.t_start_ns == T0 and walk.t_end_ns == T0 + 3 * S
    # perfect map of the static objects from the sim's truth passes the bar
    ests = [est(t.id, t.cls, t.x, t.y) for t in truths if t.static]
    assert evaluate_objects(ests, truths)["bar"]["pass"]


def test_unobservable_truths_count_neither_way(tmp_path):
    """`observable: false` truths: missing them is no FN, an estimate on one is no FP (but a wrong-class or
    far estimate near one still is); absent key = observable; a non-bool is an error naming the field."""
    objs = [gt_obj(0, "chair", 0.0, 0.0), gt_obj(1, "chair", 3.0, 0.0, observable=False),
            gt_obj(2, "tv", 0.0, 3.0, observable=False), gt_obj(3, "tv", 6.0, 3.0, observable=True)]
    gt = load_ground_truth(write(tmp_path / "ground_truth.json", gt_doc(objs)))
    assert [t.observable for t in gt] == [True, False, False, True]
    ests = [est(10, "chair", 0.1, 0.0), est(11, "chair", 3.1, 0.0), est(12, "chair", 0.0, 3.0)]
    r = evaluate_objects(ests, gt)
    o = r["static"]["overall"]
    # chair 0 TP; chair 11 sits on the unobservable chair: ignored; tv 2 missed but unobservable: no FN;
    # tv 3 missed: FN; chair 12 near the unobservable tv is a chair: FP
    assert (o["tp"], o["fp"], o["fn"], o["n_true"]) == (1, 1, 1, 2)
    assert r["static"]["unobservable_true"] == 2 and r["static"]["ignored_estimates"] == 1
    assert "never in view" in format_eval(r)
    everything = evaluate_objects(ests, [TrueObject(t.id, t.cls, t.x, t.y) for t in gt])
    assert everything["static"]["overall"]["fn"] == 2 and everything["static"]["overall"]["tp"] == 2
    with pytest.raises(InputError, match=r"objects\[0\].*observable"):
        load_ground_truth(write(tmp_path / "bad.json", gt_doc([gt_obj(0, "chair", 0, 0, observable="no")])))


def test_footprints_of_elongated_objects_are_scored(tmp_path):
    """Direction of the length axis modulo 180 deg (a TV's axis at -89 deg is 1 deg off one at 90 deg) and
    the length; round truths (chairs) and estimates without a footprint are not scored."""
    gt = write(tmp_path / "gt.json", gt_doc([
        gt_obj(0, "dining table", 0.0, 0.0, yaw=np.radians(3.0), shape="box", size=[1.6, 0.9, 0.75]),
        gt_obj(1, "tv", 4.0, 0.0, yaw=np.radians(90.0), shape="box", size=[1.2, 0.2, 1.1]),
        gt_obj(2, "chair", 0.0, 4.0, shape="circle", size=[0.5, 0.5, 0.9]),
        gt_obj(3, "couch", 4.0, 4.0, shape="box", size=[2.0, 0.9, 0.8])]))
    est = write(tmp_path / "objects.json", est_doc([
        est_obj(0, "dining table", 0.05, 0.0,
                footprint={"yaw": np.radians(-2.0), "length": 1.5, "width": 0.85}),
        est_obj(1, "tv", 4.0, 0.05, footprint={"yaw": np.radians(-89.0), "length": 1.4, "width": 0.2}),
        est_obj(2, "chair", 0.0, 4.0),
        est_obj(3, "couch", 4.0, 4.0)]))
    fp = evaluate_objects(load_estimates(est), load_ground_truth(gt))["static"]["footprints"]
    assert fp["n"] == 2
    assert fp["orientation_median_deg"] == pytest.approx(3.0)  # 5 and 1 deg
    assert fp["orientation_max_deg"] == pytest.approx(5.0)
    assert fp["length_error_median_m"] == pytest.approx(0.05)  # -0.1 and +0.2
    assert fp["length_abs_error_max_m"] == pytest.approx(0.2)
    report = format_eval(evaluate_objects(load_estimates(est), load_ground_truth(gt)))
    assert "direction off by 3.0 deg" in report


def test_runs_pool_their_counts_and_matches():
    """A perfect run and one with a miss and an estimate 0.3 m off (F1 0.67, failing the bar). Pooled, F1
    comes from the summed counts (not the mean of the runs' F1) and the RMSE from every match: with one
    perfect run 0.857, with four 0.947 (still failing), with five 0.957 (passing)."""
    truths = [truth(0, "chair", 0.0, 0.0), truth(1, "chair", 4.0, 0.0)]
    perfect = evaluate_objects([est(0, "chair", 0.0, 0.0), est(1, "chair", 4.0, 0.0)], truths)
    off = evaluate_objects([est(0, "chair", 0.3, 0.0)], truths)
    assert not off["bar"]["pass"] and off["static"]["overall"]["f1"] == pytest.approx(2 / 3)
    two = pool_static([perfect, off])
    assert (two["tp"], two["fp"], two["fn"], two["duplicates"], two["matches"]) == (3, 0, 1, 0, 3)
    assert two["f1"] == pytest.approx(6 / 7) and two["rmse_m"] == pytest.approx(math.sqrt(0.09 / 3))
    assert not two["pass"]
    five = pool_static([perfect] * 4 + [off])
    assert five["f1"] == pytest.approx(18 / 19) and not five["pass"]  # 0.947 < 0.95
    six = pool_static([perfect] * 5 + [off])
    assert six["f1"] == pytest.approx(22 / 23) and six["pass"] and six["runs"] == 6
    assert pool_static([])["f1"] is None and not pool_static([])["pass"]
