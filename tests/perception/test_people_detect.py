"""The stereo-geometry person detector (perception/people/detect.py) on inputs with known
answers: floor planes of known tilt and height, and disparity maps ray-cast from simple solids
(synthetic_bodies.py) — people, side by side, in front of a wall, cut by the border; a table,
a doorpost, a cabinet. The rendered scenes are in test_people_rendered.py."""

import math

import numpy as np
import pytest
from synthetic_bodies import Box, floor, person, render_disparity, table, wall

from stereotrack.perception.people.detect import (
    NOMINAL_FLOOR,
    FloorParams,
    GateParams,
    PeopleDetector,
    PeopleDetectorParams,
    StereoGeometry,
    body_offset,
    estimate_floor,
    two_sided_zncc,
)
from stereotrack.sim.worlds.camera import StereoRig

RIG = StereoRig()
GEOMETRY = StereoGeometry(RIG.K, RIG.baseline, RIG.mount_pose_robot(0.0))
SHAPE = (RIG.height, RIG.width)


def detect(solids, sigma_d=0.25, seed=0, geometry=GEOMETRY, seen_by=None, params=None):
    """Ray-cast ``solids`` as ``seen_by`` (default ``geometry``) sees them, detect with
    ``geometry``: (people, detector, floor)."""
    rng = np.random.default_rng(seed)
    disparity, _ = render_disparity(solids, seen_by or geometry, SHAPE, sigma_d, rng)
    det = PeopleDetector(params)
    cloud, plane = det.candidates(disparity, None, None, geometry)
    return det.detect(cloud, geometry, SHAPE), det, plane


def near(people, x, y, tol):
    return [p for p in people if math.hypot(p.x - x, p.y - y) <= tol]


# ---------------------------------------------------------------------------- the floor
def tilted_floor_points(rng, a, b, c, x=(2.5, 8.0), y=(-3.0, 3.0), n=3000, noise=0.01):
    xs = rng.uniform(*x, n)
    ys = rng.uniform(*y, n)
    zs = a * xs + b * ys + c + noise * rng.standard_normal(n)
    return np.stack([xs, ys, zs], axis=1)


def clutter(rng, n=600):
    """Points of things standing on the floor (above the floor band and in it)."""
    return np.stack(
        [rng.uniform(2, 6, n), rng.uniform(-2, 2, n), rng.uniform(0.05, 1.8, n)], axis=1
    )


def test_floor_fit_recovers_tilt_and_height():
    """A camera pitched 1.5° and rolled −1° more than its nominal mount, 3 cm high: the
    robust plane fit finds the floor through the clutter standing on it."""
    rng = np.random.default_rng(1)
    a, b, c = math.tan(math.radians(1.5)), math.tan(math.radians(-1.0)), 0.03
    pts = np.vstack([tilted_floor_points(rng, a, b, c), clutter(rng)])
    plane = estimate_floor(pts, FloorParams())
    assert plane.source == "fitted"
    assert plane.a == pytest.approx(a, abs=0.002)
    assert plane.b == pytest.approx(b, abs=0.002)
    assert plane.c == pytest.approx(c, abs=0.01)
    h = plane.height(np.array([[4.0, 1.0, a * 4 + b + c + 1.2]]))
    assert h[0] == pytest.approx(1.2, abs=0.01)


def test_floor_in_a_narrow_strip_fits_the_height_only():
    """Floor seen only in a strip (a wall close behind): its height, not its tilt."""
    rng = np.random.default_rng(2)
    pts = tilted_floor_points(rng, 0.0, 0.0, -0.04, x=(2.4, 2.9), y=(-0.5, 0.5), n=800)
    plane = estimate_floor(pts, FloorParams())
    assert plane.source == "offset"
    assert (plane.a, plane.b) == (0.0, 0.0)
    assert plane.c == pytest.approx(-0.04, abs=0.005)


