"""ONNX detector: real-model reference detections, exact synthetic-model boxes, decodings, NMS, errors."""

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from graphmap.errors import ConfigError, InputError
from graphmap.semantic.detector import (
    Detector,
    DetectorConfig,
    decode_output,
    end2end_hint,
    infer_layout,
    letterbox,
    nms,
    parse_names,
)

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "detector"
CENTERNET = DATA / "centernet_mbv3_coco_512.onnx"
TINY = DATA / "tiny_yolo.onnx"


@pytest.fixture(scope="module")
def centernet() -> Detector:
    return Detector(CENTERNET, DetectorConfig(conf=0.3, iou=0.7))


@pytest.fixture(scope="module")
def tiny() -> Detector:
    return Detector(TINY)


def _rgb(path: Path) -> np.ndarray:
    return cv2.cvtColor(cv2.imread(str(path), cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)


# ----------------------------------------------------------------------------- real model


def test_centernet_reproduces_reference_detections(centernet):
    assert (centernet.layout, centernet.num_classes, centernet.input_size) == ("yolov8", 80, 512)
    expected = json.loads((DATA / "centernet_expected.json").read_text())["results"]
    images = sorted(p.name for p in (DATA / "images").iterdir() if p.suffix in {".jpg", ".png"})
    assert sorted(expected) == images
    for name, ref in expected.items():
        xyxy, scores, ids = centernet.detect_arrays(_rgb(DATA / "images" / name))
        assert len(xyxy) == len(ref), name
        ref_xyxy = np.array([r["xyxy"] for r in ref], dtype=float)
        err = np.abs(ref_xyxy[:, None, :] - xyxy[None, :, :]).max(axis=2)
        same = np.array([[r["label"] == centernet.class_name(int(k)) for k in ids] for r in ref])
        cost = np.where(same, err, 1e6)
        rows, cols = linear_sum_assignment(cost)
        assert (cost[rows, cols] <= 3.0).all(), (name, cost[rows, cols])
        np.testing.assert_allclose(scores[cols], [ref[i]["score"] for i in rows], atol=2e-3, err_msg=name)


# ----------------------------------------------------------------------------- synthetic model

# (image w, h) -> hand-computed boxes (cx, cy, w, h) in the original image.
# 1280x720: scale 0.5, pad (0, 140); person y -40..760 and chair y 640..800 clip to the image (720).
# 640x479: scale 1, pad (0, 80) (161 rows of padding: the odd one goes to the bottom).
# 320x240: scale 2 (upscaled), pad (0, 80).
TINY_CASES = {
    (1280, 720): {"person": (640, 360, 400, 720), "chair": (200, 680, 160, 80)},
    (640, 479): {"person": (320, 240, 200, 400), "chair": (100, 420, 80, 80)},
    (320, 240): {"person": (160, 120, 100, 200), "chair": (50, 210, 40, 40)},
}


@pytest.mark.parametrize("size", list(TINY_CASES))
def test_tiny_boxes_map_back_exactly(tiny, size):
    w, h = size
    rgb = np.full((h, w, 3), 200, np.uint8)  # bright enough that mean(input) >= 0.5: scores unscaled
    dets = tiny.detect(rgb, stamp_ns=42, frame_id="camera_optical", topic="/camera/color/image_raw")
    assert (dets.stamp_ns, dets.frame_id, dets.topic) == (42, "camera_optical", "/camera/color/image_raw")
    assert [d.class_id for d in dets.detections] == ["person", "chair"]
    for d, score in zip(dets.detections, (0.9, 0.6)):
        assert d.score == pytest.approx(score, abs=1e-6)
        assert (d.cx, d.cy, d.w, d.h) == pytest.approx(TINY_CASES[size][d.class_id], abs=1e-6)


def test_tiny_black_frame_and_pad_value(tiny):
    assert tiny.detect_arrays(np.zeros((640, 640, 3), np.uint8))[0].shape == (0, 4)
    # A black 1280x720 frame: only the 280 padded rows (value 114) light the input, mean = 280/640 * 114/255.
    black = np.zeros((720, 1280, 3), np.uint8)
    factor = 2 * (280 / 640) * 114 / 255  # 0.391: person 0.352 passes 0.25, chair 0.235 does not
    assert 2 * tiny.preprocess(black)[0].mean(dtype=np.float64) == pytest.approx(factor, abs=1e-7)
    xyxy, scores, ids = tiny.detect_arrays(black)
    # (the model's float32 ReduceMean is off by ~0.1 %)
    assert ids.tolist() == [0] and scores[0] == pytest.approx(0.9 * factor, rel=3e-3)


@pytest.mark.parametrize(("conf", "names"), [(0.59, ["person", "chair"]), (0.61, ["person"]), (0.91, [])])
def test_tiny_confidence_threshold(conf, names):
    det = Detector(TINY, DetectorConfig(conf=conf))
    dets = det.detect(np.full((640, 640, 3), 200, np.uint8), 0, "cam", "/img")
    assert [d.class_id for d in dets.detections] == names


def test_class_names_override_and_fallback(tiny):
    det = Detector(TINY, DetectorConfig(class_names=[f"c{i}" for i in range(80)]))
    assert [d.class_id for d in det.detect(np.full((64, 64, 3), 200, np.uint8), 0, "c", "t").detections] == [
        "c0", "c56"]
    assert tiny.class_name(56) == "chair" and tiny.class_name(3) == "class_3"  # sparse metadata names
    with pytest.raises(InputError, match="detector.class_names has class id 80 but the yolov8 output"):
        Detector(TINY, DetectorConfig(class_names=[f"c{i}" for i in range(81)]))


def test_letterbox_rounding_and_pad():
    img, lb = letterbox(np.full((479, 640, 3), 7, np.uint8), 640)
    assert img.shape == (640, 640, 3) and (lb.scale, lb.pad_x, lb.pad_y) == (1.0, 0, 80)
    assert (img[:80] == 114).all() and (img[80:559] == 7).all() and (img[559:] == 114).all()
    img, lb = letterbox(np.zeros((1080, 810, 3), np.uint8), 512)  # bus.jpg: 384x512, pad 64 each side
    assert (lb.pad_x, lb.pad_y) == (64, 0) and lb.scale == pytest.approx(512 / 1080)


# ----------------------------------------------------------------------------- decodings and NMS


def test_decode_yolov8_layout():
    boxes = np.array([[50, 50, 20, 20], [52, 50, 20, 20], [50, 52, 20, 20], [200, 200, 40, 10]], float)
    cls = np.array([[0.9, 0.8, 0.0, 0.1], [0.0, 0.0, 0.7, 0.2], [0.1, 0.0, 0.0, 0.3]])  # 3 classes, 4 anchors
    out = np.concatenate([boxes.T, cls])[None].astype(np.float32)  # [1, 4+3, 4]
    out = np.concatenate([out, np.zeros((1, 7, 6), np.float32)], axis=2)  # 6 empty anchors: [1, 7, 10]
    assert infer_layout(out.shape) == ("yolov8", 3)
    xyxy, scores, ids = decode_output(out, "yolov8", conf=0.25, iou=0.7)
    # anchor 1 (class 0) overlaps anchor 0 (IoU 0.82) and is suppressed; anchor 2 is class 1: kept.
    assert ids.tolist() == [0, 1, 2] and scores == pytest.approx([0.9, 0.7, 0.3])
    np.testing.assert_allclose(xyxy, [[40, 40, 60, 60], [40, 42, 60, 62], [180, 195, 220, 205]])


def test_decode_yolov5_obj_times_cls():
    rows = np.array([
        [50, 50, 20, 20, 0.5, 0.8, 0.1],  # score 0.4, class 0
        [150, 50, 20, 20, 0.9, 0.2, 0.3],  # best 0.27 < 0.3: dropped
        [250, 50, 20, 20, 0.2, 0.0, 1.0],  # obj below conf: dropped
        [350, 50, 20, 20, 1.0, 0.1, 0.6],  # score 0.6, class 1
    ], np.float32)[None]  # [1, N, 5+2]
    assert infer_layout((1, 25200, 85)) == ("yolov5", 80)
    xyxy, scores, ids = decode_output(rows, "yolov5", conf=0.3)
    assert ids.tolist() == [1, 0] and scores == pytest.approx([0.6, 0.4])
    np.testing.assert_allclose(xyxy, [[340, 40, 360, 60], [40, 40, 60, 60]])


def test_decode_end2end_no_nms():
    rows = np.array([
        [10, 10, 50, 50, 0.5, 2],
        [11, 11, 50, 50, 0.8, 2],  # overlaps the first, same class: both kept (no NMS)
        [0, 0, 5, 5, 0.1, 0],  # below conf
        [0, 0, 0, 0, 0.0, 0],  # padding row
    ], np.float32)[None]
    assert infer_layout((1, 300, 6), num_names=80) == ("end2end", None)
    xyxy, scores, ids = decode_output(rows, "end2end", conf=0.25, max_detections=300)
    assert ids.tolist() == [2, 2] and scores == pytest.approx([0.8, 0.5])
    np.testing.assert_allclose(xyxy, [[11, 11, 50, 50], [10, 10, 50, 50]])
    assert len(decode_output(rows, "end2end", conf=0.25, max_detections=1)[0]) == 1


def test_nms_is_class_aware():
    boxes = np.array([[0, 0, 10, 10], [1, 0, 11, 10], [0, 0, 10, 5]], float)
    scores = np.array([0.9, 0.8, 0.7])
    assert nms(boxes, scores, np.array([0, 1, 2]), 0.7).tolist() == [0, 1, 2]  # different classes: all kept
    assert nms(boxes, scores, np.array([0, 0, 1]), 0.7).tolist() == [0, 2]  # IoU 0.82 > 0.7: suppressed
    assert nms(boxes, scores, np.array([0, 1, 0]), 0.5).tolist() == [0, 1, 2]  # IoU exactly 0.5 is kept
    assert nms(boxes, scores, np.array([0, 1, 0]), 0.49).tolist() == [0, 1]


def test_layout_rule_edge_cases():
    assert infer_layout((1, 84, 16384)) == ("yolov8", 80)
    assert infer_layout((84, 8400)) == ("yolov8", 80)
    assert infer_layout((1, 300, 6), end2end_hint=True) == ("end2end", None)
    assert infer_layout((1, 25200, 6), end2end_hint=False) == ("yolov5", 1)
    for shape, kw in [((1, 25200, 6), {}), ((1, 25200, 6), {"num_names": 1}), ((1, 84, 84), {}),
                      ((1, 4, 8400), {}), ((1, 8400, 5), {}), ((1, 2, 84, 8400), {})]:
        with pytest.raises(ValueError):
            infer_layout(shape, **kw)
    assert end2end_hint({"end2end": "True"}) is True and end2end_hint({"end2end": "False"}) is False
    assert end2end_hint({"args": "{'nms': True, 'imgsz': 640}", "end2end": "False"}) is True
    assert end2end_hint({"args": "{'nms': False}"}) is None and end2end_hint({"args": "oops("}) is None
    assert end2end_hint({}) is None


def test_names_metadata_is_parsed_not_executed(tmp_path):
    assert parse_names("{0: 'person', 56: 'chair'}") == {0: "person", 56: "chair"}
    assert parse_names("['a', 'b']") == {0: "a", 1: "b"}
    marker = tmp_path / "pwned"
    for evil in (f"__import__('pathlib').Path({str(marker)!r}).touch()",
                 f"{{0: __import__('pathlib').Path({str(marker)!r}).touch()}}"):
        with pytest.raises(InputError, match="model.onnx: metadata 'names'"):
            parse_names(evil, "model.onnx")
    assert not marker.exists()
    with pytest.raises(InputError):
        parse_names("{0: 1}", "model.onnx")


# ----------------------------------------------------------------------------- errors


def test_bad_model_files_name_the_file(tmp_path):
    with pytest.raises(InputError, match="missing.onnx: detector model not found"):
        Detector(tmp_path / "missing.onnx")
    garbage = tmp_path / "garbage.onnx"
    garbage.write_bytes(b"\x00not an onnx model\xff" * 10)
    with pytest.raises(InputError) as err:
        Detector(garbage)
    assert str(garbage) in str(err.value) and "\n" not in str(err.value)


def test_unavailable_provider(tiny):
    with pytest.raises(ConfigError, match="detector.providers: none of"):
        Detector(TINY, DetectorConfig(providers=["NoSuchExecutionProvider"]))
    det = Detector(TINY, DetectorConfig(providers=["NoSuchExecutionProvider", "CPUExecutionProvider"]))
    assert det.session.get_providers() == ["CPUExecutionProvider"]


def test_bad_frame_names_the_topic(tiny):
    bad_frames = (np.zeros((48, 64), np.uint8), np.zeros((48, 64, 3), np.float32),
                  np.zeros((0, 4, 3), np.uint8))
    for bad in bad_frames:
        with pytest.raises(InputError, match="/camera/color/image_raw: expected an RGB uint8"):
            tiny.detect(bad, 0, "cam", "/camera/color/image_raw")
