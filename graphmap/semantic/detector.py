"""2D object detector: any ultralytics-style ONNX export run with onnxruntime (paper II.B).

Pipeline per colour frame: letterbox to the model's square input -> onnxruntime -> decode the raw output ->
confidence threshold -> class-aware NMS -> boxes mapped back to the original image and clipped.

Input images are RGB uint8 (H, W, 3), as every `records.Image` already is; no BGR->RGB swap is done here
(frames read with `cv2.imread` must be converted by the caller).

Decoding rule (`infer_layout`), from the output shape `[1, a, b]` (batch dimension optional):

* `b == 6` and `a > 6`: end-to-end `[1, K, 6]` (x1, y1, x2, y2, score, class; no NMS) or single-class
  YOLOv5 `[1, N, 5+1]`. The export's metadata decides (`args['nms']` True or `end2end` True: end-to-end;
  `end2end` False: YOLOv5); else names implying more than one class (largest id > 0) mean end-to-end;
  else it is an error asking for `detector.layout`;
* `a < b`: YOLOv8/YOLO11 `[1, 4+nc, N]` (channels first: fewer rows than anchors), nc = a - 4 >= 1;
* `a > b`: YOLOv5 `[1, N, 5+nc]` (anchors first), nc = b - 5 >= 1, score = objectness x class probability;
* `a == b`, or nc < 1: unsupported. When `names` metadata is present its largest id must be < nc, which
  also rejects a transposed YOLOv8 output `[1, N, 4+nc]` that would otherwise pass as YOLOv5.

`DetectorConfig.layout` forces a layout and skips the rule.
"""

from __future__ import annotations

import ast
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import cv2
import numpy as np
import onnxruntime as ort

from graphmap.config import DetectorConfig
from graphmap.errors import ConfigError, InputError
from graphmap.records import Detection, Detections
from graphmap.semantic.classes import COCO80

log = logging.getLogger(__name__)

Layout = Literal["yolov8", "yolov5", "end2end"]
PAD_VALUE = 114

_GRAPH_OPT = {
    "disable": ort.GraphOptimizationLevel.ORT_DISABLE_ALL,
    "basic": ort.GraphOptimizationLevel.ORT_ENABLE_BASIC,
    "extended": ort.GraphOptimizationLevel.ORT_ENABLE_EXTENDED,
    "all": ort.GraphOptimizationLevel.ORT_ENABLE_ALL,
}


