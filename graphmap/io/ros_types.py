"""Typestores for ROS 2 (Jazzy) and ROS 1 (Noetic), both with vision_msgs, darknet_ros_msgs (and tf2_msgs)
registered.

vision_msgs is not built into rosbags; its messages are registered from `.msg` text using the
vision_msgs 4.x (ROS 2 Humble+) layout. The ROS 1 store gets the same layout, so a ROS 1 bag written
by graphmap round-trips; a real ROS 1 bag carries its own (1.x) definitions, which AnyReader uses and
`ros_convert` reads by field name.
"""

from __future__ import annotations

from functools import cache

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

VISION_MSGS: dict[str, str] = {
    "vision_msgs/msg/Point2D": "float64 x\nfloat64 y\n",
    "vision_msgs/msg/Pose2D": "vision_msgs/Point2D position\nfloat64 theta\n",
    "vision_msgs/msg/BoundingBox2D": "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
    "vision_msgs/msg/ObjectHypothesis": "string class_id\nfloat64 score\n",
    "vision_msgs/msg/ObjectHypothesisWithPose": (
        "vision_msgs/ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n"
    ),
    "vision_msgs/msg/Detection2D": (
        "std_msgs/Header header\nvision_msgs/ObjectHypothesisWithPose[] results\n"
        "vision_msgs/BoundingBox2D bbox\nstring id\n"
    ),
    "vision_msgs/msg/Detection2DArray": "std_msgs/Header header\nvision_msgs/Detection2D[] detections\n",
}


# darknet_ros's boxes (a common ROS 1 YOLO node), read on the detections topic
DARKNET_MSGS: dict[str, str] = {
    "darknet_ros_msgs/msg/BoundingBox": (
        "float64 probability\nint64 xmin\nint64 ymin\nint64 xmax\nint64 ymax\nint16 id\nstring Class\n"
    ),
    "darknet_ros_msgs/msg/BoundingBoxes": (
        "std_msgs/Header header\nstd_msgs/Header image_header\n"
        "darknet_ros_msgs/BoundingBox[] bounding_boxes\n"
    ),
}

TF2_MSGS: dict[str, str] = {
    "tf2_msgs/msg/TFMessage": "geometry_msgs/TransformStamped[] transforms\n",
}
"""Registered only where the store lacks it (rosbags' ROS 1 Noetic store has no tf2_msgs)."""


def _with_vision(store: Stores) -> Typestore:
    ts = get_typestore(store)
    types = {}
    for name, text in {**VISION_MSGS, **DARKNET_MSGS, **TF2_MSGS}.items():
        if name not in ts.types:
            types.update(get_types_from_msg(text, name))
    ts.register(types)
    return ts


@cache
def ros2_typestore() -> Typestore:
    """ROS 2 Jazzy typestore plus vision_msgs (built once)."""
    return _with_vision(Stores.ROS2_JAZZY)


@cache
def ros1_typestore() -> Typestore:
    """ROS 1 Noetic typestore plus vision_msgs in the 4.x layout (built once)."""
    return _with_vision(Stores.ROS1_NOETIC)
