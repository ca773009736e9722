"""The people pipeline on rendered scenes: DeepMimic humanoids in clothing (several colours and
patterns, no single hue), standing or mid-stride, among a table, a chair, a wall, a doorpost
and a cabinet on a textured floor, seen by the project's rig (PyBullet, TinyRenderer); the
truth is where each humanoid was put (its pelvis axis) and the segmentation buffer."""

import math

import numpy as np
import pytest
from people_scenes import Furniture, Person, Scene, humanoid_body

from stereotrack.perception.people.detect import PeopleDetectorParams
from stereotrack.perception.people.pipeline import PeoplePipeline, PeoplePipelineParams

SIGMA_D = 0.25  # px, the stereo error model's disparity noise
P = math.pi

SCENES = {
    "side by side, touching": ([Person(3.0, 0.25, P), Person(3.0, -0.25, P, phase=1.0)], []),
    "side by side at 1.6 m, heads above the image": (
        [Person(1.6, 0.25, P), Person(1.6, -0.27, P + 0.3, phase=2.0)],
        [],
    ),
    "side by side at 5 m": ([Person(5.0, 0.27, P), Person(5.0, -0.27, 0.0, phase=2.0)], []),
    "one behind the other": ([Person(2.5, 0.0, P), Person(4.0, 0.35, 0.3, phase=1.0)], []),
    "0.5 m before a papered wall": (
        [Person(3.5, 0.0, P, phase=1.0)],
        [Furniture("wall", 4.1, 0.0, yaw=P / 2, surface="wallpaper", size=(4.0, 0.1, 2.5))],
    ),
    "0.3 m before a plain wall": (
        [Person(3.0, 0.2, 0.0)],
        [Furniture("wall", 3.4, 0.0, yaw=P / 2, surface="plaster", size=(5.0, 0.1, 2.5))],
    ),
    "before a wall at 5 m": (
        [Person(4.5, -0.3, P, phase=3.0)],
        [Furniture("wall", 5.2, 0.0, yaw=P / 2, surface="wallpaper", size=(6.0, 0.1, 2.5))],
    ),
    "behind a table": ([Person(3.0, 0.1, P)], [Furniture("table", 2.4, 0.1)]),
    "beside a chair and a table": (
        [Person(2.8, -0.5, P / 2, phase=1.5)],
        [Furniture("chair", 2.6, 0.0, yaw=0.4), Furniture("table", 3.5, 0.8)],
    ),
    "doorpost and cabinets": (
        [Person(3.5, 0.6, P)],
        [
            Furniture("doorpost", 3.0, -0.5),
            Furniture("cabinet", 4.0, -1.2, yaw=0.3),
            Furniture("cabinet", 2.5, 1.4, size=(0.5, 0.4, 1.8)),
        ],
    ),
    "cut by the left border": ([Person(2.0, 0.95, P, phase=1.0)], []),
    "cut by the right border at 1.2 m": ([Person(1.2, -0.6, P / 2)], []),
    "four people in a furnished room": (
        [
            Person(2.2, 0.5, P, phase=0.5),
            Person(3.0, -0.6, P / 2, phase=2.0),
            Person(4.5, 0.3, 0.2, phase=4.0, height=1.6),
            Person(5.5, -1.4, -P / 2, phase=1.0, height=1.85),
        ],
        [
            Furniture("table", 3.8, 1.6),
            Furniture("chair", 2.0, -1.2, yaw=0.5),
            Furniture("wall", 7.0, 0.0, yaw=P / 2, surface="plaster", size=(8, 0.1, 2.6)),
            Furniture("doorpost", 4.0, -2.0),
        ],
    ),
}


@pytest.fixture(scope="module")
def body() -> PeopleDetectorParams:
    """The detector with the standing DeepMimic humanoid's body-offset model, measured from
    the renderer's depth buffer (the defaults are the detector's own measurements on the
    simulated walking humanoid in clothes, whose arms swing out)."""
    return PeopleDetectorParams(**humanoid_body(np.random.default_rng(99)))


