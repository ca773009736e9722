"""Stereo accuracy on rendered scenes: the human standing 1–6 m away across the field of view,
seen by the shipped rig, measured with the oracle (pure stereo error) and the colour detector."""

import math

import numpy as np
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.perception.pipeline import PipelineConfig, StereoPipeline
from stereotrack.sim.pybullet_world import PyBulletWorld
from stereotrack.sim.targets import PolylinePath

RANGES = (1.0, 1.5, 2.0, 3.0, 4.0, 5.0, 6.0)
ACROSS = (-0.85, -0.6, -0.3, 0.0, 0.3, 0.6, 0.85)  # fractions of the half field of view
SIGMA_D = 0.25  # px, the stereo error model's disparity noise


def standing(x, y, facing):
    """A person standing at (x, y) facing ``facing`` [rad] (a path too slow to move)."""
    dx, dy = 1e-4 * math.cos(facing), 1e-4 * math.sin(facing)
    return PolylinePath([(x, y), (x + dx, y + dy)], speed=1e-9, loop=False)


def measure(detector):
    rows = []
    for rng in RANGES:
        for frac in ACROSS:
            world = PyBulletWorld(RobotParams(), standing(0, 0, 0), (0, 0, 0))
            rig = world.rig
            half_fov = math.atan(0.5 * rig.width / rig.fx)
            b = frac * half_fov
            x, y = rng * math.cos(b), rng * math.sin(b)
            world.target = standing(x, y, b + math.pi)  # facing the robot
            world._last_target = (x, y)
            world._place_human(0.0)
            frame = world.render_stereo()
            world.close()
            pipe = StereoPipeline(
                rig.K, rig.baseline, rig.mount_pose_robot(0.0), PipelineConfig(detector=detector)
            )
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
