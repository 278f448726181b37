"""Typed, validated configuration.

`config/default.yaml` holds every default (the paper's Table I values for the
semantic layer). A user file given with `--config` and repeatable `--set
section.key=value` overrides are merged on top. Unknown keys and wrong types are
errors that name the key.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Literal

import yaml
from pydantic import (BaseModel, ConfigDict, Field, ValidationError, ValidationInfo, field_validator,
                      model_validator)

from graphmap.errors import ConfigError
from graphmap.records import frame_name
from graphmap.semantic.classes import canonical_class, index_names, tidy_class_name

DEFAULT_CONFIG = Path(__file__).resolve().parent.parent / "config" / "default.yaml"


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", strict=True, frozen=True)


class Topics(_Section):
    """Input topic names (ROS 2 names of the input contract)."""

    scan: str
    odom: str
    tf: str
    tf_static: str
    color_image: str
    camera_info: str
    depth_image: str
    detections: str
    # a depth camera's own depth (read where `depth_image`, aligned to colour, is absent: registered to
    # colour) and its intrinsics
    depth_unaligned: str = "/camera/depth/image_rect_raw"
    depth_camera_info: str = "/camera/depth/camera_info"


class Frames(_Section):
    """REP-105 frame names."""

    map: str
    odom: str
    base_link: str
    laser: str
    camera_link: str
    camera_optical: str

    @field_validator("*")
    @classmethod
    def _tf2_name(cls, value: str) -> str:
        return frame_name(value)


class StaticTransform(_Section):
    """Pose of `child` in `parent`: translation [m] and roll/pitch/yaw [rad]."""

    parent: str
    child: str
    xyz: list[float] = Field(min_length=3, max_length=3)
    rpy: list[float] = Field(min_length=3, max_length=3)

    @field_validator("parent", "child")
    @classmethod
    def _tf2_name(cls, value: str) -> str:
        return frame_name(value)


class Promotion(_Section):
    """Promotion gate of a short-term candidate to a confirmed object (Table I)."""

    min_hits: int = Field(ge=1)
    window_s: float = Field(gt=0)
    min_mean_score: float = Field(ge=0, le=1)


class DepthGate(_Section):
    """Valid depth interval and the patch the robust depth is taken from."""

    min_m: float = Field(gt=0)
    max_m: float = Field(gt=0)
    patch_px: int = Field(ge=1)

    @model_validator(mode="after")
    def _ordered(self) -> DepthGate:
        if self.min_m >= self.max_m:
            raise ValueError(f"min_m ({self.min_m}) must be below max_m ({self.max_m})")
        return self


class SizePrior(_Section):
    """Typical footprint of a class [m]: `length` >= `width` (horizontal extents of its bounding box)."""

    length: float = Field(gt=0)
    width: float = Field(gt=0)
    round: bool = False  # a circular footprint (a plant's pot): its radius is measured from the box's extent
    box: bool = False  # a solid box (a refrigerator): flat faces, placed as a rectangle even when near square

    @model_validator(mode="after")
    def _ordered(self) -> SizePrior:
        if self.width > self.length:
            raise ValueError(f"width ({self.width}) must not exceed length ({self.length})")
        if self.round and self.box:
            raise ValueError("a prior is round or a box, not both")
        return self


class Centre(_Section):
    """Object-centre estimation (graphmap mode): nearest-surface depth in the box, pushed back along the
    viewing ray by the class size prior (`semantic/centre.py`)."""

    enabled: bool
    priors: dict[str, SizePrior]  # per COCO class; classes without one use `default_prior`
    default_prior: SizePrior
    box_core: float = Field(gt=0, le=1)  # central fraction of the box (each axis) whose depths are used
    surface_band_m: float = Field(ge=0)  # surface: depths within prior diagonal + band of the nearest
    near_quantile: float = Field(ge=0, le=1)
    # an elongated object cut by the image border, with no LiDAR silhouette, is placed with the prior's
    # length on its hidden side: it counts as a sighting (hits) but pulls positions with this weight
    # (0: such sightings are skipped)
    partial_weight: float = Field(ge=0, le=1)
    # ... and votes on an elongated object's direction with this weight (the face it shows runs one way)
    partial_direction_weight: float = Field(ge=0, le=1)
    # a LiDAR silhouette that reaches both ends of a side measures it: the rectangle takes its length,
    # within this fraction of the prior's (0: always the prior's size)
    size_tolerance: float = Field(ge=0, lt=1)
    # an elongated object's orientation is the one its sightings agree on (summed fit costs per direction of
    # its length axis), its position the mean of their placements at that direction (`semantic/footprint.py`)
    joint_orientation: bool
    # ... and its length: each sighting also places the rectangle at these multiples of the prior's length
    # (must hold 1.0: a sighting's own centre keeps the prior's), every one costing this much [m] per unit
    # of |log multiple| over the fit (the prior is a prior); [1.0]: the prior's length only
    length_scales: list[float] = Field(min_length=1)
    # ... and its width, the same way (multiples of the prior's width, holding 1.0, the same cost per unit of
    # |log multiple|): a view across a corner shows the end face, which a view of the long side does not
    width_scales: list[float] = Field(min_length=1)
    length_penalty_m: float = Field(ge=0)

    @field_validator("length_scales", "width_scales")
    @classmethod
    def _holds_the_prior(cls, v: list[float], info: ValidationInfo) -> list[float]:
        if any(x <= 0 for x in v) or not any(abs(x - 1.0) < 1e-9 for x in v):
            raise ValueError(f"{info.field_name} must be positive and hold 1.0 (the prior's size)")
        return v


class LidarFusion(_Section):
    """Range correction of the visible surface with the LiDAR return at its bearing (`semantic/lidar.py`)."""

    enabled: bool
    gate_m: float = Field(gt=0)  # |lidar - depth| gate (also k sigma, whichever is larger)
    gate_sigma: float = Field(gt=0)
    depth_sigma_per_m2: float = Field(ge=0)  # D435 random error ~ 0.002 z^2
    depth_scale_sigma: float = Field(ge=0)  # D435 absolute accuracy: <= 2 % (2 sigma) -> 1 % of z
    lidar_sigma_m: float = Field(gt=0)
    beams: int = Field(ge=0)  # half-window of beams around the bearing (nearest valid return)
    min_agree_fraction: float = Field(ge=0, le=1)  # of the outline's points, for the LiDAR to see the object


class Evidence(_Section):
    """Negative evidence (`semantic/evidence.py`): an object expected in view, not occluded, but not
    detected for the horizon is removed."""

    enabled: bool
    dynamic_horizon_s: float = Field(gt=0)
    static_horizon_s: float = Field(gt=0)
    max_range_m: float = Field(gt=0)  # beyond this the detector is not trusted to see the object
    edge_margin_px: float = Field(ge=0)  # the projected centre must be this far inside the image
    occlusion_margin_m: float = Field(ge=0)  # depth this much nearer than the expected surface = occluded
    max_frame_gap_s: float = Field(gt=0)  # an in-view period longer than this between frames counts this much
    moving_m: float = Field(gt=0)  # a dynamic object whose sightings moved this far is tracked, not mapped:
    moving_unseen_s: float = Field(gt=0)  # ... it is removed when unseen this long, in view or not
    moving_speed_mps: float = Field(gt=0)  # ... as is one whose sightings drifted this fast when promoted


class Revisit(_Section):
    """Promotion over several visits (graphmap mode): a candidate with `min_hits_per_visit` hits is kept
    for `keep_s` instead of `candidate_expiry_s`, and is promoted once its hits over all visits reach
    the promotion gate's `min_hits` (mean score gate alike), with at least `min_hits_this_visit` in the
    current window, all within the reuse radius of their mean. Objects the route only glimpses (seen
    for less than the 2 s window at a time) are then mapped."""

    enabled: bool
    min_hits_per_visit: int = Field(ge=1)
    min_hits_this_visit: int = Field(ge=1)
    keep_s: float = Field(gt=0)


_MODE_DEFAULTS: dict[str, dict[str, Any]] = {
    # paper: Table I behaviour only
    "paper": {"refine_positions": False, "anchoring": "frozen", "centre": False, "lidar": False,
              "evidence": False, "revisit": False, "confusion_ratio": 0.0, "footprint_merge": False,
              "distinct_in_frame": False},
    "graphmap": {"refine_positions": True, "anchoring": "anchored", "centre": True, "lidar": True,
                 "evidence": True, "revisit": True, "confusion_ratio": 3.0, "footprint_merge": True,
                 "distinct_in_frame": True},
}


class Semantic(_Section):
    """Association and memory settings; Table I values. `mode` picks the behaviour: `paper` (Table I only:
    box-centre depth, pose frozen at promotion, no LiDAR, no negative evidence, frozen anchoring, one-visit
    promotion) or `graphmap` (centre estimation, LiDAR range fusion, refinement with anchoring, negative
    evidence, promotion over revisits).
    `refine_positions`, `anchoring` and each `enabled` default to the mode's value (null / unset) and can
    be set individually."""

    mode: Literal["graphmap", "paper"]
    # detections' class labels onto the names below (`semantic/classes.py`): numeric ids through
    # `class_names` (None: kept; "coco80"; or a list, index -> name), then other vocabularies' names
    class_names: str | list[str] | None = None
    class_aliases: dict[str, str] = {}
    confidence_cutoff: float = Field(ge=0, le=1)
    class_cutoffs: dict[str, float]
    classes: list[str]
    merge_radius_m: float = Field(gt=0)
    reuse_radius_m: float = Field(gt=0)
    promotion: Promotion
    depth: DepthGate
    candidate_expiry_s: float = Field(gt=0)
    dynamic_classes: list[str]
    refine_positions: bool
    anchoring: Literal["anchored", "frozen"]
    refine_huber_m: float = Field(gt=0)
    centre: Centre
    lidar: LidarFusion
    evidence: Evidence
    revisit: Revisit
    confusion_ratio: float = Field(ge=0)  # class vote; 0 = off (paper)
    footprint_merge: bool  # a candidate within its class prior's width of a same-class object is that object
    distinct_in_frame: bool  # same-class detections of a frame farther apart than the prior's length: two
    # the camera turned by the body's roll and pitch from the odometry (a VIO's odom frame is gravity-
    # aligned); false: by the static transform alone
    body_attitude: bool = True

    def cutoff(self, class_id: str) -> float:
        """Confidence cutoff of one class (its override, else the global cutoff)."""
        return self.class_cutoffs.get(class_id, self.confidence_cutoff)

    def prior(self, class_id: str) -> SizePrior:
        """Size prior of one class (its own, else the default)."""
        return self.centre.priors.get(class_id, self.centre.default_prior)

    def placement_scales(self) -> list[float]:
        """Multiples of an elongated class prior's length its sightings are placed at: `centre.length_scales`
        where objects are refined (other lengths count only in the joint footprint), else the prior's."""
        return [float(v) for v in self.centre.length_scales] if self.refine_positions else [1.0]

    def placement_width_scales(self) -> list[float]:
        """Multiples of an elongated class prior's width its sightings are placed at (as `placement_scales`,
        from `centre.width_scales`)."""
        return [float(v) for v in self.centre.width_scales] if self.refine_positions else [1.0]

    @model_validator(mode="before")
    @classmethod
    def _mode_defaults(cls, data: Any) -> Any:
        """Unset (null) switches take the mode's value."""
        if not isinstance(data, dict):
            return data
        defaults = _MODE_DEFAULTS.get(data.get("mode", "graphmap"))
        if defaults is None:
            return data  # invalid mode: reported by field validation
        out = dict(data)
        for key in ("refine_positions", "anchoring", "confusion_ratio", "footprint_merge",
                    "distinct_in_frame"):
            if out.get(key) is None:
                out[key] = defaults[key]
        for key in ("centre", "lidar", "evidence", "revisit"):
            section = out.get(key)
            if isinstance(section, dict) and section.get("enabled") is None:
                out[key] = {**section, "enabled": defaults[key]}
        return out

    @model_validator(mode="before")
    @classmethod
    def _class_keys(cls, data: Any) -> Any:
        """Class names in the per-class settings are labels like the detections': mapped the same way
        (`classes.canonical_class`), a later key winning over an earlier one of the same class."""
        if not isinstance(data, dict):
            return data

        def norm(v: Any) -> Any:  # what is not a string is left for validation to name
            return tidy_class_name(v) if isinstance(v, str) else v

        out = dict(data)
        if isinstance(out.get("class_aliases"), dict):
            out["class_aliases"] = {norm(k): norm(v) for k, v in out["class_aliases"].items()}
        given = out.get("class_aliases")
        aliases = ({k: v for k, v in given.items() if isinstance(k, str) and isinstance(v, str)}
                   if isinstance(given, dict) else {})

        def name(label: Any) -> Any:
            return canonical_class(label, aliases) if isinstance(label, str) else label

        if isinstance(out.get("class_cutoffs"), dict):
            out["class_cutoffs"] = {name(k): v for k, v in out["class_cutoffs"].items()}
        for key in ("classes", "dynamic_classes"):
            if isinstance(out.get(key), list):
                out[key] = list(dict.fromkeys(name(c) for c in out[key]))
        centre = out.get("centre")
        if isinstance(centre, dict) and isinstance(centre.get("priors"), dict):
            out["centre"] = {**centre, "priors": {name(k): v for k, v in centre["priors"].items()}}
        return out

    @field_validator("class_names")
    @classmethod
    def _known_class_list(cls, v: str | list[str] | None) -> str | list[str] | None:
        index_names(v)  # a named list must exist
        return v

    @model_validator(mode="after")
    def _cutoffs_in_range(self) -> Semantic:
        for name, value in self.class_cutoffs.items():
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"class_cutoffs.{name} = {value} is outside [0, 1]")
        return self


