"""Depth fusion: robust depth, depth gate, back-projection and camera -> base_link -> map, flattening."""

import numpy as np
import pytest

from graphmap.config import DepthGate, load_config
from graphmap.geometry import quat_from_rpy, se3
from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.semantic.projection import planar_to_matrix, project_detections, robust_depth

K = np.array([[600.0, 0.0, 319.5], [0.0, 605.0, 239.5], [0.0, 0.0, 1.0]])
W, H = 640, 480
GATE = DepthGate(min_m=0.3, max_m=5.0, patch_px=5)


def t_base_optical(camera_yaw: float = 0.0) -> np.ndarray:
    """base_link -> camera_link (config extrinsics, optional extra yaw) -> REP-103 optical frame."""
    ext = {e.child: e for e in load_config().extrinsics}
    link, opt = ext["camera_link"], ext["camera_color_optical_frame"]
    t_link = se3(np.array(link.xyz), quat_from_rpy(link.rpy[0], link.rpy[1], link.rpy[2] + camera_yaw))
    return t_link @ se3(np.array(opt.xyz), quat_from_rpy(*opt.rpy))


def info() -> CameraInfo:
    return CameraInfo("/ci", 0, "camera_color_optical_frame", W, H, K, np.zeros(5))


def render_point(p_map: np.ndarray, base_pose: np.ndarray, t_bo: np.ndarray) -> tuple[float, float, Depth]:
    """Pixel (u, v) of a map point and a float32 depth image holding its optical z around that pixel."""
    p = np.linalg.inv(planar_to_matrix(base_pose) @ t_bo) @ np.append(p_map, 1.0)
    u, v = K[0, 0] * p[0] / p[2] + K[0, 2], K[1, 1] * p[1] / p[2] + K[1, 2]
    img = np.zeros((H, W), np.float32)
    ui, vi = int(round(u)), int(round(v))
    img[vi - 3 : vi + 4, ui - 3 : ui + 4] = p[2]
    return u, v, Depth("/d", 0, "camera_color_optical_frame", img)


def frame(u: float, v: float, cls: str = "chair", score: float = 0.9) -> Detections:
    return Detections("/det", 123, "camera_color_optical_frame", (Detection(cls, score, u, v, 40.0, 80.0),))


@pytest.mark.parametrize("camera_yaw", [0.0, 0.4])
def test_known_point_is_recovered_within_a_millimetre(camera_yaw: float):
    base_pose = np.array([2.0, -1.0, 0.7])
    t_bo = t_base_optical(camera_yaw)
    p_map = np.array([4.1, 0.6, 0.4])
    u, v, depth = render_point(p_map, base_pose, t_bo)
    (o,) = project_detections(frame(u, v), depth, info(), t_bo, base_pose, GATE)
    assert np.hypot(o.x - p_map[0], o.y - p_map[1]) < 1e-3
    assert o.yaw == pytest.approx(0.7 + camera_yaw, abs=1e-9)  # optical-axis heading in the map
    assert o.camera_pose[2] == o.yaw and o.base_pose == (2.0, -1.0, 0.7)
    cam_xy = planar_to_matrix(base_pose) @ t_bo[:, 3]
    assert o.camera_pose[:2] == pytest.approx(tuple(cam_xy[:2]), abs=1e-12)
    p_base = np.linalg.inv(planar_to_matrix(base_pose)) @ np.append(p_map, 1.0)
    assert o.bearing_rad == pytest.approx(np.arctan2(p_base[1], p_base[0]), abs=1e-4)
    assert o.range_m == pytest.approx(float(depth.depth_m[int(round(v)), int(round(u))]))
    assert (o.stamp_ns, o.class_id, o.score, o.box) == (123, "chair", 0.9, (u, v, 40.0, 80.0))


def test_depth_at_another_resolution_is_sampled_at_scaled_pixels():
    base_pose, t_bo = np.array([0.0, 0.0, 0.0]), t_base_optical()
    u, v, full = render_point(np.array([3.0, 0.5, 0.3]), base_pose, t_bo)
    half = Depth("/d", 0, "cam", full.depth_m[::2, ::2].copy())
    (a,) = project_detections(frame(u, v), full, info(), t_bo, base_pose, GATE)
    (b,) = project_detections(frame(u, v), half, info(), t_bo, base_pose, GATE)
    assert (a.x, a.y) == pytest.approx((b.x, b.y), abs=1e-6)


def test_robust_depth_is_the_patch_median_ignoring_zeros_and_outside_pixels():
    img = np.zeros((10, 10), np.float32)
    img[3:6, 3:6] = [[1.0, 0.0, 3.0], [0.0, 2.0, 0.0], [9.0, 0.0, np.nan]]  # valid: 1, 3, 2, 9 -> 2.5
    img[0, 0], img[0, 1], img[1, 0] = 4.0, 5.0, 6.0
    z = robust_depth(img, np.array([4.0, 4.4, 8.0, 0.0]), np.array([4.0, 3.6, 8.0, 0.0]), 3)
    assert z[0] == 2.5 and z[1] == 2.5  # (4.4, 3.6) rounds to pixel (4, 4)
    assert np.isnan(z[2])  # only zeros: no depth
    assert z[3] == 5.0  # corner: the 4 in-image pixels 4, 5, 6, 0 -> median of 4, 5, 6


@pytest.mark.parametrize(("z", "kept"), [(0.29, False), (0.30, True), (5.0, True), (5.01, False)])
def test_depth_gate_edges(z: float, kept: bool):
    depth = Depth("/d", 0, "cam", np.full((H, W), z, np.float32))
    out = project_detections(frame(320.0, 240.0), depth, info(), t_base_optical(), np.zeros(3), GATE)
    assert len(out) == int(kept)
    if kept:
        assert out[0].range_m == pytest.approx(z, abs=1e-6)
        assert out[0].x == pytest.approx(0.30 + z, abs=1e-5)  # straight ahead of a camera 0.30 m forward


def test_frame_is_vectorised_and_keeps_order():
    img = np.zeros((H, W), np.float32)
    img[:, :320], img[:, 320:] = 2.0, 4.0
    dets = Detections("/det", 5, "cam", (Detection("a", 0.9, 100.0, 240.0, 10, 10),
                                         Detection("b", 0.8, 500.0, 240.0, 10, 10),
                                         Detection("c", 0.7, 320.0, 1000.0, 10, 10)))  # off-image: no depth
    out = project_detections(dets, Depth("/d", 0, "cam", img), info(), t_base_optical(), np.zeros(3), GATE)
    assert [o.class_id for o in out] == ["a", "b"]
    assert [o.range_m for o in out] == [2.0, 4.0]
    assert out[0].y > 0 > out[1].y  # left of the image is +y in base_link
    assert project_detections(Detections("/det", 5, "cam"), Depth("/d", 0, "cam", img), info(),
                              t_base_optical(), np.zeros(3), GATE) == []
