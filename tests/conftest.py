"""Shared fixtures: paths into ../shared (always present in CI), the default config, a short simulated run;
and a helper that rewrites a bag record by record."""

from collections.abc import Callable
from pathlib import Path

import pytest

from graphmap.config import Config, load_config
from graphmap.records import Record

SHARED = Path(__file__).resolve().parents[2] / "shared"
INTEL_RAW = SHARED / "data" / "slam" / "intel_kf910_rawodom.clf"


@pytest.fixture(scope="session")
def config() -> Config:
    return load_config()


@pytest.fixture(scope="session")
def intel_raw() -> Path:
    assert INTEL_RAW.exists(), f"{INTEL_RAW} is missing: the tests need ../shared next to the checkout"
    return INTEL_RAW


@pytest.fixture(scope="session")
def sim_dir(tmp_path_factory) -> Path:
    """A 20 s `graphmap sim` run (seed 6): sample.mcap, ground_truth.json."""
    from graphmap.cli import main

    out = tmp_path_factory.mktemp("sim") / "sim"
    assert main(["sim", "--out", str(out), "--duration", "20", "--seed", "6"]) == 0
    return out


@pytest.fixture(scope="session")
def sim_run(sim_dir: Path, tmp_path_factory) -> Path:
    """`graphmap run` of `sim_dir`'s bag with the defaults (read it, do not change it)."""
    from graphmap.cli import main

    out = tmp_path_factory.mktemp("run") / "run"
    assert main(["run", str(sim_dir / "sample.mcap"), "--out", str(out), "--no-progress"]) == 0
    return out


def rewrite_bag(src: Path, out: Path, change: Callable[[Record], list[Record]], fmt: str = "mcap") -> Path:
    """A copy of the bag `src` as `out` (`fmt`: mcap, sqlite3, ros1) with every record replaced by the
    records `change` returns for it."""
    from graphmap.io.bag_writer import BagWriter
    from graphmap.io.source import open_source

    topics = load_config().topics
    with BagWriter(out, fmt, topics) as w:
        for rec in open_source(src, topics).records():
            for new in change(rec):
                w.write(new)
    return out
