"""The band search (perception.pipeline) against independent truths: the matcher's full-range
search on the same pair, and the rendered ground-truth depth; the naive baseline
(perception.naive) against the same truths."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.perception.stereo.baseline import NaivePipeline, naive_estimate
from stereotrack.perception.stereo.matcher import DisparityMatcher, MatcherConfig
from stereotrack.perception.stereo.pipeline import PipelineConfig, StereoPipeline
from stereotrack.perception.stereo.refine import refine_disparity
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.targets import PolylinePath


def textured_pair(d: int, h: int = 120, w: int = 200, seed: int = 0):
    """A random-texture pair with a constant integer disparity d: right(x) = left(x + d)."""
    rng = np.random.default_rng(seed)
    wide = cv2.GaussianBlur(rng.uniform(0, 255, (h, w + d)).astype(np.float32), (0, 0), 1.0)
    wide = cv2.normalize(wide, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return np.ascontiguousarray(wide[:, :w]), np.ascontiguousarray(wide[:, d:])


@pytest.mark.parametrize("d", [9, 23, 40])
def test_band_equals_full_search_inside_the_band(d):
    left, right = textured_pair(d)
    m = DisparityMatcher(MatcherConfig(num_disparities=64))
    full = m.compute(left, right)
    band = m.compute(left, right, disparities=(d - 8, 16))
    both = np.isfinite(full) & np.isfinite(band)
    assert both[:, 70:].mean() > 0.95
    assert np.mean(np.abs(full[both] - band[both]) <= 1 / 16) >= 0.99
    assert abs(np.median(band[both]) - d) < 0.1
    # the configured range is restored for the next call
    assert np.array_equal(m.compute(left, right), full, equal_nan=True)


def test_refine_on_a_grid_subsample():
    left, right = textured_pair(23)
    mask = np.zeros(left.shape, bool)
    mask[20:100, 80:180] = True
    d_all, s_all = refine_disparity(left, right, mask, 23.3)
    d_sub, s_sub = refine_disparity(left, right, mask, 23.3, max_pixels=800)
    assert abs(d_all - 23) < 0.02 and abs(d_sub - 23) < 0.03
    assert s_all < s_sub < 5 * s_all  # fewer pixels, larger (honest) standard error


def _standing(x, y):
    facing = math.atan2(y, x) + math.pi
    dx, dy = 1e-4 * math.cos(facing), 1e-4 * math.sin(facing)
    return PolylinePath(waypoints=[(x, y), (x + dx, y + dy)], speed=1e-9, loop=False)


@pytest.fixture(scope="module")
def rendered():
    """The person standing at 1.0, 2.5 and 5 m (slightly off-axis): frames and the rig."""
    out = []
    for rng in (1.0, 2.5, 5.0):
        x, y = rng * math.cos(0.1), rng * math.sin(0.1)
        world = PyBulletWorld(RobotParams(), _standing(x, y), (0, 0, 0), 240.0)
        rig = world.rig
        world._last_target = (x, y)
        world._place_human(0.0)
        out.append((world.render_stereo(), rig))
        world.close()
    return out


def _true_disparity(frame, rig, mask):
    return rig.fx * rig.baseline / float(np.median(frame.depth[mask]))


def test_band_search_agrees_with_full_search_and_falls_back(rendered):
    for frame, rig in rendered:
        args = (rig.K, rig.baseline, rig.mount_pose_robot(0.0))
        # the surface cue: the matched disparities are what the band search is judged on
        full = PipelineConfig(band=0, range_cue="surface")
        reference = StereoPipeline(*args, full).process(frame.left, frame.right)
        pipe = StereoPipeline(*args, PipelineConfig(range_cue="surface"))
        first = pipe.process(frame.left, frame.right)  # coarse pass, then the band
        assert pipe.predicted_disparity == pytest.approx(first.disparity)
        tracked = pipe.process(frame.left, frame.right)  # band around the last estimate
        d_true = _true_disparity(frame, rig, pipe.last_detection.mask)
        for wrong in (0.3 * d_true, 1.8 * d_true):  # a prediction the band cannot cover
            pipe.predicted_disparity = wrong
            fallback = pipe.process(frame.left, frame.right)
            assert fallback.valid
            assert fallback.disparity == pytest.approx(tracked.disparity, rel=0.03, abs=0.3)
        for est in (first, tracked):
            assert est.valid and reference.valid
            assert est.disparity == pytest.approx(reference.disparity, rel=0.03, abs=0.3)
            assert est.disparity == pytest.approx(d_true, rel=0.06)
            assert math.hypot(est.x - reference.x, est.y - reference.y) < 0.05 * reference.range


def test_naive_baseline_agrees_with_the_pipeline(rendered):
    for frame, rig in rendered:
        args = (rig.K, rig.baseline, rig.mount_pose_robot(0.0))
        ours = StereoPipeline(*args).process(frame.left, frame.right)
        naive = NaivePipeline(*args).process(frame.left, frame.right)
        assert naive == naive_estimate(frame.left, frame.right, *args)
        assert ours.valid and naive.valid
        d_true = _true_disparity(frame, rig, frame.mask)
        assert naive.disparity == pytest.approx(d_true, rel=0.08)
        assert abs(naive.range - ours.range) < 0.06 * ours.range
