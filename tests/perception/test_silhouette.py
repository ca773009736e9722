"""The silhouette range cue (perception/pipeline.py, ``range_cue = "silhouette"``): the edge
disparity against masks shifted by a known amount, its guards, and on rendered frames that
heavy image noise moves it far less than the surface cue."""

import math

import numpy as np
import pytest

from stereotrack.control.robot import RobotParams
from stereotrack.perception.noise import NoiseStages
from stereotrack.perception.stereo.pipeline import (
    MIN_SILHOUETTE_ROWS,
    PipelineConfig,
    StereoPipeline,
    silhouette_disparity,
)
from stereotrack.sim.worlds.pybullet import PyBulletWorld
from stereotrack.sim.worlds.scene import HumanParams, SceneParams


def ellipse_mask(h=120, w=200, cx=100.0, cy=60.0, a=30.0, b=50.0):
    y, x = np.mgrid[0:h, 0:w]
    return ((x - cx) / a) ** 2 + ((y - cy) / b) ** 2 <= 1.0


@pytest.mark.parametrize("shift", [0.0, 3.0, 7.5, 12.25])
def test_shifted_outline_gives_its_shift(shift):
    """The right mask is the left one moved left by ``shift`` px: the outline's disparity is
    the shift (sub-pixel shifts come out of the mean over rows to within 0.05 px)."""
    left = ellipse_mask(cx=100.0)
    right = ellipse_mask(cx=100.0 - shift)
    d, n = silhouette_disparity(left, right)
    assert n == np.count_nonzero(left.any(axis=1) & right.any(axis=1))
    assert d == pytest.approx(shift, abs=0.05)


def test_rows_cut_by_the_border_are_left_out():
    left = ellipse_mask(cx=25.0)  # its left edge reaches column 0 in the middle rows
    right = ellipse_mask(cx=20.0)
    d, n = silhouette_disparity(left, right, border_margin=2)
    assert n < np.count_nonzero(left.any(axis=1))
    assert d == pytest.approx(5.0, abs=0.05)


def test_too_few_rows_is_nan_and_shapes_must_match():
    left = np.zeros((50, 60), bool)
    left[10 : 10 + MIN_SILHOUETTE_ROWS - 1, 20:30] = True
    d, n = silhouette_disparity(left, left)
    assert math.isnan(d) and n == MIN_SILHOUETTE_ROWS - 1
    with pytest.raises(ValueError, match="right_mask"):
        silhouette_disparity(left, left[:, :-1])


def test_unknown_range_cue_is_rejected():
    with pytest.raises(ValueError, match="range_cue"):
        PipelineConfig(range_cue="centroid")


@pytest.fixture(scope="module")
def rendered(standing):
    """The box-torso proxy (``scene.human.shape = "box"``, the shape the noise bias was
    measured on) 1.6 m ahead, turned 20° from facing away (seen from behind at an angle, as
    when following): the case where noise biased the surface cue most."""
    box = SceneParams(human=HumanParams(shape="box"))
    target = standing(1.6, 0.0, math.radians(20))
    world = PyBulletWorld(RobotParams(), target, (0, 0, 0), 240.0, scene=box)
    frame, rig = world.render_stereo(), world.rig
    world.close()
    return frame, rig


def test_noise_moves_the_silhouette_cue_far_less_than_the_surface_cue(rendered):
    """σ = 48 and 96 grey levels per channel, 6 seeds each: the mean range change against the
    clean frame (measured: surface +5.6 / +7.4 cm, silhouette +0.9 / +0.6 cm). The silhouette
    cue is used on every frame (the right image's blob is the person)."""
    frame, rig = rendered
    shift = {}
    for cue in ("surface", "silhouette"):
        pipe = StereoPipeline(
            rig.K, rig.baseline, rig.mount_pose_robot(0.0), PipelineConfig(range_cue=cue)
        )
        clean = pipe.process(frame.left, frame.right)
        assert clean.valid and pipe.last_range_cue == cue
        for sigma in (48.0, 96.0):
            e = []
            for seed in range(6):
                noise, _ = NoiseStages(image_sigma=sigma).build(np.random.default_rng(seed))
                est = pipe.process(*noise(frame.left, frame.right))
                assert est.valid and pipe.last_range_cue == cue
                e.append(est.range - clean.range)
            shift[cue, sigma] = float(np.mean(e))
    print("\n" + ", ".join(f"{c} σ{s:g}: {v:+.4f} m" for (c, s), v in shift.items()))
    for sigma in (48.0, 96.0):
        assert shift["surface", sigma] > 0.02  # the bias the cue exists for
        assert abs(shift["silhouette", sigma]) < 0.25 * shift["surface", sigma]


