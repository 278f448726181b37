"""darknet_ros's BoundingBoxes on the detections topic: boxes from their pixel edges, stamped with the image
they are of."""

from __future__ import annotations

import json
from pathlib import Path

from graphmap.cli import main
from graphmap.config import load_config
from graphmap.io.bag_writer import BagWriter
from graphmap.io.ros_convert import DARKNET_BOXES, header
from graphmap.io.source import open_source
from graphmap.records import Detections

from test_sim_tilted import _static_eval

T = load_config().topics
LATENCY_NS = 60_000_000  # darknet_ros stamps `header` when it publishes, this long after the image


def darknet_boxes(ts, dets: Detections):
    """darknet_ros's message of a frame's detections: integer pixel edges, `header` stamped late."""
    box_type = ts.types["darknet_ros_msgs/msg/BoundingBox"]
    boxes = []
    for d in dets.detections:
        edges = (d.cx - d.w / 2, d.cy - d.h / 2, d.cx + d.w / 2, d.cy + d.h / 2)
        x0, y0, x1, y1 = (int(round(v)) for v in edges)
        boxes.append(box_type(probability=d.score, xmin=x0, ymin=y0, xmax=x1, ymax=y1, id=0,
                              Class=d.class_id))
    late = header(ts, dets.stamp_ns + LATENCY_NS, "detection")
    return ts.types[DARKNET_BOXES](header=late, image_header=header(ts, dets.stamp_ns, dets.frame_id),
                                   bounding_boxes=boxes)


def test_darknet_boxes_map_the_objects_of_vision_msgs_detections(sim_dir: Path, sim_run: Path,
                                                                   tmp_path: Path):
    """The shared sim's bag (ROS 1) with its detections as darknet_ros boxes (integer edges) stamped late:
    read at their image's stamp, they map the same objects, within 5 mm RMSE; the topic's detail says
    so."""
    bag, image_stamps = tmp_path / "darknet.bag", set()
    with BagWriter(bag, "ros1", T) as w:
        for rec in open_source(sim_dir / "sample.mcap", T).records():
            if isinstance(rec, Detections):
                image_stamps.add(rec.stamp_ns)
                msg = darknet_boxes(w.ts, rec)
                w.write_message(T.detections, DARKNET_BOXES, rec.stamp_ns + LATENCY_NS, msg)
            else:
                w.write(rec)
    src = open_source(bag, T)
    assert {s.topic: s.detail for s in src.summary()}[T.detections].startswith("darknet_ros boxes, ")
    read = [r for r in src.records() if isinstance(r, Detections)]
    assert {r.stamp_ns for r in read} == image_stamps  # the image's stamp, not the late `header`
    assert {r.frame_id for r in read} == {"camera_color_optical_frame"}
    assert main(["run", str(bag), "--out", str(tmp_path / "run"), "--no-progress"]) == 0
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["topics"][T.detections]["msgtype"] == DARKNET_BOXES
    base, got = _static_eval(sim_run, sim_dir), _static_eval(tmp_path / "run", sim_dir)
    assert {m["true_id"] for m in got["matches"]} == {m["true_id"] for m in base["matches"]}
    assert got["overall"]["fp"] == 0 and got["overall"]["duplicates"] == 0
    assert abs(got["overall"]["rmse_m"] - base["overall"]["rmse_m"]) < 0.005
