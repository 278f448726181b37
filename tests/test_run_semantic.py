"""The semantic layer inside `graphmap run`: detections from the topic or from a detector, objects.json."""

import json
from pathlib import Path

from graphmap.cli import main
from graphmap.semantic.objects import objects_from_json

from conftest import SHARED


def test_run_confirms_objects_from_the_detections_topic(sim_run: Path):
    run = sim_run
    data = json.loads((run / "objects.json").read_text())
    assert data["frame_id"] == "map" and data["objects"]
    objects = objects_from_json(data)
    assert all(o.hits >= 10 and o.anchor is not None for o in objects)  # the promotion gate, anchored mode
    report = json.loads((run / "report.json").read_text())
    assert report["semantic"]["detections_from"] == "/detections"
    assert report["semantic"]["objects"] == len(objects)
    assert "objects.json" in report["outputs"]


def test_run_with_a_detector_model(sim_dir: Path, tmp_path: Path):
    """The tiny YOLOv8-layout model replaces the topic: it sees a 'person' in every bright frame."""
    run = tmp_path / "run"
    model = SHARED / "data" / "detector" / "tiny_yolo.onnx"
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run), "--no-progress",
                 "--set", f"detector.model={model}"]) == 0
    report = json.loads((run / "report.json").read_text())
    assert report["semantic"]["detections_from"] == "detector"
    assert report["semantic"]["frames"] > 200 and report["semantic"]["detections"] > 0
    assert report["timings_s"]["detector"] > 0


def test_bad_model_is_a_one_line_error(sim_dir: Path, tmp_path: Path, capsys):
    junk = tmp_path / "junk.onnx"
    junk.write_bytes(b"not a model")
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(tmp_path / "r"), "--set",
                 f"detector.model={junk}"]) == 2
    err = capsys.readouterr().err
    assert "junk.onnx" in err and len(err.strip().splitlines()) == 1


def test_end_to_end_objects_against_ground_truth(sim_dir: Path, sim_run: Path, tmp_path: Path):
    """Graphmap mode places the objects it confirms on their true footprint centres; paper mode does not."""
    from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth

    paper = tmp_path / "paper"  # graphmap mode is the default: sim_run
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(paper), "--no-progress",
                 "--set", "semantic.mode=paper"]) == 0
    scores = {mode: evaluate_objects(load_estimates(run), load_ground_truth(sim_dir))["static"]["overall"]
              for mode, run in (("graphmap", sim_run), ("paper", paper))}
    ours, paper = scores["graphmap"], scores["paper"]
    assert ours["tp"] >= 3 and ours["precision"] >= 0.9 and ours["duplicates"] == 0
    assert ours["rmse_m"] <= 0.12
    assert paper["rmse_m"] > ours["rmse_m"]


def test_optimize_run_dir_re_expresses_objects_from_their_anchors(sim_dir: Path, tmp_path: Path, capsys):
    """`graphmap optimize RUN_DIR` rewrites objects.json: anchored objects from their keyframe's new pose
    (the stored x, y are overwritten here first, so stale ones would show), frozen ones and the removed
    list as they were; a broken objects.json is a one-line error naming it."""
    from graphmap.geometry import se2_compose
    from graphmap.io.tum import read_tum

    run, out = tmp_path / "run", tmp_path / "opt"
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run), "--no-progress"]) == 0
    doc = json.loads((run / "objects.json").read_text())
    assert doc["objects"] and all(o["anchor"] is not None for o in doc["objects"])
    frozen = {**doc["objects"][0], "id": 999, "anchor": None, "x": 1.25, "y": -2.5}
    doc["removed"] = [{**doc["objects"][0], "id": 998, "removed_ns": doc["stamp_ns"], "reason": "test"}]
    for o in doc["objects"]:
        o["x"], o["y"] = o["x"] + 5.0, o["y"] - 5.0  # stale: must not survive
    doc["objects"].append(frozen)
    (run / "objects.json").write_text(json.dumps(doc))
    assert main(["optimize", str(run), "--out", str(out)]) == 0
    new = json.loads((out / "objects.json").read_text())
    _, kf = read_tum(out / "keyframes.tum")
    by_id = {o["id"]: o for o in new["objects"]}
    assert set(by_id) == {o["id"] for o in doc["objects"]}
    for o in doc["objects"][:-1]:
        expect = se2_compose(kf[o["anchor"]["keyframe"]], o["anchor"]["relative"])
        got = by_id[o["id"]]
        assert abs(got["x"] - expect[0]) < 1e-5 and abs(got["y"] - expect[1]) < 1e-5  # keyframes.tum rounding
    assert (by_id[999]["x"], by_id[999]["y"]) == (1.25, -2.5)
    assert [r["id"] for r in new["removed"]] == [998] and new["removed"][0]["reason"] == "test"
    (run / "objects.json").write_text("{broken")
    capsys.readouterr()
    assert main(["optimize", str(run), "--out", str(tmp_path / "opt2")]) == 2
    err = capsys.readouterr().err
    assert "objects.json" in err and "Traceback" not in err
