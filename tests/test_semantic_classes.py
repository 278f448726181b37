"""Class labels onto the settings' vocabulary: names, numeric ids, aliases; config, report and eval alike."""

import json
from dataclasses import replace
from pathlib import Path

import pytest

from graphmap.cli import main
from graphmap.config import load_config
from graphmap.errors import ConfigError
from graphmap.evaluation.objects import normalise_class
from graphmap.records import Detection, Detections
from graphmap.semantic.classes import COCO80, ClassVocabulary, canonical_class
from graphmap.semantic.objects import objects_from_json

from conftest import rewrite_bag

ALIASES = load_config().semantic.class_aliases


def test_labels_are_normalised_and_mapped_onto_coco_names():
    assert canonical_class("Dining_Table") == "dining table"
    assert canonical_class("  TV-Monitor ", ALIASES) == "tv"
    assert canonical_class("diningtable", ALIASES) == "dining table"
    assert canonical_class("sofa", ALIASES) == "couch"
    assert canonical_class("sofa") == "sofa"  # no alias table, no renaming
    assert canonical_class("56", ALIASES, COCO80) == "chair"
    assert canonical_class("56", ALIASES) == "56"  # an id without a name list stays the id
    assert canonical_class("80", ALIASES, COCO80) == "80"  # outside the list
    assert canonical_class("1", ALIASES, ["shelf", "Sofa"]) == "couch"  # a user's list, then the aliases


def test_vocabulary_relabels_a_frame_and_counts_what_it_did():
    vocab = ClassVocabulary(ALIASES, "coco80")
    frame = Detections("/detections", 5, "cam", (Detection("sofa", 0.9, 1, 2, 3, 4),
                                                  Detection("62", 0.8, 1, 2, 3, 4),
                                                  Detection("chair", 0.7, 1, 2, 3, 4),
                                                  Detection("123", 0.7, 1, 2, 3, 4)))
    out = vocab.relabel(frame)
    assert [d.class_id for d in out.detections] == ["couch", "tv", "chair", "123"]
    assert out.detections[0].score == 0.9 and out.stamp_ns == 5 and out.frame_id == "cam"
    assert vocab.summary() == {"renamed": {"sofa -> couch": 1, "62 -> tv": 1}, "unnamed_ids": {"123": 1}}
    same = Detections("/detections", 6, "cam", (Detection("chair", 0.7, 1, 2, 3, 4),))
    assert vocab.relabel(same) is same


def test_config_class_keys_take_the_same_names():
    cfg = load_config(overrides=["semantic.class_cutoffs={Sofa: 0.8, TV_Monitor: 0.7}",
                                 "semantic.dynamic_classes=[Person, dog, person]",
                                 "semantic.classes=[Dining-Table]",
                                 "semantic.centre.priors={Sofa: {length: 2.4, width: 1.0}}",
                                 "semantic.class_aliases={Big_Table: dining table}"]).semantic
    assert cfg.cutoff("couch") == 0.8 and cfg.cutoff("tv") == 0.7 and cfg.cutoff("chair") == 0.65
    assert cfg.dynamic_classes == ["person", "dog"] and cfg.classes == ["dining table"]
    assert cfg.prior("couch").length == 2.4  # the user's key, given as an alias, wins over the default's
    assert cfg.class_aliases["big table"] == "dining table" and cfg.class_aliases["sofa"] == "couch"
    for bad, field in (("semantic.class_names=voc", "class_names"),
                       ("semantic.class_aliases=[1]", "class_aliases"),
                       ("semantic.class_aliases={sofa: 3}", "class_aliases.sofa")):
        with pytest.raises(ConfigError, match=f"semantic.{field}"):
            load_config(overrides=[bad])


def test_a_user_file_adds_aliases_and_keeps_a_name_by_mapping_it_to_itself():
    cfg = load_config(overrides=["semantic.class_aliases={sofa: sofa, Armchair: chair}"]).semantic
    vocab = ClassVocabulary(cfg.class_aliases)
    assert [vocab.canonical(c) for c in ("sofa", "armchair", "tvmonitor")] == ["sofa", "chair", "tv"]


def test_evaluation_compares_classes_by_the_same_names():
    assert normalise_class("Sofa") == normalise_class("couch") == "couch"
    assert normalise_class("pottedplant") == "potted plant"


COCO_INDEX = {name: str(i) for i, name in enumerate(COCO80)}
VOC_NAMES = {"couch": "sofa", "dining table": "diningtable", "tv": "tvmonitor", "potted plant": "pottedplant"}


def _relabelled(label):
    """A record's change for `rewrite_bag`: every detection's class given as `label(class)`."""
    def change(rec):
        if isinstance(rec, Detections):
            dets = tuple(replace(d, class_id=label(d.class_id)) for d in rec.detections)
            rec = replace(rec, detections=dets)
        return [rec]
    return change


def _objects(run: Path) -> list[tuple[str, float, float]]:
    return sorted((o.class_id, round(o.x, 9), round(o.y, 9))
                  for o in objects_from_json(json.loads((run / "objects.json").read_text())))


def test_a_bag_labelled_with_voc_names_and_coco_indices_maps_the_same_objects(sim_dir: Path, sim_run: Path,
                                                                             tmp_path: Path, capsys):
    """VOC names and COCO index strings on /detections, with `class_names: coco80`, give the objects of the
    COCO-named bag, bit for bit (the priors, cutoffs and dynamic class apply); without the name list the
    ids stay ids and the report counts them."""
    sim_bag = sim_dir / "sample.mcap"
    voc_or_index = _relabelled(lambda c: VOC_NAMES.get(c, COCO_INDEX.get(c, c)))
    relabel = rewrite_bag(sim_bag, tmp_path / "voc.bag", voc_or_index, "ros1")
    runs, printed = {"coco": sim_run}, {}
    coco80 = ["--set", "semantic.class_names=coco80"]
    for name, bag, extra in (("voc", relabel, coco80), ("ids", relabel, [])):
        runs[name] = tmp_path / name
        capsys.readouterr()
        assert main(["run", str(bag), "--out", str(runs[name]), "--no-progress", *extra]) == 0
        printed[name] = capsys.readouterr().out
    assert "semantic.class_names" not in printed["voc"] and "numeric ids" in printed["ids"]
    assert "set semantic.class_names" in printed["ids"]
    coco = _objects(runs["coco"])
    assert len(coco) >= 3 and {"couch", "dining table"} & {c for c, _, _ in coco}
    assert _objects(runs["voc"]) == coco
    labels = json.loads((runs["voc"] / "report.json").read_text())["semantic"]["class_labels"]
    assert labels["unnamed_ids"] == {} and labels["renamed"].get("sofa -> couch", 0) > 0
    assert any(k.startswith(COCO_INDEX["chair"] + " -> chair") for k in labels["renamed"])
    most = max(labels["renamed"], key=labels["renamed"].get)  # the console shows the most frequent ones
    assert f"classes: {most} ({labels['renamed'][most]})" in printed["voc"]
    ids = json.loads((runs["ids"] / "report.json").read_text())["semantic"]["class_labels"]
    assert ids["unnamed_ids"].get(COCO_INDEX["chair"], 0) > 0
    assert {c for c, _, _ in _objects(runs["ids"])} & {COCO_INDEX["chair"], COCO_INDEX["potted plant"]}
