"""Map outputs: ROS map_server PGM + YAML (exactly as map_saver writes them) and a rendered PNG."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import yaml

from graphmap.errors import InputError
from graphmap.io.atomic import atomic_write_bytes, atomic_write_text
from graphmap.occupancy import FREE, OCCUPIED, UNKNOWN

PGM_OCCUPIED, PGM_FREE, PGM_UNKNOWN = 0, 254, 205  # map_saver's trinary pixel values


def trinary_to_pgm(trinary: np.ndarray) -> np.ndarray:
    """nav_msgs values (row 0 = lowest y) -> PGM pixels (row 0 = top of the image)."""
    pixels = np.full(trinary.shape, PGM_UNKNOWN, dtype=np.uint8)
    pixels[trinary == OCCUPIED] = PGM_OCCUPIED
    pixels[trinary == FREE] = PGM_FREE
    return pixels[::-1]


def write_map_server(
    stem: Path, trinary: np.ndarray, resolution: float, origin: tuple[float, float],
    occupied_thresh: float = 0.65, free_thresh: float = 0.196,
) -> tuple[Path, Path]:
    """Write `stem.pgm` (binary P5) and `stem.yaml` for map_server / nav2_map_server; returns both paths."""
    stem = Path(stem)
    pgm, yml = stem.with_suffix(".pgm"), stem.with_suffix(".yaml")
    pixels = trinary_to_pgm(trinary)
    header = f"P5\n# CREATOR: graphmap {resolution:.3f} m/pix\n{pixels.shape[1]} {pixels.shape[0]}\n255\n".encode()
    atomic_write_bytes(pgm, header + pixels.tobytes())
    atomic_write_text(
        yml,
        f"image: {pgm.name}\n"
        f"mode: trinary\n"
        f"resolution: {resolution:.6g}\n"
        f"origin: [{origin[0]:.6f}, {origin[1]:.6f}, 0.0]\n"
        f"negate: 0\n"
        f"occupied_thresh: {occupied_thresh}\n"
        f"free_thresh: {free_thresh}\n",
    )
    return pgm, yml


def _read_pgm(path: Path) -> np.ndarray:
    data = path.read_bytes()
    tokens: list[bytes] = []
    pos = 0
    while len(tokens) < 4:
        while pos < len(data) and data[pos : pos + 1].isspace():
            pos += 1
        if data[pos : pos + 1] == b"#":
            pos = data.index(b"\n", pos) + 1
            continue
        end = pos
        while end < len(data) and not data[end : end + 1].isspace():
            end += 1
        tokens.append(data[pos:end])
        pos = end
    if tokens[0] != b"P5" or tokens[3] != b"255":
        raise InputError(f"{path}: not an 8-bit binary PGM (P5, maxval 255)")
    width, height = int(tokens[1]), int(tokens[2])
    pixels = np.frombuffer(data[pos + 1 : pos + 1 + width * height], dtype=np.uint8)
    if pixels.size != width * height:
        raise InputError(f"{path}: truncated PGM ({pixels.size} of {width * height} pixels)")
    return pixels.reshape(height, width)


def read_map_server(yaml_path: Path) -> tuple[np.ndarray, float, tuple[float, float, float]]:
    """Read a map_server YAML + image as map_server interprets it: (trinary raster with row 0 = lowest y,
    resolution, origin)."""
    yaml_path = Path(yaml_path)
    try:
        meta = yaml.safe_load(yaml_path.read_text())
        image = yaml_path.parent / meta["image"]
        pixels = _read_pgm(image)
    except (OSError, KeyError, TypeError, yaml.YAMLError, ValueError, IndexError) as exc:
        raise InputError(f"{yaml_path}: not a readable map_server map ({exc})") from None
    occ = (255 - pixels.astype(float)) / 255.0 if not meta.get("negate", 0) else pixels / 255.0
    out = np.full(pixels.shape, UNKNOWN, dtype=np.int8)
    out[occ > meta["occupied_thresh"]] = OCCUPIED
    out[occ < meta["free_thresh"]] = FREE
    return out[::-1].copy(), float(meta["resolution"]), tuple(float(v) for v in meta["origin"])


def write_map_png(
    path: Path, trinary: np.ndarray, resolution: float, origin: tuple[float, float],
    trajectory_xy: np.ndarray | None = None, keyframes_xy: np.ndarray | None = None, scale: int = 2,
    objects: list[tuple[float, float, str]] | None = None,
    footprints: list[tuple[float, float, float, float, float]] | None = None,
) -> Path:
    """A picture of the map (black walls, white free space, grey unknown) with the trajectory drawn on it and,
    like the paper's RViz view, a marker per object labelled (e.g. with class and hits); `footprints`
    (x, y, yaw, length, width) are outlined."""
    grey = trinary_to_pgm(trinary)
    img = cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR)
    img = cv2.resize(img, None, fx=scale, fy=scale, interpolation=cv2.INTER_NEAREST)
    height = trinary.shape[0]

    def to_px(xy: np.ndarray) -> np.ndarray:
        col = (xy[:, 0] - origin[0]) / resolution * scale
        row = (height - (xy[:, 1] - origin[1]) / resolution) * scale
        return np.round(np.stack([col, row], axis=1)).astype(np.int32)

    if trajectory_xy is not None and len(trajectory_xy) > 1:
        cv2.polylines(img, [to_px(trajectory_xy)], False, (40, 40, 220), 1, cv2.LINE_AA)
    if keyframes_xy is not None:
        for x, y in to_px(keyframes_xy):
            cv2.circle(img, (int(x), int(y)), 2, (200, 120, 0), -1, cv2.LINE_AA)
    for x, y, yaw, length, width in footprints or []:
        c, s = np.cos(yaw), np.sin(yaw)
        local = 0.5 * np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * [length, width]
        corners = np.array([[x, y]]) + local @ np.array([[c, s], [-s, c]])
        cv2.polylines(img, [to_px(corners)], True, (230, 90, 20), 1, cv2.LINE_AA)
    for x, y, label in objects or []:
        (px, py), = to_px(np.array([[x, y]]))
        half = max(3, int(0.15 / resolution * scale))
        cv2.rectangle(img, (int(px) - half, int(py) - half), (int(px) + half, int(py) + half), (230, 90, 20), -1)
        cv2.putText(img, label, (int(px) + half + 2, int(py) - half), cv2.FONT_HERSHEY_SIMPLEX, 0.35,
                    (120, 40, 0), 1, cv2.LINE_AA)
    ok, png = cv2.imencode(".png", img)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    atomic_write_bytes(Path(path), png.tobytes())
    return Path(path)