def test_an_implausible_outline_falls_back_to_the_surface_cue(rendered, monkeypatch):
    """An outline whose depth is more than ``silhouette_tolerance`` from the surface's (the
    right image's blob is something else) is not used: the estimate is the surface cue's,
    exactly. Within the tolerance it is used, and the range follows it."""
    import stereotrack.perception.stereo.pipeline as pipeline

    frame, rig = rendered
    args = (rig.K, rig.baseline, rig.mount_pose_robot(0.0))
    surface = StereoPipeline(*args, PipelineConfig(range_cue="surface"))
    ref = surface.process(frame.left, frame.right)
    fb = rig.K[0, 0] * rig.baseline
    for dz, used in ((0.3, "silhouette"), (0.5, "surface"), (-0.5, "surface")):
        d_fake = fb / (fb / ref.disparity + dz)
        monkeypatch.setattr(pipeline, "silhouette_disparity", lambda *a, d=d_fake, **k: (d, 50))
        pipe = StereoPipeline(*args, PipelineConfig(range_cue="silhouette"))
        est = pipe.process(frame.left, frame.right)
        assert pipe.last_range_cue == used
        if used == "surface":
            assert est == ref
        else:  # the same ray, scaled by the depth ratio (seen from the camera)
            assert est.disparity == d_fake
            cx, cy = pipe.to_robot(0.0, 0.0, 0.0)
            seen = math.hypot(est.surface_x - cx, est.surface_y - cy)
            ref_seen = math.hypot(ref.surface_x - cx, ref.surface_y - cy)
            assert seen / ref_seen == pytest.approx(ref.disparity / d_fake, rel=1e-9)
            assert est.bearing == pytest.approx(ref.bearing, abs=0.02)


def test_no_outline_in_the_right_image_uses_the_surface_cue(rendered):
    frame, rig = rendered
    args = (rig.K, rig.baseline, rig.mount_pose_robot(0.0))
    right = frame.right.copy()
    right[:, :, 0] = right[:, :, 1]  # no red channel above green: nothing of the person's hue
    ref = StereoPipeline(*args, PipelineConfig(range_cue="surface")).process(frame.left, right)
    pipe = StereoPipeline(*args, PipelineConfig(range_cue="silhouette"))
    assert pipe.process(frame.left, right) == ref and pipe.last_range_cue == "surface"


def test_a_round_torso_makes_the_outline_independent_of_the_facing(standing):
    """The person 1.1 and 1.6 m ahead, facing away, turned 20° and 40°, and facing the robot.
    A box torso seen exactly from behind or the front shows its back or front face as its
    outline, ~10 cm nearer than the outline of the turned box (measured spread of the range
    error over these 8 views: 0.106 m); the round torso's widest section is at its centre's
    depth in every view (0.015 m). The surface cue works on both (|error| ≤ 3 cm)."""
    spread = {}
    for shape in ("box", "round"):
        scene = SceneParams(human=HumanParams(shape=shape))
        errors = {"surface": [], "silhouette": []}
        for rng in (1.1, 1.6):
            for face in (0, 20, 40, 180):
                target = standing(rng, 0.0, math.radians(face))
                world = PyBulletWorld(RobotParams(), target, (0, 0, 0), 240.0, scene=scene)
                frame, rig = world.render_stereo(), world.rig
                world.close()
                for cue in errors:
                    pipe = StereoPipeline(
                        rig.K,
                        rig.baseline,
                        rig.mount_pose_robot(0.0),
                        PipelineConfig(range_cue=cue),
                    )
                    est = pipe.process(frame.left, frame.right)
                    assert est.valid and pipe.last_range_cue == cue
                    errors[cue].append(est.range - rng)
        assert max(abs(e) for e in errors["surface"]) <= 0.03
        spread[shape] = max(errors["silhouette"]) - min(errors["silhouette"])
    assert spread["box"] > 0.08
    assert spread["round"] < 0.03
