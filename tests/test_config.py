"""Configuration: Table I defaults, overrides, and errors that name the key."""

from pathlib import Path

import pytest

from graphmap.config import load_config
from graphmap.errors import ConfigError


def test_defaults_are_the_papers_table_one():
    sem = load_config().semantic
    assert sem.confidence_cutoff == 0.65
    assert sem.merge_radius_m == 0.20
    assert sem.reuse_radius_m == 0.80
    assert (sem.promotion.min_hits, sem.promotion.window_s, sem.promotion.min_mean_score) == (10, 2.0, 0.50)
    assert (sem.depth.min_m, sem.depth.max_m) == (0.3, 5.0)


def test_per_class_cutoff_override():
    sem = load_config(overrides=["semantic.class_cutoffs={person: 0.4}"]).semantic
    assert sem.cutoff("person") == 0.4
    assert sem.cutoff("chair") == 0.65


def test_file_then_set_overrides(tmp_path: Path):
    user = tmp_path / "user.yaml"
    user.write_text("semantic:\n  reuse_radius_m: 1.5\ntopics:\n  scan: /front/scan\n")
    cfg = load_config(user, ["semantic.reuse_radius_m=1.2"])
    assert cfg.semantic.reuse_radius_m == 1.2
    assert cfg.topics.scan == "/front/scan"
    assert cfg.topics.odom == "/odom"  # untouched defaults survive a partial file


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("semantic.reuse_radius=1.0", "semantic.reuse_radius: unknown key"),
        ("semantic.merge_radius_m=wide", "semantic.merge_radius_m"),
        ("semantic.promotion.min_hits=2.5", "semantic.promotion.min_hits"),
        ("semantic.confidence_cutoff=1.5", "semantic.confidence_cutoff"),
        ("semantic.depth.min_m=6", "semantic.depth"),
        ("topics.scan=5", "topics.scan"),
        ("bogus.key=1", "bogus: unknown key"),
        ("semantic.centre.length_scales=[1.1, 1.2]", "semantic.centre.length_scales"),  # no 1.0 (the prior)
        ("semantic.centre.length_scales=[1.0, -1.0]", "semantic.centre.length_scales"),
        ("semantic.centre.width_scales=[0.9, 1.1]", "semantic.centre.width_scales"),  # no 1.0 (the prior)
        ("semantic.centre.priors.refrigerator.round=true", "semantic.centre.priors.refrigerator"),  # a box
    ],
)
def test_bad_values_name_the_key(override: str, named: str):
    with pytest.raises(ConfigError) as err:
        load_config(overrides=[override])
    assert named in str(err.value)


def test_malformed_override_and_file(tmp_path: Path):
    with pytest.raises(ConfigError, match="expected section.key=value"):
        load_config(overrides=["semantic.reuse_radius_m"])
    bad = tmp_path / "bad.yaml"
    bad.write_text("semantic: [1, 2\n")
    with pytest.raises(ConfigError, match="bad.yaml: not valid YAML"):
        load_config(bad)
    with pytest.raises(ConfigError, match="missing.yaml: cannot read"):
        load_config(tmp_path / "missing.yaml")