@pytest.mark.parametrize(
    "case", ["no floor seen", "tilted beyond max_tilt", "too high", "fit switched off"]
)
def test_floor_falls_back_to_the_nominal_plane(case):
    rng = np.random.default_rng(3)
    params = FloorParams()
    if case == "no floor seen":
        pts = clutter(rng)
        pts = pts[pts[:, 2] > params.band]
    elif case == "tilted beyond max_tilt":  # 8° of pitch error
        pts = tilted_floor_points(rng, math.tan(math.radians(8)), 0.0, -0.2, x=(2.5, 4.0))
    elif case == "too high":  # the floor 25 cm from where the mount says
        pts = tilted_floor_points(rng, 0.0, 0.0, 0.25)
    else:
        pts = tilted_floor_points(rng, 0.0, 0.0, 0.03)
        params = FloorParams(fit=False)
    assert estimate_floor(pts, params) == NOMINAL_FLOOR


def test_pitch_error_is_absorbed_by_the_floor_fit():
    """The camera pitched 2° more than the mount pose says: heights from the nominal floor
    are off by 17 cm at 5 m (a 1.7 m person comes out 1.5 m or 1.9 m tall); from the fitted
    floor they are what they are without the error."""
    true_rig = StereoRig(pitch=RIG.pitch + math.radians(2.0))
    seen_by = StereoGeometry(true_rig.K, true_rig.baseline, true_rig.mount_pose_robot(0.0))
    solids = [*floor(), *person(5.0, 0.3)]
    (reference,), _, _ = detect(solids, sigma_d=0.0)
    people, _, plane = detect(solids, sigma_d=0.0, seen_by=seen_by)
    assert plane.source == "fitted"
    assert math.degrees(plane.tilt) == pytest.approx(2.0, abs=0.3)
    (p,) = people
    assert p.height == pytest.approx(reference.height, abs=0.02)
    # the top of the visible points is a pixel or two below the crown
    assert 1.6 < reference.height <= 1.7
    nominal = PeopleDetectorParams(floor=FloorParams(fit=False))
    people_nominal, _, _ = detect(solids, sigma_d=0.0, seen_by=seen_by, params=nominal)
    assert all(abs(q.height - reference.height) > 0.1 for q in people_nominal)


# ---------------------------------------------------------------------------- clusters
@pytest.mark.parametrize("sigma_d", [0.0, 0.25])
@pytest.mark.parametrize("rng_x", [1.5, 3.0, 6.0, 8.0])
def test_one_person(rng_x, sigma_d):
    """Found, once, where it stands: its centre within 3 cm plus 1 % of the range (the
    detector's own position — the torso's points' median pushed back by the body offset,
    before the pipeline refines it), its height within a few pixels under the crown."""
    people, det, _ = detect([*floor(), *person(rng_x, -0.2)], sigma_d)
    assert len(people) == 1, det.last_rejected
    (p,) = people
    assert math.hypot(p.x - rng_x, p.y + 0.2) < 0.03 + 0.01 * rng_x
    if rng_x >= 3.0:  # nearer, the head is above the image
        assert not p.stats.cut_top
        px = rng_x / RIG.fx  # a pixel's height there
        assert 1.7 - 6 * px - 0.02 <= p.height <= 1.7 + 0.02
    assert p.torso.sum() > 0 and (p.torso & ~p.mask).sum() == 0
    assert (p.upper & p.lower).sum() == 0


@pytest.mark.parametrize("rng_x", [1.5, 3.0, 5.0])
def test_two_people_side_by_side_are_two(rng_x):
    """Shoulder to shoulder (centres 0.48 m apart, arms touching): one component on the
    plan-view grid, split at the dip between the heads — or, nearer, with the heads above
    the image, at the ridge between the two bodies in depth."""
    people, det, _ = detect([*person(rng_x, 0.24), *person(rng_x, -0.24)])
    assert len(people) == 2, det.last_rejected
    for y in (0.24, -0.24):
        assert len(near(people, rng_x, y, 0.1)) == 1


@pytest.mark.parametrize("gap", [0.4, 0.7])
def test_person_in_front_of_a_wall(gap):
    """The wall a few tenths behind the person: the depth split takes the person off the
    wall, and the wall (too wide, too tall) is no one."""
    people, det, _ = detect([*person(3.5, 0.1), *wall(3.5 + gap, -2.5, 2.5)])
    assert len(people) == 1, det.last_rejected
    assert len(near(people, 3.5, 0.1, 0.1)) == 1