# ----------------------------------------------------------------------------- pure helpers


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How an image was fitted into the square input: input = original * scale + (pad_x, pad_y)."""

    scale: float
    pad_x: int
    pad_y: int
    width: int  # original image size
    height: int


def letterbox(rgb: np.ndarray, size: int, pad_value: int = PAD_VALUE) -> tuple[np.ndarray, Letterbox]:
    """Resize keeping the aspect ratio (INTER_LINEAR, up- or down-scaling) and pad centred to size x size.

    Rounding as ultralytics' LetterBox: new size round(w*r), round(h*r); the odd padding pixel goes to the
    right/bottom (left = round(dw - 0.1), right = round(dw + 0.1) with dw half the padding).
    """
    h, w = rgb.shape[:2]
    r = min(size / w, size / h)
    nw, nh = int(round(w * r)), int(round(h * r))
    dw, dh = (size - nw) / 2, (size - nh) / 2
    left, right = int(round(dw - 0.1)), int(round(dw + 0.1))
    top, bottom = int(round(dh - 0.1)), int(round(dh + 0.1))
    img = rgb if (nw, nh) == (w, h) else cv2.resize(rgb, (nw, nh), interpolation=cv2.INTER_LINEAR)
    img = cv2.copyMakeBorder(img, top, bottom, left, right, cv2.BORDER_CONSTANT, value=(pad_value,) * 3)
    return img, Letterbox(r, left, top, w, h)


def to_tensor(img: np.ndarray, dtype: type = np.float32) -> np.ndarray:
    """HWC uint8 -> NCHW in [0, 1]."""
    x = np.ascontiguousarray(img.transpose(2, 0, 1))[None].astype(np.float32) / np.float32(255.0)
    return x.astype(dtype, copy=False)


def unletterbox(xyxy: np.ndarray, lb: Letterbox) -> np.ndarray:
    """Map input-pixel xyxy boxes back to the original image and clip them to it."""
    out = np.empty(xyxy.shape, dtype=np.float64)
    out[:, [0, 2]] = (xyxy[:, [0, 2]] - lb.pad_x) / lb.scale
    out[:, [1, 3]] = (xyxy[:, [1, 3]] - lb.pad_y) / lb.scale
    out[:, [0, 2]] = out[:, [0, 2]].clip(0, lb.width)
    out[:, [1, 3]] = out[:, [1, 3]].clip(0, lb.height)
    return out


def cxcywh_to_xyxy(b: np.ndarray) -> np.ndarray:
    """(N, 4) centre/size -> corners."""
    half = b[:, 2:4] / 2
    return np.concatenate([b[:, :2] - half, b[:, :2] + half], axis=1)


def nms(
    xyxy: np.ndarray, scores: np.ndarray, class_ids: np.ndarray, iou: float, max_keep: int | None = None
) -> np.ndarray:
    """Greedy class-aware NMS: indices kept, best first; a box suppresses same-class boxes with IoU > iou."""
    boxes = xyxy.astype(np.float64, copy=False)
    areas = np.clip(boxes[:, 2] - boxes[:, 0], 0, None) * np.clip(boxes[:, 3] - boxes[:, 1], 0, None)
    order = np.argsort(-scores, kind="stable")
    keep: list[int] = []
    while order.size and (max_keep is None or len(keep) < max_keep):
        i, rest = order[0], order[1:]
        keep.append(int(i))
        same = class_ids[rest] == class_ids[i]
        cand = rest[same]
        lo = np.maximum(boxes[i, :2], boxes[cand, :2])
        hi = np.minimum(boxes[i, 2:], boxes[cand, 2:])
        inter = np.prod(np.clip(hi - lo, 0, None), axis=1)
        union = areas[i] + areas[cand] - inter
        overlap = np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)
        suppressed = np.zeros(rest.size, dtype=bool)
        suppressed[np.flatnonzero(same)[overlap > iou]] = True
        order = rest[~suppressed]
    return np.asarray(keep, dtype=np.int64)


def infer_layout(
    shape: Sequence[int], num_names: int | None = None, end2end_hint: bool | None = None
) -> tuple[Layout, int | None]:
    """Decoding and class count (None for end-to-end) from an output shape; ValueError if unsupported."""
    dims = tuple(int(d) for d in shape)
    if len(dims) == 3 and dims[0] == 1:
        dims = dims[1:]
    if len(dims) != 2:
        raise ValueError(f"output shape {list(shape)} is not [1, a, b]")
    a, b = dims
    if b == 6 and a > 6:
        if end2end_hint is not None:
            return ("end2end", None) if end2end_hint else ("yolov5", 1)
        if num_names is not None and num_names != 1:
            return "end2end", None
        raise ValueError(f"output shape {list(shape)} is end-to-end [1, K, 6] or single-class YOLOv5 "
                         "[1, N, 6]; set detector.layout")
    if a < b and a > 4:
        layout, nc = "yolov8", a - 4
    elif a > b and b > 5:
        layout, nc = "yolov5", b - 5
    else:
        raise ValueError(f"output shape {list(shape)} is neither YOLOv8 [1, 4+nc, N], YOLOv5 [1, N, 5+nc] "
                         "nor end-to-end [1, K, 6]")
    return layout, nc


def check_layout(layout: Layout, shape: Sequence[int]) -> int | None:
    """Class count of a forced layout; ValueError if the shape cannot hold it."""
    a, b = (int(d) for d in shape[-2:])
    nc = {"yolov8": a - 4, "yolov5": b - 5, "end2end": None if b == 6 else 0}[layout]
    if nc is not None and nc < 1:
        raise ValueError(f"output shape {list(shape)} does not fit layout {layout}")
    return nc


def decode_output(
    output: np.ndarray,
    layout: Layout,
    conf: float = 0.25,
    iou: float = 0.7,
    max_detections: int = 300,
    max_candidates: int = 30000,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Raw model output -> (xyxy (N, 4) in input pixels, scores (N,), class_ids (N,)), best score first.

    Keeps score > conf; NMS (class-aware) for the YOLOv8/YOLOv5 layouts, none for end-to-end outputs.
    """
    out = np.asarray(output, dtype=np.float32)
    out = out[0] if out.ndim == 3 else out
    if layout == "end2end":
        scores = out[:, 4]
        idx = np.flatnonzero(scores > conf)
        idx = idx[np.argsort(-scores[idx], kind="stable")][:max_detections]
        return out[idx, :4].astype(np.float64), scores[idx], np.rint(out[idx, 5]).astype(np.int64)
    if layout == "yolov8":  # (4+nc, N): rows cx, cy, w, h, class scores
        cls_scores = out[4:]
        best = cls_scores.max(axis=0)
        idx = np.flatnonzero(best > conf)
        class_ids = cls_scores[:, idx].argmax(axis=0)
        boxes = out[:4, idx].T
    elif layout == "yolov5":  # (N, 5+nc): cx, cy, w, h, objectness, class probabilities
        cand = np.flatnonzero(out[:, 4] > conf)  # obj*cls <= obj: the rest cannot pass
        per_class = out[cand, 5:] * out[cand, 4:5]
        class_ids = per_class.argmax(axis=1)
        best = np.zeros(out.shape[0], dtype=np.float32)
        best[cand] = per_class[np.arange(cand.size), class_ids]
        keep = best[cand] > conf
        idx, class_ids = cand[keep], class_ids[keep]
        boxes = out[idx, :4]
    else:
        raise ValueError(f"unknown layout {layout!r}")
    scores = best[idx]
    if idx.size > max_candidates:
        top = np.argsort(-scores, kind="stable")[:max_candidates]
        boxes, scores, class_ids = boxes[top], scores[top], class_ids[top]
    xyxy = cxcywh_to_xyxy(boxes.astype(np.float64))
    keep = nms(xyxy, scores, class_ids, iou, max_detections)
    return xyxy[keep], scores[keep], class_ids[keep].astype(np.int64)


