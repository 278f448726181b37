"""The built-in sample: a simulator run generated on first use and cached."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

from graphmap.config import Config

SAMPLE_VERSION = 1
SAMPLE_SEED = 0
SAMPLE_DURATION_S = 120.0


def cache_dir() -> Path:
    """Where generated data is cached: $GRAPHMAP_CACHE, else $XDG_CACHE_HOME/graphmap, else ~/.cache/graphmap."""
    if os.environ.get("GRAPHMAP_CACHE"):
        return Path(os.environ["GRAPHMAP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "graphmap"


def sample_dir() -> Path:
    """Directory of the cached sample (it may not exist yet)."""
    return cache_dir() / f"sample-v{SAMPLE_VERSION}-seed{SAMPLE_SEED}-{SAMPLE_DURATION_S:g}s"


def ensure_sample(config: Config, log=print) -> Path:
    """Path of the sample bag, generating it with the simulator on first use."""
    from graphmap.sim.simulate import simulate

    target = sample_dir()
    marker = target / "bag_path"
    if marker.exists():
        return target / marker.read_text().strip()
    target.parent.mkdir(parents=True, exist_ok=True)
    log(f"generating the built-in sample in {target} (first use only) ...")
    work = Path(tempfile.mkdtemp(prefix=".sample-", dir=target.parent))
    try:
        result = simulate(work / "sim", seed=SAMPLE_SEED, duration_s=SAMPLE_DURATION_S, config=config)
        (work / "sim" / "bag_path").write_text(str(result.bag_path.relative_to(work / "sim")) + "\n")
        if target.exists():  # a half-written or stale copy: replace it
            shutil.rmtree(target)
        os.replace(work / "sim", target)
    finally:
        shutil.rmtree(work, ignore_errors=True)
    return target / marker.read_text().strip()
