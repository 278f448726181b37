"""A distorted camera seen as its pinhole: pixels, depth images, boxes; and end to end on a distorted bag."""

import json
from dataclasses import replace
from pathlib import Path

import cv2
import numpy as np
import pytest

from graphmap.cli import main
from graphmap.evaluation.objects import evaluate_objects, load_estimates, load_ground_truth
from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.semantic.objects import objects_from_json
from graphmap.semantic.rectify import Rectifier, is_distorted, undistort_pixels

from conftest import rewrite_bag

W, H = 640, 480
K = np.array([[600.0, 0.0, 319.5], [0.0, 600.0, 239.5], [0.0, 0.0, 1.0]])
BARREL = np.array([-0.25, 0.08, 0.0005, -0.0005, 0.0])  # plumb_bob: k1 k2 p1 p2 k3


def _info(d: np.ndarray, model: str = "plumb_bob") -> CameraInfo:
    return CameraInfo("/camera/color/camera_info", 0, "camera_color_optical_frame", W, H, K, d, model)


def _distort(uv: np.ndarray, info: CameraInfo) -> np.ndarray:
    """Pinhole pixels -> where the distorted camera images them."""
    k = np.asarray(info.k, float)
    rays = np.column_stack([(uv[:, 0] - k[0, 2]) / k[0, 0], (uv[:, 1] - k[1, 2]) / k[1, 1], np.ones(len(uv))])
    if info.distortion_model == "equidistant":
        out = cv2.fisheye.projectPoints(rays.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), k, info.d[:4])[0]
    else:
        out = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), k, info.d)[0]
    return out.reshape(-1, 2)


def _lens_maps(info: CameraInfo) -> np.ndarray:
    """(H, W, 2) float32: for each pixel of the distorted image, where the pinhole image has it."""
    uu, vv = np.meshgrid(np.arange(info.width, dtype=float), np.arange(info.height, dtype=float))
    src = undistort_pixels(np.stack([uu.ravel(), vv.ravel()], 1), info).reshape(info.height, info.width, 2)
    return src.astype(np.float32)


def _distorted_depth(pinhole: np.ndarray, info: CameraInfo, src: np.ndarray | None = None) -> np.ndarray:
    """The depth image the distorted camera takes of the scene whose pinhole image is `pinhole` (`src`: its
    `_lens_maps`, computed here when not given)."""
    src = _lens_maps(info) if src is None else src
    return cv2.remap(pinhole.astype(np.float32), src[..., 0], src[..., 1], cv2.INTER_NEAREST,
                     borderMode=cv2.BORDER_CONSTANT, borderValue=0.0)