def test_person_behind_a_table():
    """Only the upper body shows above the table top; the table is too low to be anyone."""
    people, det, _ = detect([*table(2.6, 0.0), *person(3.4, 0.1)])
    assert len(near(people, 3.4, 0.1, 0.12)) == 1 and len(people) == 1, det.last_rejected
    assert any(r.reason == "too low" for r in det.last_rejected)


@pytest.mark.parametrize(
    ("name", "solids", "reasons"),
    [
        ("table", table(2.5, 0.3), {"too low"}),
        ("doorpost", [Box(3.0, 0.3, 0.05, 0.06, 0.0, 2.1)], {"too narrow", "no head", "uniform"}),
        ("cabinet", [Box(3.0, -0.5, 0.25, 0.4, 0.0, 1.8)], {"no head", "uniform"}),
        ("wall", wall(4.0, -3.0, 3.0), {"too wide", "too tall", "wall"}),
        ("low box", [Box(2.5, 0.0, 0.3, 0.3, 0.0, 0.5)], {"too low"}),
    ],
)
def test_furniture_is_no_one(name, solids, reasons):
    people, det, _ = detect([*floor(), *solids])
    assert people == []
    assert det.last_rejected and {r.reason for r in det.last_rejected} <= reasons | {
        "too few points"
    }


def test_person_cut_by_the_image_border():
    """Half out of the view on the left: found, and flagged cut on that side."""
    people, det, _ = detect(person(2.0, 1.0))
    assert len(people) == 1, det.last_rejected
    (p,) = people
    assert p.stats.cut_left and not p.stats.cut_right
    assert math.hypot(p.x - 2.0, p.y - 1.0) < 0.25


def test_people_at_several_ranges_nearest_first():
    truth = [(2.0, 0.6), (4.0, -0.5), (6.5, 0.2)]
    solids = [*floor(), *(s for x, y in truth for s in person(x, y))]
    people, det, _ = detect(solids)
    assert len(people) == 3, det.last_rejected
    for p, (x, y) in zip(people, truth, strict=True):
        assert math.hypot(p.x - x, p.y - y) < 0.1


def test_detections_carry_masks_that_cover_the_person():
    rng = np.random.default_rng(0)
    solids = [*floor(), *person(3.0, 0.0)]
    disparity, label = render_disparity(solids, GEOMETRY, SHAPE, 0.25, rng)
    det = PeopleDetector()
    cloud, _ = det.candidates(disparity, None, None, GEOMETRY)
    (p,) = det.detect(cloud, GEOMETRY, SHAPE)
    truth = label >= 1  # every solid but the floor
    assert (p.mask & truth).sum() >= 0.97 * p.mask.sum()
    # of the body above the floor band (the detector leaves out what is lower than
    # min_point_height, and a pixel's rim where a silhouette's disparity may have spilled)
    v, u = np.nonzero(truth)
    above = np.zeros_like(truth)
    above[v, u] = GEOMETRY.points(u.astype(float), v.astype(float), disparity[v, u])[:, 2] > 0.25
    assert (p.mask & above).sum() >= 0.7 * above.sum()
    x0, y0, x1, y1 = p.box
    ys, xs = np.nonzero(p.mask)
    assert (x0, y0, x1, y1) == (xs.min(), ys.min(), xs.max(), ys.max())


# ---------------------------------------------------------------------------- pieces
def test_body_offset_interpolates_between_front_and_side():
    p = PeopleDetectorParams(
        offset_front=0.10, offset_back=0.06, offset_side=0.16, width_front=0.45, width_side=0.25
    )
    assert body_offset(p, 0.60) == pytest.approx(0.08)  # front or back: their mean
    assert body_offset(p, 0.45) == pytest.approx(0.08)
    assert body_offset(p, 0.35) == pytest.approx(0.12)
    assert body_offset(p, 0.20) == pytest.approx(0.16)
    assert body_offset(p, math.nan) == pytest.approx(0.06)  # cut: near, seen from behind


