"""Shared fixtures: paths into ../shared (always present in CI) and the default config."""

from pathlib import Path

import pytest

from graphmap.config import Config, load_config

SHARED = Path(__file__).resolve().parents[2] / "shared"
INTEL_RAW = SHARED / "data" / "slam" / "intel_kf910_rawodom.clf"


@pytest.fixture(scope="session")
def config() -> Config:
    return load_config()


@pytest.fixture(scope="session")
def intel_raw() -> Path:
    assert INTEL_RAW.exists(), f"{INTEL_RAW} is missing: the tests need ../shared next to the checkout"
    return INTEL_RAW