class DetectorConfig(_Section):
    """Detector settings (ultralytics defaults for thresholds). With no `model`, detections come from the
    source's /detections topic."""

    model: str | None = None  # path of an ultralytics-style ONNX export

    conf: float = Field(0.25, ge=0, le=1)  # keep score > conf
    iou: float = Field(0.7, gt=0, le=1)  # class-aware NMS suppresses IoU > iou
    max_detections: int = Field(300, ge=1)
    max_candidates: int = Field(30000, ge=1)  # best-scoring boxes entering NMS
    providers: list[str] = Field(default_factory=lambda: ["CPUExecutionProvider"])  # in order of preference
    intra_op_threads: int = Field(2, ge=0)  # 0 = onnxruntime default (one per physical core)
    inter_op_threads: int = Field(1, ge=0)  # > 1 switches to the parallel execution mode
    allow_spinning: bool = True  # idle intra-op threads busy-wait; False when sharing cores with SLAM
    graph_optimization: Literal["disable", "basic", "extended", "all"] = "all"
    imgsz: int = Field(640, ge=32)  # input size of models with a dynamic input shape
    layout: Literal["auto", "yolov8", "yolov5", "end2end"] = "auto"
    class_names: list[str] | None = None  # overrides the model's `names` metadata


class Keyframes(_Section):
    """Keyframe policy: a new keyframe after this much travel, turn or time."""

    min_travel_m: float = Field(ge=0)
    min_heading_rad: float = Field(ge=0)
    max_interval_s: float = Field(gt=0)


