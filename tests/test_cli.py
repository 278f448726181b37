"""The CLI end to end on real files: info and run on the Intel log, clear one-line errors."""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from graphmap.cli import main
from graphmap.io.tum import parse_stamp, read_tum

BEFORE_FIRST_KEYFRAME = {"/detections": {"frame before the first keyframe": 1}}


def _skips(report: dict) -> dict:
    """{topic: {reason: count}} of a run's skipped records."""
    return {t: e["skipped"] for t, e in report["topics"].items() if e["skipped"]}


def test_info_reports_intel_scans(intel_raw: Path, capsys):
    assert main(["info", str(intel_raw)]) == 0
    out = capsys.readouterr().out
    scan_line = next(line for line in out.splitlines() if line.startswith("/scan"))
    assert " 910 " in scan_line and "180 beams" in scan_line
    odom_line = next(line for line in out.splitlines() if line.startswith("/odom"))
    assert " 910 " in odom_line


def test_run_on_intel_writes_910_odometry_poses(intel_raw: Path, tmp_path: Path, capsys):
    out = tmp_path / "run"
    assert main(["run", str(intel_raw), "--out", str(out), "--no-progress"]) == 0
    stamps, poses = read_tum(out / "odometry.tum")
    assert len(stamps) == 910
    # the first FLASER line's stamp and odometry triple, read straight from the file
    first = next(line for line in intel_raw.read_text().splitlines() if line.startswith("FLASER")).split()
    n = int(first[1])
    assert stamps[0] == parse_stamp(first[2 + n + 6])
    np.testing.assert_allclose(poses[0], [float(v) for v in first[2 + n + 3 : 2 + n + 6]], atol=1e-6)
    traj_stamps, _ = read_tum(out / "trajectory.tum")
    np.testing.assert_array_equal(traj_stamps, stamps)  # scans and odometry share stamps in this log
    report = json.loads((out / "report.json").read_text())
    assert report["topics"]["/scan"]["read"] == 910
    assert report["topics"]["/odom"]["read"] == 910
    assert report["real_time_factor"] > 1
    assert report["topics"]["/scan"]["median_period_s"] > 1.0  # keyframe log: one scan every ~3 s


def _cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "graphmap.cli", *args], capture_output=True, text=True, timeout=120)


def test_errors_are_one_line_without_traceback(tmp_path: Path, intel_raw: Path):
    missing = _cli("info", str(tmp_path / "nope.mcap"))
    assert missing.returncode == 2
    assert "nope.mcap" in missing.stderr and "Traceback" not in missing.stderr
    assert len(missing.stderr.strip().splitlines()) == 1

    weird = tmp_path / "data.xyz"
    weird.write_text("hello")
    unsupported = _cli("info", str(weird))
    assert unsupported.returncode == 2 and "data.xyz" in unsupported.stderr
    assert "Traceback" not in unsupported.stderr

    bad_key = _cli("run", str(intel_raw), "--set", "semantic.reuse_radius=2")
    assert bad_key.returncode == 2
    assert "semantic.reuse_radius: unknown key" in bad_key.stderr and "Traceback" not in bad_key.stderr


def test_run_without_odometry_names_the_topic(tmp_path: Path):
    log = tmp_path / "scans_only.clf"
    log.write_text("PARAM robot_name test 0.0 host 0.0\n")
    result = _cli("run", str(log), "--out", str(tmp_path / "out"))
    assert result.returncode == 2
    assert "/odom" in result.stderr and "scans_only.clf" in result.stderr
    assert "Traceback" not in result.stderr


def test_sim_then_info_and_run(tmp_path: Path, capsys):
    sim_dir = tmp_path / "sim"
    assert main(["sim", "--out", str(sim_dir), "--seed", "4", "--duration", "8"]) == 0
    assert (sim_dir / "ground_truth.tum").exists() and (sim_dir / "ground_truth.json").exists()
    assert main(["info", str(sim_dir / "sample.mcap")]) == 0
    out = capsys.readouterr().out
    assert "/camera/color/image_raw" in out and "sensor_msgs/msg/LaserScan" in out
    run_dir = tmp_path / "run"
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(run_dir), "--no-progress"]) == 0
    report = json.loads((run_dir / "report.json").read_text())
    truth_stamps, _ = read_tum(sim_dir / "ground_truth.tum")
    odom_stamps, _ = read_tum(run_dir / "odometry.tum")
    np.testing.assert_array_equal(odom_stamps, truth_stamps)  # one pose per /odom message, exact stamps
    assert report["topics"]["/camera/color/image_raw"]["rate_hz"] == pytest.approx(15.0, rel=0.02)
    assert report["topics"]["/scan"]["rate_hz"] == pytest.approx(10.0, rel=0.02)
    # skipped: only the camera frame before the first keyframe (the stages' skips are counted too)
    assert report["records_skipped"] == 1 and _skips(report) == BEFORE_FIRST_KEYFRAME
    traj_stamps, _ = read_tum(run_dir / "trajectory.tum")
    assert len(traj_stamps) > len(odom_stamps)  # odometry stamps plus every scan stamp inside their span
    assert main(["sim", "--out", str(sim_dir)]) == 2  # never overwrites a run
    assert "sim" in capsys.readouterr().err


def test_default_run_uses_the_built_in_sample(tmp_path: Path):
    """The README's first command: `graphmap run` with no source, in a fresh cache and working directory."""
    env = {**os.environ, "GRAPHMAP_CACHE": str(tmp_path / "cache")}
    result = subprocess.run([sys.executable, "-m", "graphmap.cli", "run"], cwd=tmp_path, env=env,
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr
    latest = tmp_path / "runs" / "latest"
    assert latest.is_symlink()
    report = json.loads((latest / "report.json").read_text())
    assert report["records_skipped"] == 1 and _skips(report) == BEFORE_FIRST_KEYFRAME
    assert report["data_duration_s"] > 100
    stamps, poses = read_tum(latest / "odometry.tum")
    assert len(stamps) == report["topics"]["/odom"]["read"] > 5000
    assert "generating the built-in sample" in result.stderr
    # the second run reuses the cached sample
    again = subprocess.run([sys.executable, "-m", "graphmap.cli", "run"], cwd=tmp_path, env=env,
                           capture_output=True, text=True, timeout=300)
    assert again.returncode == 0 and "generating" not in again.stderr
    assert len(list((tmp_path / "runs").iterdir())) == 3  # two runs and the latest link