def test_two_sided_correlation_rejects_fattened_pixels():
    """A textured square at 12 px of disparity over a textured background at 4 px: inside
    the square its disparity correlates on both sides; a background pixel beside it given
    the square's disparity (what window matching does at a silhouette) does not."""
    rng = np.random.default_rng(7)
    h, w = 80, 160
    bg = rng.uniform(0, 255, (h, w + 40)).astype(np.float32)
    fg = rng.uniform(0, 255, (40, 40)).astype(np.float32)
    left = bg[:, 4 : 4 + w].copy()
    right = bg[:, 8 : 8 + w].copy()  # background shifted by 4
    left[20:60, 80:120] = fg
    right[20:60, 68:108] = fg  # foreground shifted by 12
    left, right = left.astype(np.uint8), right.astype(np.uint8)
    rows = np.full(8, 40)
    inside = two_sided_zncc(left, right, rows, np.arange(88, 96), np.full(8, 12.0))
    beside = two_sided_zncc(left, right, rows, np.arange(120, 128), np.full(8, 12.0))
    background = two_sided_zncc(left, right, rows, np.arange(130, 138), np.full(8, 4.0))
    assert inside.min() > 0.9 and background.min() > 0.9
    assert beside.max() < 0.5


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"torso": (0.8, 0.4)}, "torso"),
        ({"width_front": 0.2, "width_side": 0.3}, "width_front"),
        ({"min_point_height": 2.6}, "max_point_height"),
        ({"gates": {"min_height": 2.0, "max_height": 1.5}}, "max_height"),
        ({"cell": -0.1}, "cell"),
        ({"min_zncc": math.nan}, "min_zncc"),
    ],
)
def test_bad_parameters_are_refused(kwargs, field):
    with pytest.raises(ValueError, match=field):
        PeopleDetectorParams(**kwargs)


def test_gate_params_refuse_a_cross_field_contradiction():
    with pytest.raises(ValueError, match="max_width"):
        GateParams(min_width=0.5, max_width=0.4)


def test_pipeline_refuses_bad_input():
    from stereotrack.perception.people.pipeline import PeoplePipeline

    T = RIG.mount_pose_robot(0.0)
    with pytest.raises(ValueError, match="baseline"):
        PeoplePipeline(RIG.K, -0.1, T)
    with pytest.raises(ValueError, match="K"):
        PeoplePipeline(np.eye(2), RIG.baseline, T)
    pipe = PeoplePipeline(RIG.K, RIG.baseline, T)
    img = np.zeros(SHAPE, np.uint8)
    with pytest.raises(ValueError, match="right_rgb"):
        pipe.process(img, img[:, :-1])
    with pytest.raises(ValueError, match="predictions"):
        pipe.process(img, img, predictions=[(math.nan, 0.0)])
    assert pipe.process(img, img) == []  # a blank pair: no one, no error


def test_body_offset_of_a_walker_is_the_radius_of_an_elliptic_section():
    """Told the walking direction, the offset is the radius of an ellipse with the back (or
    front) offset along the walk and the side offset across it: the ends are the measured
    offsets, and in between it lies below the blend linear in cos²."""
    p = PeopleDetectorParams(offset_front=0.08, offset_back=0.05, offset_side=0.14)
    assert body_offset(p, 0.5, 1.0) == pytest.approx(0.05)  # the width is not used
    assert body_offset(p, math.nan, -1.0) == pytest.approx(0.08)
    assert body_offset(p, 0.5, 0.0) == pytest.approx(0.14)
    c = math.cos(math.radians(30))
    x = 0.05 * 0.14 / math.hypot(0.14 * c, 0.05 * 0.5)  # the polar radius at 30°
    assert body_offset(p, 0.5, c) == pytest.approx(x)
    assert body_offset(p, 0.5, c) < 0.05 * c * c + 0.14 * (1 - c * c)
    offsets = [body_offset(p, 0.5, math.cos(a)) for a in np.linspace(0, math.pi / 2, 20)]
    assert np.all(np.diff(offsets) > 0)


def test_a_limb_reaching_into_a_near_view_is_no_one():
    """Near the camera the image's top cuts everyone, so height and head tell nothing: a
    cluster that stops in mid-air (an arm swinging out beside the person followed, 0.4 m
    to the side) is refused as floating; a person whose legs a nearer box hides is not."""
    arm = [Box(1.2, 0.45, 0.06, 0.12, 0.7, 1.5)]  # 24 cm across (a sleeve, spread), 0.7 m up
    people, det, _ = detect([*floor(), *person(1.1, -0.1), *arm], sigma_d=0.0)
    assert len(people) == 1 and abs(people[0].y + 0.1) < 0.1
    floating = [r for r in det.last_rejected if r.reason == "floating"]
    assert floating and abs(floating[0].y - 0.45) < 0.15
    assert all(r.stats.cut_top for r in floating)
    # the same mid-air cluster, with a box before it up to its lower end: something hides it
    crate = [Box(0.9, 0.45, 0.1, 0.25, 0.0, 0.75)]
    _, det, _ = detect([*floor(), *arm, *crate], sigma_d=0.0)
    assert not [r for r in det.last_rejected if r.reason == "floating"]