def run(people, furniture, seed, params, supersample=1):
    with Scene(np.random.default_rng(seed), supersample=supersample) as sc:
        for person in people:
            sc.add_person(person)
        for item in furniture:
            sc.add_furniture(item)
        frame, masks = sc.render()
        pipe = PeoplePipeline(sc.K, sc.rig.baseline, sc.T_robot_cam, params)
        return pipe, pipe.process(frame.left, frame.right), frame, masks, sc.K


def sigma_z(rng, K, baseline):
    return rng**2 * SIGMA_D / (K[0, 0] * baseline)


@pytest.mark.parametrize("seed", [1, 2])
@pytest.mark.parametrize(
    "person, wall_x",
    [(Person(0.9, 0.2, P, phase=1.0), 2.4), (Person(0.8, 0.25, P / 2, phase=1.0), 2.3)],
    ids=["from behind", "side-on"],
)
def test_a_near_person_before_a_wood_grain_wall(person, wall_x, seed, body):
    """A person under a metre away, cut by the image top, before a wall of wood grain 1.5 m
    behind them: the fine pass searches only the person's disparities, where the grain finds
    wrong matches (aliases) spread over the whole image at the person's range; unchecked,
    they pulled the centre 0.15–0.2 m towards the middle of the image. Checked against the
    full-range coarse pass: the centre within 0.1 m, the mask on the person, nothing else."""
    wall = Furniture("wall", wall_x, 0.0, yaw=P / 2, surface="wood", size=(5.0, 0.1, 2.5))
    params = PeoplePipelineParams(detector=body)
    _, estimates, _, (mask,), _ = run([person], [wall], seed, params)
    assert len(estimates) == 1, [(e.x, e.y) for e in estimates]
    (est,) = estimates
    assert math.hypot(est.x - person.x, est.y - person.y) <= 0.1, (est.x, est.y)
    m = est.detection.mask
    assert np.count_nonzero(m & mask) >= 0.9 * np.count_nonzero(m)


@pytest.mark.parametrize("name", list(SCENES))
def test_every_person_is_found_and_nothing_else(name, body):
    """Each person with at least 200 pixels in view is found once, its centre within
    0.1 m + 2 % of its range + σ_Z of the stereo error model there (0.1 m more when the image
    border cuts it: then only one edge of the torso is seen), its mask more on that person
    than off; no other detection."""
    people, furniture = SCENES[name]
    seed = 1000 + list(SCENES).index(name)
    pipe, estimates, _, masks, _ = run(people, furniture, seed, PeoplePipelineParams(detector=body))
    visible = [(p, m) for p, m in zip(people, masks, strict=True) if m.sum() >= 200]
    assert len(estimates) == len(visible), [(e.x, e.y) for e in estimates]
    free = list(estimates)
    o = pipe.geometry.origin
    for person, mask in visible:
        est = min(free, key=lambda e: math.hypot(e.x - person.x, e.y - person.y))
        free = [e for e in free if e is not est]
        error = math.hypot(est.x - person.x, est.y - person.y)
        r = math.hypot(person.x - o[0], person.y - o[1])
        bound = 0.1 + 0.02 * r + sigma_z(r, pipe.geometry.K, pipe.geometry.baseline)
        if est.detection.cut:
            bound += 0.1
        assert error <= bound, (person, error, bound)
        # the mask's pixels mostly that person's: the rest is the background the matcher
        # spread the person's disparity over (in the gaps between arms, legs and body)
        m = est.detection.mask
        assert (m & mask).sum() >= 0.55 * m.sum()


def test_furniture_alone_is_no_one(body):
    """A table, a chair, a cabinet and a papered wall: none of them is anyone."""
    furniture = [
        Furniture("table", 2.5, 0.3),
        Furniture("chair", 3.0, -0.8, yaw=1.0),
        Furniture("cabinet", 4.5, -0.2),
        Furniture("wall", 6.0, 0.0, yaw=P / 2, surface="wallpaper", size=(6, 0.1, 2.5)),
    ]
    _, estimates, _, _, _ = run([], furniture, 2000, PeoplePipelineParams(detector=body))
    assert estimates == []


@pytest.mark.xfail(strict=True, reason="a 12 cm doorpost before a patterned wall, its width "
                   "spread by the matcher to a side-on person's, passes the gates")  # fmt: skip
