"""Stereo accuracy on rendered scenes: the human standing 1–6 m away across the field of view,
seen by the shipped rig, measured with the oracle (pure stereo error) and the colour detector."""

import math

import numpy as np
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.perception.stereo.pipeline import PipelineConfig, StereoPipeline
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.targets import PolylinePath

RANGES = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
ACROSS = (-0.85, -0.6, -0.3, 0.0, 0.3, 0.6, 0.85)  # fractions of the half field of view
SIGMA_D = 0.25  # px, the stereo error model's disparity noise


def standing(x, y, facing):
    """A person standing at (x, y) facing ``facing`` [rad] (a path too slow to move)."""
    dx, dy = 1e-4 * math.cos(facing), 1e-4 * math.sin(facing)
    return PolylinePath(waypoints=[(x, y), (x + dx, y + dy)], speed=1e-9, loop=False)


def measure(detector):
    rows = []
    for rng in RANGES:
        for frac in ACROSS:
            world = PyBulletWorld(RobotParams(), standing(0, 0, 0), (0, 0, 0), 240.0)
            rig = world.rig
            half_fov = math.atan(0.5 * rig.width / rig.fx)
            b = frac * half_fov
            x, y = rng * math.cos(b), rng * math.sin(b)
            world.target = standing(x, y, b + math.pi)  # facing the robot
            world._last_target = (x, y)
            world._place_human(0.0)
            frame = world.render_stereo()
            world.close()
            # the surface cue: its disparity is the matched pixels', judged against their depth
            cfg = PipelineConfig(detector=detector, range_cue="surface")
            pipe = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0), cfg)
            est = pipe.process(frame.left, frame.right, frame.mask)
            xs = np.nonzero(frame.mask)[1]
            in_view = xs.size and xs.min() > 2 and xs.max() < rig.width - 3
            d_true = rig.fx * rig.baseline / np.median(frame.depth[frame.mask])
            in_range = 1 <= d_true <= 63
            if est.valid:
                used = pipe.last_detection.mask & np.isfinite(pipe.last_disparity)
                z_true = float(np.median(frame.depth[used]))
                z_est = rig.fx * rig.baseline / est.disparity
                sigma = z_true**2 * SIGMA_D / (rig.fx * rig.baseline)
                bearing_err = math.atan2(est.y, est.x) - math.atan2(y, x)
            else:
                z_true = z_est = sigma = bearing_err = math.nan
            rows.append((rng, frac, bool(in_view and in_range), est.valid, z_true, z_est, sigma,
                         bearing_err))  # fmt: skip
    return np.array(rows, dtype=float)


@pytest.mark.parametrize("detector", ["oracle", "color"])
def test_rendered_accuracy(detector):
    r = measure(detector)
    rng, seen, valid = r[:, 0], r[:, 2] > 0, r[:, 3] > 0
    assert seen.sum() >= 30
    assert valid[seen].mean() >= 0.99  # valid wherever the target is fully in view
    ok = valid & seen
    dz, z, sigma = r[ok, 5] - r[ok, 4], r[ok, 4], r[ok, 6]
    for value in RANGES:  # range bias ≤ 2 % of range, at every range
        at = rng[ok] == value
        if at.any():
            assert abs(np.mean(dz[at])) <= 0.02 * value, (value, np.mean(dz[at]))
    # range scatter within 1.5× the stereo error model Z²σ_d/(fB), σ_d = 0.25 px
    assert np.sqrt(np.mean((dz / sigma) ** 2)) <= 1.5
    assert math.degrees(np.sqrt(np.mean(r[ok, 7] ** 2))) <= 0.5
    assert np.all(np.abs(dz / z) < 0.1)


def test_depth_detector_finds_any_target():
    """The depth detector knows nothing of colour: the nearest upright cluster on the floor.
    Its range is as good; its direction is coarser (SGBM fattens the silhouette onto the
    background, so the cluster's edges are a few pixels out)."""
    r = measure("depth")
    seen, valid = r[:, 2] > 0, r[:, 3] > 0
    assert valid[seen].mean() >= 0.9
    ok = valid & seen
    dz = r[ok, 5] - r[ok, 4]
    assert abs(np.mean(dz / r[ok, 4])) <= 0.02
    assert np.sqrt(np.mean((dz / r[ok, 6]) ** 2)) <= 1.5
    assert math.degrees(np.sqrt(np.mean(r[ok, 7] ** 2))) <= 2.0


@pytest.mark.parametrize("facing_away", [False, True])
def test_default_centre_accuracy(facing_away):
    """The default pipeline (colour detector, silhouette range cue) against the true centre of
    the person, seen from the front or from behind, 1–6 m across the field of view: every
    valid view's range error within 6 cm plus twice the stereo error model's σ_Z (the outline's
    edges are whole pixels: at 6 m a pixel of disparity is 0.6 m), the mean over all views
    within 3 cm, the bearing error RMS within 0.6°. Measured: mean +2.4 cm, worst 0.26 m at
    6 m (σ_Z = 0.26 m there), bearing 0.3°."""
    errors, bearings = [], []
    for rng in RANGES:
        for frac in ACROSS:
            world = PyBulletWorld(RobotParams(), standing(0, 0, 0), (0, 0, 0), 240.0)
            rig = world.rig
            b = frac * math.atan(0.5 * rig.width / rig.fx)
            x, y = rng * math.cos(b), rng * math.sin(b)
            world.target = standing(x, y, b + (0.0 if facing_away else math.pi))
            world._last_target = (x, y)
            world._place_human(0.0)
            frame = world.render_stereo()
            world.close()
            xs = np.nonzero(frame.mask)[1]
            if not (xs.size and xs.min() > 2 and xs.max() < rig.width - 3):
                continue  # cut by the image border: not this test's case
            pipe = StereoPipeline(rig.K, rig.baseline, rig.mount_pose_robot(0.0))
            est = pipe.process(frame.left, frame.right)
            assert est.valid and pipe.last_range_cue == "silhouette"
            sigma_z = rng**2 * SIGMA_D / (rig.fx * rig.baseline)
            assert abs(est.range - rng) <= 0.06 + 2.0 * sigma_z, (rng, frac, est.range)
            errors.append(est.range - rng)
            bearings.append(est.bearing - b)
    assert len(errors) >= 30
    assert abs(np.mean(errors)) <= 0.03
    assert math.degrees(np.sqrt(np.mean(np.square(bearings)))) <= 0.6