class OdometryNoise(_Section):
    """Odometry sigmas used when a message has no meaningful covariance."""

    sigma_xy_per_m: float = Field(gt=0)
    sigma_yaw_per_rad: float = Field(gt=0)
    sigma_xy_min_m: float = Field(gt=0)
    sigma_yaw_min_rad: float = Field(gt=0)
    kernel: Literal["none", "huber", "cauchy", "dcs"]
    kernel_width: float = Field(gt=0)


class OdometryScale(_Section):
    """Online calibration of the odometry's linear scale against well-constrained scan matches."""

    enabled: bool
    window_m: float = Field(gt=0)  # forgetting length of the estimate
    min_distance_m: float = Field(ge=0)  # well-matched motion needed before the scale is applied
    min_step_m: float = Field(gt=0)  # shorter keyframe steps (turns on the spot) are not used
    max_std_m: float = Field(gt=0)  # steps whose match std along the motion exceeds this are not used
    max_ratio_error: float = Field(gt=0)  # steps whose matched/odometry distance is off by more: slips
    rescale_batch: bool  # the final batch re-scales every odometry factor with the final estimate
    min_scale: float = Field(gt=0)  # the estimate is clamped to [min_scale, max_scale]
    max_scale: float = Field(gt=0)
    prior_std: float = Field(ge=0)  # scale uncertainty until calibrated: added to the factors along the motion


