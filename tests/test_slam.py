"""SLAM end to end on real and simulated data: accuracy against odometry, no false loop closures, offline pass."""

import json
from pathlib import Path

import numpy as np
import pytest

from graphmap.cli import main
from graphmap.evaluation.load import load_series
from graphmap.evaluation.metrics import associate_and_align, ate
from graphmap.evaluation.relations import read_relations, relation_errors
from graphmap.geometry import se2_between
from graphmap.io.g2o import read_g2o
from graphmap.io.map_files import read_map_server
from graphmap.io.tum import read_tum
from graphmap.slam import Slam
from graphmap.trajectory import interpolate_poses

from conftest import SHARED, rewrite_bag
from test_run_recorded_otherwise import _upside_down

SLAM_DATA = SHARED / "data" / "slam"


@pytest.fixture(scope="module")
def intel_short(tmp_path_factory) -> Path:
    """The first 300 scans of the Intel log (about 15 minutes of the run, with several revisits)."""
    lines = [l for l in (SLAM_DATA / "intel_kf910_rawodom.clf").read_text().splitlines() if l.startswith("FLASER")]
    path = tmp_path_factory.mktemp("intel") / "intel_300.clf"
    path.write_text("\n".join(lines[:300]) + "\n")
    return path


@pytest.fixture(scope="module")
def intel_run(intel_short: Path, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("run") / "run"
    assert main(["run", str(intel_short), "--out", str(out), "--no-progress"]) == 0
    return out


def _relation_mean(spec, config) -> tuple[float, int]:
    scored = relation_errors(load_series(spec, config.topics), read_relations(SLAM_DATA / "intel.relations"))
    return scored["stats"]["trans_m"]["mean"], scored["scored"]


def test_intel_relation_error_beats_odometry_by_far(intel_run: Path, config):
    slam, n = _relation_mean(intel_run, config)
    odom, n_odom = _relation_mean(intel_run / "odometry.tum", config)
    assert n == n_odom > 20
    assert slam < 0.03  # the full-log bar is 0.022 m; the design reaches ~0.018
    assert slam < odom / 20
    report = json.loads((intel_run / "report.json").read_text())
    assert report["slam"]["loops_accepted"] > 0
    assert report["slam"]["constraints"]["scan"] > 0.9 * report["slam"]["keyframes"]
    closures = report["slam"]["loop_closures"]  # each accepted closure: when, which keyframe, how far it moved
    assert 0 < len(closures) <= report["slam"]["loops_accepted"]
    kf_stamps, _ = read_tum(intel_run / "keyframes.tum")
    kf_ns = {int(t) for t in kf_stamps}  # read_tum gives int ns
    assert all(min(abs(c["stamp_ns"] - k) for k in kf_ns) < 1_000_000 for c in closures)
    assert [c["stamp_ns"] for c in closures] == sorted(c["stamp_ns"] for c in closures)
    assert all(c["moved_m"] >= 0 for c in closures) and max(c["moved_m"] for c in closures) > 0.001


def test_run_outputs_are_standard_files(intel_run: Path):
    stamps, _ = read_tum(intel_run / "trajectory.tum")
    assert len(stamps) == 300  # one pose per scan and odometry stamp (they coincide in this log)
    kf_stamps, kf_poses = read_tum(intel_run / "keyframes.tum")
    graph = read_g2o(intel_run / "graph.g2o")
    assert len(graph.vertices) == len(kf_stamps)
    np.testing.assert_allclose(np.array([graph.vertices[i] for i in range(len(kf_stamps))])[:, :2], kf_poses[:, :2],
                               atol=1e-6)
    report = json.loads((intel_run / "report.json").read_text())
    assert len(graph.edges) == sum(report["slam"]["constraints"].values())
    raster, resolution, origin = read_map_server(intel_run / "map.yaml")
    assert resolution == 0.05 and (raster == 100).sum() > 1000 and (raster == 0).sum() > 10 * (raster == 100).sum()
    assert (intel_run / "map.png").read_bytes()[:4] == b"\x89PNG"
    assert set(report["timings_s"]) >= {"slam.scan_matching", "slam.graph", "occupancy"}


def test_offline_optimize_of_a_run(intel_run: Path, tmp_path: Path, config, capsys):
    out = tmp_path / "optimized"
    assert main(["optimize", str(intel_run), "--out", str(out)]) == 0
    assert "added by the global pass" in capsys.readouterr().out
    report = json.loads((out / "report.json").read_text())
    assert report["offline"]["loops_added"] >= 0 and report["offline"]["final_cost"] <= report["offline"]["initial_cost"]
    before, _ = _relation_mean(intel_run, config)
    after, _ = _relation_mean(out, config)
    assert after < 1.2 * before  # the global pass never wrecks the map
    assert (out / "map.pgm").exists() and (out / "odometry.tum").exists()


def test_optimize_rejects_what_is_not_a_run(tmp_path: Path, capsys):
    assert main(["optimize", str(tmp_path)]) == 2
    assert "slam_state.npz" in capsys.readouterr().err


def _loop_errors(sim_dir: Path, run_dir: Path) -> np.ndarray:
    """For every loop constraint: how far its measurement is from the true relative pose [m]."""
    gt_stamps, gt_poses = read_tum(sim_dir / "ground_truth.tum")
    kf_stamps, _ = read_tum(run_dir / "keyframes.tum")
    truth = interpolate_poses(gt_stamps, gt_poses, kf_stamps)
    graph = read_g2o(run_dir / "graph.g2o")
    odometry_like = {(e.i, e.j) for e in graph.edges if e.j == e.i + 1}
    loops = [e for e in graph.edges if (e.i, e.j) not in odometry_like]
    return np.array([np.hypot(*(e.measurement - se2_between(truth[e.i], truth[e.j]))[:2]) for e in loops])


@pytest.mark.parametrize("world", ["default", "twin_rooms"])
def test_simulated_loops_are_true_and_beat_odometry(world: str, tmp_path: Path, config):
    sim_dir, run_dir = tmp_path / "sim", tmp_path / "run"
    assert main(["sim", "--out", str(sim_dir), "--world", world, "--duration", "75", "--seed", "3"]) == 0
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run_dir), "--no-progress"]) == 0
    gt = load_series(sim_dir / "ground_truth.tum", config.topics)
    errors = {name: ate(associate_and_align(load_series(path, config.topics), gt, 1_000_000, "none"))["trans"]
              for name, path in (("slam", run_dir), ("odometry", run_dir / "odometry.tum"))}
    rmse = {k: float(np.sqrt(np.mean(v**2))) for k, v in errors.items()}
    assert rmse["slam"] < 0.3 * rmse["odometry"]
    assert rmse["slam"] < 0.05
    loop_err = _loop_errors(sim_dir, run_dir)
    assert len(loop_err) > 0
    assert loop_err.max() < 0.15  # every accepted closure is a true one
    # the odometry's drawn scale error (1.5-2.5 %) is calibrated online against the scans
    true_error = json.loads((sim_dir / "ground_truth.json").read_text())["sensors"]["odometry"]["scale_error"]
    scale = json.loads((run_dir / "report.json").read_text())["slam"]["odometry_scale"]
    assert scale["scale"] == pytest.approx(1 / (1 + true_error), abs=0.004)