def parse_names(text: str, source: str = "model") -> dict[int, str]:
    """Class names from the `names` metadata: a Python dict {id: name} (or list) literal, never evaluated."""
    try:
        value = ast.literal_eval(text)
    except (ValueError, SyntaxError, TypeError, MemoryError, RecursionError) as e:
        raise InputError(f"{source}: metadata 'names' is not a Python literal ({type(e).__name__}); "
                         "set detector.class_names") from None
    if isinstance(value, (list, tuple)):
        value = dict(enumerate(value))
    if not isinstance(value, dict) or not all(isinstance(k, int) and isinstance(v, str)
                                              for k, v in value.items()):
        raise InputError(f"{source}: metadata 'names' is not a {{int: str}} dict; set detector.class_names")
    return value


def _literal_bool(meta: Mapping[str, str], key: str) -> bool | None:
    try:
        value = ast.literal_eval(meta[key])
    except (KeyError, ValueError, SyntaxError):
        return None
    return value if isinstance(value, bool) else None


def end2end_hint(meta: Mapping[str, str]) -> bool | None:
    """End-to-end per the export: `args["nms"]` True, else the `end2end` key; None if it says nothing."""
    try:
        args = ast.literal_eval(meta.get("args", "None"))
    except (ValueError, SyntaxError):
        args = None
    if isinstance(args, dict) and args.get("nms") is True:  # NMS baked into the graph
        return True
    return _literal_bool(meta, "end2end")


# ----------------------------------------------------------------------------- detector


