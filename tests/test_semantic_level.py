"""A camera turned down seen as the level camera at its optical centre: its rotation, depth and boxes, on
views the simulator renders for the real (tilted) camera."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.records import CameraInfo, Depth, Detection, Detections
from graphmap.geometry import is_level_camera as is_level
from graphmap.semantic.level import Leveller, level_rotation, needs_levelling
from graphmap.sim.views import camera_view

from test_semantic_centre import BASE_Z, CAM, prism, tilted_mounting

INFO = CameraInfo("/ci", 0, "camera_color_optical_frame", CAM.width, CAM.height, CAM.k, np.zeros(5))
mounting = tilted_mounting


def test_the_level_camera_shares_the_heading_and_looks_level():
    assert is_level(mounting(0.0, yaw=0.7)) and not is_level(mounting(20.0, yaw=0.7))
    assert not is_level(mounting(0.0, roll_deg=3.0))
    rot = level_rotation(mounting(25.0, yaw=0.7, roll_deg=4.0))
    np.testing.assert_allclose(rot.T @ rot, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(rot[:, 1], [0.0, 0.0, -1.0])  # image y straight down
    np.testing.assert_allclose(rot[:, 2], [np.cos(0.7), np.sin(0.7), 0.0], atol=1e-12)  # the heading, level
    assert is_level(np.block([[rot, np.zeros((3, 1))], [np.zeros((1, 3)), np.ones((1, 1))]]))


def test_a_wall_ahead_is_at_one_level_depth_everywhere():
    """Turned down 25 deg, a wall across the heading 3 m ahead has other optical depths row by row; seen as
    the level camera it is at the same depth at every pixel (each depth sample is converted, not just
    moved), and the canvas holds the whole real image."""
    t_bo = mounting(25.0)
    wall = np.array([[[3.3, -9.0], [3.3, 9.0]], [[-9.0, 9.0], [9.0, 9.0]]])
    view = camera_view([], np.zeros(3), t_bo, CAM, None, walls=wall, base_height_m=BASE_Z)
    leveller = Leveller(INFO, t_bo)
    level = leveller.depth(Depth("/d", 0, "f", view.depth)).depth_m
    assert level.max() <= 3.0 + 1e-4  # nothing beyond the wall; the floor in front is nearer
    assert (np.abs(level - 3.0) < 1e-4).sum() > 5000  # float32 depth
    column = view.depth[:, CAM.width // 2]  # the real camera's rows on the wall: 2.67 m at the top, 2.88 at
    assert column[0] < 2.7 and column[60] > 2.85  # row 60, down the wall
    assert leveller.level_info.width > CAM.width and leveller.level_info.height > CAM.height // 2
    corners = leveller.to_level(np.array([[0.0, 0.0], [CAM.width - 1.0, CAM.height - 1.0]]))
    size = (leveller.level_info.width, leveller.level_info.height)
    assert ((corners >= -0.5) & (corners <= np.array(size) - 0.5)).all()


@pytest.mark.parametrize("bearing", [0.25, 0.5])
def test_a_leaning_box_becomes_the_level_box_of_the_object(bearing: float):
    """A plant near the image's side, turned down 25 deg: its box in the real image is wider than the
    object at any one row (its sides lean); the level box's sides are the plant's tangent bearings within
    2 px, and a real box cut by the image border is flagged cut on that side and reaches past the object."""
    t_bo = mounting(25.0)
    d = 2.5
    x, y = 0.3 + d * np.cos(bearing), d * np.sin(bearing)
    plant = prism("potted plant", x, y, 0.0, "circle", 0.4, 0.4, 1.0)
    view = camera_view([plant], np.zeros(3), t_bo, CAM, None, base_height_m=BASE_Z)
    leveller = Leveller(INFO, t_bo)
    det = Detection("potted plant", 0.9, *view.boxes[0])
    (level,) = leveller.detections(Detections("/det", 0, "f", (det,))).detections
    half = np.arcsin(0.2 / d)
    k = leveller.level_k
    cols = [k[0, 2] + k[0, 0] * np.tan(-(bearing + half)), k[0, 2] + k[0, 0] * np.tan(-(bearing - half))]
    left, right = level.cx - level.w / 2, level.cx + level.w / 2
    assert right == pytest.approx(cols[1], abs=2.0)  # the bottom circle bulges past the tangent's foot
    if det.cx - det.w / 2 > 1.5:  # inside the real image: the level box is the object's
        assert level.cut == (False, False)
        assert left == pytest.approx(cols[0], abs=2.0)
        assert det.w > level.w + 5  # the real box is wider than the object at any row: its sides lean
    else:  # cut by the real image's left border: the object goes on past where that border is
        assert level.cut == (True, False)
        assert left < cols[0] - 3


def test_a_box_cut_by_the_real_border_is_flagged_cut_on_the_canvas():
    t_bo = mounting(30.0)
    leveller = Leveller(INFO, t_bo)
    det = Detection("couch", 0.9, 20.0, 150.0, 40.0, 60.0)  # its left side on the real image's border
    (level,) = leveller.detections(Detections("/det", 0, "f", (det,))).detections
    assert level.cut == (True, False)
    border = leveller.to_level(np.array([[0.0, 120.0], [0.0, 180.0]]))  # that border on the canvas
    assert level.cx - level.w / 2 == pytest.approx(border[:, 0].min(), abs=1e-6)
    assert level.cx - level.w / 2 > 1.5  # not the canvas border: the canvas reaches past the real image


def test_a_camera_looking_straight_down_has_no_level_camera():
    """Within 15 deg of straight down no level camera shares the view: such a camera is left as it is rather
    than seen through a canvas of the floor at its feet; a level one needs nothing."""
    with pytest.raises(ValueError, match="straight up or down"):
        level_rotation(mounting(90.0))
    pitches = (0.0, 20.0, 70.0, 80.0, -80.0)
    assert [needs_levelling(mounting(p)) for p in pitches] == [False, True, True, False, False]


def test_a_box_straight_below_the_level_camera_is_dropped():
    """Turned down 70 deg, the image's bottom rows look behind the level camera (below its optical centre):
    a box there is dropped, one higher up kept."""
    leveller = Leveller(INFO, mounting(70.0))
    low = Detection("chair", 0.9, 160.0, 230.0, 20.0, 15.0)
    high = Detection("chair", 0.9, 160.0, 20.0, 20.0, 15.0)
    out = leveller.detections(Detections("/det", 0, "f", (low, high))).detections
    assert len(out) == 1 and np.isfinite([out[0].cx, out[0].cy, out[0].w, out[0].h]).all()


def test_a_box_side_within_its_own_error_of_the_border_is_cut():
    """A detector's box edge is off by a few per cent of the box: 3 px from the real border, a 40 px box
    (margin 1.5 + 4 px) is taken as cut there; 8 px from it, it is the object's own side."""
    leveller = Leveller(INFO, mounting(20.0))
    near = Detection("chair", 0.9, 3.0 + 20.0, 120.0, 40.0, 80.0)
    far = Detection("chair", 0.9, 8.0 + 20.0, 120.0, 40.0, 80.0)
    right = Detection("chair", 0.9, CAM.width - 1.0 - 3.0 - 20.0, 120.0, 40.0, 80.0)
    out = leveller.detections(Detections("/det", 0, "f", (near, far, right))).detections
    assert [d.cut for d in out] == [(True, False), (False, False), (False, True)]


