"""Noise-adaptive pre-smoothing of a stereo pair before detection and matching.

Heavy sensor noise does not only scatter the stereo estimate, it *biases* it: SGBM's disparities
over the person come out low (more in the middle of the body than at its edges, and the same
with the oracle mask, so it is the matcher, not the detector), and the range from the visible
surface comes out long. A follower that trusts that range drives closer than d_d. Smoothing
both images with a Gaussian of a couple of pixels first removes most of the bias and cuts the
scatter, while on clean images the same smoothing would blur texture for nothing. The tests
check it on rendered frames of the box-torso proxy at σ = 96 grey levels: without smoothing the
range is more than 2 cm long, with it the bias is at most half that and the scatter smaller.
(The default range cue, the outline, is not biased by noise in the first place: see
:mod:`.pipeline`.)

So the smoothing is adaptive: the noise level is estimated from the left image itself and the
pair is smoothed only when there is noise to remove:

* the noise σ_n [grey levels] of the grey image is estimated from the response to the 3×3
  operator N = [[1, −2, 1], [−2, 4, −2], [1, −2, 1]] (Immerkær 1996, *Fast noise variance
  estimation*), which cancels locally linear intensity: σ(N ∗ noise) = 6σ_n. Its median
  absolute value (MAD, ×1.4826 for a Gaussian) rather than Immerkær's mean ignores edges and
  texture, which occupy a minority of pixels, so clean renders estimate (close to) no noise.
* σ_b = σ_n / :data:`SIGMA_PER_BLUR` px, capped at :data:`MAX_BLUR`, and nothing below
  :data:`MIN_NOISE` grey levels (where the bias is below the refinement's own error).

Where it would fail: the estimate assumes white noise; strongly textured scenes (foliage,
gravel) where most 3×3 neighbourhoods are not locally linear read as noise and get smoothed,
and compressed or demosaiced camera noise, which is spatially correlated, reads as less noise
than it is.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from stereotrack.perception.stereo.matcher import to_gray

MIN_NOISE = 3.0
"""[grey levels] estimated noise below which the pair is left as it is."""
SIGMA_PER_BLUR = 22.0
"""[grey levels per px] σ_b = σ_n / SIGMA_PER_BLUR (≈ 1 px at σ_n = 22, 2 px at 44)."""
MAX_BLUR = 2.5
"""[px] the largest pre-smoothing σ."""

_N = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


def estimate_noise(gray: np.ndarray, stride: int | None = None) -> float:
    """Robust estimate of the white-noise σ [grey levels] of a grey image (module doc):
    1.4826·median|N ∗ I| / 6 over the interior, on every ``stride``-th row and column (None:
    the stride that leaves about 20 000 samples, at least 2)."""
    g = np.asarray(gray, dtype=np.float32)
    if g.ndim != 2 or min(g.shape) < 3:
        raise ValueError(f"estimate_noise: expected a 2-D image of at least 3×3, got {g.shape}")
    if stride is None:
        stride = max(2, math.ceil(math.sqrt(g.size / 20_000)))
    response = cv2.filter2D(g, cv2.CV_32F, _N)[1:-1:stride, 1:-1:stride]
    return float(1.4826 * np.median(np.abs(response)) / 6.0)


def blur_sigma(noise: float) -> float:
    """The pre-smoothing σ_b [px] for an estimated noise σ_n (0 = leave the pair alone)."""
    if not noise >= MIN_NOISE:  # also NaN
        return 0.0
    return min(MAX_BLUR, noise / SIGMA_PER_BLUR)


def denoise_pair(
    left: np.ndarray, right: np.ndarray, left_gray: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, float]:
    """(left, right, σ_b): the pair smoothed by the σ_b its left image's noise calls for, or
    the inputs themselves (σ_b = 0). ``left_gray``: the left image in grey, if already at hand
    (the estimate is made on it)."""
    gray = to_gray(left) if left_gray is None else left_gray
    sigma = blur_sigma(estimate_noise(gray))
    if sigma == 0.0:
        return left, right, 0.0
    k = 2 * math.ceil(3.0 * sigma) + 1
    smooth = [
        cv2.GaussianBlur(im, (k, k), sigma, borderType=cv2.BORDER_REFLECT_101)
        for im in (left, right)
    ]
    return smooth[0], smooth[1], sigma
