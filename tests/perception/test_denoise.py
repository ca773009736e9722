"""Noise-adaptive pre-smoothing (perception/denoise.py): the noise estimate against known
noise, the rule, identity on clean images, and the range bias it removes on rendered frames."""

import math

import numpy as np
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.perception.noise import NoiseStages
from stereotrack.perception.stereo.denoise import (
    MAX_BLUR,
    MIN_NOISE,
    blur_sigma,
    denoise_pair,
    estimate_noise,
)
from stereotrack.perception.stereo.pipeline import PipelineConfig, StereoPipeline
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.scene import HumanParams, SceneParams
from stereotrack.sim.worlds.targets import PolylinePath


def smooth_scene(h=240, w=320, seed=0):
    """A clean image: smooth shading plus piecewise-constant blocks (like the renders)."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:h, 0:w]
    shade = 60 + 0.3 * x + 0.2 * y
    blocks = np.kron(rng.integers(0, 60, (h // 16, w // 16)), np.ones((16, 16)))
    return np.clip(shade + blocks, 0, 255)


@pytest.mark.parametrize("sigma", [4.0, 10.0, 25.0, 40.0])
def test_noise_estimate_recovers_known_noise(sigma):
    clean = smooth_scene()
    noisy = clean + np.random.default_rng(1).normal(0, sigma, clean.shape)
    assert estimate_noise(noisy) == pytest.approx(sigma, rel=0.1)


def test_clean_images_pass_untouched():
    clean = smooth_scene().astype(np.uint8)
    assert estimate_noise(clean) < MIN_NOISE
    rgb = np.repeat(clean[:, :, None], 3, axis=2)
    left, right, sigma = denoise_pair(rgb, rgb)
    assert sigma == 0.0 and left is rgb and right is rgb


def test_blur_rule():
    assert blur_sigma(0.0) == 0.0 and blur_sigma(MIN_NOISE * 0.99) == 0.0
    assert blur_sigma(math.nan) == 0.0
    values = [blur_sigma(n) for n in np.linspace(MIN_NOISE, 200, 50)]
    assert all(b > 0 for b in values) and values == sorted(values)
    assert max(values) == MAX_BLUR


@pytest.fixture(scope="module")
def rendered():
    """The person standing 2 m ahead, rendered by the shipped rig: the box-torso proxy, the one
    the smoothing rule was tuned on (on the round torso the surface cue's noise bias is
    larger, about +10 cm here, and smoothing does not reduce it: the default silhouette range
    cue is what removes it there, see tests/test_silhouette.py)."""
    target = PolylinePath(waypoints=[(2.0, 0.0), (2.0 - 1e-4, 0.0)], speed=1e-9, loop=False)
    box = SceneParams(human=HumanParams(shape="box"))
    world = PyBulletWorld(RobotParams(), target, (0, 0, 0), 240.0, scene=box)
    frame, rig = world.render_stereo(), world.rig
    world.close()
    return frame, rig


def test_heavy_noise_bias_removed_on_rendered_frames(rendered):
    """σ = 96 grey levels per channel: without pre-smoothing the range comes out biased long
    against the clean frame's estimate (SGBM's disparities low); with it the bias is at most
    half as large and the scatter smaller (measured: +6.2 cm → +2.1 cm)."""
    frame, rig = rendered
    errors = {}
    for denoise in (False, True):
        pipe = StereoPipeline(
            rig.K, rig.baseline, rig.mount_pose_robot(0.0),
            PipelineConfig(detector="oracle", denoise=denoise),
        )  # fmt: skip
        clean = pipe.process(frame.left, frame.right, frame.mask)
        assert clean.valid and pipe.last_blur == 0.0  # clean frame: untouched either way
        e = []
        for seed in range(8):
            noise, _ = NoiseStages(image_sigma=96.0).build(np.random.default_rng(seed))
            left, right = noise(frame.left, frame.right)
            pipe.reset()
            est = pipe.process(left, right, frame.mask)
            assert est.valid
            assert (pipe.last_blur > 1.5) == denoise
            e.append(math.hypot(est.x, est.y) - math.hypot(clean.x, clean.y))
        errors[denoise] = np.array(e)
    print(f"\nbias raw {errors[False].mean():+.4f} m, denoised {errors[True].mean():+.4f} m")
    assert errors[False].mean() > 0.02  # the bias this module exists for
    assert abs(errors[True].mean()) < 0.5 * errors[False].mean()
    assert errors[True].std() < errors[False].std()