def _reference_level_depth(leveller: Leveller, real: np.ndarray) -> np.ndarray:
    """The level canvas' depth pixel by pixel: the nearest real depth pixel of each canvas pixel's ray, times
    the level depth of that pixel's own ray (real optical depth 1)."""
    info, lk = leveller.info, leveller.level_k
    height, width = real.shape
    su, sv = width / info.width, height / info.height
    out = np.zeros((leveller.level_info.height, leveller.level_info.width), np.float32)
    k = np.asarray(info.k, float)
    for v in range(out.shape[0]):
        for u in range(out.shape[1]):
            level_ray = np.array([(u - lk[0, 2]) / lk[0, 0], (v - lk[1, 2]) / lk[1, 1], 1.0])
            ray = leveller.r_level_optical.T @ level_ray
            if ray[2] <= 1e-6:
                continue
            pix = k @ (ray / ray[2])
            col, row = np.round((pix[0] + 0.5) * su - 0.5), np.round((pix[1] + 0.5) * sv - 0.5)
            if not (0 <= col < width and 0 <= row < height) or not real[int(row), int(col)] > 0:
                continue
            centre = np.array([(col + 0.5) / su - 0.5, (row + 0.5) / sv - 0.5, 1.0])
            factor = (leveller.r_level_optical @ (np.linalg.inv(k) @ centre))[2]
            if np.isfinite(real[int(row), int(col)]) and factor > 0:
                out[v, u] = real[int(row), int(col)] * factor
    return out


