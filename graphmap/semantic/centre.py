"""Object centre, not the visible surface: the footprint centre of a detection from its depth pixels and a
per-class size prior (graphmap mode; the paper uses the depth at the box centre).

Per detection:

1. `surface_outline`: per image column of the box core (`box_core`, the full width on a side cut by the
   image border), a near quantile of the depths in the box's upper half (floor pixels sit in the lower
   part of a box) -> the visible outline of the object in the horizontal plane. Columns are split into
   depth-continuous runs (`centre_segment`, jumps > 0.25 m + 3 sigma): the run at the box centre is the
   object, background seen beside it (the wall behind a plant, a table behind a chair) is dropped, as are
   depths farther than the prior's diagonal (+ band) behind the nearest. When that run is the surface of
   another detection of the frame (a larger overlapping box of another class: a table in front of a
   chair), the pixels at and in front of it are masked and the object is looked for behind -- on both
   sides of it where the surface behind continues as one plane (`same_surface`: a TV behind a plant).
2. `footprint_centre`: near-round priors (length / width < 1.25: chair, person, plant) use a circle: the
   visible surface on the box-centre ray (its apex: the outline beside the ray less its `sagitta`) pushed
   back by half the visible width (the box's angular extent at the centre range), bounded by the prior's
   half width and half length (a circular prior, a plant's pot: the radius of the circle the box's edges are
   tangent to, within the size tolerance); a box cut by the
   image border fits a circle of the prior's mean radius to the visible arc (`circle_fit`; where the whole
   outline fits none behind it -- the arc with a table's corner beside it -- the piece at the box centre).
   Elongated priors (table, tv, couch, bed) and solid boxes (`box`: a refrigerator, whose flat front
   pushed back along the ray would slide sideways, seen obliquely or cut by the image border) use a
   rectangle of the prior's size (`rect_centre`): for every
   direction of its length axis (`rect_hypotheses`, 2.5 deg steps) it is placed against the outline --
   along each axis, if the outline spans >= 75 % of the extent and the camera is in front of the span the
   centre is its middle,
   otherwise the near face (a LiDAR silhouette's seen from in front or across its corner amid its noisy
   returns: `near_faces`) or, seen obliquely, the near end plus half the extent (or of the span, if longer;
   the far end where the image border cuts the near one: the object goes on hidden towards the camera) -- and
   costs the RMS distance of the outline points to its boundary plus the mismatch of its angular extent with
   the box's (on a border-cut side it only has to reach beyond the border). The cheapest placement wins. Cut
   on one side, the box's other edge is a real end of the object: the outline is extended to it
   (`_box_edge_point`), and an axis the outline only partly spans, or runs along into an occluder (the object
   may end at it or go on behind it), may end at either end of the span (both are tried).
   A box edge is not the object's end where something nearer straddles it (`side_end`: past the end of
   the surface run the depth jumps nearer within `EDGE_STRIP` of the box width of its edge -- a
   detector's modal box ends at the occluder; an amodal one reaching over it says where the object
   ends): that side is truncated, and the rectangle may go on behind the occluder but not past where it
   ends (`reach_left` / `reach_right`); where the depth jumps farther instead, the object's end is seen
   (`edge_left` / `edge_right`). Where an amodal box reaches over an occluder, its edge is the object's
   end but the surface run's end is the occluder's (`hidden_left` / `hidden_right`: a plant before a TV's
   near end): along an axis the outline runs into that side, the rectangle may end at either end of the
   span. A surface that goes on to the image border is cut by the border,
   whatever the box edge's last few pixels say. A LiDAR silhouette (the mapper's, for truncated boxes)
   is truncated the same way where its scan end is occluded. When both its ends are seen, a side it
   spans within `size_tolerance` of the prior is measured: the rectangle takes the seen length (plus
   half the beam spacing at each end), within that tolerance -- unless it runs into a truncated end. A
   measured side pays the length penalty per unit |log ratio| to the prior's: of two rectangles that fit
   a face, one as the prior's length and one as its width stretched, the first is taken. Returns a
   silhouette was cut from as not the object's (a wall beside it: `Outline.free`) were seen through where
   the object is not: a placement that hides them pays half their chord through it (`hidden_chord`).

Geometry is planar in base_link (x forward, y left), rays from the optical centre. Errors left: the prior
size vs the true size on the hidden side (a 1.2 x 0.7 table with the 1.5 x 0.85 prior: up to 0.15 m; less
on sides a silhouette measures), which sightings from several viewpoints average (the confirmed object's
running mean, `memory`) and the sizes their sightings agree on (`rect_hypotheses` with `length_scales` and
`width_scales`, fused in `footprint`, where the views' agreement on the centre tells a shorter length: a
rectangle shorter than the object is hardly penalised by one view); a single oblique view that fits the
prior better turned by 90 deg, which the sightings' summed costs per direction overrule (`footprint`).
The depth rows assume objects are roughly vertical prisms (furniture seen from a low camera).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np

OCCLUDER_TOL_M = 0.2  # a surface run this close to an occluder's range is the occluder
SAME_SURFACE_M = 0.03  # a column depth this close to its unmasked value is the same surface
ROUND_RATIO = 1.25  # priors closer to square than this are treated as round
DIRECTIONS = 72  # hypotheses for the direction of a rectangle's length axis over [0, pi) (2.5 deg)
# a face's returns lie within about two sigmas of it, the nearest about two sigmas in front: it is the median
# of the points up to this many sigmas of the range noise behind the nearest, over this middle fraction of
# the face (where there are this many)
FACE_BAND_SIGMAS = 4.0
FACE_CORE = 0.5
FACE_MIN_POINTS = 5
# ... seen from in front, or obliquely where its returns spread across the other axis this many sigmas (twice
# the band: a line's noise does not; an end seen past has only the long face's line across it)
FACE_SEEN_SIGMAS = 2 * FACE_BAND_SIGMAS
# a side measured longer or shorter than a hypothesis costs this many times the length penalty per unit
# |log ratio|: at the same weight as the prior's preference every length between the prior's and the measured
# one cost the same (a 1.4 m TV with the 1.0 m prior published at 1.05 m), now the measured one wins
STRETCH_WEIGHT = 2.0
ROWS_TOP, ROWS_BOTTOM = 0.05, 0.55  # rows of the box used (fractions from its top): floor pixels lie lower
# an occluder at a box edge is looked for within this fraction of the box width of it (detectors' box edges
# are off by a few % of the box size)
EDGE_STRIP = 0.1
DEPTH_SIGMA_PER_M2 = 0.002  # D435 RMS depth error ~ 0.002 z^2: jumps and surface continuations allow 3 sigma
# a surface going on above a box's top edge is looked for in these rows (fractions of the box height above it:
# a detector's box edge is off by a few % of its size), within this tolerance of its depth (+ 3 sigma)
ABOVE_ROWS = (0.25, 0.08)
ABOVE_TOL_M = 0.05


@dataclass(frozen=True)
class FreeRays:
    """Returns seen through the space an object might fill (a wall the LiDAR sees beside or behind it): rays
    from `origin` (2,) to `points` (n, 2), base_link xy; a placement that hides one pays for it. `margins`
    (n,): how far inside a rectangle a ray must pass to count (about a beam spacing at its range)."""

    origin: np.ndarray
    points: np.ndarray
    margins: np.ndarray


@dataclass(frozen=True)
class Outline:
    """Visible outline of one detection: points (n, 2) in base_link xy, the camera origin (2,) and the box's
    angular extent (left, right bearings in base_link, rad) and its centre bearing."""

    points: np.ndarray
    origin: np.ndarray
    bearing_left: float
    bearing_right: float
    bearing_centre: float
    truncated_left: bool = False  # the object goes on beyond the box there (image border, occluder)
    truncated_right: bool = False
    columns: np.ndarray | None = None  # depth-image columns of the points and their optical depths
    depths: np.ndarray | None = None  # (occlusion reasoning between detections of a frame)
    # a truncated side may extend up to this bearing (hidden behind an occluder whose shadow ends there;
    # unbounded beyond the image border)
    reach_left: float = np.inf
    reach_right: float = -np.inf
    ends_seen: bool = False  # both ends are edges against the background or an occluder (LiDAR silhouettes)
    # a truncated side ends at something nearer (an occluder), not at the image border
    occluded_left: bool = False
    occluded_right: bool = False
    # an untruncated side ends at a depth edge to the background (the object's end seen, not only the box's)
    edge_left: bool = False
    edge_right: bool = False
    # an untruncated side whose end an occluder inside the (amodal) box hides: the box edge is the object's
    # end, the outline's last points there are not
    hidden_left: bool = False
    hidden_right: bool = False
    free: FreeRays | None = None  # returns the object does not hide (LiDAR silhouettes)
    # range noise (1 sigma) of the points (LiDAR silhouettes): a face lies inside its returns, not at the
    # nearest (0: taken at its extreme point)
    noise_m: float = 0.0

    @property
    def border_sides(self) -> tuple[bool, bool]:
        """Per side (left, right): truncated by the image border, not by an occluder."""
        return (self.truncated_left and not self.occluded_left,
                self.truncated_right and not self.occluded_right)

    @property
    def border_cut(self) -> bool:
        """Truncated by the image border on a side, not by an occluder (which bounds the hidden side where it
        ends -- or, itself cut by the border, leaves it to the prior's size as the border does)."""
        return any(self.border_sides)

    @property
    def far_end_seen(self) -> bool:
        """Cut by the image border on one side, ending at a depth edge on the other: the object's end there
        is seen (a partial view that can place the object from that end)."""
        left_cut, right_cut = self.border_sides
        return ((left_cut and not self.truncated_right and self.edge_right)
                or (right_cut and not self.truncated_left and self.edge_left))


def column_depths(depth_m: np.ndarray, u0: float, u1: float, v0: float, v1: float, near_quantile: float,
                  behind: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(columns, per-column near-quantile depth) over depth rows [v0, v1) and columns [u0, u1] (depth
    pixels); zeros and non-finite values ignored, NaN where a column has none. With `behind`, pixels not
    farther than behind + OCCLUDER_TOL_M (an occluder) are ignored too."""
    h, w = depth_m.shape
    c0, c1 = max(int(np.floor(u0)), 0), min(int(np.ceil(u1)), w - 1)
    r0, r1 = max(int(np.floor(v0)), 0), min(int(np.ceil(v1)), h)
    if c1 < c0 or r1 <= r0:
        return np.zeros(0, np.int64), np.zeros(0)
    block = depth_m[r0:r1, c0:c1 + 1].astype(float)
    block = np.where(np.isfinite(block) & (block > 0), block, np.nan)
    if behind is not None:
        block = np.where(block > behind + OCCLUDER_TOL_M, block, np.nan)
    cols = np.arange(c0, c1 + 1)
    ok = np.any(~np.isnan(block), axis=0)
    z = np.full(len(cols), np.nan)
    if ok.any():
        z[ok] = nanquantile_columns(block[:, ok], near_quantile)
    return cols, z


def nanquantile_columns(block: np.ndarray, q: float) -> np.ndarray:
    """Per column of `block` (each with a finite value), the `q` quantile of its non-NaN values -- the same
    numbers as `np.nanquantile(block, q, axis=0)` (linear interpolation), which loops over the columns in
    Python; here one sort does all of them (20-70x faster on depth-image boxes)."""
    valid = ~np.isnan(block)
    last = valid.sum(axis=0) - 1
    srt = np.sort(np.where(valid, block, np.inf), axis=0)
    pos = q * last
    lo = np.floor(pos).astype(np.int64)
    hi = np.minimum(lo + 1, last)
    t = pos - lo
    cols = np.arange(block.shape[1])
    a, b = srt[lo, cols], srt[hi, cols]
    return np.where(t >= 0.5, b - (b - a) * (1 - t), a + (b - a) * t)  # numpy's lerp, to the bit


def centre_segment(cols: np.ndarray, z: np.ndarray, centre_col: float, jump_m: float) -> np.ndarray:
    """Mask of the depth-continuous run of columns at the box centre: runs split where neighbouring
    columns differ by more than `jump_m` (plus 3 sigma of D435 noise) or skip more than 3 columns; the run
    holding the column nearest to `centre_col` is kept (the detected object is at the box centre)."""
    n = len(z)
    if n < 2:
        return np.ones(n, bool)
    gate = jump_m + 3 * DEPTH_SIGMA_PER_M2 * np.minimum(z[1:], z[:-1]) ** 2
    split = (np.abs(np.diff(z)) > gate) | (np.diff(cols) > 3)
    label = np.concatenate([[0], np.cumsum(split)])
    chosen = label[int(np.argmin(np.abs(cols - centre_col)))]
    return label == chosen


def _covers(occluder: Outline, cols: np.ndarray, z: np.ndarray) -> float | None:
    """When the run (cols, z) is mostly the occluder's surface (>= half its columns are the occluder's, at
    its depth within OCCLUDER_TOL_M), the occluder's farthest depth there; else None."""
    if occluder.columns is None or occluder.depths is None or len(cols) == 0:
        return None
    common, i_run, i_occ = np.intersect1d(cols, occluder.columns, return_indices=True)
    if len(common) < 0.5 * len(cols):
        return None
    same = np.abs(z[i_run] - occluder.depths[i_occ]) <= OCCLUDER_TOL_M
    if same.sum() < 0.5 * len(cols):
        return None
    return float(np.max(occluder.depths[i_occ][same]))


def _surface_run(depth_m: np.ndarray, window: tuple[float, float, float, float], near_quantile: float,
                 centre_col: float, jump_m: float, behind: float | None) -> tuple[np.ndarray, np.ndarray]:
    cols, z = column_depths(depth_m, *window, near_quantile, behind)
    good = np.isfinite(z)
    cols, z = cols[good], z[good]
    if len(z) == 0:
        return cols, z
    seg = centre_segment(cols, z, centre_col, jump_m)
    return cols[seg], z[seg]


def _behind_occluder(depth_m: np.ndarray, window: tuple[float, float, float, float], near_quantile: float,
                     centre_col: float, jump_m: float, occluder_depth: float, run_cols: np.ndarray,
                     run_z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The surface run behind an occluder: pixels not farther than its depth (+ tolerance) masked, and the
    columns where what is left is still the occluder's run (`run_cols`, `run_z`: e.g. its side, receding
    continuously beyond the tolerance when seen obliquely) dropped too."""
    cols, z = column_depths(depth_m, *window, near_quantile, occluder_depth)
    good = np.isfinite(z)
    cols, z = cols[good], z[good]
    pos = np.searchsorted(run_cols, cols).clip(0, max(len(run_cols) - 1, 0))
    own = (len(run_cols) > 0) & (run_cols[pos] == cols) & (np.abs(z - run_z[pos]) <= SAME_SURFACE_M)
    cols, z = cols[~own], z[~own]
    if len(z) == 0:
        return cols, z
    seg = centre_segment(cols, z, centre_col, jump_m)
    keep = seg | same_surface(cols, z, seg)
    return cols[keep], z[keep]


def same_surface(cols: np.ndarray, z: np.ndarray, seg: np.ndarray) -> np.ndarray:
    """Columns outside the run `seg` on the continuation of its surface (its plane: 1 / depth affine in the
    column, within SAME_SURFACE_M + 3 sigma of the depth noise): the object seen on the occluder's other
    side too (a TV half hidden behind a plant in front of its middle)."""
    if seg.sum() < 3 or seg.all():
        return np.zeros(len(z), bool)
    slope, icpt = np.polyfit(cols[seg].astype(float), 1.0 / z[seg], 1)
    inv = slope * cols + icpt
    with np.errstate(divide="ignore", invalid="ignore"):
        expected = np.where(inv > 0, 1.0 / inv, np.inf)
    return ~seg & (np.abs(z - expected) <= SAME_SURFACE_M + 3 * DEPTH_SIGMA_PER_M2 * z ** 2)


def surface_outline(depth_m: np.ndarray, box: tuple[float, float, float, float], k: np.ndarray,
                    scale_uv: tuple[float, float], t_base_optical: np.ndarray, core: float,
                    near_quantile: float, band_m: float, image_width: int | None = None,
                    edge_px: float = 1.5, jump_m: float = 0.25,
                    occluders: list[Outline] | None = None,
                    cut: tuple[bool, bool] = (False, False)) -> Outline | None:
    """The nearest-surface outline of a box (cx, cy, w, h in colour pixels) from the aligned depth image
    (sampled at `scale_uv` = depth px per colour px); None when the box holds no valid depth. With
    `image_width`, a box within `edge_px` of the left/right border is flagged truncated on that side (its
    core then reaches the border). `occluders`: outlines of other detections of the frame (larger
    overlapping boxes of other classes); when the surface run at the box centre is (mostly) one of them
    -- same columns, same depths -- the pixels at and in front of it are ignored and the object is looked
    for behind (a chair behind a table). `cut`: sides the border of the image the box was detected in cuts
    (where that is not this depth image's border: `semantic.level`), truncated as at the border."""
    cx, cy, bw, bh = box
    su, sv = scale_uv
    trunc_l = cut[0] or (image_width is not None and cx - 0.5 * bw <= edge_px)
    trunc_r = cut[1] or (image_width is not None and cx + 0.5 * bw >= image_width - 1 - edge_px)
    half = 0.5 * core * bw
    v_top = cy - 0.5 * bh
    lo_u = cx - 0.5 * bw if trunc_l else cx - half
    hi_u = cx + 0.5 * bw if trunc_r else cx + half
    window = ((lo_u + 0.5) * su - 0.5, (hi_u + 0.5) * su - 0.5, (v_top + ROWS_TOP * bh + 0.5) * sv - 0.5,
              (v_top + ROWS_BOTTOM * bh + 0.5) * sv - 0.5)
    centre_col = (cx + 0.5) * su - 0.5
    cols, z = _surface_run(depth_m, window, near_quantile, centre_col, jump_m, None)
    hit = [b for b in (_covers(o, cols, z) for o in occluders or []) if b is not None]
    if hit:  # the run at the centre is another detection's surface, in front: look behind it
        behind = _behind_occluder(depth_m, window, near_quantile, centre_col, jump_m, max(hit), cols, z)
        if len(behind[1]) >= 3:
            cols, z = behind
    if len(z) == 0:
        return None
    keep = z <= float(np.min(z)) + band_m
    cols, z = cols[keep], z[keep]
    u = (cols + 0.5) / su - 0.5  # colour pixel of the column
    rows = (window[2], window[3])
    edge_l, edge_r = (cx - 0.5 * bw + 0.5) * su - 0.5, (cx + 0.5 * bw + 0.5) * su - 0.5
    margin = max(3.0, EDGE_STRIP * bw * su)
    border: tuple[str, int | None] = ("border", None)
    end_l = border if trunc_l else side_end(depth_m, rows, near_quantile, int(cols[0]), float(z[0]), -1,
                                            edge_l, margin, jump_m)
    end_r = border if trunc_r else side_end(depth_m, rows, near_quantile, int(cols[-1]), float(z[-1]), 1,
                                            edge_r, margin, jump_m)
    rot, trans = t_base_optical[:3, :3], t_base_optical[:3, 3]
    # each column's point at the row its depth came from: a camera turned down sees a face's rows at other
    # ranges (a level camera's rows all project to the same horizontal point)
    r0, r1 = max(int(np.floor(rows[0])), 0), min(int(np.ceil(rows[1])), depth_m.shape[0])
    block = depth_m[r0:r1, cols].astype(float)
    row = r0 + np.argmin(np.abs(np.where(np.isfinite(block) & (block > 0), block, np.inf) - z), axis=0)
    yn = ((row + 0.5) / sv - 0.5 - k[1, 2]) / k[1, 1]
    xn = (u - k[0, 2] - k[0, 1] * yn) / k[0, 0]
    p_opt = np.stack([xn * z, yn * z, z], axis=1)
    pts = (p_opt @ rot.T + trans)[:, :2]
    yn_band = (v_top + 0.5 * (ROWS_TOP + ROWS_BOTTOM) * bh - k[1, 2]) / k[1, 1]  # the rows the depth is from

    def bearing(uu: float, yn: float = yn_band) -> float:
        xq = (uu - k[0, 2] - k[0, 1] * yn) / k[0, 0]
        d = rot @ np.array([xq, yn, 1.0])
        return float(np.arctan2(d[1], d[0]))

    centre = bearing(cx)
    # the box's side is the object's at its top or bottom row: a camera turned down sees vertical edges lean
    # (they meet below the image), so the silhouette reaches the box side at one end only; of the bearings
    # there, the inner one is the object's (a level camera's are the same)
    ends_yn = [(v - k[1, 2]) / k[1, 1] for v in (v_top, v_top + bh)]
    left = min((bearing(cx - 0.5 * bw, yn) for yn in ends_yn), key=lambda b: _wrap(b - centre))
    right = max((bearing(cx + 0.5 * bw, yn) for yn in ends_yn), key=lambda b: _wrap(b - centre))

    def reach(end: tuple[str, int | None], box_bearing: float, side: int) -> float:
        if end[1] is None:
            return np.inf if side == 0 else -np.inf
        b = bearing((end[1] + 0.5) / su - 0.5)
        return max(b, box_bearing) if side == 0 else min(b, box_bearing)

    ends = ("end", "edge", "hidden")
    return Outline(pts, trans[:2].copy(), left, right, centre, end_l[0] not in ends,
                   end_r[0] not in ends,
                   cols.copy(), z.copy(), reach(end_l, left, 0), reach(end_r, right, 1),
                   occluded_left=end_l[0] == "occluded", occluded_right=end_r[0] == "occluded",
                   edge_left=end_l[0] == "edge", edge_right=end_r[0] == "edge",
                   hidden_left=end_l[0] == "hidden", hidden_right=end_r[0] == "hidden")


def side_end(depth_m: np.ndarray, rows: tuple[float, float], near_quantile: float, end_col: int, end_z: float,
             step: int, edge_col: float, margin: float, jump_m: float) -> tuple[str, int | None]:
    """How the surface run ending at depth column `end_col` (depth `end_z`) ends on one side, walking outward
    (`step` -1 left, +1 right) over the column depths of `rows`. The surface may go on continuously (within
    the run's jump gate) up to `margin` columns past the box edge `edge_col`; the first jump decides:
    ("edge", None) -- farther: the background beyond the object's end, a depth edge seen there;
    ("end", None) -- no jump before the margin (the surface goes on: what the object touches, or the
    surface is not the object's): the box edge is the object's end (the detector says so; the depth does
    not show it);
    ("hidden", None) -- an occluder that starts more than half the margin inside the box (the detector drew
    the hidden part: an amodal box) or ends before the margin (the object shows again within its box): the
    box edge is the object's end, the run's end is the occluder's, not the object's;
    ("occluded", col) -- nearer, an occluder straddling the box edge (a modal box ends at it): `col` is
    the depth column where it ends (the first one not nearer than the run's end again), None when it
    reaches the image border;
    ("border", None) -- the surface goes on to the image border (a box cut by the border, its edge a
    few pixels inside it)."""
    w = depth_m.shape[1]
    limit_col = edge_col + step * margin
    lim = int(np.clip(np.floor(limit_col) if step < 0 else np.ceil(limit_col), 0, w - 1))
    beyond_image = limit_col < 0 if step < 0 else limit_col > w - 1
    if (lim - end_col) * step <= 0:
        return ("border", None) if beyond_image else ("end", None)

    def outward(a: int, b: int) -> tuple[np.ndarray, np.ndarray]:  # column depths a..b in walking order
        cols, z = column_depths(depth_m, min(a, b), max(a, b), *rows, near_quantile)
        return (cols[::-1], z[::-1]) if step < 0 else (cols, z)

    cols, z = outward(end_col + step, lim)
    prev, start = end_z, None
    for c, zc in zip(cols, z):
        if not np.isfinite(zc):
            continue
        gate = jump_m + 3 * DEPTH_SIGMA_PER_M2 * min(zc, prev) ** 2
        if zc > prev + gate:
            return "edge", None  # background beyond the end
        if zc < prev - gate:
            start = int(c)
            break
        prev = float(zc)
    if start is None:
        return ("border", None) if beyond_image else ("end", None)
    if (start - (edge_col - 0.5 * step * margin)) * step < 0:
        return "hidden", None  # the box reaches over the occluder
    far = 0 if step < 0 else w - 1
    chunk = max(16, int(4 * margin))  # most occluders end within a few box margins: walk in chunks
    c0 = start
    while (far - c0) * step >= 0:
        c1 = max(c0 - chunk + 1, far) if step < 0 else min(c0 + chunk - 1, far)
        cols, z = outward(c0, c1)
        back = np.isfinite(z) & (z >= prev - OCCLUDER_TOL_M)
        if back.any():
            reach = int(cols[int(np.argmax(back))])
            return ("occluded", reach) if (reach - lim) * step > 0 else ("hidden", None)
        c0 = c1 + step
    return "occluded", None


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def round_centre(outline: Outline, length: float, width: float, size_tolerance: float = 0.0,
                 circular: bool = False) -> np.ndarray | None:
    """Centre of a near-round object: nearest surface on the box-centre ray, pushed back by half the
    visible width (angular box extent at the centre range), bounded by the prior's half width .. half
    length. A `circular` one (a plant's pot) with `size_tolerance` is pushed back by the radius of the
    circle whose tangents are the box's edges, r = r_surface sin a / (1 - sin a) for the box's angular half
    extent a, within that tolerance of those bounds (a prior's size is one pot among many). A box truncated
    by the image border: a circle of the mean prior half extent fitted to the visible arc (`circle_fit`),
    or to the piece of it at the box centre where the whole fits none."""
    o = outline.origin
    if outline.border_cut:
        radius = 0.25 * (length + width)
        centre = circle_fit(outline.points, o, radius)
        if centre is None:  # the arc with something beside it (a table's corner by a chair): the arc alone
            centre = circle_fit(outline.points[_piece_at_centre(outline, 0.5 * radius)], o, radius)
        return centre
    ray = np.array([np.cos(outline.bearing_centre), np.sin(outline.bearing_centre)])
    rel = outline.points - o
    along = rel @ ray
    across = rel @ np.array([-ray[1], ray[0]])
    near = np.abs(across) <= max(0.25 * width, 0.05)
    half_span = 0.5 * abs(float(_wrap(outline.bearing_left - outline.bearing_right)))
    push = 0.5 * width
    for _ in range(3):
        # the nearest surface: beside the ray a round front lies behind its apex by the sagitta there
        r_surface = (float(np.median(along[near] - sagitta(across[near], push))) if near.any()
                     else float(np.min(along)))
        if circular and size_tolerance > 0:
            sin_half = min(np.sin(half_span), 0.5)
            radius = r_surface * sin_half / (1.0 - sin_half)
            push = float(np.clip(radius, 0.5 * (1 - size_tolerance) * width,
                                 0.5 * (1 + size_tolerance) * length))
        else:  # the visible width at the centre range
            visible = 2.0 * (r_surface + push) * np.tan(half_span)
            push = float(np.clip(0.5 * visible, 0.5 * width, 0.5 * length))
    return o + (r_surface + push) * ray


def sagitta(offset: np.ndarray, radius: float) -> np.ndarray:
    """How far behind a circle's apex (radius `radius`) its surface lies at `offset` beside it."""
    return radius - np.sqrt(np.maximum(radius**2 - np.asarray(offset, float) ** 2, 0.0))


def _piece_at_centre(outline: Outline, gap_m: float) -> np.ndarray:
    """Mask of the outline's piece at the box-centre bearing: its points (in outline order, by bearing)
    split where consecutive ones lie more than `gap_m` apart (a round object's surface is continuous, even
    at its limb)."""
    pts = outline.points
    label = np.concatenate([[0], np.cumsum(np.hypot(*np.diff(pts, axis=0).T) > gap_m)])
    rel = pts - outline.origin
    at = int(np.argmin(np.abs(_wrap(np.arctan2(rel[:, 1], rel[:, 0]) - outline.bearing_centre))))
    return label == label[at]


def circle_fit(points: np.ndarray, origin: np.ndarray, radius: float,
               iterations: int = 10) -> np.ndarray | None:
    """Centre of a circle of known radius through the visible arc (Gauss-Newton on |p - c| - r), started
    behind the nearest point; None with fewer than 3 points or when the fit ends nearer than the arc."""
    if len(points) < 3:
        return None
    rel = points - origin
    rng = np.hypot(rel[:, 0], rel[:, 1])
    i = int(np.argmin(rng))
    c = points[i] + radius * rel[i] / max(rng[i], 1e-9)
    for _ in range(iterations):
        d = points - c
        n = np.maximum(np.hypot(d[:, 0], d[:, 1]), 1e-9)
        r = n - radius
        j = -d / n[:, None]
        step, *_ = np.linalg.lstsq(j, -r, rcond=None)
        c = c + step
        if np.hypot(*step) < 1e-4:
            break
    if np.hypot(*(c - origin)) < float(np.median(rng)):
        return None
    return c


def seen_interval(local: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per axis, the interval (lo, hi) the outline covers in rectangle-axis coordinates `local` (..., n, 2)
    (points along the second-last axis): its extreme points plus half the point spacing there (the real
    ends lie up to a beam spacing beyond them)."""
    lo, hi = local.min(axis=-2), local.max(axis=-2)
    if local.shape[-2] < 2:
        return lo, hi
    srt = np.sort(local, axis=-2)
    return lo - 0.5 * (srt[..., 1, :] - srt[..., 0, :]), hi + 0.5 * (srt[..., -1, :] - srt[..., -2, :])


def _rect_costs(pts: np.ndarray, origin: np.ndarray, yaws: np.ndarray, ext: np.ndarray,
                bearings: tuple[float, float], trunc: tuple[bool, bool] = (False, False),
                size_tolerance: float = 0.0, reach: tuple[float, float] = (np.inf, -np.inf),
                border: tuple[bool, bool] = (False, False),
                size_penalty_m: float = 0.0, free: FreeRays | None = None,
                hidden: tuple[bool, bool] = (False, False), noise_m: float = 0.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Place rectangles of extents `ext` (H, 2) (along yaw, across) at `yaws` (H,) against the outline (all
    hypotheses at once); returns (costs (H,) [m], centres (H, 2)). Along each axis: seen from in front of a
    span that covers >= 75 % of the extent, its middle; seen from beside it, the near face (or end) plus half
    the extent (or of the span, if longer) -- the far one where the image border (`border`) cuts the near end,
    as the object goes on hidden towards the camera there; partly seen from within and cut by the image
    border, or running along the axis into an occluder, the span's middle or either end of it (the other end
    is hidden), or running along it into a `hidden` side (an occluder inside the box hides the object's end
    there), either end of the span -- every combination is tried, the cheapest wins. With `size_tolerance`, an
    axis the outline spans (seen within that fraction of the extent) and does not run along into a truncated
    side is as long as seen (plus half the point spacing at each end), within that fraction (a 1.2 m table is
    not placed as the 1.5 m prior: its far end would overshoot the silhouette), centred on the seen interval
    (the ends' point spacings differ: a far end seen obliquely). A side measured longer or shorter than the
    hypothesis' extent costs `size_penalty_m` per unit |log ratio| (a rectangle the view fits only stretched
    is the less likely one). A placement that hides `free` returns (seen through it) adds their
    `hidden_chord`s summed over the outline's point count: each counts as a point that far off."""
    n_h = len(yaws)
    # what depends on the direction only is computed once per direction (U of them), shared by its lengths
    dirs, of = np.unique(yaws, return_inverse=True)
    c, s = np.cos(dirs), np.sin(dirs)
    axes_u = np.stack([np.stack([c, s], -1), np.stack([-s, c], -1)], 1)  # (U, 2, 2): rows are the unit axes
    local_u = np.einsum("nj,haj->hna", pts, axes_u)  # (U, n, 2) coordinates along the rectangle axes
    lo_u, hi_u = local_u.min(axis=1), local_u.max(axis=1)
    runs = _runs_along(pts, origin, axes_u)  # (2 sides, U, 2 axes)
    cam_u = axes_u @ origin  # (U, 2): the camera along the rectangle axes
    axes, lo, hi, cam = axes_u[of], lo_u[of], hi_u[of], cam_u[of]
    span = hi - lo
    prior = np.asarray(ext, float)
    full = span >= 0.75 * prior
    half_sum = 0.5 * (lo + hi)
    middle = half_sum
    ext = prior
    if size_tolerance > 0:
        seen_lo, seen_hi = (bound[of] for bound in seen_interval(local_u))
        seen = seen_hi - seen_lo
        measured = np.clip(seen, (1 - size_tolerance) * prior, (1 + size_tolerance) * prior)
        use = (seen >= (1 - size_tolerance) * prior) & ~_runs_into(runs, trunc)[of]
        ext = np.where(use, measured, prior)
        middle = np.where(use, 0.5 * (seen_lo + seen_hi), middle)  # a measured side: its seen interval's
    in_front = full & (lo <= cam) & (cam <= hi)
    below, above = ~in_front & (cam < lo), ~in_front & (cam > hi)
    reach_out = 0.5 * np.maximum(ext, span)
    near_cut = _near_end_cut(pts, origin, local_u, lo_u, hi_u, runs, border)[of]  # (H, 2 axes, 2 sides)
    face_lo, face_hi = (face[of] for face in near_faces(local_u, lo_u, hi_u, cam_u, noise_m))
    below_from = np.where(near_cut[..., 0], hi - reach_out, face_lo + 0.5 * np.maximum(ext, hi - face_lo))
    above_from = np.where(near_cut[..., 1], lo + reach_out, face_hi - 0.5 * np.maximum(ext, face_hi - lo))
    beside = np.where(below, below_from, np.where(above, above_from, half_sum))
    first = np.where(in_front, middle, beside)
    either_end = ~in_front & ~below & ~above & (trunc[0] or trunc[1])
    # along an axis the outline runs into an occluder, the object may end at it or go on behind it
    # (or into a hidden side: the run's end there is the occluder's shadow, not the object's end)
    either_end |= _runs_into(runs, ((trunc[0] and not border[0]) or hidden[0],
                                    (trunc[1] and not border[1]) or hidden[1]))[of]
    options = np.stack([first, lo + 0.5 * ext, hi - 0.5 * ext], -1)  # (H, 2 axes, 3)
    valid = np.stack([np.ones_like(either_end), either_end, either_end], -1)
    u, v = np.broadcast_arrays(options[:, 0, :, None], options[:, 1, None, :])
    centres = np.stack([u, v], -1).reshape(n_h, 9, 2)
    ok = (valid[:, 0, :, None] & valid[:, 1, None, :]).reshape(n_h, 9)
    hh, cc = np.nonzero(ok)  # only the valid combinations (most hypotheses have one)
    cost = np.full(ok.shape, np.inf)
    along_u, across_u = np.ascontiguousarray(local_u[..., 0]), np.ascontiguousarray(local_u[..., 1])
    m = of[hh]
    cost[hh, cc] = _placement_costs((along_u[m], across_u[m]), centres[hh, cc], axes[hh], origin, ext[hh],
                                    bearings, trunc, reach)
    if free is not None and len(free.points):
        cost[hh, cc] += hidden_chord(free, centres[hh, cc], axes[hh], ext[hh]).sum(axis=1) / len(pts)
    best = np.argmin(cost, axis=1)
    rows = np.arange(n_h)
    stretch = size_penalty_m * np.abs(np.log(ext / prior)).sum(axis=1)
    return cost[rows, best] + stretch, np.einsum("ha,haj->hj", centres[rows, best], axes)


def near_faces(local: np.ndarray, lo: np.ndarray, hi: np.ndarray, cam: np.ndarray, noise_m: float
               ) -> tuple[np.ndarray, np.ndarray]:
    """Per direction (U) and rectangle axis: where the faces across that axis at the low and the high end of
    the outline's span lie (U, 2) each. Seen from in front (the camera `cam` (U, 2) within the span along the
    other axis) or obliquely (the outline spans FACE_SEEN_SIGMAS along the other axis: a face across the
    view), the extreme point (`lo` / `hi`, (U, 2)) is the nearest of the face's noisy returns, about two
    sigmas (`noise_m`) before it (a couch's front 3 cm before it at 1.5 cm, 2.3 cm across its corner): the
    face is the median of the points within FACE_BAND_SIGMAS sigmas of the extreme over the middle FACE_CORE
    of that span (a round object's front curves away beside its apex: a person's), where there are
    FACE_MIN_POINTS of them. Else (an end seen past, only the long face's line across it, whose extreme is
    where the beams reach it) the extreme point."""
    if noise_m <= 0:
        return lo, hi
    band = FACE_BAND_SIGMAS * noise_m
    faces = (lo.copy(), hi.copy())
    for a in (0, 1):
        b = 1 - a
        mid, half = 0.5 * (lo[:, b] + hi[:, b]), 0.5 * (hi[:, b] - lo[:, b])
        core = np.abs(local[..., b] - mid[:, None]) <= FACE_CORE * half[:, None]  # (U, n)
        seen = (lo[:, b] <= cam[:, b]) & (cam[:, b] <= hi[:, b])  # from in front ...
        seen |= hi[:, b] - lo[:, b] >= FACE_SEEN_SIGMAS * noise_m  # ... or obliquely, as a surface
        for face, end, sign in ((faces[0], lo, 1.0), (faces[1], hi, -1.0)):
            depth = sign * (local[..., a] - end[:, a, None])  # (U, n) behind the extreme point
            on = core & (depth <= band)
            enough = seen & (on.sum(axis=1) >= FACE_MIN_POINTS)
            if enough.any():
                med = np.nanmedian(np.where(on[enough], depth[enough], np.nan), axis=1)
                face[enough, a] = end[enough, a] + sign * med
    return faces


def _near_end_cut(pts: np.ndarray, origin: np.ndarray, local: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  runs: np.ndarray, border: tuple[bool, bool]) -> np.ndarray:
    """Per hypothesis and rectangle axis (`runs`: `_runs_along`), whether the end of the span nearer the
    camera -- lo seen from below, hi seen from above: (H, 2, 2) -- is where the image border (`border`: left,
    right) cuts the outline, which runs along that axis into it. That end is not the object's, which goes on
    hidden towards the camera: its far end is."""
    cut = np.zeros(lo.shape + (2,), bool)
    if not (border[0] or border[1]) or len(pts) < 2:
        return cut
    rel = pts - origin
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    tol = np.maximum(0.1 * (hi - lo), 0.02)
    for side, i in ((0, int(np.argmax(ang))), (1, int(np.argmin(ang)))):
        if border[side]:
            at = local[:, i, :]  # (H, 2): where the cut point lies along each axis (not both ends of it)
            cut[..., 0] |= runs[side] & (at <= lo + tol) & (at < hi - tol)
            cut[..., 1] |= runs[side] & (at >= hi - tol) & (at > lo + tol)
    return cut


def _runs_along(pts: np.ndarray, origin: np.ndarray, axes: np.ndarray) -> np.ndarray:
    """Per outline side (left, right), hypothesis and rectangle axis (axes (H, 2, 2)): (2, H, 2) whether the
    outline runs along that axis into that side (the direction of its last points there): where the side is
    truncated, the object may go on hidden along that axis and its span does not measure it."""
    runs = np.zeros((2,) + axes.shape[:2], bool)
    if len(pts) < 2:
        return runs
    rel = pts - origin
    order = np.argsort(np.arctan2(rel[:, 1], rel[:, 0]))  # right to left
    k = min(4, len(pts))
    for side, (a, b) in ((0, (order[-k], order[-1])), (1, (order[k - 1], order[0]))):
        t = pts[b] - pts[a]
        n = float(np.hypot(*t))
        if n > 1e-9:
            runs[side] = np.abs(axes @ t) / n > np.cos(np.pi / 4)
    return runs


def _runs_into(runs: np.ndarray, sides: tuple[bool, bool]) -> np.ndarray:
    """(H, 2): whether the outline runs along each axis into one of `sides` (left, right; `_runs_along`)."""
    return (runs[0] & sides[0]) | (runs[1] & sides[1])


def hidden_chord(free: FreeRays, centres_local: np.ndarray, axes: np.ndarray, ext: np.ndarray) -> np.ndarray:
    """Per rectangle (K: centres in its own axes `axes` (K, 2, 2), extents `ext` (K, 2)) and free ray (F):
    half the length of the ray's segment from its origin to its return inside the rectangle, shrunk by the
    ray's margin (K, F): a rectangle that hides a return seen through it pays half the chord (zero for
    one the ray misses or grazes within the margin)."""
    a = axes @ free.origin - centres_local  # (K, 2): the ray origin in each rectangle's axes
    b = np.einsum("fj,kaj->kfa", free.points, axes) - centres_local[:, None, :]  # (K, F, 2)
    d = b - a[:, None, :]
    half = np.maximum(0.5 * ext[:, None, :] - free.margins[None, :, None], 0.0)  # (K, F, 2)
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (-half - a[:, None, :]) / d
        t2 = (half - a[:, None, :]) / d
    inside = np.abs(a[:, None, :]) <= half  # a ray parallel to an axis: all or nothing along it
    parallel = np.abs(d) < 1e-12
    lo = np.where(parallel, np.where(inside, 0.0, np.inf), np.minimum(t1, t2))
    hi = np.where(parallel, np.where(inside, 1.0, -np.inf), np.maximum(t1, t2))
    t0 = np.maximum(lo.max(axis=2), 0.0)
    t_end = np.minimum(hi.min(axis=2), 1.0)
    return 0.5 * np.maximum(t_end - t0, 0.0) * np.hypot(d[..., 0], d[..., 1])


def _placement_costs(local: tuple[np.ndarray, np.ndarray], centre_local: np.ndarray, axes: np.ndarray,
                     origin: np.ndarray, ext: np.ndarray, bearings: tuple[float, float],
                     trunc: tuple[bool, bool], reach: tuple[float, float] = (np.inf, -np.inf)) -> np.ndarray:
    """Per placement (M of them: outline points `local` -- their coordinates along and across its
    rectangle's axes `axes` (M, 2, 2), (M, n) each -- centre (M, 2), extents (M, 2)): the RMS distance of the
    outline points to the rectangle's boundary, plus its angular-extent mismatch with the box times the range
    (a truncated side has to reach beyond the box's bearing, but not past `reach`)."""
    # per axis, the distance outside (+) / inside (-) the rectangle's sides (one contiguous array per axis:
    # the elementwise passes over (M, n) are the placement's cost)
    du = np.abs(local[0] - centre_local[:, 0, None])
    du -= 0.5 * ext[:, 0, None]
    dv = np.abs(local[1] - centre_local[:, 1, None])
    dv -= 0.5 * ext[:, 1, None]
    # squared distance to the boundary: inside (both negative), that of the nearest side; outside, that of
    # the nearest boundary point (the positive parts)
    sq = np.minimum(np.maximum(du, dv), 0.0)
    sq *= sq
    for part in (du, dv):
        np.maximum(part, 0.0, out=part)
        part *= part
        sq += part
    fit = np.sqrt(sq.mean(axis=-1))
    signs = 0.5 * np.array([[1, 1], [1, -1], [-1, 1], [-1, -1]], float)
    corners = centre_local[:, None, :] + signs * ext[:, None, :]  # (M, 4, 2)
    rel = corners @ axes - origin  # back to base xy
    ang = np.arctan2(rel[..., 1], rel[..., 0])
    mid = 0.5 * (bearings[0] + bearings[1])
    ang = mid + _wrap(ang - mid)
    rng = np.linalg.norm(np.einsum("ma,maj->mj", centre_local, axes) - origin, axis=-1)
    # the rectangle must project onto the box; where the box is cut by the image border, beyond it
    a_left, a_right = ang.max(axis=-1), ang.min(axis=-1)
    left_err = (np.maximum(bearings[0] - a_left, 0.0) + np.maximum(a_left - reach[0], 0.0) if trunc[0]
                else np.abs(a_left - bearings[0]))
    right_err = (np.maximum(a_right - bearings[1], 0.0) + np.maximum(reach[1] - a_right, 0.0) if trunc[1]
                 else np.abs(a_right - bearings[1]))
    return fit + rng * (left_err + right_err)


def _box_edge_point(outline: Outline) -> np.ndarray:
    """Where the box's uncut side edge meets the object: the outline point nearest that bearing moved
    onto it at the same range (the box core leaves the object's real end out of the outline)."""
    edge = outline.bearing_right if outline.truncated_left else outline.bearing_left
    rel = outline.points - outline.origin
    ang = np.arctan2(rel[:, 1], rel[:, 0])
    i = int(np.argmin(np.abs(_wrap(ang - edge))))
    return outline.origin + float(np.hypot(*rel[i])) * np.array([np.cos(edge), np.sin(edge)])


def rect_hypotheses(outline: Outline, length: float, width: float, size_tolerance: float = 0.0,
                    yaw_offset: float = 0.0, length_scales: Sequence[float] = (1.0,),
                    length_penalty_m: float = 0.0, width_scales: Sequence[float] = (1.0,)
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The prior rectangle placed against the outline for each of `DIRECTIONS` directions of its length
    axis, theta_k = k pi / DIRECTIONS - `yaw_offset` in base_link (k pi / DIRECTIONS in a frame rotated by
    `yaw_offset`, e.g. the map's with the base yaw: sightings from several viewpoints then share the
    directions), and for each size: `length_scales` x the prior's length by `width_scales` x its width (the
    fit cost plus `length_penalty_m` x (|log length scale| + |log width scale|), and STRETCH_WEIGHT times as
    much per unit |log ratio| of a side measured within `size_tolerance`): (costs (S * DIRECTIONS,) [m],
    centres (S * DIRECTIONS, 2) in base_link), hypothesis s * DIRECTIONS + k for direction k and size s =
    width index x len(length_scales) + length index. See the module doc."""
    left, right = outline.bearing_left, outline.bearing_right  # left > right (y left)
    pts = outline.points
    if outline.truncated_left != outline.truncated_right and outline.columns is not None:
        pts = np.vstack([pts, _box_edge_point(outline)])  # a camera outline stops at the box core
    tol = size_tolerance if outline.ends_seen else 0.0
    ws, ls = np.meshgrid(np.asarray(width_scales, float), np.asarray(length_scales, float), indexing="ij")
    scales = np.stack([ls.ravel(), ws.ravel()], axis=1)  # (S, 2): s = width index x lengths + length index
    yaws = np.tile(np.pi * np.arange(DIRECTIONS) / DIRECTIONS - yaw_offset, len(scales))
    ext = np.repeat(scales * (length, width), DIRECTIONS, axis=0)
    costs, centres = _rect_costs(pts, outline.origin, yaws, ext, (left, right),
                                 (outline.truncated_left, outline.truncated_right), tol,
                                 (outline.reach_left, outline.reach_right), outline.border_sides,
                                 STRETCH_WEIGHT * length_penalty_m, outline.free,
                                 (outline.hidden_left, outline.hidden_right), outline.noise_m)
    return costs + length_penalty_m * np.repeat(np.abs(np.log(scales)).sum(axis=1), DIRECTIONS), centres


def rect_centre(outline: Outline, length: float, width: float, size_tolerance: float = 0.0) -> np.ndarray:
    """Centre of an elongated object: the best-fitting placement of the prior rectangle (see module doc);
    `size_tolerance`: see `_rect_costs` (applied to outlines that reach the object's ends: LiDAR
    silhouettes, whose points are not cut to the box core)."""
    costs, centres = rect_hypotheses(outline, length, width, size_tolerance)
    return centres[int(np.argmin(costs))]


def footprint_centre(outline: Outline, length: float, width: float, size_tolerance: float = 0.0,
                     circular: bool = False, box: bool = False) -> np.ndarray | None:
    """Footprint centre (base_link xy) of an object of prior `length` x `width` (`circular`: see
    `round_centre`) from its visible outline (None: a round object's arc does not fit). An elongated
    object's box truncated by the image border is placed with the border constraint only (the rectangle
    must reach beyond it): weak, the mapper uses the LiDAR silhouette instead. A `box` (a solid box with
    flat faces, a refrigerator) is placed as a rectangle even when its prior is near square."""
    if len(outline.points) < 3 or (length < ROUND_RATIO * width and not box):
        return round_centre(outline, length, width, size_tolerance, circular)
    return rect_centre(outline, length, width, size_tolerance)


def surface_above_box(depth_m: np.ndarray, box: tuple[float, float, float, float], k: np.ndarray,
                      scale_uv: tuple[float, float], t_base_optical: np.ndarray, points: np.ndarray,
                      scale: float = 1.0, rows: tuple[float, float] = ABOVE_ROWS,
                      tol_m: float = ABOVE_TOL_M) -> np.ndarray:
    """Per point (n, 2) in base_link xy, at the camera's height (LiDAR returns): whether the depth image
    (times the depth `scale` correction) shows its surface going on above the top edge of the `box` (cx,
    cy, w, h in colour pixels) -- the median distance ahead (along the optical axis' heading) of the rows
    `rows` (fractions of the box height) above it, in the point's column, within `tol_m` + 1.2 x 0.002 z^2
    of the point's (z its optical depth: 3 sigma of that median, whose noise is ~0.4 of a pixel's): a wall
    the box overlaps, not the object, which ends at its box's top. False where that is not seen (the box's top at the image's, a column outside the image,
    no depth there)."""
    cx, cy, bw, bh = box
    su, sv = scale_uv
    dw = depth_m.shape[1]
    v_top = cy - 0.5 * bh
    r0 = max(0, int(np.floor((v_top - rows[0] * bh + 0.5) * sv - 0.5)))
    r1 = int(np.floor((v_top - rows[1] * bh + 0.5) * sv - 0.5))
    out = np.zeros(len(points), bool)
    if r1 <= r0 or len(points) == 0:
        return out
    rot, trans = t_base_optical[:3, :3], t_base_optical[:3, 3]
    p_base = np.column_stack([points, np.full(len(points), trans[2])])
    p_opt = (p_base - trans) @ rot  # rot.T applied to each row
    z = p_opt[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = k[0, 0] * p_opt[:, 0] / z + k[0, 2]
    col = np.floor((u + 0.5) * su)  # the depth column holding colour column u
    seen = (z > 0) & np.isfinite(col) & (col >= 0) & (col < dw)
    if not seen.any():
        return out
    block = depth_m[r0:r1, col[seen].astype(np.int64)].astype(float)
    block[~(np.isfinite(block) & (block > 0))] = np.nan
    # compared as distances ahead along the optical axis' heading: a camera turned down sees the wall above
    # the box at other optical depths than the point at its own height (a level camera's are the same)
    heading = rot[:2, 2] / np.hypot(rot[0, 2], rot[1, 2])
    yn = ((np.arange(r0, r1) + 0.5) / sv - 0.5 - k[1, 2]) / k[1, 1]
    xn = (u[seen][None, :] - k[0, 2] - k[0, 1] * yn[:, None]) / k[0, 0]
    ahead = heading @ rot[:2, :2] @ np.stack([xn, np.broadcast_to(yn[:, None], xn.shape)]).reshape(2, -1)
    ahead = ahead.reshape(xn.shape) + heading @ rot[:2, 2]  # per unit optical depth, per row and point
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns: no depth above the box there
        above = scale * np.nanmedian(block * ahead, axis=0)
    zs, ahead_of_point = z[seen], (points[seen] - trans[:2]) @ heading
    out[seen] = np.abs(above - ahead_of_point) <= tol_m + 1.2 * DEPTH_SIGMA_PER_M2 * zs ** 2
    return out


def surface_range(outline: Outline) -> float:
    """Distance from the camera origin to the visible surface on the box-centre ray."""
    ray = np.array([np.cos(outline.bearing_centre), np.sin(outline.bearing_centre)])
    rel = outline.points - outline.origin
    along = rel @ ray
    across = rel @ np.array([-ray[1], ray[0]])
    near = np.abs(across) <= 0.1
    return float(np.median(along[near])) if near.any() else float(np.min(along))


def scale_outline(outline: Outline, factor: float) -> Outline:
    """The outline with its ranges from the camera origin scaled (a depth-scale correction)."""
    pts = outline.origin + factor * (outline.points - outline.origin)
    return replace(outline, points=pts, depths=None if outline.depths is None else outline.depths * factor)
