"""Scene faults (issue 5): the human sidestepping out of view, occluders crossing the line of
sight, clutter in the person's hue, and the model world's field-of-view stage.

Truths are written out here independently of the code under test: the sidestep's closed-form
bump, the pinhole camera's image bounds, the crossing's occlusion interval from width and
speed, and the box's placement from the camera and human positions.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pybullet as p
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stereotrack.control.robot import RobotParams
from stereotrack.perception.model import IdealPerception, NoisyPerception, StereoErrorModel
from stereotrack.perception.scene import FieldOfView
from stereotrack.perception.stereo.detect import ColorDetector
from stereotrack.sim.build import build, generators
from stereotrack.sim.cli import main
from stereotrack.sim.config import ConfigError, load_scenario, validate
from stereotrack.sim.sweep.spec import load_spec, plan
from stereotrack.sim.worlds.camera import CameraParams
from stereotrack.sim.worlds.pybullet import PARKED, PyBulletWorld, clutter_boxes
from stereotrack.sim.worlds.scene import CrossingParams, SceneParams
from stereotrack.sim.worlds.targets import CirclePath, PolylinePath, Sidestep, SidestepParams

P = RobotParams()


def sets(**keys):
    """--set arguments for dotted keys given as a__b__c=value."""
    out = []
    for k, v in keys.items():
        out += ["--set", f"{k.replace('__', '.')}={v}"]
    return out


# --------------------------------------------------------------------------- sidestep
def bump(t, start, duration, ramp):
    """The documented profile h(t), piecewise, written out."""
    s = t - start
    if s <= 0 or s >= duration:
        return 0.0
    if s < ramp:
        return 0.5 * (1 - math.cos(math.pi * s / ramp))
    if s > duration - ramp:
        return 0.5 * (1 - math.cos(math.pi * (duration - s) / ramp))
    return 1.0


@pytest.mark.parametrize("ramp", [0.8, 1.5])  # with a plateau, and the pure bump (= duration/2)
def test_sidestep_is_the_closed_form_bump(ramp):
    base = PolylinePath(waypoints=[(0.0, 0.0), (10.0, 0.0)], speed=1.0, loop=False)  # walks +x
    side = Sidestep(base, SidestepParams(time=2.0, offset=1.5, duration=3.0, ramp=ramp))
    t = np.linspace(0.0, 8.0, 1601)
    x, y = side.positions(t)
    bx, by = base.positions(t)
    expected = np.array([1.5 * bump(ti, 2.0, 3.0, ramp) for ti in t])
    assert np.allclose(x, bx, atol=1e-12)  # the walker's left is +y: nothing along x
    assert np.allclose(y - by, expected, atol=1e-12)
    outside = (t <= 2.0) | (t >= 5.0)
    assert np.all(x[outside] == bx[outside]) and np.all(y[outside] == by[outside])
    assert np.max(y - by) == pytest.approx(1.5)
    for ti in t[::7]:  # the scalar path agrees with the array one
        assert side.position(ti) == pytest.approx((x[t == ti][0], y[t == ti][0]), abs=1e-12)
    # smooth: the peak lateral speed is π·offset/(2·ramp), no jumps
    v = np.diff(y - by) / np.diff(t)
    assert np.max(np.abs(v)) == pytest.approx(math.pi * 1.5 / (2 * ramp), rel=1e-3)
    assert side.heading(3.0) == base.heading(3.0)  # a sidestep, not a turn


def test_sidestep_direction_is_the_left_normal_at_the_start_held_fixed():
    base = CirclePath()  # CCW: walks +y at t = 0, its left is −x (toward the centre)
    side = Sidestep(base, SidestepParams(time=0.0, offset=-0.7, duration=4.0, ramp=1.0))
    for t in (0.3, 1.0, 2.0, 3.6):
        (x, y), (bx, by) = side.position(t), base.position(t)
        h = bump(t, 0.0, 4.0, 1.0)
        assert (x - bx, y - by) == pytest.approx((0.7 * h, 0.0), abs=1e-12)  # −0.7·(−1, 0)


def test_sidestep_keys_validate_and_reach_the_target(tmp_path, run):
    with pytest.raises(ConfigError) as info:
        validate({"scene": {"sidestep": {"duration": 1.0, "ramp": 0.6}}}, "x.toml")
    assert str(info.value).startswith("x.toml: scene.sidestep.ramp: ") and "ramp" in str(info.value)
    with pytest.raises(ConfigError, match=r"^x\.toml: scene\.sidestep\.offset: "):
        validate({"scene": {"sidestep": {"offset": "left"}}}, "x.toml")
    assert main(["run", "paper_circle", "--set", "scene.sidestep.tme=1", "--out",
                 str(tmp_path / "bad")]) == 2  # fmt: skip
    _, c = run("paper_circle", tmp_path / "side", "--duration", 6,
               *sets(scene__sidestep__time=2, scene__sidestep__offset=1, scene__sidestep__duration=2))  # fmt: skip  # noqa: E501
    path = CirclePath()
    moved = np.hypot(c["target_x"] - path.positions(c["t"])[0],
                     c["target_y"] - path.positions(c["t"])[1])  # fmt: skip
    assert moved.max() == pytest.approx(1.0, abs=1e-6)
    assert np.all(moved[(c["t"] <= 2.0) | (c["t"] >= 4.0)] < 1e-9)
    again = load_scenario(str(tmp_path / "side" / "config.toml"))
    assert again.scene.sidestep.offset == 1.0 and again.scene.sidestep.duration == 2.0


# --------------------------------------------------------------------------- field of view
CAM = CameraParams()


def in_image(x, y, cam=CAM):
    """Pinhole truth: the point projects inside the image columns (camera X right = −y)."""
    f = (cam.height / 2) / math.tan(cam.vfov / 2)
    return x > 0 and abs(f * y / x) <= cam.width / 2


def test_hfov_of_the_default_camera():
    # 320 × 240 px, vfov 45°: hfov = 2·atan(4/3·tan 22.5°) = 57.82°
    assert math.degrees(CAM.hfov) == pytest.approx(57.822, abs=1e-3)


@settings(max_examples=500, deadline=None)
@given(st.floats(-20, 20), st.floats(-20, 20))
def test_fov_stage_invalidates_exactly_outside_the_field_of_view(x, y):
    stage = FieldOfView(IdealPerception(), CAM.hfov)
    ex, ey, valid = stage(x, y)
    bearing = math.atan2(y, x)
    if abs(abs(bearing) - CAM.hfov / 2) > 1e-9:  # not on the edge itself
        assert valid == (x > 0 and abs(bearing) <= CAM.hfov / 2) == in_image(x, y)
    if valid:
        assert (ex, ey) == (x, y)
    else:
        assert math.isnan(ex) and math.isnan(ey)


def test_fov_stage_leaves_the_noise_stream_alone():
    """The wrapped noisy stage draws its numbers whether or not the target is in view."""
    model = StereoErrorModel(focal_px=CAM.focal_px, baseline=CAM.baseline, sigma_d=0.5, sigma_u=0.5)
    plain = NoisyPerception(model, np.random.default_rng(3))
    wrapped = FieldOfView(NoisyPerception(model, np.random.default_rng(3)), CAM.hfov)
    for k in range(200):
        x, y = 2.0 + math.cos(k), 3.0 * math.sin(0.3 * k)
        a, b = plain(x, y), wrapped(x, y)
        assert b[2] == (a[2] and in_image(x, y))
        if b[2]:
            assert b[:2] == a[:2]


def test_model_fov_off_by_default_and_on_by_key(tmp_path, run):
    """Walking away to the side: with the key the model world loses the person (the single
    target's perception; people detection always has the camera's field of view)."""
    args = ("--duration", 8, "--set", "tracker.enabled=false",
            *sets(scene__sidestep__time=2, scene__sidestep__offset=3, scene__sidestep__duration=3,
                  scene__sidestep__ramp=1))  # fmt: skip
    off, _ = run("follow_crossing", tmp_path / "off", "--world", "model", "--perception",
                 "ideal", "--set", "scene.obstacles=[]", *args)  # fmt: skip
    on, c = run("follow_crossing", tmp_path / "on", "--world", "model", "--perception", "ideal",
                "--set", "scene.obstacles=[]", "--set", "noise.model_fov=true",
                "--set", "controller.d_d=1.0", *args)  # fmt: skip
    assert off.valid_fraction == 1.0 and off.lost_events == 0
    assert on.lost_events >= 1
    rows = slice(None, None, 4)
    seen = c["est_valid"][rows] > 0.5
    truth = np.array([in_image(x, y) for x, y in zip(c["true_x"][rows], c["true_y"][rows],
                                                     strict=True)])  # fmt: skip
    assert np.array_equal(seen, truth)


# --------------------------------------------------------------------------- crossing
def test_crossing_keys_validate():
    with pytest.raises(ConfigError, match=r"^x\.toml: scene\.crossing\.period: .*overlap"):
        validate({"scene": {"crossing": {"period": 2.0}}}, "x.toml")  # (0.5 + 2)/1 = 2.5 s
    with pytest.raises(ConfigError, match=r"^x\.toml: scene\.crossing\.speed: "):
        validate({"scene": {"crossing": {"period": 5.0, "speed": 0.0}}}, "x.toml")


def test_crossing_blanks_the_analytic_interval_in_the_model_world(tmp_path, run, proxy):
    """Valid exactly outside |t − t_k| ≤ width/(2·speed), t_k = first + k·period."""
    first, period, width, speed = 4.05, 6.0, 0.6, 1.5
    s, c = run("follow_circle", tmp_path / "cross", *proxy, "--world", "model", "--perception",
               "noisy",
               "--duration", 20, *sets(scene__crossing__period=period, scene__crossing__first=first,
                                       scene__crossing__width=width, scene__crossing__speed=speed))  # fmt: skip  # noqa: E501
    t = c["t"][::4]  # the perception rows (30 Hz of 120 Hz)
    valid = c["est_valid"][::4] > 0.5
    half = width / (2 * speed)
    tk = first + period * np.arange(4)
    hidden = np.any(np.abs(t[:, None] - tk[None, :]) <= half, axis=1)
    assert hidden.sum() == 3 * 12  # 0.4 s at 30 Hz, three crossings in 20 s
    assert np.array_equal(valid, ~hidden)
    # each 0.4 s gap outlasts no hold of 0.5 s (the scenario's): no loss, 36 dropped frames
    assert s.lost_events == 0 and s.dropped_frames == 36
    short, _ = run("follow_circle", tmp_path / "short", *proxy, "--world", "model",
                   "--perception", "noisy", "--duration", 20, "--set", "controller.hold_time=0.3",
                   *sets(scene__crossing__period=period, scene__crossing__first=first,
                         scene__crossing__width=width, scene__crossing__speed=speed))  # fmt: skip
    assert short.lost_events == 3 and short.dropped_frames == 36  # a hold of 0.3 s: three


def test_crossing_box_is_placed_across_the_line_of_sight():
    cam = CameraParams()
    scene = SceneParams(
        crossing=CrossingParams(period=6.0, first=2.0, width=0.5, speed=1.2, height=2.0)
    )
    target = PolylinePath(waypoints=[(2.0, 1.0), (2.0, 5.0)], speed=0.5, loop=False)
    world = PyBulletWorld(P, target, (0.0, 0.0, 0.4), 240.0, scene, cam)
    try:
        c = world.client

        def box():
            pos, quat = p.getBasePositionAndOrientation(world.crossing, physicsClientId=c)
            return np.array(pos), p.getEulerFromQuaternion(quat)[2]

        world.step(48)  # t = 0.2 s: 1.2·1.8 = 2.16 m from the line, off stage (> 0.25 + 1)
        assert box()[0] == pytest.approx(PARKED)
        for _ in range(17):  # drive (turning) to t = 1.9 s, then look at t = 1.9, 2.0, 2.1 s
            world.apply_torques(0.05, 0.03)
            world.step(24)
        for _ in range(3):
            x, y, th = world.robot_pose()
            cam_xy = np.array([x + cam.mount_forward * math.cos(th),
                               y + cam.mount_forward * math.sin(th)])  # fmt: skip
            human = np.array(world.target_position())
            u = (human - cam_xy) / np.linalg.norm(human - cam_xy)
            normal = np.array([-u[1], u[0]])
            s = 1.2 * (world.time - 2.0)
            (bx, by, bz), yaw = box()
            expected = 0.5 * (cam_xy + human) + s * normal
            assert (bx, by) == pytest.approx(tuple(expected), abs=1e-9)
            assert bz == pytest.approx(1.0)
            assert math.cos(yaw - math.atan2(u[1], u[0])) == pytest.approx(1.0)
            world.step(24)  # 0.1 s on
    finally:
        world.close()


# --------------------------------------------------------------------------- clutter
def test_scene_generator_is_a_third_child_that_leaves_the_others_alone():
    perception_rng, noise_rng, scene_rng = generators(7)
    a, b = np.random.default_rng(7).spawn(2)
    assert np.array_equal(perception_rng.random(5), a.random(5))
    assert np.array_equal(noise_rng.random(5), b.random(5))
    assert np.array_equal(scene_rng.random(5), np.random.default_rng(7).spawn(3)[2].random(5))


def test_clutter_is_deterministic_per_seed():
    def boxes(seed, n=6):
        return clutter_boxes(n, (6.0, 10.0), (1.0, -2.0), generators(seed)[2])

    assert boxes(0) == boxes(0)
    assert boxes(0) != boxes(1)
    assert boxes(0, 3) == boxes(0)[:3]  # more boxes keep the first ones
    for b in boxes(0, 200):
        r = math.hypot(b.x - 1.0, b.y + 2.0)
        assert 6.0 <= r <= 10.0
        assert 0.35 <= b.size[1] <= 0.55 and 0.2 <= b.size[0] <= 0.3 and 0.6 <= b.size[2] <= 0.8
        assert b.z - 0.5 * b.size[2] == pytest.approx(0.8)


def test_clutter_keys_validate_and_the_model_world_ignores_them(tmp_path, run):
    with pytest.raises(ConfigError, match=r"^x\.toml: scene\.clutter_ring: "):
        validate({"world": "pybullet", "scene": {"clutter_ring": [5.0, 2.0]}}, "x.toml")
    with pytest.raises(ConfigError, match=r"^x\.toml: scene\.clutter: "):
        validate({"scene": {"clutter": -1}}, "x.toml")
    run("paper_circle", tmp_path / "plain", "--duration", 5)
    run("paper_circle", tmp_path / "clutter", "--duration", 5, "--set", "scene.clutter=4")
    assert (tmp_path / "clutter" / "trajectory.csv").read_bytes() == (
        tmp_path / "plain" / "trajectory.csv"
    ).read_bytes()


def test_clutter_is_built_from_the_runs_seed_and_rendered():
    cfg = load_scenario("follow_circle", ["scene.clutter=5", "seed=3"])
    parts = build(cfg)
    try:
        world = parts.world
        expected = clutter_boxes(5, (6.0, 10.0), (cfg.start.x, cfg.start.y), generators(3)[2])
        for body, b in zip(world.clutter, expected, strict=True):
            pos, _ = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
            assert pos == pytest.approx((b.x, b.y, b.z))
    finally:
        world.close()
    # turn the robot toward box 0, the person far behind it: the box is what the camera sees
    b = expected[0]
    theta = math.atan2(b.y - cfg.start.y, b.x - cfg.start.x)
    behind = (cfg.start.x - 30 * math.cos(theta), cfg.start.y - 30 * math.sin(theta))
    detector = ColorDetector()
    found = []
    raw = cfg.model_dump(mode="json", exclude_none=True)
    raw["start"]["theta"] = theta
    raw["target"] = {"path": "polyline", "waypoints": [behind, (behind[0] + 1, behind[1])]}
    for n in (5, 0):
        parts = build(validate({**raw, "scene": {"clutter": n}}, "test"))
        try:
            frame = parts.world.render_stereo()
            assert not frame.mask.any()  # the person is not in view
            found.append(detector.detect(frame.left, None, None))
        finally:
            parts.world.close()
    assert found[0] is not None and found[0].n_pixels > 150  # clutter looks like the person
    assert found[1] is None


# --------------------------------------------------------------------------- defaults off
OFF = ["scene.sidestep.time=0", "scene.sidestep.offset=0", "scene.sidestep.duration=0",
       "scene.crossing.period=0", "scene.clutter=0", "noise.model_fov=false"]  # fmt: skip


@pytest.mark.parametrize(
    ("name", "args"),
    [("paper_circle", ("--duration", 20)), ("follow_circle", ("--duration", 1.5)),
     ("follow_circle", ("--world", "model", "--perception", "noisy", "--duration", 20))],
)  # fmt: skip
def test_keys_at_their_off_values_change_nothing(tmp_path, name, args, run):
    run(name, tmp_path / "plain", *args)
    run(name, tmp_path / "off", *args, *[a for k in OFF for a in ("--set", k)])
    plain = (tmp_path / "plain" / "trajectory.csv").read_bytes()
    assert (tmp_path / "off" / "trajectory.csv").read_bytes() == plain
    assert (tmp_path / "off" / "config.toml").read_text() == (
        tmp_path / "plain" / "config.toml"
    ).read_text()


def test_sweep_grid_takes_the_nested_keys():
    spec = load_spec(Path(__file__).parents[2] / "data" / "sweeps" / "scene_model.toml")
    assert "scene.crossing.period" in spec.grid and "scene.sidestep.offset" in spec.grid
    plans = plan(spec, Path("/nonexistent"))
    periods = {pl.config.scene.crossing.period for pl in plans}
    offsets = {pl.config.scene.sidestep.offset for pl in plans}
    assert periods == set(spec.grid["scene.crossing.period"])
    assert offsets == set(spec.grid["scene.sidestep.offset"])
    assert all(pl.config.world == "model" and pl.config.perception == "noisy" for pl in plans)


# --------------------------------------------------------------------------- rendered world
@pytest.mark.slow
def test_crossing_blanks_frames_around_the_predicted_times_and_tracking_survives(
    tmp_path, run, proxy
):
    """PyBullet, stereo: the rendered box hides the person near each t_k; hold bridges it."""
    first, period, width, speed = 3.0, 4.0, 0.5, 1.0
    s, c = run("follow_crossing", tmp_path / "cross", *proxy, "--duration", 10,
               "--set", "scene.obstacles=[]",
               *sets(scene__crossing__period=period, scene__crossing__first=first,
                     scene__crossing__width=width, scene__crossing__speed=speed))  # fmt: skip
    t, valid = c["t"][::4], c["est_valid"][::4] > 0.5
    tk = first + period * np.arange(2)  # crossings at 3 and 7 s (the next one, 11 s, is after)
    half = width / (2 * speed)
    for centre in tk:  # every crossing blanks frames, all within the predicted interval ± 0.1 s
        near = np.abs(t - centre) <= half + 0.1
        assert (~valid[near]).sum() >= 4
    near_any = np.any(np.abs(t[:, None] - tk[None, :]) <= half + 0.1, axis=1)
    assert valid[~near_any].all()
    # a loss is a gap longer than the hold time (0.5 s), once per gap
    gaps, last_seen, counted = 0, None, False
    for ti, vi in zip(t, valid, strict=True):
        if vi:
            last_seen, counted = ti, False
        elif last_seen is not None and not counted and ti - last_seen > 0.5:
            gaps, counted = gaps + 1, True
    assert s.lost_events == gaps and s.dropped_frames == int((~valid).sum())
    assert s.capture_time is not None and s.rms_distance_error < 0.15
    assert s.collisions == 0


@pytest.mark.slow
def test_sidestep_leaves_the_view_and_the_follower_reacquires(tmp_path, run, proxy):
    """A 3 m dart to the left and back (ramps of 1 s) at 1 m: the camera loses the person,
    the follower holds, searches and finds them again."""
    s, c = run("follow_crossing", tmp_path / "side", *proxy, "--duration", 12,
               "--set", "scene.obstacles=[]", "--set", "controller.d_d=1.0",
               *sets(scene__sidestep__time=4, scene__sidestep__offset=3,
                     scene__sidestep__duration=3, scene__sidestep__ramp=1))  # fmt: skip
    valid = c["est_valid"] > 0.5
    assert valid[c["t"] < 4].all()
    assert s.lost_events >= 1 and not valid[(c["t"] > 4) & (c["t"] < 8)].all()
    search = c["mode"] == 2
    assert search.any()
    after = c["t"] > c["t"][np.flatnonzero(search)[-1]]
    assert np.mean(valid[after]) > 0.95  # reacquired, and kept
    assert s.capture_time is not None and s.collisions == 0
