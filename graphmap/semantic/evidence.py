"""Negative evidence (graphmap mode): confirmed objects that should have been seen but were not are
removed.

Per camera frame, for every confirmed object not detected in the frame (`expected_visible`):

- in the camera frustum: its centre, on a horizontal ray at the camera's height, projects at least
  `edge_margin_px` inside the image width, in front of the camera (a camera turned down that sees that
  height above the image looks at a lower point of the object's axis, down to base_link's height);
- within range: the expected visible surface (centre range minus half the prior's width) lies inside the
  depth gate and within `max_range_m`;
- not occluded: the measured depth around that point's pixel is not notably nearer
  than that surface (`occlusion_margin_m`); no valid depth counts as unknown (not expected).

The time the object is expected but not detected accumulates (each frame counts its gap to the previous
one, at most `max_frame_gap_s`); a detection resets it. Past `dynamic_horizon_s` (dynamic classes, e.g.
person) or `static_horizon_s` (static ones) the object is removed. A dynamic object whose estimate has
moved more than `moving_m` since it was confirmed is being tracked (a walking person): it is removed once
not detected for `moving_unseen_s`, in view or not, since its position is unknown once it is not seen; so
is one whose sightings before promotion drifted at `moving_speed_mps` or more (confirmed while walking).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from graphmap.semantic.objects import ConfirmedObject

NS = 1_000_000_000


# the lowest point of an object's vertical axis looked at: base_link's height (map z = 0) -- the floor's is
# not known, and a legged robot's base_link is above it, so an object there is one taller than its body
PROBE_LOWEST_M = 0.0
PROBE_STEPS = 8  # heights tried from the optical centre's down to PROBE_LOWEST_M
PROBE_ROW_MARGIN_PX = 2.0  # a probe's row at least this far inside the image (its depth patch)


def project_to_image(points_map: np.ndarray, t_map_optical: np.ndarray, k: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Columns u, optical depths z and rows v of map points (n, 3); u, v NaN behind the camera."""
    p = (np.asarray(points_map, float).reshape(-1, 3) - t_map_optical[:3, 3]) @ t_map_optical[:3, :3]
    z = p[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k[0, 0] * p[:, 0] / z + k[0, 1] * p[:, 1] / z + k[0, 2]
        v = k[1, 1] * p[:, 1] / z + k[1, 2]
    return np.where(z > 0, u, np.nan), z, np.where(z > 0, v, np.nan)


def probe_in_image(xy_map: np.ndarray, t_map_optical: np.ndarray, k: np.ndarray, height_px: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per map point (an object's centre) the pixel (u, v) and optical depth z of the point on its vertical
    axis the camera sees: at the optical centre's height (a level camera's horizon row), or where that row
    is out of the image (a camera turned down sees it above the top) the highest of a few lower points,
    down to base_link's height (`PROBE_LOWEST_M`), inside it; u, v NaN where none is."""
    xy = np.asarray(xy_map, float).reshape(-1, 2)
    top = max(float(t_map_optical[2, 3]), PROBE_LOWEST_M)
    heights = np.linspace(top, PROBE_LOWEST_M, PROBE_STEPS)
    pts = np.concatenate([np.repeat(xy, len(heights), axis=0),
                          np.tile(heights, len(xy))[:, None]], axis=1)
    u, z, v = (a.reshape(len(xy), len(heights)) for a in project_to_image(pts, t_map_optical, k))
    inside = np.isfinite(v) & (v >= PROBE_ROW_MARGIN_PX) & (v <= height_px - 1 - PROBE_ROW_MARGIN_PX)
    first = np.argmax(inside, axis=1)
    rows = np.arange(len(xy))
    seen = inside[rows, first]
    return (np.where(seen, u[rows, first], np.nan), z[rows, first], np.where(seen, v[rows, first], np.nan))


def depth_at_columns(depth_m: np.ndarray, u: np.ndarray, v: np.ndarray, scale_uv: tuple[float, float],
                     half_px: int = 2) -> np.ndarray:
    """Median valid depth of a (2 half_px + 1)-square patch per colour pixel (u, v); NaN where none or
    outside the image."""
    h, w = depth_m.shape
    out = np.full(len(u), np.nan)
    for i, (uu, vv) in enumerate(zip(np.asarray(u, float), np.asarray(v, float))):
        if not (np.isfinite(uu) and np.isfinite(vv)):
            continue
        c = int(round((uu + 0.5) * scale_uv[0] - 0.5))
        r = int(round((vv + 0.5) * scale_uv[1] - 0.5))
        if not (0 <= r < h and 0 <= c < w):
            continue  # outside the image (a negative slice end would wrap round)
        patch = depth_m[max(r - half_px, 0):min(r + half_px + 1, h),
                        max(c - half_px, 0):min(c + half_px + 1, w)]
        vals = patch[np.isfinite(patch) & (patch > 0)]
        if vals.size:
            out[i] = float(np.median(vals))
    return out


def expected_visible(xy_map: np.ndarray, half_depth_m: np.ndarray, t_map_optical: np.ndarray, k: np.ndarray,
                     width: int, depth_m: np.ndarray, scale_uv: tuple[float, float], min_m: float,
                     max_m: float,
                     edge_margin_px: float, occlusion_margin_m: float) -> np.ndarray:
    """Mask of map points (object centres) the camera should see now: in frustum, in range, not occluded."""
    u, z, v = probe_in_image(xy_map, t_map_optical, k, depth_m.shape[0] / scale_uv[1])
    surface = z - np.asarray(half_depth_m, float)
    in_view = np.isfinite(u) & (u >= edge_margin_px) & (u <= width - 1 - edge_margin_px)
    in_view &= (surface >= min_m) & (surface <= max_m)
    measured = np.full(len(u), np.nan)
    if in_view.any():
        measured[in_view] = depth_at_columns(depth_m, u[in_view], v[in_view], scale_uv)
    return in_view & np.isfinite(measured) & (measured >= surface - occlusion_margin_m)


@dataclass
class _Track:
    origin: tuple[float, float]
    unseen_s: float = 0.0
    last_frame_ns: int | None = None
    last_detected_ns: int = 0
    moving: bool = False


@dataclass
class NegativeEvidence:
    """Per-object unseen-while-expected time; decides removals."""

    dynamic_horizon_s: float
    static_horizon_s: float
    max_frame_gap_s: float
    moving_m: float
    moving_unseen_s: float
    moving_speed_mps: float = float("inf")
    tracks: dict[int, _Track] = field(default_factory=dict)

    def update(self, objects: list[ConfirmedObject], detected: set[int], expected: np.ndarray,
               stamp_ns: int) -> list[tuple[int, str]]:
        """One frame: `objects` confirmed now, ids `detected` in this frame, `expected` mask over
        `objects`; returns (id, reason) of the objects to remove."""
        remove: list[tuple[int, str]] = []
        alive = set()
        for obj, exp in zip(objects, np.asarray(expected, bool).tolist()):
            alive.add(obj.id)
            tr = self.tracks.get(obj.id)
            if tr is None:
                walking = obj.dynamic and obj.speed_mps is not None and obj.speed_mps >= self.moving_speed_mps
                tr = self.tracks[obj.id] = _Track((obj.x, obj.y), last_detected_ns=obj.last_seen_ns,
                                                  moving=walking)
            gap = 0.0 if tr.last_frame_ns is None else min(max(stamp_ns - tr.last_frame_ns, 0) / NS,
                                                            self.max_frame_gap_s)
            tr.last_frame_ns = stamp_ns
            if obj.dynamic and np.hypot(obj.x - tr.origin[0], obj.y - tr.origin[1]) > self.moving_m:
                tr.moving = True
            if obj.id in detected:
                tr.unseen_s = 0.0
                tr.last_detected_ns = max(tr.last_detected_ns, obj.last_seen_ns, stamp_ns)
                continue
            if exp:
                tr.unseen_s += gap
            horizon = self.dynamic_horizon_s if obj.dynamic else self.static_horizon_s
            if tr.unseen_s > horizon:
                remove.append((obj.id, "not seen while in view"))
            elif tr.moving and (stamp_ns - max(tr.last_detected_ns, obj.last_seen_ns)) / NS \
                    > self.moving_unseen_s:
                remove.append((obj.id, "moving object lost"))
        for oid in list(self.tracks):
            if oid not in alive:
                del self.tracks[oid]
        return remove
