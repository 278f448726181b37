"""One orientation for an elongated object over its sightings: summed fit costs per direction of the length
axis, the object at the mean of its sightings' placements at the agreed direction."""

from __future__ import annotations

import numpy as np
import pytest

from graphmap.config import load_config
from graphmap.semantic.centre import DIRECTIONS, Outline, rect_hypotheses
from graphmap.semantic.footprint import FootprintHypotheses, JointFootprint
from graphmap.semantic.memory import SemanticMemory
from graphmap.semantic.objects import ObjectObservation
from test_semantic_centre import looking_at, outline_of, prism

NS = 1_000_000_000
TRUE = np.array([2.0, 1.0])
TURNED = TRUE + [0.0, 0.4]  # the same sighting's placement with the length axis turned by 90 deg


def two_way(k_right: int, prefers_right: bool) -> FootprintHypotheses:
    """A sighting that fits two orientations: the right one (direction k_right, centre at TRUE) and the one
    turned by 90 deg (centre 0.4 m off); a view that prefers the wrong turn fits the right one only a
    little worse, one that prefers the right turn rules the wrong one out (an L against a single face)."""
    cost = np.full(DIRECTIONS, 1.0)
    centre = np.tile(TRUE + [0.3, 0.3], (DIRECTIONS, 1))
    k_turned = (k_right + DIRECTIONS // 2) % DIRECTIONS
    cost[k_right], cost[k_turned] = (0.05, 0.6) if prefers_right else (0.15, 0.04)
    centre[k_right], centre[k_turned] = TRUE, TURNED
    return FootprintHypotheses(cost, centre)


def test_sightings_that_take_the_wrong_turn_are_placed_at_the_agreed_orientation():
    views = [two_way(3, i % 5 < 3) for i in range(20)]  # 40 % prefer the wrong turn
    fp = JointFootprint(DIRECTIONS, 0.1)
    for h in views:
        fp.add(h)
    assert fp.direction() == 3
    assert np.allclose(fp.position(), TRUE)
    mean_of_best = np.mean([h.best() for h in views], axis=0)
    assert np.linalg.norm(mean_of_best - TRUE) > 0.15  # what the running mean of the sightings gave


def test_a_few_confident_outlier_views_do_not_outvote_the_rest():
    """3 of 10 views whose outline is not the object's alone fit a diagonal and nothing else (1.2 m cost
    elsewhere); the 7 others fit the object's direction, the diagonal 0.13-0.19 m worse. Summed raw costs
    take the diagonal (0.6 m off); the capped votes keep the object's direction."""
    good = []
    for i in range(7):
        cost = np.full(DIRECTIONS, 0.5)
        cost[0], cost[18] = 0.06, 0.06 + 0.13 + 0.01 * i
        good.append(FootprintHypotheses(cost, np.tile(TRUE, (DIRECTIONS, 1))))
    odd = []
    for _ in range(3):
        cost = np.full(DIRECTIONS, 1.2)
        cost[18] = 0.2
        odd.append(FootprintHypotheses(cost, np.tile(TRUE + [0.45, 0.45], (DIRECTIONS, 1))))
    fp = JointFootprint(DIRECTIONS, 0.1)
    for h in good + odd:
        fp.add(h)
    assert fp.direction() == 0
    raw = sum(h.cost for h in good + odd)
    assert int(np.argmin(raw)) == 18  # what the raw sum chose


def test_per_direction_means_are_robust_and_move_with_the_object():
    fp = JointFootprint(DIRECTIONS, 0.1)
    for dy in (0.0, 0.02, -0.02, 0.0, 1.0):  # the last sighting 1 m off pulls only with weight 0.1 / 1
        fp.add(FootprintHypotheses(np.zeros(DIRECTIONS), np.tile(TRUE + [0.0, dy], (DIRECTIONS, 1))))
    x, y = fp.position()
    assert x == pytest.approx(TRUE[0]) and 1.0 + 0.015 < y < 1.0 + 0.03
    fp.shift(0.5, -0.25)
    assert fp.position() == pytest.approx((x + 0.5, y - 0.25))
    fp.add(two_way(3, True), weight=0.0)  # a zero-weight sighting changes nothing
    assert fp.position() == pytest.approx((x + 0.5, y - 0.25))



def test_a_direction_that_fits_a_view_badly_takes_little_of_its_centre():
    """Ten first views (an occluded end) prefer the wrong turn and fit the right direction 0.8 m worse; their
    centres there are 0.6 m off. Twenty-five good views then agree on the right direction. The object sits
    within 0.1 m of their centre: the first views' centres count by their fit (with the 0.1 m Huber weight
    alone the first views' mean held it 0.4 m off)."""
    k, off = 36, TRUE + [0.0, -0.6]
    first = []
    for _ in range(10):
        cost = np.full(DIRECTIONS, 1.0)
        cost[0], cost[k] = 0.05, 0.85
        centre = np.tile(off, (DIRECTIONS, 1))
        first.append(FootprintHypotheses(cost, centre))
    good = []
    for _ in range(25):
        cost = np.full(DIRECTIONS, 1.0)
        cost[k], cost[0] = 0.02, 0.7
        good.append(FootprintHypotheses(cost, np.tile(TRUE, (DIRECTIONS, 1))))
    fp = JointFootprint(DIRECTIONS, 0.1)
    for h in first + good:
        fp.add(h)
    assert fp.direction() == k
    assert np.linalg.norm(np.array(fp.position()) - TRUE) < 0.1

def test_views_around_a_short_table_agree_on_its_orientation():
    """The default world's 1.2 x 0.7 table (prior 1.5 x 0.85) seen from 3 m over a quarter turn round it: a
    third of the single views fit the prior better on a diagonal or turned by 90 deg (0.2-0.4 m off); the
    joint footprint keeps the table's orientation and is nearer than the mean of the views."""
    truth, yaw = np.array([7.96, 1.75]), 0.07
    table = prism("dining table", *truth, yaw, "box", 1.2, 0.7, 0.75)
    fp = JointFootprint(DIRECTIONS, 0.1)
    best = []
    for bearing in np.radians(np.arange(-150, -89, 5)):
        pose = looking_at(tuple(truth), 3.0, bearing)
        pose[2] += 0.4  # the table off the image centre
        cost, centres = rect_hypotheses(outline_of([table], pose, 1.5, 0.85), 1.5, 0.85, 0.3,
                                        yaw_offset=float(pose[2]))
        c, s = np.cos(pose[2]), np.sin(pose[2])
        h = FootprintHypotheses(cost, centres @ np.array([[c, -s], [s, c]]).T + pose[:2])
        fp.add(h)
        best.append(h.best())
    joint = np.linalg.norm(np.array(fp.position()) - truth)
    assert joint < np.linalg.norm(np.mean(best, axis=0) - truth) - 0.03
    assert joint < 0.12  # left: the prior's size
    assert abs(np.pi * fp.direction() / DIRECTIONS - yaw) < np.radians(10)


def _obs(t_s: float, h: FootprintHypotheses) -> ObjectObservation:
    x, y = h.best()
    return ObjectObservation(round(t_s * NS), "dining table", 0.9, float(x), float(y), 0.0, 2.0, 0.0,
                             (1.0, 2.0, 3.0, 4.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), hypotheses=h)


@pytest.mark.parametrize(("joint", "refine"), [(True, True), (False, True), (True, False)])
def test_memory_promotes_and_refines_at_the_agreed_orientation(joint: bool, refine: bool):
    flags = [f"semantic.centre.joint_orientation={str(joint).lower()}",
             f"semantic.refine_positions={str(refine).lower()}"]
    cfg = load_config(overrides=["semantic.mode=graphmap", "semantic.centre.length_scales=[1.0]",
                               "semantic.centre.width_scales=[1.0]", *flags])
    joint = joint and refine  # a refinement: frozen objects keep the mean of their promoting sightings
    mem = SemanticMemory(cfg.semantic)
    views = [two_way(3, i % 5 < 3) for i in range(30)]
    promoted = []
    for i, h in enumerate(views[:10]):
        promoted += mem.update([_obs(0.1 * i, h)]).promoted
    (oid,) = promoted
    o = mem.get(oid)
    err = np.hypot(o.x - TRUE[0], o.y - TRUE[1])
    assert (err < 1e-9) if joint else (err > 0.1)
    for i, h in enumerate(views[10:]):
        mem.update([_obs(1.0 + 0.1 * i, h)])
    o = mem.get(oid)
    err = np.hypot(o.x - TRUE[0], o.y - TRUE[1])
    if joint:
        assert err < 1e-9
    elif refine:  # the periodic refit over the sightings' own centres: the majority's spot (and since, the
        assert 0 < err < 0.05  # running mean's pull of the last few)
    else:
        assert err > 0.05
    prior = cfg.semantic.prior("dining table")
    if joint:
        assert o.footprint is not None
        assert (o.footprint.yaw, o.footprint.length, o.footprint.width) == pytest.approx(
            (3 * np.pi / DIRECTIONS, prior.length, prior.width))
    else:
        assert o.footprint is None
    assert mem.objects()[0].footprint == o.footprint
    if joint:  # re-anchored 1 m along x: the placements move with it (or the next sighting pulls it back)
        mem.move(oid, o.x + 1.0, o.y)
        h = two_way(3, False)
        mem.update([_obs(5.0, FootprintHypotheses(h.cost, h.centre + [1.0, 0.0]))])
        o = mem.get(oid)
        assert (o.x, o.y) == pytest.approx((TRUE[0] + 1.0, TRUE[1]))


def test_views_along_a_long_tv_agree_on_its_length():
    """Office seed 4's 1.42 m TV (prior 1.0 x 0.2) seen end-first while walking towards it: placed at the
    prior's length from its near end every view lands ~0.2 m short along it; the far end's bearing says
    where it ends, and the sightings' summed costs over length multiples agree on ~1.4 x the prior."""
    truth, yaw = np.array([7.38, 11.54]), 1.569
    tv = prism("tv", *truth, yaw, "box", 1.42, 0.26, 1.12)
    scales = load_config().semantic.centre.length_scales
    prior_only, free = JointFootprint(DIRECTIONS, 0.1), JointFootprint(DIRECTIONS, 0.1, scales, 0.2)
    for y in np.arange(7.3, 8.65, 0.1):
        pose = np.array([8.5, y, 1.57])
        outline = outline_of([tv], pose, 1.0, 0.2)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        for fp, sc in ((prior_only, [1.0]), (free, scales)):
            cost, centres = rect_hypotheses(outline, 1.0, 0.2, 0.3, float(pose[2]), sc, 0.05)
            fp.add(FootprintHypotheses(cost, centres @ np.array([[c, -s], [s, c]]).T + pose[:2]))
    err_prior = np.linalg.norm(np.array(prior_only.position()) - truth)
    err_free = np.linalg.norm(np.array(free.position()) - truth)
    assert err_prior > 0.12
    assert err_free < 0.06
    axis, length, width = free.rectangle()
    assert length == pytest.approx(1.4, abs=0.1) and width == 0.2
    assert abs(axis - (yaw - np.pi)) < np.radians(5)  # the axis' direction in [-pi/2, pi/2)


def test_views_across_a_corner_tell_a_table_narrower_than_its_prior():
    """The default world's 1.4 x 0.7 m tables (prior 1.5 x 0.85) seen while walking past their long side,
    2 m from it, from beyond one end to beyond the other: placed with the prior's width from the face they
    show, they sit (0.85 - 0.7) / 2 m too far behind it whatever the length. The views past the table's ends
    see the end face across the corner, and the rectangle's width then decides how far its silhouette
    reaches: with width multiples the sightings agree on the narrower rectangle (by more than the margin a
    width other than the prior's needs) and its centre."""
    truth = np.array([0.0, 0.0])
    table = prism("dining table", *truth, 0.0, "box", 1.4, 0.7, 0.75)
    centre_cfg = load_config().semantic.centre
    rng = np.random.default_rng(5)
    lengths = [1.5 * v for v in centre_cfg.length_scales]
    fixed = JointFootprint(DIRECTIONS, 0.1, lengths, 0.85)
    free = JointFootprint(DIRECTIONS, 0.1, lengths, 0.85, [0.85 * v for v in centre_cfg.width_scales])
    for x in np.linspace(-4.0, 4.0, 17):
        pose = np.array([x, -2.0, np.arctan2(2.0, -x)])
        outline = outline_of([table], pose, 1.5, 0.85, rng)
        c, s = np.cos(pose[2]), np.sin(pose[2])
        for fp, widths in ((fixed, [1.0]), (free, centre_cfg.width_scales)):
            cost, centres = rect_hypotheses(outline, 1.5, 0.85, centre_cfg.size_tolerance, float(pose[2]),
                                            centre_cfg.length_scales, centre_cfg.length_penalty_m, widths)
            fp.add(FootprintHypotheses(cost, centres @ np.array([[c, -s], [s, c]]).T + pose[:2]))
    err_fixed = np.array(fixed.position()) - truth
    err_free = np.array(free.position()) - truth
    assert err_fixed[1] > 0.05  # behind the long face by about the width difference's half
    assert np.hypot(*err_free) < 0.025
    axis, length, width = free.rectangle()
    assert width == pytest.approx(0.85 * 0.85) and abs(axis) < np.radians(5)


def _bench_view(dy: float, hidden: bool) -> Outline:
    """Office seed 7's 1.22 m bench (prior 1.5 x 0.45) seen straight on from (0, dy), facing +x: its face at
    x = 4, y -0.61..0.61, the outline cut to the box core and the box's edges at its ends; `hidden`: a
    chair in front hides its right end (an occluded side, the chair's shadow reaching 0.3 m past it)."""
    ys = np.arange(-0.49, 0.491, 0.02)
    if hidden:
        ys = ys[ys > -0.35]
    pts = np.stack([np.full(len(ys), 4.0), ys - dy], axis=1)
    ang = np.arctan2(pts[:, 1], pts[:, 0])
    cut = dict(truncated_right=True, occluded_right=True, reach_right=float(np.arctan2(-0.9 - dy, 4.0)))
    return Outline(pts, np.zeros(2), float(np.arctan2(0.61 - dy, 4.0)), float(np.arctan2(-0.61 - dy, 4.0)),
                   float(ang.mean()), columns=np.arange(len(pts)), depths=pts[:, 0].copy(), edge_left=True,
                   edge_right=not hidden, **(cut if hidden else {}))


def test_views_of_a_bench_shorter_than_its_prior_agree_on_a_shorter_length():
    """Seen whole, the 1.5 m prior overshoots both box edges and is centred on the face; seen with its right
    end behind a chair, it is placed from the left end it shows and goes on behind the chair: the two kinds
    of view land 0.14 m apart, and with lengths from the prior's up the object sat between them (office 7's
    bench 0.07 m off). Lengths down to 0.8 x the prior's let both place it where it is."""
    truth = np.array([4.23, 0.0])
    centre_cfg = load_config().semantic.centre
    longer_only = [1.0, 1.1, 1.2, 1.3, 1.4, 1.5]
    for scales, bound in ((longer_only, None), (centre_cfg.length_scales, 0.03)):
        fp = JointFootprint(DIRECTIONS, 0.1, [1.5 * v for v in scales], 0.45)
        for i, dy in enumerate(np.linspace(-0.3, 0.3, 20)):
            cost, centres = rect_hypotheses(_bench_view(dy, i % 2 == 1), 1.5, 0.45, centre_cfg.size_tolerance,
                                            0.0, scales, centre_cfg.length_penalty_m)
            fp.add(FootprintHypotheses(cost, centres + [0.0, dy]))
        err = np.hypot(*(np.array(fp.position()) - truth))
        if bound is None:
            assert err > 0.05
        else:
            axis, length, _ = fp.rectangle()
            assert err < bound and length == pytest.approx(1.2, abs=0.01)
            assert abs(axis) == pytest.approx(np.pi / 2)


def test_where_views_agree_on_the_centre_decides_between_equally_cheap_lengths():
    """Every view fits the prior's length and 0.8 x it equally well (cost excess 0 at both); at the prior's,
    the views seen from either end place the object 0.15 m apart, at 0.8 x they agree: the joint footprint
    takes the shorter length, and sits at the views' common centre. With the prior's length only, the
    views' disagreement is not counted (it would be the same at every direction)."""
    n = 2 * DIRECTIONS
    at_prior, shorter = 0, DIRECTIONS  # direction 0 at 1.0 x and at 0.8 x the prior's length
    fp = JointFootprint(DIRECTIONS, 0.1, (1.0, 0.8), 0.45)
    for i in range(12):
        cost = np.full(n, 0.5)
        cost[at_prior] = cost[shorter] = 0.03
        centre = np.tile(TRUE + [0.3, 0.3], (n, 1))
        centre[at_prior] = TRUE + [0.075 if i % 2 else -0.075, 0.0]
        centre[shorter] = TRUE
        fp.add(FootprintHypotheses(cost, centre))
    assert fp.cost[at_prior] == fp.cost[shorter]  # the costs alone tie
    assert fp.direction() == shorter and np.allclose(fp.position(), TRUE)
    fixed = JointFootprint(DIRECTIONS, 0.1)
    for i in range(12):
        cost = np.full(DIRECTIONS, 0.5)
        cost[0] = 0.03
        centre = np.tile(TRUE + [0.075 if i % 2 else -0.075, 0.0], (DIRECTIONS, 1))
        fixed.add(FootprintHypotheses(cost, centre))
    assert not fixed.spread.any() and fixed.direction() == 0


@pytest.mark.parametrize(("views", "narrow"), [(10, False), (20, True)])
def test_another_width_than_the_priors_must_win_the_vote_by_a_margin(views: int, narrow: bool):
    """Every view fits a rectangle 0.8 x the prior's width 0.02 m better than the prior's: ten views (0.2
    m summed, less than one view's full vote) keep the prior's width, twenty (0.4 m) take the narrower."""
    fp = JointFootprint(DIRECTIONS, 0.1, (1.0,), 0.5, (0.4, 0.5))
    for _ in range(views):
        cost = np.full(2 * DIRECTIONS, 0.5)
        cost[0], cost[DIRECTIONS] = 0.01, 0.03  # direction 0 at width 0.4 and at the prior's 0.5
        fp.add(FootprintHypotheses(cost, np.tile(TRUE, (2 * DIRECTIONS, 1))))
    assert fp.rectangle() == pytest.approx((0.0, 1.0, 0.4 if narrow else 0.5))
    assert fp.direction() == (0 if narrow else DIRECTIONS)



def test_views_that_no_rectangle_fits_do_not_tell_the_width():
    """Three views of a wall in front of the object (best fit 0.7 m: no rectangle is the object), each 0.15 m
    less badly fitted by the narrower rectangle (0.45 m summed, over the margin), and two that fit every
    width alike: the prior's width is kept; the same preference from views that fit takes the narrower."""
    for fits in (False, True):
        fp = JointFootprint(DIRECTIONS, 0.1, (1.0,), 0.5, (0.4, 0.5, 0.6))
        base = 0.05 if fits else 0.7
        for _ in range(3):
            cost = np.full(3 * DIRECTIONS, base + 0.5)
            cost[0], cost[DIRECTIONS], cost[2 * DIRECTIONS] = base, base + 0.15, base + 0.2
            fp.add(FootprintHypotheses(cost, np.tile(TRUE, (3 * DIRECTIONS, 1))))
        for _ in range(2):
            cost = np.full(3 * DIRECTIONS, 0.5)
            cost[::DIRECTIONS] = 0.02  # direction 0 at every width
            fp.add(FootprintHypotheses(cost, np.tile(TRUE, (3 * DIRECTIONS, 1))))
        assert fp.rectangle() == pytest.approx((0.0, 1.0, 0.4 if fits else 0.5))



def test_the_direction_and_length_are_agreed_at_the_priors_width_as_without_other_widths():
    """Random views of three widths x two lengths: the direction and length agreed at the prior's width are
    those of a footprint that knows the prior's width only (what its views fit at other widths, e.g. a
    couch seen end-on fitting turned and narrower, cannot turn it); at that direction another width may
    win by the margin."""
    rng = np.random.default_rng(3)
    lengths, widths, n = (1.0, 1.2), (0.4, 0.5, 0.6), 2 * DIRECTIONS
    for trial in range(20):
        every = JointFootprint(DIRECTIONS, 0.1, lengths, 0.5, widths)
        prior_only = JointFootprint(DIRECTIONS, 0.1, lengths, 0.5)
        for _ in range(12):
            cost = rng.uniform(0.0, 0.6, 3 * n)
            centre = TRUE + rng.normal(0.0, 0.2, (3 * n, 2))
            every.add(FootprintHypotheses(cost, centre))
            prior_only.add(FootprintHypotheses(cost[n:2 * n], centre[n:2 * n]))
        agreed, alone = every.direction(), prior_only.direction()
        assert agreed % DIRECTIONS == alone % DIRECTIONS
        if agreed // n == 1:  # the prior's width: the same length too
            assert agreed - n == alone


def _two_lengths(k_costs: dict[int, tuple[float, float]], elsewhere: float) -> FootprintHypotheses:
    """Placements at lengths 1.2 and 1.5 m (width 0.45): (cost at 1.2, cost at 1.5) per listed direction."""
    cost = np.full((2, DIRECTIONS), elsewhere)
    for k, (short, prior) in k_costs.items():
        cost[:, k] = short, prior
    return FootprintHypotheses(cost.ravel(), np.tile(TRUE, (2 * DIRECTIONS, 1)))


@pytest.mark.parametrize("direction_weight", [None, 0.1])
def test_partial_views_vote_on_the_direction_their_face_runs_not_on_the_length(direction_weight):
    """Office seed 7's 1.6 m bench, below the LiDAR: 33 views cut by the image border (position weight 0.01)
    all fit its direction (k = 36) and rule out one 22.5 deg off (k = 27); its one whole view, its outline
    not the bench's alone, fits k = 27 best. Counted at their position weight the partial views lose the
    direction to the whole view (0.13 m off); voting on the direction with 0.1 they keep it, and the
    length stays the whole view's (a partial view placed with the prior's length beyond the border does
    not see where the bench ends)."""
    fp = JointFootprint(DIRECTIONS, 0.1, (1.2, 1.5), 0.45)
    for _ in range(33):
        fp.add(_two_lengths({36: (0.07, 0.02), 27: (0.25, 0.25)}, 0.5), 0.01, direction_weight)
    fp.add(_two_lengths({27: (0.10, 0.15), 36: (0.30, 0.35)}, 0.6))
    axis, length, _ = fp.rectangle()
    k = int(round((axis % np.pi) / (np.pi / DIRECTIONS)))
    assert k == (27 if direction_weight is None else 36)
    assert length == pytest.approx(1.2)
    counted_in_full = JointFootprint(DIRECTIONS, 0.1, (1.2, 1.5), 0.45)
    for _ in range(33):
        counted_in_full.add(_two_lengths({36: (0.07, 0.02), 27: (0.25, 0.25)}, 0.5), 0.1)
    counted_in_full.add(_two_lengths({27: (0.10, 0.15), 36: (0.30, 0.35)}, 0.6))
    assert counted_in_full.rectangle()[1] == pytest.approx(1.5)  # at 0.1 in full: the prior's length


def test_partial_views_that_no_rectangle_fits_well_barely_turn_the_object():
    """Office seed 6's 2.0 x 1.6 m bed, 0.59 m high: 67 views cut by the image border, each fitting its
    best rectangle 0.1-0.15 m badly (a low, deep top seen from above, cut), prefer directions 2.5-15 deg
    off; its 9 whole views agree on its direction (k = 0) by 0.15 m summed. Their direction votes count as
    their fit allows: the whole views keep it."""
    fp = JointFootprint(DIRECTIONS, 0.1, (1.2, 1.5), 0.45)
    for _ in range(67):
        fp.add(_two_lengths({1: (0.13, 0.12), 0: (0.15, 0.15)}, 0.5), 0.01, 0.1)
    for _ in range(9):
        fp.add(_two_lengths({0: (0.06, 0.05), 1: (0.077, 0.067)}, 0.5))
    assert fp.rectangle()[0] == pytest.approx(0.0)
    fitting = JointFootprint(DIRECTIONS, 0.1, (1.2, 1.5), 0.45)
    for _ in range(67):  # the same preference from views that fit well: 67 x 0.09 x 0.03 m outvote 0.15 m
        fitting.add(_two_lengths({1: (0.03, 0.02), 0: (0.05, 0.05)}, 0.5), 0.01, 0.1)
    for _ in range(9):
        fitting.add(_two_lengths({0: (0.06, 0.05), 1: (0.077, 0.067)}, 0.5))
    assert fitting.rectangle()[0] == pytest.approx(np.pi / DIRECTIONS)