def test_batch_rescales_every_odometry_factor_when_asked(tmp_path: Path, config):
    """`slam.odometry_scale.rescale_batch`: the final graph's odometry factors all carry the final scale
    estimate, also those added before it was known (the first 10 m)."""
    sim_dir, run_dir = tmp_path / "sim", tmp_path / "run"
    assert main(["sim", "--out", str(sim_dir), "--duration", "45", "--seed", "2"]) == 0
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run_dir), "--no-progress",
                 "--set", "slam.odometry_scale.rescale_batch=true"]) == 0
    scale = json.loads((run_dir / "report.json").read_text())["slam"]["odometry_scale"]["scale"]
    assert scale != 1.0
    state = np.load(run_dir / "slam_state.npz")
    odo = state["c_kind"][:, 0] == "odometry"
    i, j = state["c_ij"][odo].T
    raw = np.hypot(*se2_between(state["kf_odom"][i], state["kf_odom"][j])[:, :2].T)
    used = np.hypot(*state["c_measurement"][odo][:, :2].T)
    moving = raw > 0.05
    np.testing.assert_allclose(used[moving] / raw[moving], scale, rtol=1e-9)
    # ... and none keeps the scale's uncertainty (prior_std x d along the motion) it had before then
    cov = state["c_covariance"][odo]
    assert np.isfinite(state["c_odom_cov"][odo]).all()
    np.testing.assert_array_equal(cov, state["c_odom_cov"][odo])
    step = raw > 0.4  # keyframe steps (min_travel_m 0.5): the prior would give them a std >= 8 cm along
    assert np.sqrt(cov[step, 0, 0]).max() < 0.5 * config.slam.odometry_scale.prior_std * 0.4
    restored = Slam.load(run_dir / "slam_state.npz", config.slam)  # what `graphmap optimize` resumes from
    assert restored.odometry_scale.scale() == scale
    assert sorted(restored._odometry_raw) == np.flatnonzero(odo).tolist()
    restored._rescale_odometry()  # the same scale again: no factor changes
    np.testing.assert_array_equal([c.measurement for c in restored.graph.constraints], state["c_measurement"])
    gt = load_series(sim_dir / "ground_truth.tum", config.topics)
    err = ate(associate_and_align(load_series(run_dir, config.topics), gt, 1_000_000, "none"))["trans"]
    assert float(np.sqrt(np.mean(err**2))) < 0.05


