"""`graphmap bench`: the relation metric reproduces the Freiburg reference values, ATE/RPE agree with evo."""

import json
from pathlib import Path

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.core import sync as evo_sync
from evo.core.trajectory import PoseTrajectory3D

from graphmap.cli import main
from graphmap.errors import GraphmapError, InputError
from graphmap.evaluation.bench import BenchOptions, score_estimate
from graphmap.evaluation.load import load_series
from graphmap.evaluation.metrics import associate_and_align, ate, rpe
from graphmap.evaluation.poses import PoseSeries, planar, se3_from_quaternions
from graphmap.evaluation.relations import read_relations
from graphmap.geometry import quat_from_rpy
from graphmap.io.tum import format_stamp, write_tum

from conftest import SHARED

SLAM = SHARED / "data" / "slam"


def test_relations_reproduce_reference_values(config):
    relations = read_relations(SLAM / "intel.relations")
    assert len(relations) == 2984
    opts = BenchOptions()
    gm = score_estimate(load_series(SLAM / "intel_kf910_gmapping.clf", config.topics), None, relations, opts)
    rel = gm.summary["relations"]
    assert rel["scored"] == 97 and rel["unassociated"] == 2984 - 97
    assert round(rel["trans_m"]["mean"], 4) == 0.0360 and round(rel["trans_m"]["std_sample"], 4) == 0.0262
    assert round(rel["rot_deg"]["mean"], 3) == 0.558 and round(rel["rot_deg"]["std_sample"], 3) == 0.851
    raw = score_estimate(load_series(SLAM / "intel_kf910_rawodom.clf", config.topics), None, relations, opts)
    rel = raw.summary["relations"]
    assert rel["scored"] == 97
    assert round(rel["trans_m"]["mean"], 2) == 3.25 and round(rel["trans_m"]["std_sample"], 2) == 7.24
    assert round(rel["rot_deg"]["mean"], 1) == 17.1 and round(rel["rot_deg"]["std_sample"], 1) == 34.7


