"""Stereo that knows when it does not know: over true ranges of 0.2–8 m no valid estimate is
wrong by more than max(0.1 m, 4 σ_Z), and where the range is well posed (the body's disparity
inside the search range, the body in view) nearly every estimate is valid.

Truth is the world's: where the person was put, the renderer's depth buffer and segmentation.
σ_Z = Z²σ_d/(f·B) at σ_d = 0.25 px, the stereo error model's. The rendered cases are the
single-target pipeline on the round proxy (standing across the view, walking straight away
from 0.3 m, and the circle of issue 16 passing the robot at 0.2 m) and the people pipeline on
the DeepMimic humanoid standing 0.25–8 m away."""

import math

import numpy as np
import pytest
from people_scenes import Person, Scene, humanoid_body

from stereotrack.control.robot import RobotParams
from stereotrack.perception.people.detect import PeopleDetectorParams
from stereotrack.perception.people.pipeline import PeoplePipeline, PeoplePipelineParams
from stereotrack.perception.stereo.pipeline import REASONS, PipelineConfig, StereoPipeline
from stereotrack.perception.validity import (
    REASON_MOTION,
    REASON_RANGE_END,
    REASON_TOO_LARGE,
    REASON_TOO_SMALL,
    MotionGate,
    RangeChecks,
)
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath

SIGMA_D = 0.25  # px, the stereo error model's disparity noise
RANGES = (0.2, 0.25, 0.3, 0.35, 0.4, 0.45, 0.5, 0.55, 0.6, 0.65, 0.7, 0.75, 0.8, 0.9, 1.0, 1.2,
          1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)  # fmt: skip


CUT = PipelineConfig().body_width
"""[m] what a body cut by the image's left or right side may be off by besides: its centre is
extrapolated from the edge left in view (half a body width in), and the part left in view is
the body's flank, a body's half-width behind its front (measured: 0.43 m at 3.2 m, a body
with 0.2 m of it in view at the left border)."""


def bound(z_cam: float, fb: float, cut: bool = False) -> float:
    """The largest range error [m] a valid estimate may have: max(0.1 m, 4 σ_Z), plus
    :data:`CUT` for a body cut by the image's side."""
    return max(0.1, 4.0 * z_cam**2 * SIGMA_D / fb) + (CUT if cut else 0.0)


def cut(box, width: int, margin: int = 2) -> bool:
    """Whether a detection's box touches the image's left or right side."""
    return box[0] < margin or box[2] > width - 1 - margin


def standing(x, y, facing):
    """A person standing at (x, y) facing ``facing`` [rad] (a path too slow to move)."""
    dx, dy = 1e-4 * math.cos(facing), 1e-4 * math.sin(facing)
    return PolylinePath(waypoints=[(x, y), (x + dx, y + dy)], speed=1e-9, loop=False)


def well_posed(frame, mask, fb: float, d_end: float, width: int) -> bool:
    """The truth's verdict: the body clear of the image's left and right borders, and 95 % of
    its pixels' true disparities (from the depth buffer) inside the search range."""
    xs = np.nonzero(mask)[1]
    if xs.size < 200 or xs.min() <= 2 or xs.max() >= width - 3:
        return False
    d_true = fb / frame.depth[mask]
    return float(np.percentile(d_true, 95)) < d_end - 1.0


# ---------------------------------------------------------------------------- the checks alone
def test_range_end_counts_the_matches_at_the_end_of_the_range():
    checks = RangeChecks()  # 2 px margin, 80 % share
    inside = np.full(1000, 40.0)
    assert not checks.range_end(inside, 64)
    piled = inside.copy()
    piled[:850] = 62.0  # OpenCV's clamped minimum one pixel short of the end
    assert checks.range_end(piled, 64)
    piled[:850] = 60.5  # 2.5 px short: inside
    assert not checks.range_end(piled, 64)
    assert not checks.range_end(np.array([]), 64)


def test_probe_counts_the_matches_beyond_the_range():
    checks = RangeChecks()
    assert checks.probe_disparities(64) == (0, 48)  # 3 × 64 px at quarter resolution
    assert checks.probe_disparities(96) == (0, 80)
    assert checks.beyond(np.r_[np.full(40, 20.0), np.full(60, 88.0)], 64)
    assert not checks.beyond(np.r_[np.full(60, 20.0), np.full(40, 88.0)], 64)
    # a probe that matched little of the target is blind: the strict range-end share decides
    piled = np.r_[np.full(80, 40.0), np.full(20, 62.0)]
    seen = np.full(100, 40.0)
    assert not checks.nearer_than_range(piled, seen, 100, 64)
    assert checks.nearer_than_range(piled, seen[:30], 100, 64)
    assert checks.nearer_than_range(piled, None, 100, 64)