def test_short_range_lidar_in_plain_corridors_does_not_stall(tmp_path: Path, config):
    """A 270-degree, 10 m LiDAR in the corridor-loop world: in the corridors' middles the scans constrain
    nothing along them. The tracker must then follow odometry there (before, the matcher held the robot
    back against the local map's range edge: 8 m of error after one corridor)."""
    sim_dir, run_dir = tmp_path / "sim", tmp_path / "run"
    assert main(["sim", "--out", str(sim_dir), "--world", "corridor_loop", "--lidar", "ust-10lx",
                 "--duration", "45", "--seed", "1"]) == 0
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run_dir), "--no-progress"]) == 0
    gt = load_series(sim_dir / "ground_truth.tum", config.topics)
    errors = {name: ate(associate_and_align(load_series(path, config.topics), gt, 1_000_000, "none"))["trans"]
              for name, path in (("slam", run_dir), ("odometry", run_dir / "odometry.tum"))}
    assert float(np.max(errors["slam"])) < max(0.3, 1.5 * float(np.max(errors["odometry"])))


def test_optimize_cli_on_a_g2o_file(tmp_path: Path, capsys):
    out = tmp_path / "csail-opt.g2o"
    assert main(["optimize", str(SHARED / "data" / "posegraph" / "CSAIL.g2o"), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "cost of the input guess (the odometry chain)" in text
    final = float(text.split("final cost ")[1].split(",")[0])
    assert final == pytest.approx(20.275, rel=1e-3)
    optimized = read_g2o(out)
    assert len(optimized.vertices) == 1045 and len(optimized.edges) == 1172
    assert main(["optimize", str(tmp_path / "missing.g2o")]) == 2


def test_scans_without_returns_leave_odometry_keyframes(config):
    """A LiDAR that sees nothing in range (an open hall) for a whole loop, then walls: no local map, no
    loop submap to match, odometry keyframes, and tracking once returns come."""
    from graphmap.records import Scan

    slam = Slam(config.slam)
    empty = np.full(360, np.inf, np.float32)
    angles = np.deg2rad(np.arange(360.0) - 180.0)
    walls = (4.0 / np.maximum(np.abs(np.cos(angles)), np.abs(np.sin(angles)))).astype(np.float32)  # a room
    laser = np.zeros(3)
    n_loop = 240  # a 4 m circle at 10 Hz, twice round
    for k in range(n_loop + 40):
        t = 0.1 * k
        a = min(t, 0.1 * n_loop) * 2 * np.pi / 12.0
        odom = np.array([2.0 * np.sin(a), 2.0 - 2.0 * np.cos(a), a]) if k < n_loop else np.zeros(3)
        ranges = empty if k < n_loop else walls
        scan = Scan("/scan", int(t * 1e9) + 1, "laser", -np.pi, np.deg2rad(1.0), 0.1, 30.0, ranges)
        slam.process_scan(scan, odom, None, laser)
    stats = slam.stats
    assert stats.loop_searches > 0 and stats.loops_accepted == 0
    assert stats.loops_rejected.get("no points", 0) == stats.loop_candidates > 0
    assert stats.matches_rejected["no local map"] >= n_loop - 1
    assert stats.matches_valid >= 30 and len(slam.keyframes) > 20


def test_a_sweeping_lidar_is_deskewed(tmp_path: Path, config, capsys):
    """A LiDAR measuring its beams through each 0.1 s revolution (`graphmap sim --lidar-sweep`): with the
    beams moved to the stamp by the odometry the keyframes are about as good as the instantaneous scans'
    twin's; without, several times worse."""
    sims = {}
    for name, extra in (("sweep", ["--lidar-sweep"]), ("still", [])):
        sims[name] = tmp_path / name
        assert main(["sim", "--out", str(sims[name]), "--duration", "25", "--seed", "6", *extra]) == 0
    assert main(["info", str(sims["sweep"] / "sample.mcap")]) == 0
    assert "360 beams, 1.000 deg, -180.0..179.0 deg, swept in 99.7 ms" in capsys.readouterr().out
    # the swept bag as an upside-down LiDAR listing its beams clockwise records it: the beams' times reverse
    # with their order, twice
    flipped = rewrite_bag(sims["sweep"] / "sample.mcap", tmp_path / "flipped", _upside_down)
    rmse = {}
    for name, bag, sets in (("deskewed", "sweep", []), ("raw", "sweep", ["--set", "slam.deskew=false"]),
                            ("still", "still", []), ("flipped", "flipped", [])):
        run = tmp_path / f"run_{name}"
        source = flipped if bag == "flipped" else sims[bag] / "sample.mcap"
        assert main(["run", str(source), "--out", str(run), "--no-progress", *sets]) == 0
        gt = load_series(sims["still" if bag == "still" else "sweep"] / "ground_truth.tum", config.topics)
        err = ate(associate_and_align(load_series(run / "keyframes.tum", config.topics), gt, 1_000_000,
                                      "se2"))["trans"]
        rmse[name] = float(np.sqrt(np.mean(err**2)))
        report = json.loads((run / "report.json").read_text())
        deskewed = 0 if name in ("raw", "still") else report["slam"]["scans"]
        assert report["slam"]["deskewed_scans"] == deskewed
    assert rmse["deskewed"] < 2.0 * rmse["still"] + 0.002  # 4.2 and 2.8 mm when written
    assert rmse["raw"] > 2.0 * rmse["deskewed"]  # 14.1 mm
    assert rmse["flipped"] == pytest.approx(rmse["deskewed"], abs=2e-4)
    # the keyframes' de-skewed beams keep their own bearings through the saved state (`graphmap optimize`)
    restored = Slam.load(tmp_path / "run_deskewed" / "slam_state.npz", config.slam)
    scan = restored.keyframes[-1].scan
    assert scan.beam_angles is not None and scan.time_increment == 0.0
    uniform = scan.angle_min + scan.angle_increment * np.arange(len(scan.ranges))
    assert 0 < np.abs(scan.angles - uniform).max() < 0.1
    still = Slam.load(tmp_path / "run_still" / "slam_state.npz", config.slam)
    assert still.keyframes[-1].scan.beam_angles is None