def _synthetic_pair(seed: int = 3) -> tuple[PoseSeries, PoseSeries]:
    """A wavy 3D ground truth at 20 Hz and a drifting, noisy estimate at jittered 30 Hz stamps."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, 60, 0.05)
    pos = np.c_[5 * np.sin(t / 8), 3 * np.sin(t / 5) + t / 10, 0.3 * np.sin(t / 3)]
    quat = np.array([quat_from_rpy(0.05 * np.sin(a), 0.04 * np.cos(a / 2), a / 4) for a in t])
    gt = PoseSeries("gt", (t * 1e9).astype(np.int64) + 1_600_000_000_000_000_000, se3_from_quaternions(pos, quat))
    te = np.sort(rng.uniform(0.5, 59.5, 1500))
    pe = np.c_[5 * np.sin(te / 8), 3 * np.sin(te / 5) + te / 10, 0.3 * np.sin(te / 3)] * 1.02
    pe += np.cumsum(rng.normal(0, 0.01, pe.shape), axis=0) + 1.5
    qe = np.array([quat_from_rpy(0.05 * np.sin(a) + 0.01, 0.04 * np.cos(a / 2), a / 4 + 0.3 + 0.002 * a) for a in te])
    est = PoseSeries("est", (te * 1e9).astype(np.int64) + 1_600_000_000_000_000_000, se3_from_quaternions(pe, qe))
    return est, gt


def _evo(series: PoseSeries) -> PoseTrajectory3D:
    return PoseTrajectory3D(poses_se3=list(series.poses), timestamps=series.stamps_ns / 1e9)


def _evo_pair(est: PoseSeries, gt: PoseSeries, scale: bool):
    ref, e = evo_sync.associate_trajectories(_evo(gt), _evo(est), max_diff=0.01)
    e.align(ref, correct_scale=scale)
    return ref, e


def _assert_stats_match(ours: np.ndarray, evo_metric) -> None:
    theirs = evo_metric.get_all_statistics()
    assert len(ours) == len(evo_metric.error)
    for key, value in [("rmse", np.sqrt(np.mean(ours**2))), ("mean", ours.mean()), ("median", np.median(ours)),
                       ("std", ours.std()), ("max", ours.max()), ("min", ours.min())]:
        assert value == pytest.approx(theirs[key], abs=1e-6), key


@pytest.mark.parametrize("scale", [False, True])
def test_ate_and_rpe_agree_with_evo_on_3d_pair(scale: bool):
    est, gt = _synthetic_pair()
    pair = associate_and_align(est, gt, 10_000_000, "se3", scale)
    ref_evo, est_evo = _evo_pair(est, gt, scale)
    assert len(pair.ref) == ref_evo.num_poses > 300
    ours = ate(pair)
    for relation, key, conv in [(evo_metrics.PoseRelation.translation_part, "trans", 1.0),
                                (evo_metrics.PoseRelation.rotation_angle_deg, "rot", np.degrees(1.0))]:
        ape = evo_metrics.APE(relation)
        ape.process_data((ref_evo, est_evo))
        _assert_stats_match(ours[key] * conv, ape)
    for delta, unit, evo_unit in [(2.0, "m", evo_metrics.Unit.meters), (7, "f", evo_metrics.Unit.frames)]:
        ours_rpe = rpe(pair, delta, unit)
        for relation, key, conv in [(evo_metrics.PoseRelation.translation_part, "trans", 1.0),
                                    (evo_metrics.PoseRelation.rotation_angle_deg, "rot", np.degrees(1.0))]:
            theirs = evo_metrics.RPE(relation, delta=delta, delta_unit=evo_unit, all_pairs=False,
                                     pairs_from_reference=True)
            theirs.process_data((ref_evo, est_evo))
            _assert_stats_match(ours_rpe[key] * conv, theirs)


def test_ate_agrees_with_evo_on_intel_pair(config, tmp_path: Path):
    """The real pair: GMapping's poses as reference, raw odometry as estimate, both through TUM files."""
    files = {}
    for name in ("gmapping", "rawodom"):
        series = load_series(SLAM / f"intel_kf910_{name}.clf", config.topics)
        files[name] = tmp_path / f"{name}.tum"
        write_tum(files[name], series.stamps_ns, planar(series.poses))
    gt, est = load_series(files["gmapping"], config.topics), load_series(files["rawodom"], config.topics)
    pair = associate_and_align(est, gt, 10_000_000, "se3", False)
    ref_evo, est_evo = _evo_pair(est, gt, False)
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((ref_evo, est_evo))
    _assert_stats_match(ate(pair)["trans"], ape)
    se2 = associate_and_align(est, gt, 10_000_000, "se2", False)
    np.testing.assert_allclose(ate(se2)["trans"], ate(pair)["trans"], atol=1e-6)  # planar: SE(2) == SE(3)
    itself = ate(associate_and_align(gt, gt, 10_000_000, "se3", False))
    assert itself["trans"].max() < 1e-6 and itself["rot"].max() < 1e-6


def _write_tum_lines(path: Path, lines: list[str]) -> Path:
    path.write_text("\n".join(lines) + "\n")
    return path


def test_bad_inputs_name_file_and_line(tmp_path: Path, config):
    ok = [f"{format_stamp(i * 100_000_000)} {i * 0.1} 0 0 0 0 0 1" for i in range(20)]
    bad = _write_tum_lines(tmp_path / "bad.tum", ok[:5] + ["0.55 1.0 zero 0 0 0 0 1"] + ok[6:])
    with pytest.raises(InputError, match=r"bad.tum:6: unparsable number"):
        load_series(bad, config.topics)
    nan = _write_tum_lines(tmp_path / "nan.tum", ok[:3] + ["0.35 nan 0 0 0 0 0 1"])
    with pytest.raises(InputError, match=r"nan.tum:4: NaN"):
        load_series(nan, config.topics)
    single = load_series(_write_tum_lines(tmp_path / "one.tum", ok[:1]), config.topics)
    full = load_series(_write_tum_lines(tmp_path / "full.tum", ok), config.topics)
    with pytest.raises(GraphmapError, match="1 poses associated"):
        associate_and_align(single, full, 10_000_000)
    later = _write_tum_lines(tmp_path / "later.tum", [f"{1000 + i}.0 0 0 0 0 0 0 1" for i in range(20)])
    with pytest.raises(GraphmapError, match="no timestamp overlap"):
        associate_and_align(load_series(later, config.topics), full, 10_000_000)
    rel = tmp_path / "r.relations"
    rel.write_text("1.0 2.0 0 0 0 0 0 0\n1.0 2.0 0 0 0\n")
    with pytest.raises(InputError, match=r"r.relations:2: expected 8 fields"):
        read_relations(rel)