def test_size_against_range():
    """A person 0.45 m wide and 1.75 m tall seen at 2 m by f = 290 px: 65 × 254 px. At 10 m
    (a range 5× too far) the same outline is 2.2 m wide; at 0.3 m, 7 cm."""
    checks, f = RangeChecks(), 290.0
    assert checks.size(65, 254, 2.0, f, cut_sides=False) == ""
    assert checks.size(65, 254, 10.0, f, cut_sides=False) == REASON_TOO_LARGE
    assert checks.size(65, 100, 0.3, f, cut_sides=False) == REASON_TOO_SMALL
    assert checks.size(65, 100, 0.3, f, cut_sides=True) == ""  # a cut outline: a lower bound
    assert checks.size(200, 240, 3.0, f, cut_sides=True) == REASON_TOO_LARGE


def test_motion_gate():
    """|ΔZ| ≤ v_max·Δt + margin + k·√(σ₁² + σ₂²): 4 m/s, 0.15 m, 4σ; judged against the last
    accepted range for at most 1 s; without times nothing is judged."""
    gate = MotionGate(RangeChecks())
    assert gate.check(0.0, 2.0, 0.03)
    gate.accept(0.0, 2.0, 0.03)
    allowed = 4.0 / 30 + 0.15 + 4.0 * math.hypot(0.03, 0.03)
    assert gate.check(1 / 30, 2.0 + 0.99 * allowed, 0.03)
    assert not gate.check(1 / 30, 2.0 + 1.01 * allowed, 0.03)
    assert not gate.check(1 / 30, 0.8, 0.03)  # 1.2 m in a frame
    assert gate.check(1.5, 0.8, 0.03)  # the reference is older than motion_memory
    assert gate.check(None, 9.0, 0.03)
    gate.reset()
    assert gate.check(1 / 30, 9.0, 0.03)


def test_reasons_are_listed():
    for reason in (REASON_RANGE_END, REASON_TOO_LARGE, REASON_TOO_SMALL, REASON_MOTION):
        assert reason in REASONS


def test_a_jump_is_refused_with_its_reason():
    """The pipeline with timestamps: a body that reads 2 m and, a frame later, 4 m is refused
    as 'range jumped'; without timestamps the same frames are valid."""
    world = PyBulletWorld(RobotParams(), standing(2.0, 0.0, math.pi), (0, 0, 0), 240.0)
    rig = world.rig
    frames = []
    for x in (2.0, 4.0):
        world.target = standing(x, 0.0, math.pi)
        world._last_target = (x, 0.0)
        world._place_human(0.0)
        frames.append(world.render_stereo())
    world.close()
    for t, expect in ((1 / 30, (True, False)), (None, (True, True))):
        pipe = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0))
        got = [pipe.process(f.left, f.right, t=None if t is None else k * t)
               for k, f in enumerate(frames)]  # fmt: skip
        assert tuple(e.valid for e in got) == expect, [e.reason for e in got]
    assert got[1].range == pytest.approx(4.0, abs=0.2)


# ---------------------------------------------------------------------------- single target
def test_standing_proxy_0p2_to_8m():
    """The round proxy standing 0.2–8 m away, five places across the view, facing the robot.
    Measured: every view nearer than 0.7 m is refused ('nearer than the disparity range',
    'at image border', 'too large for its range'); before the checks all but six were valid
    at 0.75–0.90 m whatever the true range (0.2–0.7 m). From 0.8 m every view is valid and
    within max(0.1 m, 4σ_Z); all 50 well-posed views are valid (required: 95 %)."""
    world = PyBulletWorld(RobotParams(), standing(0, 0, 0), (0, 0, 0), 240.0)
    rig = world.rig
    fb = rig.fx * rig.baseline
    d_end = PipelineConfig().matcher.max_disparity
    posed, posed_valid, refused = 0, 0, set()
    for rng in RANGES:
        for frac in (-0.6, -0.3, 0.0, 0.3, 0.6):
            b = frac * math.atan(0.5 * rig.width / rig.fx)
            x, y = rng * math.cos(b), rng * math.sin(b)
            world.target = standing(x, y, b + math.pi)
            world._last_target = (x, y)
            world._place_human(0.0)
            frame = world.render_stereo()
            pipe = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0))
            est = pipe.process(frame.left, frame.right)
            z_cam = math.hypot(x - rig.mount_forward, y)
            if est.valid:
                limit = bound(z_cam, fb, cut(est.box, rig.width))
                assert abs(est.range - rng) <= limit, (rng, frac, est.range)
            else:
                refused.add(est.reason)
            if well_posed(frame, frame.mask, fb, d_end, rig.width):
                posed += 1
                posed_valid += est.valid
    world.close()
    assert posed >= 45
    assert posed_valid / posed >= 0.95, (posed_valid, posed)
    assert REASON_RANGE_END in refused


