"""Perception without pixels: ideal ground truth and the analytic stereo error model.

Both take the target's true position in the robot frame (REP-103: x forward, y left) and return
an estimate ``(est_x, est_y, valid)`` in the same frame. The model-world camera sits at the axle
midpoint looking along the robot's x axis, with its image +X to the robot's right.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike
from pydantic import Field, StrictFloat
from pydantic.dataclasses import dataclass

from stereotrack.perception.params import PARAMS


@dataclass(frozen=True, config=PARAMS)
class DisparityNoise:
    """The stereo error model's noise levels (in section ``[noise]``): σ_d on the disparity
    and σ_u on the target's image column. They drive ``--perception noisy`` and are the σ the
    stereo pipeline reports its estimates with."""

    # keyword-only: a subclass's own fields come after these (pydantic's Field ignores the
    # decorator's kw_only), so positional arguments would land in the wrong ones
    sigma_d: StrictFloat = Field(0.25, ge=0, kw_only=True, description="[px] disparity noise σ_d")
    sigma_u: StrictFloat = Field(
        0.25, ge=0, kw_only=True, description="[px] image-column noise σ_u"
    )


@dataclass(frozen=True, config=PARAMS, kw_only=True)
class StereoErrorModel(DisparityNoise):
    """First-order error model of a rectified stereo pair.

    Depth from disparity is Z = f·B/δ, so a disparity error σ_d [px] gives
    σ_Z = Z²·σ_d/(f·B) [m]; a column error σ_u [px] gives a lateral error Z·σ_u/f.
    """

    focal_px: StrictFloat = Field(gt=0, kw_only=True, description="[px] focal length f")
    baseline: StrictFloat = Field(gt=0, kw_only=True, description="[m] baseline B")

    def depth_sigma(self, z: ArrayLike) -> np.ndarray:
        """σ_Z = Z²·σ_d/(f·B) [m] at depth Z [m]."""
        z = np.asarray(z, dtype=float)
        return z * z * self.sigma_d / (self.focal_px * self.baseline)

    def disparity(self, z: ArrayLike) -> np.ndarray:
        """δ = f·B/Z [px] at depth Z [m]."""
        return self.focal_px * self.baseline / np.asarray(z, dtype=float)


class IdealPerception:
    """The true target position, always valid."""

    name = "ideal"

    def __call__(self, x: float, y: float) -> tuple[float, float, bool]:
        return x, y, True


class NoisyPerception:
    """Ground truth seen through :class:`StereoErrorModel`, sample by sample.

    The true point is projected to a disparity δ = f·B/Z and a column u = f·X/Z (camera X to the
    right, Z forward); Gaussian noise of σ_d and σ_u is added to them and the point is
    triangulated back, so range errors grow as Z² (and skew at long range) as real stereo does.
    A target behind the camera, or a noisy disparity ≤ 0, gives no estimate (``valid`` False).

    Args:
        model: the error model (the nominal calibration perception assumes).
        rng: this stage's own generator (spawned from the run's).
        disparity_scale, disparity_offset: a calibration error the model does not know: the
            true disparity is ``disparity_scale·f·B/Z + disparity_offset`` [px] (a baseline
            scale error scales it; a relative yaw of the right camera, f·tan(yaw), or a shift of
            its principal point, −Δc_x, offsets it), while triangulation assumes f·B/Z.
    """

    name = "noisy"

    def __init__(
        self,
        model: StereoErrorModel,
        rng: np.random.Generator,
        disparity_scale: float = 1.0,
        disparity_offset: float = 0.0,
    ) -> None:
        self.model, self.rng = model, rng
        self.fb = model.focal_px * model.baseline  # [px·m] f·B
        self.disparity_scale, self.disparity_offset = disparity_scale, disparity_offset

    def __call__(self, x: float, y: float) -> tuple[float, float, bool]:
        if x <= 0.0:
            return math.nan, math.nan, False
        n_d, n_u = self.rng.standard_normal(2)
        f = self.model.focal_px
        disparity = (
            self.disparity_scale * self.fb / x + self.disparity_offset
            + self.model.sigma_d * float(n_d)
        )  # fmt: skip
        if disparity <= 0.0:
            return math.nan, math.nan, False
        z = self.fb / disparity
        u = -f * y / x + self.model.sigma_u * float(n_u)
        return z, -u * z / f, True