def test_cli_compares_several_estimates(tmp_path: Path, capsys):
    json_out, plots = tmp_path / "bench.json", tmp_path / "plots"
    rc = main(["bench", str(SLAM / "intel_kf910_rawodom.clf"), str(SLAM / "intel_kf910_gmapping.clf"),
               "--relations", str(SLAM / "intel.relations"), "--json", str(json_out), "--plot", str(plots)])
    assert rc == 0
    out = capsys.readouterr().out
    assert "97/2984" in out and "0.0360 ± 0.0262" in out and "3.2496 ± 7.2396" in out
    assert "2887 have a stamp with no pose" in out
    results = json.loads(json_out.read_text())["results"]
    assert [r["relations"]["scored"] for r in results] == [97, 97]
    pngs = sorted(p.name for p in plots.glob("*.png"))
    assert len(pngs) == 4 and all((plots / p).stat().st_size > 5000 for p in pngs)


def test_cli_bench_errors_are_one_line(tmp_path: Path, capsys):
    bad = _write_tum_lines(tmp_path / "bad.tum", ["0.0 0 0 0 0 0 0 1", "garbage line"])
    assert main(["bench", str(bad), "--gt", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "bad.tum:2" in err and len(err.strip().splitlines()) == 1
    assert main(["bench", str(bad)]) == 2
    assert "--gt" in capsys.readouterr().err


def test_every_trajectory_format_loads_the_same_poses(tmp_path: Path, config):
    """TUM file, KITTI file, run directory and bag topic of one simulated run give the same poses."""
    sim_dir, run_dir = tmp_path / "sim", tmp_path / "run"
    assert main(["sim", "--out", str(sim_dir), "--duration", "6", "--seed", "2"]) == 0
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run_dir), "--no-progress"]) == 0
    from_bag = load_series(f"{sim_dir / 'sample.mcap'}:/odom", config.topics)
    from_tum = load_series(run_dir / "odometry.tum", config.topics)
    from_run = load_series(run_dir, config.topics)  # its trajectory.tum: odometry plus scan stamps
    np.testing.assert_array_equal(from_bag.stamps_ns, from_tum.stamps_ns)
    np.testing.assert_allclose(from_bag.poses, from_tum.poses, atol=1e-6)
    assert set(from_tum.stamps_ns) <= set(from_run.stamps_ns)
    kitti = tmp_path / "poses.txt"
    kitti.write_text("".join(" ".join(f"{v:.9f}" for v in p[:3].ravel()) + "\n" for p in from_tum.poses))
    from_kitti = load_series(kitti, config.topics)
    assert from_kitti.indexed and len(from_kitti) == len(from_tum)
    np.testing.assert_allclose(from_kitti.poses, from_tum.poses, atol=1e-6)
    with pytest.raises(GraphmapError, match="KITTI"):
        associate_and_align(from_kitti, from_tum, 10_000_000)
    with pytest.raises(InputError, match="no topic /nope"):
        load_series(f"{sim_dir / 'sample.mcap'}:/nope", config.topics)
    with pytest.raises(InputError, match="needs a topic"):
        load_series(sim_dir / "sample.mcap", config.topics)
    # odometry against the simulator's ground truth: the drift the simulator was built with (1-3 %)
    gt = load_series(sim_dir / "ground_truth.tum", config.topics)
    score = score_estimate(from_run, gt, None, BenchOptions(align="none", segments_m=(2.0,)))
    assert score.summary["ate"]["associated"] == len(gt)
    assert 0.0 < score.summary["drift"]["trans_pct"] < 6.0