@pytest.mark.parametrize("pitch_deg, roll_deg, shape", [(3.0, -2.0, (60, 80)), (35.0, 0.0, (45, 80)),
                                                        (-20.0, 5.0, (30, 40))])
def test_the_level_depth_is_each_canvas_pixel_s_nearest_real_depth_converted(pitch_deg, roll_deg, shape):
    """On a small camera, against a pixel-by-pixel reference: a depth image of another resolution than the
    colour one, with holes (0), NaN and inf (no return: 0 on the canvas)."""
    k = np.array([[70.0, 0.0, 39.2], [0.0, 71.0, 30.4], [0.0, 0.0, 1.0]])
    info = CameraInfo("/ci", 0, "f", 80, 60, k, np.zeros(5))
    leveller = Leveller(info, mounting(pitch_deg, yaw=0.3, roll_deg=roll_deg))
    rng = np.random.default_rng(int(pitch_deg + 100))
    real = rng.uniform(0.3, 6.0, shape).astype(np.float32)
    real[rng.random(shape) < 0.1] = 0.0
    real[rng.random(shape) < 0.03] = np.nan
    real[rng.random(shape) < 0.03] = np.inf
    level = leveller.depth(Depth("/d", 0, "f", real)).depth_m
    assert level.dtype == np.float32 and np.isfinite(level).all()
    expected = _reference_level_depth(leveller, real)
    assert level.shape == expected.shape and (expected > 0).mean() > 0.5
    np.testing.assert_allclose(level, expected, rtol=1e-6, atol=0.0)


def test_canvas_rays_behind_the_real_camera_take_no_depth():
    """A canvas reaching behind the real camera (widened here: a real one is the level box of the image's own
    rays) meets the real image plane at the antipodes of its rays, whose pixels look behind the level camera:
    those canvas pixels stay 0."""
    from dataclasses import replace

    k = np.array([[30.0, 0.0, 39.3], [0.0, 30.0, 29.6], [0.0, 0.0, 1.0]])  # no rounding ties
    info = CameraInfo("/ci", 0, "f", 80, 60, k, np.zeros(5))
    leveller = Leveller(info, mounting(60.0))
    wide = 4 * leveller.level_info.height
    leveller.level_k = leveller.level_k + np.array([[0.0, 0.0, 0.0], [0.0, 0.0, wide], [0.0, 0.0, 0.0]])
    leveller.level_info = replace(leveller.level_info, height=leveller.level_info.height + 2 * wide,
                                  k=leveller.level_k)
    real = np.random.default_rng(3).uniform(0.5, 5.0, (60, 80)).astype(np.float32)
    level = leveller.depth(Depth("/d", 0, "f", real)).depth_m
    h = leveller._canvas_to_depth(60, 80)
    behind = h[2, 1] * np.arange(level.shape[0])[:, None] + h[2, 0] * np.arange(level.shape[1]) + h[2, 2] <= 0
    assert behind.any() and not level[behind].any()
    expected = _reference_level_depth(leveller, real)  # the same but for a few near-ties of the rounding
    assert (expected > 0).sum() > 10 * real.size
    assert (np.abs(level - expected) > 1e-5 * expected).mean() < 1e-4