def _distorted_box(cx: float, cy: float, w: float, h: float, info: CameraInfo) -> tuple[float, ...]:
    """The box a distorted camera's detector draws around a pinhole box (its whole outline, distorted)."""
    t = np.linspace(-0.5, 0.5, 41)
    edges = [np.stack([cx + t * w, np.full_like(t, cy + s * h)], 1) for s in (-0.5, 0.5)]
    edges += [np.stack([np.full_like(t, cx + s * w), cy + t * h], 1) for s in (-0.5, 0.5)]
    uv = _distort(np.concatenate(edges), info)
    size = [info.width - 1, info.height - 1]
    lo, hi = np.clip(uv.min(0), 0, size), np.clip(uv.max(0), 0, size)
    return (lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, hi[0] - lo[0], hi[1] - lo[1]


@pytest.mark.parametrize(("model", "d"), [("plumb_bob", BARREL), ("plumb_bob", -BARREL),
                                          ("rational_polynomial", np.r_[BARREL, 0.01, -0.02, 0.005]),
                                          ("equidistant", np.array([0.05, -0.02, 0.004, -0.001]))])
def test_pixels_round_trip_through_each_model(model: str, d: np.ndarray):
    info = _info(d, model)
    uv = np.random.default_rng(1).uniform([40, 40], [W - 40, H - 40], (200, 2))
    np.testing.assert_allclose(undistort_pixels(_distort(uv, info), info), uv, atol=0.05)


def test_depth_is_resampled_without_blending_edges():
    pinhole = np.full((H, W), 3.0, np.float32)
    pinhole[150:330, 200:420] = 1.25  # an object in front of a wall
    pinhole[:, 500:] = 0.0  # no return
    info = _info(BARREL)
    rect = Rectifier(info).depth(Depth("/d", 0, "cam", _distorted_depth(pinhole, info)))
    assert set(np.unique(rect.depth_m)) <= {0.0, 1.25, 3.0}  # nearest neighbour: never a depth between
    inner = (slice(60, H - 60), slice(60, W - 60))
    assert np.mean(rect.depth_m[inner] == pinhole[inner]) > 0.99  # differences only along edges (1 px)


def test_a_depth_image_of_half_the_colour_resolution_is_rectified_on_its_own_grid():
    """Aligned depth at half the colour resolution (same field of view): the colour intrinsics scaled."""
    info = _info(BARREL)
    half = replace(info, width=W // 2, height=H // 2,
                   k=np.array([[0.5, 0, -0.25], [0, 0.5, -0.25], [0, 0, 1]]) @ K)  # u' = (u + 0.5) / 2 - 0.5
    pinhole = np.full((H // 2, W // 2), 3.0, np.float32)
    pinhole[75:165, 100:210] = 1.25
    rect = Rectifier(info).depth(Depth("/d", 0, "cam", _distorted_depth(pinhole, half)))
    assert rect.depth_m.shape == pinhole.shape
    inner = (slice(30, H // 2 - 30), slice(30, W // 2 - 30))
    assert np.mean(rect.depth_m[inner] == pinhole[inner]) > 0.98


def test_boxes_come_back_to_the_pinhole_box_and_border_cuts_stay_cut():
    info = _info(BARREL)
    boxes = [(200.0, 150.0, 120.0, 90.0), (500.0, 380.0, 160.0, 120.0), (320.0, 240.0, 60.0, 200.0)]
    dets = Detections("/detections", 0, "cam", tuple(Detection("chair", 0.9, *_distorted_box(*b, info))
                                                      for b in boxes))
    out = Rectifier(info).detections(dets)
    for b, d in zip(boxes, out.detections):
        assert np.allclose((d.cx, d.cy, d.w, d.h), b, atol=0.2), (b, d)
    far = (5.0, 200.0, 10.0, 80.0)  # cut by the left border of the distorted image: it goes on beyond it
    cut = Rectifier(_info(-BARREL)).detections(Detections("/d", 0, "cam", (Detection("tv", 0.9, *far),)))
    (d,) = cut.detections
    assert d.cx - d.w / 2 == 0.0 and d.w > 0


def test_a_pinhole_camera_is_left_alone_and_unknown_models_are_named():
    assert not is_distorted(_info(np.zeros(5))) and is_distorted(_info(BARREL))
    with pytest.raises(ValueError, match="'kannala'"):
        Rectifier(_info(BARREL, "kannala"))


def _through_lens(model: str):
    """A record's change for `rewrite_bag`: the sim's (pinhole) camera as a barrel-distorted one would record
    the scene (depth, boxes, CameraInfo.d); `model` names the distortion model in CameraInfo."""
    info, maps = None, None

    def change(rec):
        nonlocal info, maps
        if isinstance(rec, CameraInfo):
            info = replace(rec, d=BARREL, distortion_model="plumb_bob")
            rec = replace(info, distortion_model=model)
        elif isinstance(rec, Depth) and info is not None:
            if maps is None:  # one camera: its lens maps once, not per frame
                maps = _lens_maps(info)
            rec = replace(rec, depth_m=_distorted_depth(rec.depth_m, info, maps))
        elif isinstance(rec, Detections) and info is not None:
            boxes = [_distorted_box(d.cx, d.cy, d.w, d.h, info) for d in rec.detections]
            rec = replace(rec, detections=tuple(replace(d, cx=cx, cy=cy, w=w, h=h)
                                                for d, (cx, cy, w, h) in zip(rec.detections, boxes)))
        return [rec]
    return change


def test_a_distorted_camera_maps_the_pinhole_camera_s_objects(sim_dir: Path, sim_run: Path, tmp_path: Path,
                                                               capsys):
    """The same scene through a barrel-distorted lens (k1 = -0.25: 30-40 px at the image corners): rectified,
    the objects land within a centimetre of the pinhole run's; taken as pinhole, metres off or lost."""
    runs, src = {"pinhole": sim_run}, sim_dir / "sample.mcap"
    rectified = rewrite_bag(src, tmp_path / "d.mcap", _through_lens("plumb_bob"))
    ignored = rewrite_bag(src, tmp_path / "u.mcap", _through_lens("unknown"))
    printed = {}
    for name, bag in (("rectified", rectified), ("ignored", ignored)):
        runs[name] = tmp_path / name
        capsys.readouterr()
        assert main(["run", str(bag), "--out", str(runs[name]), "--no-progress"]) == 0
        printed[name] = capsys.readouterr().out
    assert "plumb_bob distortion" in printed["rectified"] and "rectified" in printed["rectified"]
    assert "'unknown' unknown, frames taken as pinhole" in printed["ignored"]
    camera = json.loads((runs["rectified"] / "report.json").read_text())["semantic"]["camera"]
    assert camera["distorted"] and camera["rectified_frames"] > 200 and not camera["unsupported_model"]
    ignored = json.loads((runs["ignored"] / "report.json").read_text())["semantic"]["camera"]
    assert ignored["unsupported_model"] and ignored["rectified_frames"] == 0

    def nearest(a: str, b: str) -> np.ndarray:
        ours = objects_from_json(json.loads((runs[a] / "objects.json").read_text()))
        theirs = objects_from_json(json.loads((runs[b] / "objects.json").read_text()))
        return np.array([min((np.hypot(o.x - q.x, o.y - q.y) for q in ours if q.class_id == o.class_id),
                             default=np.inf) for o in theirs])

    pinhole_objects = nearest("pinhole", "pinhole")
    assert len(pinhole_objects) >= 5
    assert nearest("rectified", "pinhole").max() <= 0.02
    assert nearest("ignored", "pinhole").max() > 0.3
    truth = load_ground_truth(sim_dir)
    score = {n: evaluate_objects(load_estimates(r), truth)["static"]["overall"] for n, r in runs.items()}
    assert score["rectified"]["tp"] == score["pinhole"]["tp"] and score["rectified"]["fp"] == 0
    assert score["rectified"]["rmse_m"] <= score["pinhole"]["rmse_m"] + 0.005 < score["ignored"]["rmse_m"]