class ScanMatching(_Section):
    """Scan-to-local-map matching of every scan against the recent keyframes."""

    resolution_m: float = Field(gt=0)
    voxel_m: float = Field(gt=0)
    local_map_keyframes: int = Field(ge=1)
    linear_window_m: float = Field(gt=0)
    angular_window_rad: float = Field(gt=0)
    min_std_m: float = Field(gt=0)
    min_std_rad: float = Field(gt=0)


class LoopClosure(_Section):
    """Loop-closure search against older keyframes, verification and robust kernel."""

    enabled: bool
    search_radius_m: float = Field(gt=0)
    min_separation_keyframes: int = Field(ge=1)
    min_separation_m: float = Field(ge=0)
    drift_per_m: float = Field(ge=0)
    max_window_m: float = Field(gt=0)
    angular_window_rad: float = Field(gt=0)
    submap_keyframes: int = Field(ge=0)
    max_candidates: int = Field(ge=1)
    cooldown_keyframes: int = Field(ge=0)
    min_score: float = Field(ge=0, le=1)
    min_inlier_fraction: float = Field(ge=0, le=1)
    max_ambiguity: float = Field(gt=0, le=1)
    max_std_m: float = Field(gt=0)  # a closure constrains only translational directions with std below this
    kernel: Literal["none", "huber", "cauchy", "dcs"]
    kernel_width: float = Field(gt=0)


