"""TfBuffer: interpolation, chains through static + dynamic edges, inverse direction, extrapolation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from graphmap.geometry import quat_from_yaw, se3, yaw_from_quat
from graphmap.records import Transform
from graphmap.tf_buffer import TfBuffer, TfLookupError, slerp

S = 1_000_000_000


def tf(parent: str, child: str, t: int, xyz, yaw: float, static: bool = False) -> Transform:
    return Transform("/tf_static" if static else "/tf", t, parent, child, np.array(xyz, float), quat_from_yaw(yaw), static)


def yaw_of(m: np.ndarray) -> float:
    return math.atan2(m[1, 0], m[0, 0])


@pytest.fixture
def buf() -> TfBuffer:
    b = TfBuffer()
    b.add(tf("odom", "base_link", 1 * S, [0.0, 0.0, 0.0], 0.0))
    b.add(tf("odom", "base_link", 3 * S, [2.0, 4.0, 0.0], math.pi / 2))
    b.add_static("base_link", "laser", [0.2, 0.0, 0.3], [0.0, 0.0, 0.0])
    return b


def test_exact_stamp_returns_sample(buf: TfBuffer) -> None:
    m = buf.lookup("odom", "base_link", 3 * S)
    np.testing.assert_allclose(m, se3(np.array([2.0, 4.0, 0.0]), quat_from_yaw(math.pi / 2)), atol=1e-12)


def test_midpoint_interpolation(buf: TfBuffer) -> None:
    m = buf.lookup("odom", "base_link", 2 * S)
    np.testing.assert_allclose(m[:3, 3], [1.0, 2.0, 0.0], atol=1e-12)  # linear translation
    assert yaw_of(m) == pytest.approx(math.pi / 4, abs=1e-12)  # slerp of 0 and 90 deg about z
    # a quarter of the way: 22.5 deg, translation (0.5, 1.0)
    q = buf.lookup("odom", "base_link", int(1.5 * S))
    np.testing.assert_allclose(q[:3, 3], [0.5, 1.0, 0.0], atol=1e-12)
    assert yaw_of(q) == pytest.approx(math.pi / 8, abs=1e-12)


def test_slerp_takes_short_arc() -> None:
    q = slerp(quat_from_yaw(math.radians(170)), quat_from_yaw(math.radians(-170)), 0.5)
    assert abs(abs(yaw_from_quat(q)) - math.pi) < 1e-9


def test_chain_static_and_dynamic_and_inverse(buf: TfBuffer) -> None:
    buf.add(tf("map", "odom", 0, [10.0, 0.0, 0.0], math.pi, static=True))
    m = buf.lookup("map", "laser", 3 * S)
    # laser at (0.2, 0, 0.3) in base; base at (2, 4) yaw 90 in odom -> (2, 4.2, 0.3); odom yaw 180 at (10, 0)
    np.testing.assert_allclose(m[:3, 3], [8.0, -4.2, 0.3], atol=1e-12)
    assert yaw_of(m) == pytest.approx(-math.pi / 2, abs=1e-12)
    inv = buf.lookup("laser", "map", 3 * S)
    np.testing.assert_allclose(inv @ m, np.eye(4), atol=1e-12)
    # through a common ancestor: laser seen from a sibling camera
    buf.add_static("base_link", "camera", [0.3, 0.0, 0.25], [0.0, 0.0, 0.0])
    lc = buf.lookup("camera", "laser", 2 * S)
    np.testing.assert_allclose(lc[:3, 3], [-0.1, 0.0, 0.05], atol=1e-12)
    point_laser = np.array([1.0, 0.0, 0.0, 1.0])
    np.testing.assert_allclose(buf.lookup("base_link", "laser", 0) @ point_laser, [1.2, 0.0, 0.3, 1.0])


def test_extrapolation_limit(buf: TfBuffer) -> None:
    np.testing.assert_allclose(buf.lookup("odom", "base_link", 3 * S + 40_000_000)[:3, 3], [2.0, 4.0, 0.0])
    with pytest.raises(TfLookupError, match=r"'base_link'.*'odom'.*3\.100000000 s"):
        buf.lookup("odom", "base_link", 3 * S + 100_000_000)
    with pytest.raises(LookupError, match="before|data for"):
        buf.lookup("odom", "laser", 0)
    assert buf.lookup("base_link", "laser", 123)[0, 3] == pytest.approx(0.2)  # static: any time


def test_unknown_and_unconnected_frames(buf: TfBuffer) -> None:
    with pytest.raises(TfLookupError, match="unknown frame 'nope'"):
        buf.lookup("odom", "nope", S)
    buf.add_static("world", "tag", [0, 0, 0], [0, 0, 0])
    with pytest.raises(TfLookupError, match="not connected"):
        buf.lookup("tag", "laser", S)


def test_bounded_memory_and_late_samples() -> None:
    b = TfBuffer(cache_duration_ns=1 * S)
    for i in range(1000):
        b.add(tf("odom", "base_link", i * 10_000_000, [i * 0.01, 0.0, 0.0], 0.0))
    t, _, _ = b._dynamic["base_link"].view()
    assert len(t) <= 201 and t[-1] == 999 * 10_000_000
    with pytest.raises(TfLookupError):
        b.lookup("odom", "base_link", 0)
    b.add(tf("odom", "base_link", 9_985_000_000, [5.0, 0.0, 0.0], 0.0))  # late sample is inserted in order
    assert b.lookup("odom", "base_link", 9_985_000_000)[0, 3] == pytest.approx(5.0)
    assert b.lookup("odom", "base_link", 9_982_500_000)[0, 3] == pytest.approx(0.5 * (9.98 + 5.0))