def walk(path, start, duration, rate=30.0):
    """The round proxy on ``path`` seen by a robot standing at ``start``: the pipeline with
    timestamps, frame by frame. Yields (true range from the axle, camera depth of the centre,
    the estimate, well posed)."""
    world = PyBulletWorld(RobotParams(), path, start, 240.0)
    rig = world.rig
    fb = rig.fx * rig.baseline
    pipe = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0))
    d_end = pipe.cfg.matcher.max_disparity
    sx, sy, th = world.robot_pose()
    c, s = math.cos(th), math.sin(th)
    world._last_target = path.position(0.0)
    out = []
    for k in range(int(duration * rate)):
        t = k / rate
        world._place_human(t)
        frame = world.render_stereo()
        est = pipe.process(frame.left, frame.right, t=t)
        gx, gy = path.position(t)
        x, y = c * (gx - sx) + s * (gy - sy), -s * (gx - sx) + c * (gy - sy)
        z_cam = math.hypot(x - rig.mount_forward, y)
        out.append((math.hypot(x, y), z_cam, est, well_posed(frame, frame.mask, fb, d_end,
                                                             rig.width)))  # fmt: skip
    world.close()
    return out, fb, rig.width


@pytest.mark.parametrize(
    "case",
    [
        # walking straight away at 1.5 m/s from 0.3 m to 8.3 m
        ("away", PolylinePath(waypoints=[(0.3, 0.0), (9.0, 0.0)], speed=1.5, loop=False),
         (0.0, 0.0, 0.0), 5.4),
        # issue 16's case: follow_circle's person passing a robot that stands at (3.8, 1.0)
        ("circle", CirclePath(center=(1.0, 1.0), radius=3.0, phase_rate=1 / 3),
         (3.8, 1.0, math.pi / 2), 5.0),
    ],
    ids=lambda c: c[0],
)  # fmt: skip
def test_walking_proxy(case):
    """Frame by frame with timestamps (the motion test on). Every valid estimate within
    max(0.1 m, 4σ_Z) of the true range, :data:`CUT` more when the image's side cuts the body
    (before the checks: 0.76 m for 0.28 m, 1.42 m for
    0.50 m, 2.33 m for 2.03 m); in the well-posed frames at least 95 % valid (measured: all of
    them, 151 walking away, 61 on the circle)."""
    _, path, start, duration = case
    rows, fb, width = walk(path, start, duration)
    posed = [r for r in rows if r[3]]
    for rng, z_cam, est, _ in rows:
        if est.valid:
            limit = bound(z_cam, fb, cut(est.box, width))
            assert abs(est.range - rng) <= limit, (rng, est.range)
    if case[0] == "away":
        assert len(posed) >= 100
        assert min(r[0] for r in rows) < 0.35 and max(r[0] for r in rows) > 8.0
    assert posed and sum(r[2].valid for r in posed) / len(posed) >= 0.95


# ---------------------------------------------------------------------------- the people pipeline
@pytest.fixture(scope="module")
def body() -> PeopleDetectorParams:
    """The detector with the standing DeepMimic humanoid's body-offset model (as in
    test_people_rendered.py)."""
    return PeopleDetectorParams(**humanoid_body(np.random.default_rng(99)))


def test_people_pipeline_0p25_to_8m(body):
    """The humanoid standing 0.25–8 m away, three places across the view, facing the robot
    or side-on: no detection farther than max(0.1 m, 4σ_Z) from the person's true centre in
    range, :data:`CUT` more when the image's side cuts them (before the checks: 0.58 m for
    0.25 m, 0.73 m for 0.35 m); where the body is well posed the person is found in at least
    90 % of the views (measured: 56 of 60; the four missed, side-on at 0.55 and 0.7 m and at
    8 m, are the detector's misses, none refused)."""
    params = PeoplePipelineParams(detector=body)
    d_end = params.matcher.max_disparity
    posed, found, refused = 0, 0, 0
    seed = 6000
    for rng in (0.25, 0.35, 0.45, 0.55, 0.7, 1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0):
        for frac in (-0.4, 0.0, 0.4):
            for facing in (math.pi, math.pi / 2):
                seed += 1
                with Scene(np.random.default_rng(seed)) as sc:
                    half = math.atan(0.5 * sc.rig.width / sc.K[0, 0])
                    o = sc.T_robot_cam[:3, 3]
                    b = frac * half
                    x, y = o[0] + rng * math.cos(b), o[1] + rng * math.sin(b)
                    person = Person(x, y, facing=b + facing, phase=1.0 + seed % 4)
                    sc.add_person(person, outfit=seed % 6)
                    frame, (mask,) = sc.render()
                    pipe = PeoplePipeline(sc.K, sc.rig.baseline, sc.T_robot_cam, params)
                fb = pipe.geometry.fb
                ests = pipe.process(frame.left, frame.right)
                refused += len(pipe.last_refused)
                axle = math.hypot(x, y)
                for e in ests:
                    limit = bound(rng, fb, e.detection.cut)
                    assert abs(e.range - axle) <= limit, (rng, frac, facing, e.range)
                if well_posed(frame, mask, fb, d_end, sc.rig.width):
                    posed += 1
                    found += bool(ests)
    assert posed >= 40
    assert found / posed >= 0.9, (found, posed)
    assert refused > 0