class Occupancy(_Section):
    """Log-odds sensor model of the occupancy raster and map_server thresholds."""

    log_odds_hit: float = Field(gt=0)
    log_odds_miss: float = Field(lt=0)
    occupied_thresh: float = Field(gt=0, lt=1)
    free_thresh: float = Field(gt=0, lt=1)
    missing_ray_m: float = Field(ge=0)


class Slam(_Section):
    """SLAM parameters (SLAM Toolbox-like defaults)."""

    map_resolution_m: float = Field(gt=0)
    max_laser_range_m: float = Field(gt=0)
    keyframes: Keyframes
    odometry_noise: OdometryNoise
    odometry_scale: OdometryScale
    scan_matching: ScanMatching
    loop_closure: LoopClosure
    occupancy: Occupancy
    batch_optimize: bool
    deskew: bool


class Run(_Section):
    """Behaviour of `graphmap run`."""

    progress: bool
    reorder_window_s: float = Field(ge=0)
    max_reorder_window_s: float = Field(ge=0)
    gap_factor: float = Field(gt=1)


class Config(_Section):
    """The whole configuration."""

    topics: Topics
    frames: Frames
    extrinsics: list[StaticTransform]
    semantic: Semantic
    detector: DetectorConfig
    slam: Slam
    run: Run


def _read_yaml(path: Path) -> dict[str, Any]:
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read config ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML ({exc})".replace("\n", " ")) from None
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: the top level must be a mapping of sections")
    return data


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    """Deep-merge `over` into a copy of `base`; unknown keys are kept so validation names them."""
    out = dict(base)
    for key, value in over.items():
        if isinstance(value, dict) and isinstance(out.get(key), dict) and key != "class_cutoffs":
            out[key] = _merge(out[key], value)
        else:
            out[key] = value
    return out


def parse_override(text: str) -> dict[str, Any]:
    """Turn `section.key=value` into a nested dict; the value is parsed as YAML (numbers, lists, ...)."""
    if "=" not in text:
        raise ConfigError(f"--set {text!r}: expected section.key=value")
    dotted, raw = text.split("=", 1)
    keys = dotted.strip().split(".")
    if not all(keys):
        raise ConfigError(f"--set {text!r}: empty key in {dotted!r}")
    try:
        value = yaml.safe_load(raw) if raw.strip() else ""
    except yaml.YAMLError:
        value = raw
    node: dict[str, Any] = {keys[-1]: value}
    for key in reversed(keys[:-1]):
        node = {key: node}
    return node


def _describe(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        key = ".".join(str(p) for p in err["loc"]) or "(top level)"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        elif err["type"] == "missing":
            msg = "required key is missing"
        lines.append(f"{key}: {msg}")
    return "; ".join(lines)


def load_config(path: Path | None = None, overrides: list[str] | None = None) -> Config:
    """Defaults, then the user file, then `--set` overrides; validated."""
    data = _read_yaml(DEFAULT_CONFIG)
    if path is not None:
        data = _merge(data, _read_yaml(Path(path)))
    for text in overrides or []:
        data = _merge(data, parse_override(text))
    source = f"{path}" if path is not None else "config"
    try:
        return Config.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(f"{source}: {_describe(exc)}") from None
