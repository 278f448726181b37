"""The CLI end to end on real files: info and run on the Intel log, clear one-line errors."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np

from graphmap.cli import main
from graphmap.io.tum import parse_stamp, read_tum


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