class Detector:
    """An ONNX detector; `detect` turns one RGB frame into a `Detections` record."""

    def __init__(self, model_path: str | Path, config: DetectorConfig | None = None) -> None:
        self.path = Path(model_path)
        self.config = config or DetectorConfig()
        if not self.path.is_file():
            raise InputError(f"{self.path}: detector model not found")
        self.session = self._open_session()
        self.input_name, self.input_size, self._input_dtype = self._read_input()
        meta = dict(self.session.get_modelmeta().custom_metadata_map)
        if self.config.class_names is not None:
            self.names: dict[int, str] | None = dict(enumerate(self.config.class_names))
        else:
            self.names = parse_names(meta["names"], str(self.path)) if "names" in meta else None
        self._e2e_hint = end2end_hint(meta)
        self.layout: Layout | None = None
        self.num_classes: int | None = None
        shape = self.session.get_outputs()[0].shape
        if all(isinstance(d, int) for d in shape):
            self._resolve_layout(shape)  # static output: validate now; dynamic: on the first frame

    def _open_session(self) -> ort.InferenceSession:
        available = ort.get_available_providers()
        providers = [p for p in self.config.providers if p in available]
        missing = [p for p in self.config.providers if p not in available]
        if not providers:
            raise ConfigError(f"detector.providers: none of {self.config.providers} is available "
                              f"(onnxruntime {ort.__version__} offers {available})")
        if missing:
            log.warning("detector: execution providers %s unavailable, using %s", missing, providers)
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self.config.intra_op_threads
        opts.inter_op_num_threads = self.config.inter_op_threads
        opts.execution_mode = (ort.ExecutionMode.ORT_PARALLEL if self.config.inter_op_threads > 1
                               else ort.ExecutionMode.ORT_SEQUENTIAL)
        opts.graph_optimization_level = _GRAPH_OPT[self.config.graph_optimization]
        opts.add_session_config_entry("session.intra_op.allow_spinning", str(int(self.config.allow_spinning)))
        try:
            session = ort.InferenceSession(str(self.path), sess_options=opts, providers=providers)
        except Exception as e:  # onnxruntime raises its own pybind exception types
            first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
            raise InputError(f"{self.path}: not a loadable ONNX model ({first[:200]})") from None
        if session.get_providers()[0] != providers[0]:
            log.warning("detector: %s fell back to %s", providers[0], session.get_providers())
        return session

    def _read_input(self) -> tuple[str, int, type]:
        inputs = self.session.get_inputs()
        if len(inputs) != 1:
            raise InputError(f"{self.path}: expected one image input, the model has {len(inputs)}")
        inp = inputs[0]
        shape = list(inp.shape)
        if len(shape) != 4 or (isinstance(shape[1], int) and shape[1] != 3):
            raise InputError(f"{self.path}: input {inp.name!r} has shape {shape}, expected [1, 3, S, S]")
        h, w = shape[2], shape[3]
        if isinstance(h, int) and isinstance(w, int):
            if h != w:
                raise InputError(f"{self.path}: input {inp.name!r} is {h}x{w}; only square inputs supported")
            size = h
        else:  # dynamic spatial dims
            size = int(h) if isinstance(h, int) else int(w) if isinstance(w, int) else self.config.imgsz
        dtypes = {"tensor(float)": np.float32, "tensor(float16)": np.float16}
        if inp.type not in dtypes:
            raise InputError(f"{self.path}: input {inp.name!r} is {inp.type}, expected float or float16")
        return inp.name, size, dtypes[inp.type]

    def _resolve_layout(self, shape: Sequence[int]) -> None:
        try:
            if self.config.layout == "auto":
                n = max(self.names, default=-1) + 1 if self.names else None  # class count implied by names
                self.layout, self.num_classes = infer_layout(shape, n, self._e2e_hint)
            else:
                self.layout = self.config.layout
                self.num_classes = check_layout(self.layout, shape)
        except ValueError as e:
            raise InputError(f"{self.path}: {e}") from None
        if self.names and self.num_classes is not None and max(self.names) >= self.num_classes:
            what = "metadata 'names' has" if self.config.class_names is None else "detector.class_names has"
            raise InputError(f"{self.path}: {what} class id {max(self.names)} but the {self.layout} "
                             f"output {list(shape)} holds {self.num_classes} classes")

    def class_name(self, class_id: int) -> str:
        """Name of a class id: model/override names, else COCO-80 (80-class or e2e models), else class_<i>."""
        if self.names is not None:
            return self.names.get(class_id, f"class_{class_id}")
        if self.num_classes in (None, 80) and 0 <= class_id < 80:
            return COCO80[class_id]
        return f"class_{class_id}"

    def preprocess(self, rgb: np.ndarray, source: str = "image") -> tuple[np.ndarray, Letterbox]:
        """RGB uint8 (H, W, 3) -> model input tensor and the letterbox to undo."""
        if not (isinstance(rgb, np.ndarray) and rgb.dtype == np.uint8 and rgb.ndim == 3 and rgb.shape[2] == 3
                and rgb.shape[0] > 0 and rgb.shape[1] > 0):
            desc = f"{rgb.dtype} {rgb.shape}" if isinstance(rgb, np.ndarray) else type(rgb).__name__
            raise InputError(f"{source}: expected an RGB uint8 (H, W, 3) image, got {desc}")
        img, lb = letterbox(rgb, self.input_size)
        return to_tensor(img, self._input_dtype), lb

    def infer(self, tensor: np.ndarray) -> np.ndarray:
        """Run the model on an input tensor; the first output, float32."""
        out = self.session.run(None, {self.input_name: tensor})[0]
        return np.asarray(out, dtype=np.float32)

    def detect_arrays(
        self, rgb: np.ndarray, source: str = "image"
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(xyxy (N, 4) in original pixels, clipped; scores (N,); class_ids (N,)), best score first.

        Boxes that clip to zero width or height are dropped.
        """
        tensor, lb = self.preprocess(rgb, source)
        out = self.infer(tensor)
        if self.layout is None:
            self._resolve_layout(out.shape)
        assert self.layout is not None
        c = self.config
        xyxy, scores, class_ids = decode_output(
            out, self.layout, c.conf, c.iou, c.max_detections, c.max_candidates
        )
        xyxy = unletterbox(xyxy, lb)
        ok = (xyxy[:, 2] > xyxy[:, 0]) & (xyxy[:, 3] > xyxy[:, 1])
        return xyxy[ok], scores[ok], class_ids[ok]

    def detect(self, rgb: np.ndarray, stamp_ns: int, frame_id: str, topic: str) -> Detections:
        """Detections of one RGB frame, boxes as centre/size in original image pixels."""
        xyxy, scores, class_ids = self.detect_arrays(rgb, topic)
        dets = tuple(
            Detection(self.class_name(int(k)), float(s), (x1 + x2) / 2, (y1 + y2) / 2, x2 - x1, y2 - y1)
            for (x1, y1, x2, y2), s, k in zip(xyxy.tolist(), scores.tolist(), class_ids.tolist())
        )
        return Detections(topic=topic, stamp_ns=stamp_ns, frame_id=frame_id, detections=dets)
