"""A walking body that rolls and pitches: the simulator turns the camera with it and reports the attitude in
the odometry; the pipeline turns the camera by that attitude before anything else sees it."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.errors import GraphmapError
from graphmap.geometry import quat_from_rpy, tilt_matrix
from graphmap.sim import Simulation, default_world
from graphmap.sim.sensors import BodySway
from graphmap.sim.simulate import SimParams
from graphmap.sim.tilted import pixel_rays

from test_sim_tilted import _static_eval

SWAY_DEG = 10.0  # a hard gait: the effect of ignoring it stands clear of a short run's noise


def test_the_sway_peaks_at_its_amplitude_and_the_odometry_reports_it():
    sway = BodySway(amplitude_rad=np.deg2rad(3.0))
    sim = Simulation(default_world(6), load_config(), 20.0, 6, SimParams(sway=sway))
    roll, pitch = sway.attitude(np.linspace(0.0, 60.0, 20001), sim.sway_phases)
    for angle in (roll, pitch):
        assert np.abs(angle).max() <= np.deg2rad(3.0) + 1e-12 and np.abs(angle).max() > np.deg2rad(2.0)
    assert np.std(np.diff(roll)) > 0 and abs(np.corrcoef(roll, pitch)[0, 1]) < 0.5
    assert np.all(np.abs(sim.attitude_bias) < np.deg2rad(1.0))
    odom, tf = sim.odometry(100)
    true = np.array(sim.true_attitude(odom.stamp_ns))
    np.testing.assert_allclose([odom.roll, odom.pitch], true + sim.attitude_bias, atol=1e-12)
    np.testing.assert_allclose(tf.transforms[0].rotation, quat_from_rpy(odom.roll, odom.pitch, odom.yaw),
                               atol=1e-12)
    level = Simulation(default_world(6), load_config(), 20.0, 6)
    assert level.true_attitude(odom.stamp_ns) == (0.0, 0.0) and not level.attitude_bias.any()
    with pytest.raises(GraphmapError, match="body sway"):
        Simulation(default_world(6), load_config(), 20.0, 6, SimParams(sway=BodySway(np.deg2rad(20.0))))


def test_the_camera_turns_with_the_body():
    """The floor in the lower rows of a swaying camera's depth lies at z = 0 through the body's attitude; the
    unturned pose puts it off the floor."""
    sim = Simulation(default_world(6), load_config(), 20.0, 6,
                     SimParams(sway=BodySway(amplitude_rad=np.deg2rad(SWAY_DEG))))
    i = next(i for i in range(len(sim.camera_stamps))
             if max(np.abs(sim.true_attitude(int(sim.camera_stamps[i])))) > np.deg2rad(6.0))
    frame = sim.camera_frame(i)
    turned = sim.map_to_optical(frame.info.stamp_ns)
    roll, pitch = sim.true_attitude(frame.info.stamp_ns)
    base = turned @ np.linalg.inv(sim.mounting.base_to_optical)
    unturned = base @ np.linalg.inv(tilt_matrix(roll, pitch)) @ sim.mounting.base_to_optical
    floor = frame.depth.depth_m[-10:]
    for pose, expect_on_floor in ((turned, True), (unturned, False)):
        rays = pixel_rays(pose, sim.params.camera)[-10:]
        z = pose[2, 3] + floor * rays[:, :, 2]
        assert (np.median(np.abs(z[floor > 0])) < 0.02) == expect_on_floor


@pytest.fixture(scope="module")
def swaying_sim(tmp_path_factory) -> Path:
    """The shared 20 s sim's seed and world, the body swaying up to SWAY_DEG."""
    from graphmap.cli import main

    out = tmp_path_factory.mktemp("sway") / "sim"
    args = ["--duration", "20", "--seed", "6", "--body-sway", str(SWAY_DEG)]
    assert main(["sim", "--out", str(out), *args]) == 0
    return out


def _run_and_eval(sim: Path, out: Path, *overrides: str) -> tuple[dict, dict]:
    from graphmap.cli import main

    args = [a for o in overrides for a in ("--set", o)]
    assert main(["run", str(sim / "sample.mcap"), "--out", str(out), "--no-progress", *args]) == 0
    return _static_eval(out, sim), json.loads((out / "report.json").read_text())


def test_a_swaying_body_s_objects_are_mapped_through_its_attitude(swaying_sim: Path, sim_dir: Path,
                                                                   sim_run: Path, tmp_path: Path):
    """The shared sim's run again with the body swaying: turned by the odometry's attitude, the camera maps
    every object the level run found, none falsely, within 5 mm of the level run's RMSE (0.032 vs 0.034 m);
    by its static transform alone, 5 mm worse than that (0.043 m)."""
    level = _static_eval(sim_run, sim_dir)
    swaying, report = _run_and_eval(swaying_sim, tmp_path / "run")
    attitude = report["semantic"]["camera"]["body_attitude"]
    assert attitude["enabled"] and attitude["frames"] > 250 and attitude["ignored_frames"] == 0
    assert attitude["max_tilt_deg"] == pytest.approx(SWAY_DEG, abs=1.0)
    assert {m["true_id"] for m in level["matches"]} <= {m["true_id"] for m in swaying["matches"]}
    overall = swaying["overall"]
    assert overall["fp"] == 0 and overall["duplicates"] == 0 and overall["f1"] >= 0.95
    assert overall["rmse_m"] <= level["overall"]["rmse_m"] + 0.005
    static_only, report = _run_and_eval(swaying_sim, tmp_path / "static", "semantic.body_attitude=false")
    assert report["semantic"]["camera"]["body_attitude"]["frames"] == 0
    assert static_only["overall"]["rmse_m"] >= overall["rmse_m"] + 0.005