def test_a_thin_doorpost_before_a_patterned_wall_is_no_one(body):
    furniture = [
        Furniture("table", 2.5, 0.3),
        Furniture("doorpost", 3.5, 0.9),
        Furniture("wall", 6.0, 0.0, yaw=P / 2, surface="wallpaper", size=(6, 0.1, 2.5)),
    ]
    _, estimates, _, _, _ = run([], furniture, 2001, PeoplePipelineParams(detector=body))
    assert estimates == []


def test_predictions_find_the_person_without_the_coarse_pass(body):
    """With a tracker's prediction the coarse pass can be skipped (``coarse_every``): the
    person is then found from the prediction's box alone, where the full pass found them;
    a prediction where no one stands finds no one."""
    params = PeoplePipelineParams(detector=body, coarse_every=2)
    with Scene(np.random.default_rng(3000)) as sc:
        sc.add_person(Person(3.2, 0.4, P, phase=1.0))
        sc.add_furniture(Furniture("table", 2.4, -0.9))
        frame, _ = sc.render()
        pipe = PeoplePipeline(sc.K, sc.rig.baseline, sc.T_robot_cam, params)
    (full,) = pipe.process(frame.left, frame.right, predictions=[(3.0, 0.5)])
    assert pipe.coarse_ran
    (tracked,) = pipe.process(frame.left, frame.right, predictions=[(full.x + 0.2, full.y)])
    assert not pipe.coarse_ran
    assert math.hypot(tracked.x - full.x, tracked.y - full.y) < 0.02
    pipe.process(frame.left, frame.right, predictions=[(full.x, full.y)])
    assert pipe.coarse_ran
    assert pipe.process(frame.left, frame.right, predictions=[(2.0, -1.5)]) == []
    assert not pipe.coarse_ran


@pytest.mark.slow
def test_walking_humanoid_range_and_bearing(body):
    """The walking humanoid 1–6 m away, left, centre and right of the view, walking away,
    towards and across, four phases of the stride: the centre's range error against the
    true centre, for the detector and for the oracle (the segmentation mask as the person's
    pixels, the same ranging). Rendered with 2× supersampling (see Scene).

    From 1.5 m on: bias ≤ 2 % of the range, scatter ≤ 2× the stereo error model's σ_Z
    (σ_d = 0.25 px). At 1 m, where σ_Z is 7 mm and the image cuts the person above the
    chest, the body offset of what is seen (the arms and legs swinging through the torso band)
    is not the calibrated one and varies with the pose by more than σ_Z: bias ≤ 2.5 cm and
    scatter ≤ 2·(σ_Z + 1 cm) there. Bearing RMS ≤ 1° at every range. People cut by the left
    or right image border are left out (their centre comes from one edge)."""
    rows = []
    rng_seed = 4000
    params = PeoplePipelineParams(detector=body)
    for rng_x in (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0):
        for frac in (-0.5, 0.0, 0.5):
            for facing in (0.0, P / 2, P):
                for phase in (0.7, 2.3, 3.9, 5.5):
                    rng_seed += 1
                    with Scene(np.random.default_rng(rng_seed), supersample=2) as sc:
                        half = math.atan(0.5 * sc.out_rig.width / sc.K[0, 0])
                        b = frac * half
                        o = sc.T_robot_cam[:3, 3]
                        x, y = o[0] + rng_x * math.cos(b), o[1] + rng_x * math.sin(b)
                        person = Person(x, y, facing=b + facing, phase=phase)
                        sc.add_person(person, outfit=rng_seed % 6)
                        frame, (mask,) = sc.render()
                        pipe = PeoplePipeline(sc.K, sc.rig.baseline, sc.T_robot_cam, params)
                    ests = pipe.process(frame.left, frame.right)
                    oracle = pipe.estimate_mask(frame.left, frame.right, mask, height=1.7)
                    det = min(ests, key=lambda e: math.hypot(e.x - x, e.y - y), default=None)
                    if det is not None and math.hypot(det.x - x, det.y - y) > 0.5:
                        det = None

                    def errors(e, x=x, y=y, o=o):
                        if e is None:
                            return math.nan, math.nan
                        r_true = math.hypot(x - o[0], y - o[1])
                        dr = math.hypot(e.x - o[0], e.y - o[1]) - r_true
                        db = math.atan2(e.y - o[1], e.x - o[0]) - math.atan2(y - o[1], x - o[0])
                        return dr, db

                    cut = det is not None and det.detection.cut
                    rows.append((rng_x, float(cut), *errors(det), *errors(oracle)))
    a = np.array(rows)
    found = np.isfinite(a[:, 2])
    assert found.mean() >= 0.97, a[~found, 0]
    lines, failures = [], []
    for rng_x in np.unique(a[:, 0]):
        at = (a[:, 0] == rng_x) & (a[:, 1] == 0)
        sz = rng_x**2 * SIGMA_D / pipe.geometry.fb
        for name, k in (("detector", 2), ("oracle", 4)):
            err = a[at, k][np.isfinite(a[at, k])]
            bear = a[at, k + 1][np.isfinite(a[at, k + 1])]
            bias, scatter = float(np.mean(err)), float(np.std(err))
            bearing = math.degrees(math.sqrt(np.mean(bear**2)))
            near = rng_x < 1.5
            bias_bound = 0.025 if near else 0.02 * rng_x
            scatter_bound = 2.0 * (sz + 0.01) if near else 2.0 * sz
            line = (rng_x, name, err.size, bias, scatter, sz, bearing)
            lines.append(line)
            if abs(bias) > bias_bound or scatter > scatter_bound or bearing > 1.0:
                failures.append(line)
    for r, name, n, bias, scatter, sz, bearing in lines:
        print(f"range {r:.1f} m {name:8s} n={n:2d} bias {bias:+.4f} m scatter {scatter:.4f} m "
              f"sigma_Z {sz:.4f} m bearing {bearing:.2f}°")  # fmt: skip
    assert not failures


