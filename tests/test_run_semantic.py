"""The semantic layer inside `graphmap run`: detections from the topic or from a detector, objects.json."""

import json
from pathlib import Path

import pytest

from graphmap.cli import main
from graphmap.semantic.objects import objects_from_json

from conftest import SHARED


@pytest.fixture(scope="module")
def sim_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("sim") / "sim"
    assert main(["sim", "--out", str(out), "--duration", "20", "--seed", "6"]) == 0
    return out


def test_run_confirms_objects_from_the_detections_topic(sim_dir: Path, tmp_path: Path):
    run = tmp_path / "run"
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run), "--no-progress"]) == 0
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


def test_end_to_end_objects_against_ground_truth(sim_dir: Path, tmp_path: Path):
    """Graphmap mode places the objects it confirms on their true footprint centres; paper mode does not."""
    from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth

    scores = {}
    for mode in ("graphmap", "paper"):
        run = tmp_path / mode
        assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run), "--no-progress",
                     "--set", f"semantic.mode={mode}"]) == 0
        scores[mode] = evaluate_objects(load_estimates(run), load_ground_truth(sim_dir))["static"]["overall"]
    ours, paper = scores["graphmap"], scores["paper"]
    assert ours["tp"] >= 3 and ours["precision"] >= 0.9 and ours["duplicates"] == 0
    assert ours["rmse_m"] <= 0.12
    assert paper["rmse_m"] > ours["rmse_m"]
