"""A depth camera's own depth registered to the colour camera, for bags recorded without aligned depth."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from graphmap.records import CameraInfo
from graphmap.semantic.register import depth_rays, footprint_px, register_depth
from graphmap.sim.camera import CameraModel
from graphmap.sim.simulate import DEPTH_BASELINE_M, DEPTH_CAMERA
from graphmap.sim.views import camera_view

from test_semantic_centre import BASE_Z, CAM, prism, tilted_mounting
from test_sim_tilted import _static_eval

COLOUR = CameraInfo("/ci", 0, "colour", CAM.width, CAM.height, CAM.k, np.zeros(5))
DEPTH = CameraInfo("/di", 0, "depth", DEPTH_CAMERA.width, DEPTH_CAMERA.height, DEPTH_CAMERA.k, np.zeros(5))
BESIDE = np.eye(4)  # the depth optical frame in the colour one: 15 mm to its left
BESIDE[0, 3] = -DEPTH_BASELINE_M


ROOM = np.array([[[-1.0, -3.0], [7.0, -3.0]], [[7.0, -3.0], [7.0, 3.0]], [[7.0, 3.0], [-1.0, 3.0]],
                 [[-1.0, 3.0], [-1.0, -3.0]]])  # walls round the robot, 3-7 m away


def test_registered_depth_is_the_colour_camera_s_view():
    """A plant, a chair and a table in a room, seen by the wider depth camera 15 mm aside: registered, every
    colour pixel with depth gets it (but a thin band the depth camera cannot see past the objects' edges),
    at the colour camera's optical depth but for the rounding to pixels (as a RealSense's own alignment: on
    the floor and walls seen at a slant the depth of a neighbouring pixel); the same camera in the same
    place registers to itself exactly."""
    objects = [prism("potted plant", 2.0, 0.4, 0.0, "circle", 0.4, 0.4, 1.0),
               prism("chair", 3.0, -0.5, 0.4, "box", 0.5, 0.5, 0.9),
               prism("dining table", 4.5, 0.8, 0.2, "box", 1.4, 0.8, 0.75)]
    t_bo = tilted_mounting(0.0)
    colour = camera_view(objects, np.zeros(3), t_bo, CAM, None, ROOM, base_height_m=BASE_Z).depth
    depth = camera_view(objects, np.zeros(3), t_bo @ BESIDE, DEPTH_CAMERA, None, ROOM,
                        base_height_m=BASE_Z).depth
    footprint = footprint_px(DEPTH, DEPTH_CAMERA.width, COLOUR)
    assert footprint == 2  # the colour camera has the denser pixels
    got = register_depth(depth, depth_rays(DEPTH, *depth.shape), BESIDE, COLOUR, footprint)
    both = (got > 0) & (colour > 0)
    assert both.sum() > 0.97 * (colour > 0).sum()
    rel = np.abs(got[both] - colour[both]) / colour[both]
    assert np.median(rel) < 0.005 and np.mean(rel < 0.02) > 0.9
    naive = np.abs(depth[both] - colour[both]) / colour[both]  # the unregistered image taken as aligned
    assert np.mean(naive < 0.02) < 0.5
    same = register_depth(colour, depth_rays(COLOUR, *colour.shape), np.eye(4), COLOUR)
    np.testing.assert_allclose(same, colour, rtol=1e-6)


def test_distorted_cameras_rays_and_projections_are_opencv_s():
    """A distorted depth camera's rays project back onto its pixels; into a distorted colour camera each
    point lands on the pixel OpenCV projects it to."""
    d = np.array([-0.2, 0.05, 0.001, -0.001, 0.0])
    k = np.array([[30.0, 0, 19.7], [0, 30.0, 14.6], [0, 0, 1]])
    depth_info = CameraInfo("/di", 0, "depth", 40, 30, k, d)
    rays = depth_rays(depth_info, 30, 40)
    pts = np.concatenate([rays.reshape(2, -1).T, np.ones((1200, 1))], axis=1)
    uv, _ = cv2.projectPoints(pts.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), depth_info.k, d)
    v, u = np.mgrid[0:30, 0:40]
    np.testing.assert_allclose(uv.reshape(-1, 2), np.stack([u.ravel(), v.ravel()], -1), atol=0.02)
    colour = CameraInfo("/ci", 0, "colour", 64, 48, np.array([[50.0, 0, 31.6], [0, 50.0, 23.4], [0, 0, 1]]),
                        np.array([0.15, -0.03, 0.0, 0.0, 0.0]))
    one = np.zeros((30, 40), np.float32)
    one[7, 31] = 2.5  # a single point
    got = register_depth(one, rays, BESIDE, colour)
    point = rays[:, 7, 31].tolist() + [1.0]
    point = np.array(point) * 2.5 + BESIDE[:3, 3]
    expect, _ = cv2.projectPoints(point.reshape(1, 1, 3), np.zeros(3), np.zeros(3), colour.k, colour.d)
    col, row = np.round(expect.ravel()).astype(int)
    assert np.flatnonzero(got).tolist() == [row * 64 + col]
    assert got[row, col] == np.float32(point[2])


def test_a_bag_without_aligned_depth_maps_the_objects_of_one_with_it(sim_run: Path, sim_dir: Path,
                                                                    tmp_path: Path):
    """The shared sim's seed recorded as a RealSense without align_depth does (the depth camera's own image
    and camera_info, 15 mm aside, a wider view): registered, its objects are the aligned run's, within 5 mm
    RMSE; the depth camera's image taken for aligned depth (the topic set to it) loses most of them."""
    from graphmap.cli import main

    sim = tmp_path / "sim"
    assert main(["sim", "--out", str(sim), "--duration", "20", "--seed", "6", "--depth", "unaligned"]) == 0
    camera = json.loads((sim / "ground_truth.json").read_text())["sensors"]["depth_camera"]
    assert camera["hfov_deg"] == DEPTH_CAMERA.hfov_deg and camera["baseline_m"] == DEPTH_BASELINE_M
    assert main(["run", str(sim / "sample.mcap"), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["semantic"]["camera"]["registered_depth_frames"] > 250
    assert report["records_skipped"] == 1  # the camera frame before the first keyframe, as the aligned bag's
    aligned, registered = _static_eval(sim_run, sim_dir), _static_eval(tmp_path / "run", sim)
    assert {m["true_id"] for m in aligned["matches"]} <= {m["true_id"] for m in registered["matches"]}
    overall = registered["overall"]
    assert overall["fp"] == 0 and overall["duplicates"] == 0
    assert overall["rmse_m"] <= aligned["overall"]["rmse_m"] + 0.005  # 0.033 vs 0.034 m
    naive = ["--set", "topics.depth_image=/camera/depth/image_rect_raw"]
    assert main(["run", str(sim / "sample.mcap"), "--out", str(tmp_path / "naive"), "--no-progress",
                 *naive]) == 0
    assert _static_eval(tmp_path / "naive", sim)["overall"]["f1"] < 0.5  # 0.25