@pytest.mark.slow
def test_a_walker_seen_obliquely_is_centred(tmp_path):
    """The simulated walking humanoid (the one the ``follow_*`` scenarios play) seen from
    behind, walking at α = ±0.4 and ±1.0 rad to the line of sight, 1.5 and 2.5 m away, at four
    phases of the stride, with the walking velocity a tracker would predict: the centre's
    mean error across the line of sight within 2 cm at every α (its torso leads its centre
    on the floor: 2.7–6 cm without the lean correction, towards the walk)."""
    from stereotrack.sim.worlds.clothing import ClothingParams, draw_clothing
    from stereotrack.sim.worlds.humanoid import HumanoidBody

    lateral: dict[float, list[float]] = {}
    for rng_x in (1.5, 2.5):
        for alpha in (0.4, -0.4, 1.0, -1.0):
            for k in range(4):
                rng = np.random.default_rng(300 + 10 * k + int(10 * rng_x))
                with Scene(rng) as sc:
                    o = sc.T_robot_cam[:3, 3]
                    b = 0.15 * (k % 3 - 1)
                    x, y = o[0] + rng_x * math.cos(b), o[1] + rng_x * math.sin(b)
                    yaw = b + alpha
                    clothes = draw_clothing(ClothingParams(), rng)
                    body = HumanoidBody(sc.client, 1.6 + 0.08 * k, 1.0, clothes, tmp_path, f"p{k}")
                    body.place(x, y, yaw, 0.12 + 0.31 * k, True, 1 / 240)
                    frame, _ = sc.render()
                    pipe = PeoplePipeline(sc.K, sc.rig.baseline, sc.T_robot_cam)
                pred = [(x, y, math.cos(yaw), math.sin(yaw))]
                est = min(
                    pipe.process(frame.left, frame.right, pred),
                    key=lambda e, x=x, y=y: math.hypot(e.x - x, e.y - y),
                )
                assert math.hypot(est.x - x, est.y - y) < 0.3
                ray = math.atan2(y - o[1], x - o[0])
                dx, dy = est.x - x, est.y - y
                lateral.setdefault(alpha, []).append(-math.sin(ray) * dx + math.cos(ray) * dy)
    means = {a: float(np.mean(v)) for a, v in lateral.items()}
    assert all(abs(m) <= 0.02 for m in means.values()), means