def test_the_coarse_check_by_hand():
    """PeoplePipeline's coarse check on a hand-made coarse map (scale 2): a wall at 20 px
    with a near body at 60 px on the left, a patch of speckle (an untextured near body the
    coarse pass could not match either) and holes on the right. A fine value is
    dropped only where at least 5 of the 3×3 coarse neighbours have a value and fewer than 2
    agree with it (within 3 px + 10 %)."""
    from stereotrack.perception.people.pipeline import PeoplePipeline

    pipe = PeoplePipeline(RIG.K, RIG.baseline, RIG.mount_pose_robot(0.0))
    coarse = np.full((20, 20), 10.0)  # coarse pixels: 10 = 20 full-resolution pixels
    coarse[:, :6] = 30.0  # the near body, 60 px
    coarse[:, 14:] = np.nan  # no coarse value
    coarse[:, 12] = np.nan  # a column of holes: 6 of 9 neighbours still valid beside it
    coarse[0:4, 6:10] = np.where(np.indices((4, 4)).sum(0) % 2, 25.0, 40.0)  # speckle
    pipe.last_coarse_disparity, pipe._support = coarse, None
    disp = np.full((40, 40), np.nan, np.float32)
    disp[10, 4] = 35.0  # on the body, a band alias at 35 px: nobody agrees
    disp[10, 5] = 59.0  # on the body, right: kept
    disp[10, 11] = 60.0  # beside the body's edge (coarse column 5 is body): 3 agree, kept
    disp[10, 20] = 21.0  # the wall: kept
    disp[10, 21] = 45.0  # the wall, an alias: dropped
    disp[10, 22] = 45.0  # beside the hole column: 6 valid, none agree: dropped
    disp[10, 26] = 45.0  # between the holes and the empty part: 3 valid, kept
    disp[10, 28] = 45.0  # coarse column 14 on is empty: 3 valid neighbours, kept
    disp[10, 35] = 45.0  # no coarse value at all: kept
    disp[2, 14] = 34.0  # in the speckle (50 and 80 px about): nothing agrees, dropped
    disp[2, 15] = 52.0  # the speckle's 50s agree: kept
    out = pipe._coarse_consistent(disp, 1, (0, 0, 39, 39))
    kept = {c for c in (4, 5, 11, 20, 21, 22, 26, 28, 35) if np.isfinite(out[10, c])}
    assert kept == {5, 11, 20, 26, 28, 35}
    assert np.isnan(out[2, 14]) and out[2, 15] == 52.0
    assert np.isnan(out).sum() == disp.size - 7  # nothing else touched


def test_walk_lean_by_hand():
    """offset_lean·sin α from behind and side-on, nothing from 60° off the front on, and no
    jump in between (a person turning through side-on)."""
    from stereotrack.perception.people.detect import PeopleDetectorParams, walk_lean

    p = PeopleDetectorParams(offset_lean=0.07)
    lean = lambda a: walk_lean(p, math.cos(a), math.sin(a))  # noqa: E731
    assert lean(0.0) == 0.0
    assert lean(1.0) == pytest.approx(0.07 * math.sin(1.0))
    assert lean(-1.0) == pytest.approx(-0.07 * math.sin(1.0))
    assert lean(math.pi / 2) == pytest.approx(0.07)
    assert lean(2.0 * math.pi / 3) == pytest.approx(0.0, abs=1e-12)  # cos α = −0.5
    assert lean(2.5) == 0.0 and lean(math.pi) == 0.0
    alphas = np.linspace(-math.pi, math.pi, 2001)
    values = np.array([lean(a) for a in alphas])
    assert np.max(np.abs(np.diff(values))) < 0.07 * 3 * (alphas[1] - alphas[0])  # continuous
